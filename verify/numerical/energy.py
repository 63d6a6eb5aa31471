"""Energy conservation over random lossless interfaces.

The powers of all outgoing waves must sum to 1 for any lossless, non-magnetic interface:
isotropic, uniaxial, biaxial and tensor media on either side, twins of one crystal, wave
normals near optic axes and binormals, grazing incidence. The set is built in chunks of
:attr:`~.framework.Config.chunk` cases, each from its own seed, so its size does not change
the cases it starts with. A chunk is drawn as arrays, each random quantity for all of its
cases at once (docs/verify.md, "The energy set", lists the mix); the expectation, a power
sum of 1, needs no model, and the closed forms only keep the incident waves physical.
"""
from __future__ import annotations

import math

import numpy as np

from .. import closed_forms as cf
from .cases import WAVELENGTH
from .framework import CaseSet, Check, m_energy

#: media pairs (incident-transmitted) and their shares of the set
PAIRS = ("iso-aniso", "aniso-iso", "aniso-aniso", "twin", "iso-iso")
PAIR_P = (.3, .3, .2, .1, .1)
ISO, UNI, BIAX, TENSOR = 0, 1, 2, 3
_MODES = np.array(["slow", "fast", "o", "e"], dtype=object)


def _indices(rng, m, k):
    """``m`` rows of ``k`` sorted indices in [1.3, 2.2], each row's at least 0.005 apart."""
    n = np.sort(rng.uniform(1.3, 2.2, (m, k)), axis=1)
    while k > 1:
        bad = np.flatnonzero(np.min(np.diff(n, axis=1), axis=1) <= 5e-3)
        if bad.size == 0:
            break
        n[bad] = np.sort(rng.uniform(1.3, 2.2, (bad.size, k)), axis=1)
    return n


def _media(rng, kind, n_iso=None, twin_of=None):
    """Random lossless media of ``kind`` (codes ISO..TENSOR) as arrays: principal indices ``n``
    (uniaxial: n_o, n_e, n_e), axes (rows; uniaxial: the optic axis is row 2), the permittivity
    ``eps`` and the optic axes (up to two per medium, ``n_axes`` of them). ``twin_of``: the
    same crystals' indices, in fresh random orientations."""
    m = len(kind)
    axes = cf.random_rotation(rng, m)
    n = np.empty((m, 3))
    iso, uni = kind == ISO, kind == UNI
    n[iso] = (rng.uniform(1.0, 2.2, m) if n_iso is None else n_iso)[iso, None]
    n2 = _indices(rng, m, 2)
    n2 = np.where((rng.uniform(size=m) < 0.5)[:, None], n2[:, ::-1], n2)  # n_o > n_e or n_o < n_e
    n[uni] = n2[uni][:, [0, 1, 1]]
    n3 = _indices(rng, m, 3)
    as_uniaxial = (kind == TENSOR) & (rng.uniform(size=m) < 0.25)  # two equal eigenvalues
    n3[as_uniaxial, 1] = n3[as_uniaxial, 0]
    bt = ~iso & ~uni
    n[bt] = n3[bt]
    if twin_of is not None:
        n = twin_of["n"].copy()
        as_uniaxial = twin_of["as_uniaxial"]
    c = axes[:, 2]
    eps = np.einsum("mki,mk,mkj->mij", axes, n**2, axes)  # A^T diag(n^2) A
    eps_uni = n[:, :1, None] ** 2 * np.eye(3) + (n[:, 1] ** 2 - n[:, 0] ** 2)[:, None, None] * (
        c[:, :, None] * c[:, None, :])
    eps = np.where(uni[:, None, None], eps_uni, eps)
    eps = np.where(iso[:, None, None], n[:, :1, None] ** 2 * np.eye(3), eps)
    eps = np.where((kind == TENSOR)[:, None, None], (eps + np.swapaxes(eps, 1, 2)) / 2, eps)
    # optic axes: the uniaxial axis; a biaxial medium's binormals (Born & Wolf §15.3.2)
    ea, eb, eg = (n[:, j] ** -2.0 for j in range(3))
    with np.errstate(invalid="ignore"):
        V = np.arctan2(np.sqrt(np.maximum(ea - eb, 0)), np.sqrt(np.maximum(eb - eg, 0)))
    x = axes[:, 0]
    opt = np.stack([np.cos(V)[:, None] * c + np.sin(V)[:, None] * x,
                    np.cos(V)[:, None] * c - np.sin(V)[:, None] * x], axis=1)
    opt[uni | as_uniaxial, 0] = c[uni | as_uniaxial]
    n_axes = np.where(iso, 0, np.where(uni | as_uniaxial, 1, 2))
    return dict(kind=kind, n=n, axes=axes, eps=eps, opt=opt, n_axes=n_axes, as_uniaxial=as_uniaxial)


