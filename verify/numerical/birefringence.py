"""Section 3.3: birefringence at normal and oblique incidence, and the parallel exit.

Uniaxial crystals from air or glass: o and e wave normals, indices, rays (the e-ray walk-off
``tan theta_ray = (n_o/n_e)^2 tan theta_wave``, Born & Wolf ch. 15), polarizations and the
normal-incidence powers; then each transmitted wave through a second, parallel face into
air, where both must leave parallel to the incident wave. Where the paper's statement on
the exit polarizations holds only approximately, docs/errata.md says so.
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from ..batch import Batch
from .cases import (CALCITE, STOKES, UNIAXIALS, incidence, iso, random_frame, random_stokes, random_transverse,
                    request, uniaxial)
from .framework import CaseSet, Check, missing, take

#: Walk-off of calcite at 589.3 nm for a wave normal at 45 deg to the optic axis, to the three
#: decimals quoted: the walk-off formula with Ghosh's indices (:data:`~.cases.CALCITE`).
CALCITE_WALKOFF_DEG = 6.232


def _in_plane_axis(N, u, beta):
    """Optic axis at angle beta from the normal, in the plane spanned by N and u."""
    return cf.unit(np.cos(beta)[..., None] * N + np.sin(beta)[..., None] * u)


def build_biref_normal(rng, cfg):
    rows = []
    for crystal in UNIAXIALS:
        for beta in [45.0, 10.0, 30.0, 60.0, 80.0, *rng.uniform(1, 89, 2)]:
            for st in ["unpolarized", "random", "random"]:
                rows.append((crystal, np.radians(beta), st))
    m = len(rows)
    N, u = random_frame(rng, m)
    beta = np.array([r[1] for r in rows])
    n_o = np.array([r[0][0] for r in rows])
    n_e = np.array([r[0][1] for r in rows])
    c = _in_plane_axis(N, u, beta)
    k = -N
    e1 = random_transverse(rng, k)
    stokes = np.array([STOKES["unpolarized"] if r[2] == "unpolarized" else random_stokes(rng, 1)[0] for r in rows])
    reqs = [request(f"biref-normal-{i:03d}", N[i], iso(1.0), uniaxial(n_o[i], n_e[i], c[i]), k[i],
                    stokes=stokes[i], e1=e1[i]) for i in range(m)]
    m_dir = cf.unit(np.cross(N, c))  # normal of the principal plane (N, c)
    C_in = cf.to_world(cf.stokes_to_coherency2(stokes), e1, np.cross(k, e1))
    f_o = np.einsum("ni,nij,nj->n", m_dir, C_in.real, m_dir)
    R_o, T_o, R_e, T_e, n_th = cf.normal_incidence_uniaxial(1.0, n_o, n_e, np.cos(beta))
    w = cf.uniaxial_waves(np.zeros((m, 3)), -N, c, n_o, n_e)
    data = dict(N=N, c=c, beta=beta, n_o=n_o, n_e=n_e, m=m_dir, n_th=n_th,
                P_o=f_o * T_o, P_e=(1 - f_o) * T_e, R=f_o * R_o + (1 - f_o) * R_e, ray_e=w["ray_e"],
                walkoff=np.abs(cf.walkoff_ray_angle(n_o, n_e, beta) - beta))
    return reqs, data


def m_biref_normal_dirs(c):
    b, d = c.b, c.data
    o, e, r = b.pick(1, "o"), b.pick(1, "e"), b.pick(0)
    err = np.maximum.reduce([cf.norm(take(b.k, o) - b.k_in), cf.norm(take(b.k, e) - b.k_in),
                             cf.norm(take(b.k, r) + b.k_in), cf.norm(take(b.ray, o) - b.k_in),
                             np.abs(cf.dot(take(b.ray, e), d["m"])), cf.norm(take(b.ray, e) - d["ray_e"])])
    return err + missing(o) + missing(e) + missing(r), b.ids


def _fraction_along(C, v):
    """Fraction of a unit-trace coherency's power along real unit vector v."""
    return np.einsum("ni,nij,nj->n", v, C, v).real


def m_biref_normal_pol(c):
    b, d = c.b, c.data
    o, e = b.pick(1, "o"), b.pick(1, "e")
    err = np.maximum(1 - _fraction_along(take(b.C, o), d["m"]), _fraction_along(take(b.C, e), d["m"]))
    return err + missing(o) + missing(e), b.ids


def m_biref_normal_index_power(c):
    b, d = c.b, c.data
    o, e, r = b.pick(1, "o"), b.pick(1, "e"), b.pick(0)
    err = np.maximum.reduce([np.abs(take(b.n, o) - d["n_o"]), np.abs(take(b.n, e) - d["n_th"]),
                             np.abs(take(b.power, o) - d["P_o"]), np.abs(take(b.power, e) - d["P_e"]),
                             np.abs(take(b.power, r) - d["R"])])
    return err + missing(o) + missing(e) + missing(r), b.ids


def m_walkoff(c):
    b, d = c.b, c.data
    e = b.pick(1, "e")
    ang = cf.angle_between(take(b.ray, e), take(b.k, e))
    return np.abs(ang - d["walkoff"]) + missing(e), b.ids


