"""Building the suite's requests: media, interface frames, polarization states, materials.

Every request is made by :func:`request`, in the interface protocol's terms
(docs/interface-protocol.md); :func:`iso_cases` also computes the closed-form
expectations of the isotropic case sets.
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from ..batch import incident_phase_index

#: Calcite at 589.3 nm (n_o, n_e): Ghosh's Sellmeier fit (G. Ghosh, Opt. Commun. 163, 95-102, 1999).
CALCITE = (1.65834, 1.48613)
#: The uniaxial crystals of the birefringence and hard sets: calcite (negative), quartz-like, strong positive.
UNIAXIALS = [CALCITE, (1.5443, 1.5534), (1.5, 2.0)]
WAVELENGTH = 589.3


def iso(n):
    return {"type": "isotropic", "n": float(n)}


def uniaxial(n_o, n_e, axis):
    return {"type": "uniaxial", "n_o": float(n_o), "n_e": float(n_e),
            "optic_axis": [float(x) for x in cf.unit(axis)]}


def biaxial(n, axes):
    return {"type": "biaxial", "n": [float(x) for x in n], "axes": [[float(x) for x in a] for a in axes]}


def tensor(eps):
    e = np.asarray(eps, float)
    e = (e + e.T) / 2
    return {"type": "tensor", "epsilon": [[float(x) for x in row] for row in e]}


def request(rid, normal, incident_medium, transmitted_medium, wave_normal, *, stokes=None, e1=None,
            mode=None, power=1.0):
    inc = {"wave_normal": [float(x) for x in wave_normal]}
    if mode is None:
        inc["stokes"] = [float(x) for x in stokes]
        inc["e1"] = [float(x) for x in e1]
    else:
        inc["power"] = float(power)
        inc["mode"] = mode
    return {"id": rid, "wavelength_nm": WAVELENGTH, "normal": [float(x) for x in normal],
            "media": {"incident": incident_medium, "transmitted": transmitted_medium}, "incident": inc}


def incidence(normal, theta, tangent):
    """Unit wave normal at angle ``theta`` from -normal, tilted towards unit ``tangent``."""
    return cf.unit(np.sin(theta)[..., None] * tangent - np.cos(theta)[..., None] * normal)


def random_frame(rng, m):
    """Random interface normals N and unit tangents u (u . N = 0)."""
    N = cf.random_unit(rng, m)
    u = cf.unit(np.cross(N, cf.random_unit(rng, m)))
    return N, u


def random_transverse(rng, k):
    return cf.unit(np.cross(k, cf.random_unit(rng, len(k))))


def random_stokes(rng, m):
    """Random partially polarized Stokes vectors with S0 = 1."""
    d = cf.random_unit(rng, m) * rng.uniform(0, 1, size=(m, 1))
    return np.concatenate([np.ones((m, 1)), d], axis=1)


STOKES = {"unpolarized": [1, 0, 0, 0], "e1": [1, 1, 0, 0], "e2": [1, -1, 0, 0],
          "diag": [1, 0, 1, 0], "circular": [1, 0, 0, 1]}


def iso_cases(rng, pairs, angles_fn, states, prefix):
    """Isotropic requests: for each index pair, each angle, each polarization state."""
    rows = []
    for n1, n2 in pairs:
        for th in angles_fn(n1, n2):
            for st in states:
                rows.append((n1, n2, th, st))
    m = len(rows)
    N, u = random_frame(rng, m)
    n1 = np.array([r[0] for r in rows])
    n2 = np.array([r[1] for r in rows])
    th = np.array([r[2] for r in rows])
    k = incidence(N, th, u)
    s_dir = cf.unit(np.cross(N, u))  # normalize(N x k) for theta > 0
    stokes = np.zeros((m, 4))
    e1 = np.zeros((m, 3))
    rand = random_stokes(rng, m)
    for i, r in enumerate(rows):
        st = r[3]
        p_dir = np.cross(k[i], s_dir[i])
        if st == "s":
            stokes[i], e1[i] = STOKES["e1"], s_dir[i]
        elif st == "p":
            stokes[i], e1[i] = STOKES["e1"], p_dir
        elif st == "random":
            stokes[i], e1[i] = rand[i], random_transverse(rng, k[i:i + 1])[0]
        else:  # a named state on the (s, p) basis
            stokes[i], e1[i] = STOKES[st], s_dir[i]
    reqs = [request(f"{prefix}-{i:04d}", N[i], iso(n1[i]), iso(n2[i]), k[i], stokes=stokes[i], e1=e1[i])
            for i in range(m)]
    exp = cf.isotropic_interface(n1, n2, N, k, stokes, e1)
    data = dict(n1=n1, n2=n2, theta=th, N=N, k=k, stokes=stokes, e1=e1, state=[r[3] for r in rows],
                exp=exp)
    return reqs, data


# ---------------------------------------------------------------------------- random media


def _random_indices(rng, k):
    """k sorted indices in [1.3, 2.2] at least 0.005 apart."""
    while True:
        n = np.sort(rng.uniform(1.3, 2.2, k))
        if k == 1 or np.min(np.diff(n)) > 5e-3:
            return n


def random_medium(rng, kind):
    """A random lossless medium of ``kind`` (isotropic, uniaxial, biaxial or tensor)."""
    if kind == "isotropic":
        return iso(rng.uniform(1.0, 2.2))
    if kind == "uniaxial":
        n = _random_indices(rng, 2)
        if rng.uniform() < 0.5:
            n = n[::-1]
        return uniaxial(n[0], n[1], cf.random_unit(rng, 1)[0])
    axes = cf.random_rotation(rng, 1)[0]
    if kind == "biaxial":
        return biaxial(_random_indices(rng, 3), axes)
    n = _random_indices(rng, 3)
    if rng.uniform() < 0.25:  # a uniaxial medium given as a tensor (two equal eigenvalues)
        n[1] = n[0]
    return tensor(axes.T @ np.diag(n**2) @ axes)


ANISO = ("uniaxial", "biaxial", "tensor")


def rotate_away(rng, axis, delta):
    """A unit vector at angle delta from unit ``axis`` (random direction of the offset)."""
    perp = cf.unit(np.cross(axis, cf.random_unit(rng, 1)[0]))
    return cf.unit(np.cos(delta) * axis + np.sin(delta) * perp)


def incident_ray(medium, k, mode):
    """Ray of the incident eigenwave (closed forms), to keep generated requests physical."""
    eps = cf.epsilon_of(medium)
    n = incident_phase_index(medium, eps, k, {"mode": mode})
    return cf.eigenwave_ray(eps, k, n)


def physical_incidence(medium, N, k, mode, margin=1e-6):
    """True when both the wave normal and the energy of the incident wave go towards the interface."""
    if medium["type"] == "isotropic":
        return float(np.dot(k, N)) < 0
    return float(np.dot(k, N)) < 0 and float(np.dot(incident_ray(medium, k, mode), N)) < -margin