def _rotate_away(rng, axis, delta):
    """Unit vectors at angle ``delta`` from the unit ``axis`` rows, offset in random directions."""
    perp = cf.unit(np.cross(axis, cf.random_unit(rng, len(axis))))
    return cf.unit(np.cos(delta)[:, None] * axis + np.sin(delta)[:, None] * perp)


def _near_axis(rng, med):
    """One of each medium's optic axes, either sign, moved 1e-9..1e-3 rad away."""
    m = len(med["kind"])
    pick = np.minimum(rng.integers(0, 2, m), np.maximum(med["n_axes"] - 1, 0))
    axis = med["opt"][np.arange(m), pick] * rng.choice([-1.0, 1.0], m)[:, None]
    return _rotate_away(rng, axis, 10 ** rng.uniform(-9, -3, m))


def _incident_ray(med, k, mode):
    """Ray of the incident eigenwave (closed forms: the index of the mode, the null vector of
    ``eps - n^2 (I - k k^T)`` and its Poynting direction), to keep the requests physical."""
    n = med["n"]
    slow, fast = cf.phase_indices(med["eps"], k)
    cos_axis = cf.dot(k, med["axes"][:, 2])
    idx = np.select([mode == 0, mode == 1, mode == 2],
                    [slow, fast, n[:, 0]], cf.extraordinary_index(n[:, 0], n[:, 1], cos_axis))
    M = med["eps"] - idx[:, None, None] ** 2 * (np.eye(3) - k[:, :, None] * k[:, None, :])
    w, v = np.linalg.eigh(M)
    E = v[np.arange(len(k)), :, np.argmin(np.abs(w), axis=1)]
    return cf.poynting_direction(k, (E[:, :, None] * E[:, None, :]).astype(complex))


def _medium_json(med, i):
    kind, n = med["kind"][i], med["n"][i]
    if kind == ISO:
        return {"type": "isotropic", "n": float(n[0])}
    if kind == UNI:
        return {"type": "uniaxial", "n_o": float(n[0]), "n_e": float(n[1]),
                "optic_axis": med["axes"][i, 2].tolist()}
    if kind == BIAX:
        return {"type": "biaxial", "n": n.tolist(), "axes": med["axes"][i].tolist()}
    return {"type": "tensor", "epsilon": med["eps"][i].tolist()}