def m_walkoff_published(c):
    b, d = c.b, c.data
    sel = np.flatnonzero((d["n_o"] == CALCITE[0]) & (np.abs(d["beta"] - np.radians(45)) < 1e-15))
    e = b.pick(1, "e")[sel]
    ang = np.degrees(cf.angle_between(take(b.ray, e), take(b.k, e)))
    return np.abs(ang - CALCITE_WALKOFF_DEG) + missing(e), [b.ids[i] for i in sel]


BIREF_NORMAL = CaseSet("biref-normal", build_biref_normal, [
    Check("biref.normal.directions", "3.3 st.1", "normal incidence on a uniaxial crystal, optic axis oblique: "
          "o and e wave normals along the incident one, reflected opposite; incident, o and e rays in the "
          "principal plane (normal, optic axis)", 1e-12, m_biref_normal_dirs),
    Check("biref.normal.polarization", "3.3 st.1", "o wave polarized perpendicular to the principal plane, "
          "e wave in it", 1e-12, m_biref_normal_pol),
    Check("biref.normal.index_power", "3.3", "e phase index 1/n^2 = cos^2/n_o^2 + sin^2/n_e^2; each eigenwave "
          "transmits T = 4n/(1+n)^2 of its share of the input", 1e-12, m_biref_normal_index_power),
    Check("biref.walkoff", "3.3", "e-ray walk-off: tan theta_ray = (n_o/n_e)^2 tan theta_wave", 1e-12, m_walkoff,
          unit="rad"),
    Check("biref.walkoff_published", "3.3", "calcite at 589.3 nm, wave normal at 45 deg to the axis: "
          "walk-off 6.232 deg (published)", 5e-4, m_walkoff_published, unit="deg", published=True),
])


def build_biref_oblique(rng, cfg):
    rows = []
    for crystal in UNIAXIALS:
        for n1 in (1.0, 1.0, 1.5):
            for _ in range(12):
                rows.append((crystal, n1))
    m = len(rows)
    N, u = random_frame(rng, m)
    th = rng.uniform(0, np.radians(85), m)
    k = incidence(N, th, u)
    c = cf.random_unit(rng, m)
    n_o = np.array([r[0][0] for r in rows])
    n_e = np.array([r[0][1] for r in rows])
    n1 = np.array([r[1] for r in rows])
    e1 = random_transverse(rng, k)
    stokes = random_stokes(rng, m)
    reqs = [request(f"biref-oblique-{i:03d}", N[i], iso(n1[i]), uniaxial(n_o[i], n_e[i], c[i]), k[i],
                    stokes=stokes[i], e1=e1[i]) for i in range(m)]
    w = cf.uniaxial_waves(n1[:, None] * cf.tangential(k, N), -N, c, n_o, n_e)
    return reqs, dict(c=c, n_o=n_o, n_e=n_e, n1=n1, w=w)


def m_o_snell(c):
    b, d = c.b, c.data
    o = b.pick(1, "o")
    ko = take(b.k, o)
    snell = np.abs(d["n1"] * cf.norm(np.cross(b.normal, b.k_in)) - d["n_o"] * cf.norm(np.cross(b.normal, ko)))
    err = np.maximum.reduce([cf.norm(ko - d["w"]["k_o"]), np.abs(take(b.n, o) - d["n_o"]), snell])
    return err + missing(o), b.ids


def m_e_wave(c):
    b, d = c.b, c.data
    e = b.pick(1, "e")
    w = d["w"]
    err = np.maximum.reduce([cf.norm(take(b.k, e) - w["k_e"]), np.abs(take(b.n, e) - w["n_e"]),
                             cf.norm(take(b.ray, e) - w["ray_e"])])
    return err + missing(e), b.ids


def m_oblique_pol(c):
    b, d = c.b, c.data
    o, e = b.pick(1, "o"), b.pick(1, "e")
    errs = []
    for idx, want_along in ((o, True), (e, False)):
        kc = np.cross(take(b.k, idx), d["c"])
        ok = cf.norm(kc) > 1e-6
        f = _fraction_along(take(b.C, idx), cf.unit(np.where(ok[:, None], kc, 1.0)))
        errs.append(np.where(ok, (1 - f) if want_along else f, 0.0) + missing(idx))
    return np.maximum(*errs), b.ids


BIREF_OBLIQUE = CaseSet("biref-oblique", build_biref_oblique, [
    Check("biref.oblique.o_snell", "3.3 st.2", "for any angle of incidence the o wave obeys Snell's law with "
          "n2 = n_o (and stays in the plane of incidence)", 1e-12, m_o_snell),
    Check("biref.oblique.e_wave", "3.3", "e wave: wave normal and index from the index surface "
          "k_perp^2/n_e^2 + k_par^2/n_o^2 = 1 with the tangential wave vector conserved; ray along its "
          "gradient", 1e-12, m_e_wave),
    Check("biref.oblique.polarization", "3.3", "o wave polarized perpendicular to the plane (its wave normal, "
          "optic axis), e wave in it", 1e-12, m_oblique_pol),
])