def random_cases(rng, m, start=0):
    """``m`` random lossless interface requests, ids ``energy-{start}``... (see :data:`ENERGY`)."""
    pair = rng.choice(len(PAIRS), size=m, p=PAIR_P)
    aniso_in, aniso_out = np.isin(pair, (1, 2, 3)), np.isin(pair, (0, 2, 3))
    kin = np.where(aniso_in, rng.integers(UNI, TENSOR + 1, m), ISO)
    kout = np.where(pair == 3, kin, np.where(aniso_out, rng.integers(UNI, TENSOR + 1, m), ISO))
    mi = _media(rng, kin)
    vacuum = (pair == 1) & (rng.uniform(size=m) < 0.5)  # often a crystal-vacuum face from inside
    mo = _media(rng, kout, n_iso=np.where(vacuum, 1.0, rng.uniform(1.0, 2.2, m)),
                twin_of=None)
    twin = pair == 3
    if np.any(twin):  # the same crystal on both sides, rotated (a twin or grain boundary)
        mt = _media(rng, kout, twin_of=mi)
        for key in ("n", "axes", "eps", "opt", "n_axes", "as_uniaxial"):
            mo[key] = np.where(twin.reshape((m,) + (1,) * (mo[key].ndim - 1)), mt[key], mo[key])

    u = rng.uniform(size=m)
    N = cf.random_unit(rng, m)
    near_in = (u < 0.2) & (kin != ISO)  # wave normal 1e-9..1e-3 rad from an optic axis / binormal
    near_out = ~near_in & (u < 0.3) & (kout != ISO)  # transmitted wave normal near one (normal incidence)
    plain = ~near_in & ~near_out
    k_in = _near_axis(rng, mi)
    N_in = np.where((cf.dot(k_in, N) > 0)[:, None], -N, N)
    N_in = np.where((np.abs(cf.dot(k_in, N_in)) < 1e-3)[:, None], cf.unit(N_in - 0.5 * k_in), N_in)
    N_out = -_near_axis(rng, mo)
    cos_i = np.where(u < 0.4, 10 ** rng.uniform(-9, -3, m), rng.uniform(1e-3, 1.0, m))  # grazing, or any
    t = cf.unit(np.cross(N, cf.random_unit(rng, m)))
    k_plain = cf.unit(np.sqrt(np.maximum(0.0, 1 - cos_i**2))[:, None] * t - cos_i[:, None] * N)
    N = np.select([near_in[:, None], near_out[:, None]], [N_in, N_out], N)
    k = np.select([near_in[:, None], near_out[:, None]], [k_in, -N_out], k_plain)

    e1 = cf.unit(np.cross(k, cf.random_unit(rng, m)))
    stokes = np.concatenate([np.ones((m, 1)), cf.random_unit(rng, m) * rng.uniform(0, 1, (m, 1))], axis=1)
    mode = np.where(kin == UNI, rng.integers(0, 4, m), rng.integers(0, 2, m))  # slow, fast (o, e)
    aniso = np.flatnonzero(kin != ISO)
    if aniso.size:  # the incident energy must flow towards the interface: else another normal
        sub = {key: v[aniso] for key, v in mi.items()}
        ray = _incident_ray(sub, k[aniso], mode[aniso])
        for _ in range(100):
            Na = N[aniso]
            bad = (cf.dot(k[aniso], Na) >= 0) | (cf.dot(ray, Na) >= -1e-6)
            if not np.any(bad):
                break
            Na[bad] = cf.random_unit(rng, int(bad.sum()))
            N[aniso] = Na

    reqs = []
    N_l, k_l, e1_l, st_l, modes = N.tolist(), k.tolist(), e1.tolist(), stokes.tolist(), _MODES[mode]
    for i in range(m):
        if kin[i] == ISO:
            inc = {"wave_normal": k_l[i], "stokes": st_l[i], "e1": e1_l[i]}
        else:
            inc = {"wave_normal": k_l[i], "power": 1.0, "mode": modes[i]}
        reqs.append({"id": f"energy-{start + i:07d}", "wavelength_nm": WAVELENGTH, "normal": N_l[i],
                     "media": {"incident": _medium_json(mi, i), "transmitted": _medium_json(mo, i)},
                     "incident": inc})
    return reqs


def energy_chunks(cfg):
    return max(1, math.ceil(cfg.cases / cfg.chunk))


def build_energy(rng, cfg, chunk=0):
    start = chunk * cfg.chunk
    return random_cases(rng, min(cfg.chunk, cfg.cases - start), start), {}


ENERGY = CaseSet("energy-random", build_energy, [
    Check("energy.random", "energy", "powers of all outgoing waves sum to 1 over random lossless cases: "
          "isotropic, uniaxial, biaxial and tensor media; vacuum-crystal, crystal-vacuum (internal reflection, "
          "TIR), crystal-crystal and twins; 20% near an optic axis or binormal, 10% grazing", 1e-12, m_energy),
], chunks=energy_chunks)