# ---------------------------------------------------------------------------- parallel exit
# The exit through a second, parallel face: chained requests.


def build_exit(rng, cfg):
    rows = []
    for crystal in (CALCITE, (1.5, 2.0)):
        for config in ("normal", "in_plane", "perpendicular", "general"):
            for _ in range(6):
                rows.append((crystal, config))
    m = len(rows)
    N, u = random_frame(rng, m)
    config = np.array([r[1] for r in rows])
    th = np.where(config == "normal", 0.0, rng.uniform(np.radians(5), np.radians(80), m))
    k = incidence(N, th, u)
    beta = rng.uniform(np.radians(5), np.radians(85), m)
    c = np.where((config == "in_plane")[:, None], _in_plane_axis(N, u, beta), cf.random_unit(rng, m))
    c = np.where((config == "normal")[:, None], _in_plane_axis(N, u, beta), c)
    c = np.where((config == "perpendicular")[:, None], cf.unit(np.cross(N, u)), c)
    n_o = np.array([r[0][0] for r in rows])
    n_e = np.array([r[0][1] for r in rows])
    e1 = random_transverse(rng, k)
    stokes = np.tile(STOKES["unpolarized"], (m, 1)).astype(float)
    reqs = [request(f"exit-{i:03d}", N[i], iso(1.0), uniaxial(n_o[i], n_e[i], c[i]), k[i],
                    stokes=stokes[i], e1=e1[i]) for i in range(m)]
    return reqs, dict(N=N, c=c, config=config, n_o=n_o, n_e=n_e)


def follow_exit(b: Batch, data: dict) -> list[dict]:
    """Second face: each transmitted o and e wave meets the parallel exit face (normal N again,
    pointing into the crystal, the incident medium there) and leaves into vacuum."""
    reqs, chain = [], []
    for mode in ("o", "e"):
        idx = b.pick(1, mode)
        for i in range(len(b)):
            if idx[i] < 0:
                continue
            med = b.requests[i]["media"]["transmitted"]
            reqs.append(request(f"{b.ids[i]}-{mode}-exit", b.normal[i], med, iso(1.0), b.k[idx[i]], mode=mode))
            chain.append((i, mode))
    data["chain"] = chain
    return reqs


def _exit_waves(c):
    b, b2, d = c.b, c.b2, c.data
    chain = d["chain"]
    first = np.array([i for i, _ in chain], dtype=np.int64)
    modes = np.array([mode for _, mode in chain])
    t = b2.pick(1)
    # cases whose o or e wave never appeared in the first batch are failures too
    lost = [f"{b.ids[i]}-{mode}" for mode in ("o", "e") for i in np.flatnonzero(b.pick(1, mode) < 0)]
    return b, b2, d, first, modes, t, lost


def m_exit_parallel(c):
    b, b2, d, first, modes, t, lost = _exit_waves(c)
    k0 = b.k_in[first]
    err = np.maximum(cf.norm(take(b2.k, t) - k0), cf.norm(take(b2.ray, t) - k0)) + missing(t)
    return np.concatenate([err, np.full(len(lost), np.inf)]), list(b2.ids) + lost


def m_exit_polarization(c):
    b, b2, d, first, modes, t, lost = _exit_waves(c)
    exact = d["config"][first] != "general"
    kx = take(b2.k, t)
    mvec = cf.unit(np.cross(kx, d["c"][first]))
    f = _fraction_along(take(b2.C, t), mvec)
    dev = np.where(modes == "o", 1 - f, f) + missing(t)
    note = ""
    if np.any(~exact):
        note = (f"note: for a general optic-axis orientation the exit polarizations deviate from the paper's "
                f"planes by up to {np.max(dev[~exact]):.3g} in power fraction (see docs/errata.md)")
    ids = [b2.ids[i] for i in np.flatnonzero(exact)] + lost
    return np.concatenate([dev[exact], np.full(len(lost), np.inf)]), ids, note


def m_exit_linear(c):
    b, b2, d, first, modes, t, lost = _exit_waves(c)
    C = take(b2.C, t)
    err = np.maximum(1 - cf.degree_of_polarization(C), cf.circularity(C, take(b2.k, t))) + missing(t)
    return np.concatenate([err, np.full(len(lost), np.inf)]), list(b2.ids) + lost


EXIT = CaseSet("parallel-exit", build_exit, [
    Check("biref.exit.parallel", "3.3 st.2", "after the second parallel face the o- and e-derived waves leave "
          "parallel to the incident wave, for any angle of incidence", 1e-12, m_exit_parallel),
    Check("biref.exit.polarization", "3.3 st.2", "exit o wave polarized perpendicular to the plane (exit wave "
          "normal, optic axis), e wave in it: exact at normal incidence and for an optic axis in or "
          "perpendicular to the plane of incidence", 1e-12, m_exit_polarization,
          erratum="the paper states it for any orientation; in general it holds only approximately"),
    Check("biref.exit.linear", "3.3 st.2", "both exit waves are linearly polarized (DOP 1, S3 = 0) for any "
          "orientation", 1e-12, m_exit_linear),
], follow_up=follow_exit)
