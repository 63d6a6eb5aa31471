"""The hard cases: where a local model's numerics break down.

A plate cut perpendicular to a binormal (the paper's Fig. 15, where the paper's renderer
failed), wave normals 1e-9..1e-3 rad from an optic axis or a binormal, grazing incidence
and the neighbourhood of the critical angle. Energy must hold everywhere; near the critical
angle the Fresnel powers are compared with a 40-digit reference, in units of a tolerance
scaled by the condition of the problem.
"""
from __future__ import annotations

import math

import numpy as np

from .. import closed_forms as cf
from .cases import (ANISO, STOKES, UNIAXIALS, biaxial, incidence, iso, physical_incidence, random_frame,
                    random_medium, random_stokes, request, rotate_away, uniaxial)
from .framework import PRECISIONS, CaseSet, Check, m_energy, missing, take

#: The paper's hypothetical biaxial crystal (n_alpha, n_beta, n_gamma).
HYPOTHETICAL = (1.3, 1.4, 1.5)
#: Aragonite's principal indices (mineral data).
ARAGONITE = (1.530, 1.680, 1.685)


def m_energy_signed_note(c):
    err, ids = m_energy(c)
    # over the answered cases (unanswered ones fail through err; unsupported ones are not judged)
    excess = np.max(np.where(c.b.answered, c.b.power_sum() - 1, -np.inf)) if np.any(c.b.answered) else 0.0
    return err, ids, f"note: largest excess of the power sum over 1: {excess:.3g}"


def build_fig15(rng, cfg):
    reqs = []
    deltas = [0.0, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 3e-2]
    for crystal in (HYPOTHETICAL, ARAGONITE):
        for rep in range(3):
            axes = cf.random_rotation(rng, 1)[0]
            med = biaxial(crystal, axes)
            bn = cf.binormals(*crystal, axes)[rng.integers(2)] * rng.choice([-1, 1])
            N = bn  # plate cut perpendicular to the binormal
            for d in deltas:
                t = cf.unit(np.cross(N, cf.random_unit(rng, 1)[0]))
                k = cf.unit(math.sin(d) * t - math.cos(d) * N)
                for st in ("unpolarized", "random", "e1"):
                    e1 = cf.unit(np.cross(k, cf.random_unit(rng, 1)[0]))
                    S = STOKES[st] if st != "random" else random_stokes(rng, 1)[0]
                    reqs.append(request(f"fig15-in-{len(reqs):03d}", N, iso(1.0), med, k, stokes=S, e1=e1))
                # the exit face of the plate: the wave inside, within d of the binormal, leaving into air
                kin = cf.unit(math.cos(d / 1.4) * -N + math.sin(d / 1.4) * t)
                for mode in ("slow", "fast"):
                    reqs.append(request(f"fig15-out-{len(reqs):03d}", N, med, iso(1.0), kin, mode=mode))
    return reqs, {}


FIG15 = CaseSet("hard-fig15", build_fig15, [
    Check("hard.fig15_plate", "3 / Fig.15", "near-normal incidence (0..3e-2 rad) on and exit from a plate cut "
          "perpendicular to a binormal of the (1.3, 1.4, 1.5) crystal and aragonite: powers sum to 1, never "
          "above (the paper's renderer failed here)", 1e-12, m_energy_signed_note),
])


def build_near_axis(rng, cfg):
    reqs = []
    media = [("uniaxial", c) for c in UNIAXIALS[:2]] + [("biaxial", HYPOTHETICAL), ("biaxial", ARAGONITE)]
    for kind, crystal in media:
        for d in np.logspace(-9, -3, 7):
            axes = cf.random_rotation(rng, 1)[0]
            med = uniaxial(*crystal, axes[2]) if kind == "uniaxial" else biaxial(crystal, axes)
            opt = cf.optic_axes_of(med)
            ax = opt[rng.integers(len(opt))] * rng.choice([-1, 1])
            k = rotate_away(rng, ax, d)
            N = cf.unit(-k + 0.8 * cf.unit(np.cross(k, cf.random_unit(rng, 1)[0])))
            for mode in ("slow", "fast"):
                reqs.append(request(f"near-axis-{len(reqs):03d}", N, med, iso(1.0), k, mode=mode))
                reqs.append(request(f"near-axis-{len(reqs):03d}", N, med, random_medium(rng, "biaxial"), k,
                                    mode=mode))
            # from air at normal incidence onto a face whose normal is d from the axis
            N2 = -rotate_away(rng, ax, d)
            for st in ("unpolarized", "random"):
                S = STOKES[st] if st != "random" else random_stokes(rng, 1)[0]
                e1 = cf.unit(np.cross(N2, cf.random_unit(rng, 1)[0]))
                reqs.append(request(f"near-axis-{len(reqs):03d}", N2, iso(1.0), med, -N2, stokes=S, e1=e1))
    return reqs, {}


NEAR_AXIS = CaseSet("hard-near-axis", build_near_axis, [
    Check("hard.near_axis", "3 / hard", "wave normals 1e-9..1e-3 rad from an optic axis (calcite, quartz) or a "
          "binormal (1.3/1.4/1.5, aragonite), inside and from air: powers sum to 1", 1e-12, m_energy_signed_note),
])


def build_grazing(rng, cfg):
    reqs = []
    iso_rows = []
    for n1, n2 in [(1.0, 1.5), (1.5, 1.0), (1.33, 1.52), (1.0, 2.4)]:
        for d in np.logspace(-9, -3, 7):
            N, u = random_frame(rng, 1)
            k = cf.unit(math.cos(d) * u[0] - math.sin(d) * N[0])
            for st in ("s", "p", "random"):
                e1 = cf.unit(np.cross(N[0], k)) if st != "p" else np.cross(k, cf.unit(np.cross(N[0], k)))
                S = STOKES["e1"] if st != "random" else random_stokes(rng, 1)[0]
                reqs.append(request(f"grazing-{len(reqs):03d}", N[0], iso(n1), iso(n2), k, stokes=S, e1=e1))
                iso_rows.append((n1, n2, N[0], k, S, e1))
    n_iso = len(reqs)
    for kind in ANISO:
        for d in np.logspace(-9, -3, 7):
            N, u = random_frame(rng, 1)
            k = cf.unit(math.cos(d) * u[0] - math.sin(d) * N[0])
            med = random_medium(rng, kind)
            e1 = cf.unit(np.cross(k, cf.random_unit(rng, 1)[0]))
            reqs.append(request(f"grazing-{len(reqs):03d}", N[0], iso(1.0), med, k, stokes=random_stokes(rng, 1)[0], e1=e1))
            for mode in ("slow", "fast"):
                # grazing inside a crystal: the wave normal (and, when the ray would leave the
                # interface, the mirrored wave normal) 1e-9..1e-3 rad from the face
                kk = k if physical_incidence(med, N[0], k, mode) else cf.unit(k - 2 * np.dot(k, u[0]) * u[0])
                if not physical_incidence(med, N[0], kk, mode):
                    continue
                reqs.append(request(f"grazing-{len(reqs):03d}", N[0], med, iso(1.0), kk, mode=mode))
                reqs.append(request(f"grazing-{len(reqs):03d}", N[0], med, random_medium(rng, kind), kk, mode=mode))
    n1, n2, N, k, S, e1 = (np.array([r[j] for r in iso_rows]) for j in range(6))
    return reqs, dict(n_iso=n_iso, exp=cf.isotropic_interface(n1, n2, N, k, S, e1))


def m_iso_fresnel(c):
    """Powers of the set's first ``n_iso`` (isotropic) cases against the Fresnel powers ``exp``;
    an absent transmitted wave counts as a zero one."""
    b, d = c.b, c.data
    m = d["n_iso"]
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    exp = d["exp"]
    err = np.abs(take(b.power, r) - exp["power_r"]) + missing(r)
    et = np.abs(np.where(t >= 0, take(b.power, t), 0.0) - exp["power_t"])
    return np.maximum(err, et), b.ids[:m]


GRAZING = CaseSet("hard-grazing", build_grazing, [
    Check("hard.grazing_energy", "3 / hard", "grazing incidence, 1e-9..1e-3 rad from the interface, isotropic "
          "and anisotropic on both sides: powers sum to 1", 1e-12, m_energy),
    Check("hard.grazing_fresnel", "3 / hard", "grazing incidence between isotropic media: powers follow the "
          "Fresnel equations (R -> 1)", 1e-12, m_iso_fresnel),
])


def build_critical(rng, cfg):
    reqs, rows = [], []
    for n1, n2 in [(1.5, 1.0), (2.4, 1.0), (1.52, 1.33), (1.0001, 1.0)]:
        tc = float(cf.critical_angle(n1, n2))
        for d in (1e-9, 1e-8, 1e-7, 1e-6, 1e-3):
            for side in (-1, 1):
                th = tc + side * d
                N, u = random_frame(rng, 1)
                k = cf.unit(math.sin(th) * u[0] - math.cos(th) * N[0])
                for st in ("s", "p", "random"):
                    s_dir = cf.unit(np.cross(N[0], k))
                    e1 = s_dir if st != "p" else np.cross(k, s_dir)
                    S = STOKES["e1"] if st != "random" else random_stokes(rng, 1)[0]
                    reqs.append(request(f"critical-{len(reqs):03d}", N[0], iso(n1), iso(n2), k, stokes=S, e1=e1))
                    rows.append((n1, n2, N[0], k, S, e1, side, th, d))
    n_iso = len(reqs)
    aniso_side, aniso_d = [], []
    for crystal in UNIAXIALS[:2]:  # the o wave leaving a uniaxial crystal into air
        tc = math.asin(1 / crystal[0])
        for d in (1e-9, 1e-7, 1e-3):
            for side in (-1, 1):
                N, u = random_frame(rng, 1)
                k = cf.unit(math.sin(tc + side * d) * u[0] - math.cos(tc + side * d) * N[0])
                med = uniaxial(*crystal, cf.random_unit(rng, 1)[0])
                reqs.append(request(f"critical-{len(reqs):03d}", N[0], med, iso(1.0), k, mode="o"))
                aniso_side.append(side)
                aniso_d.append(d)
    n1, n2, N, k, S, e1 = (np.array([r[j] for r in rows]) for j in range(6))
    side = np.array([r[6] for r in rows])
    th = np.array([r[7] for r in rows])
    dd = np.array([r[8] for r in rows])
    exp = cf.isotropic_interface(n1, n2, N, k, S, e1)
    # the reference itself must be far more accurate than the tolerance here: the exact Fresnel
    # powers of the float64 inputs as sent, in 40-digit arithmetic
    import mpmath as mp

    with mp.workdps(40):
        for i in range(len(rows)):
            Ni = [mp.mpf(float(x)) for x in N[i]]
            ki = [mp.mpf(float(x)) for x in k[i]]
            ci = -mp.fsum(a * c for a, c in zip(Ni, ki)) / mp.sqrt(mp.fsum(a * a for a in Ni)) / mp.sqrt(
                mp.fsum(a * a for a in ki))
            a1, a2 = mp.mpf(float(n1[i])), mp.mpf(float(n2[i]))
            c2 = ((a2 - a1) * (a2 + a1) + (a1 * ci) ** 2) / a2**2
            ct = mp.sqrt(c2) if c2 >= 0 else mp.mpc(0, mp.sqrt(-c2))
            Rs = abs((a1 * ci - a2 * ct) / (a1 * ci + a2 * ct)) ** 2
            Rp = abs((a2 * ci - a1 * ct) / (a2 * ci + a1 * ct)) ** 2
            s_dir = exp["s"][i]
            C_in = cf.to_world(cf.stokes_to_coherency2(S[i]), e1[i], np.cross(k[i], e1[i]))
            f_s = float(np.real(s_dir @ C_in @ s_dir))
            R = f_s * Rs + (1 - f_s) * Rp
            exp["power_r"][i] = float(R)
            exp["power_t"][i] = float(1 - R) if c2 >= 0 else 0.0
    # condition: input rounding moves the angle by ~eps; a backward-stable model may be off by
    # that much times |dR/dtheta|. Numerical derivative on the same side of the critical angle.
    h = dd / 10
    k2 = incidence(N, th - side * h, cf.unit(cf.tangential(k, N)))
    exp2 = cf.isotropic_interface(n1, n2, N, k2, S, e1)
    dR = np.abs(exp["power_r"] - exp2["power_r"]) / h
    eps, floor = PRECISIONS[cfg.precision]
    tol = max(1e-12, floor) + 8 * eps * dR
    # The side of the critical angle a model can tell: its rounding of the unit wave normal moves
    # the angle by a few eps, and on the wrong side R jumps (to 1, or away from it), which no
    # tolerance on the slope covers. Cases closer than 16 eps are judged only where that is below
    # the nearest one (float64: all of them; float32: the 1e-3 rad cases).
    d_all = np.concatenate([dd, np.array(aniso_d)])
    return reqs, dict(n_iso=n_iso, exp=exp, side=side, tol=tol, aniso_side=np.array(aniso_side),
                      decidable=d_all > 16 * eps)


def m_critical_flag(c):
    b, d = c.b, c.data
    side = np.concatenate([d["side"], d["aniso_side"]])
    nt = b.count(1)
    above = side > 0
    err = np.where(above, (nt > 0) | ~b.tir, (nt == 0) | b.tir).astype(float)
    keep = d["decidable"]
    return np.where(b.answered, err, np.inf)[keep], np.asarray(b.ids)[keep]


def m_critical_fresnel(c):
    err, ids = m_iso_fresnel(c)
    keep = c.data["decidable"][:len(err)]
    return (err / c.data["tol"])[keep], np.asarray(ids)[keep]


CRITICAL = CaseSet("hard-critical", build_critical, [
    Check("hard.critical_tir", "3.1 / hard", "+-1e-9..1e-3 rad around the critical angle (isotropic pairs, and "
          "the o wave leaving calcite and quartz): TIR exactly beyond it, a refracted wave before it",
          0.0, m_critical_flag),
    Check("hard.critical_energy", "3.1 / hard", "around the critical angle: powers sum to 1", 1e-12, m_energy),
    Check("hard.critical_fresnel", "3.1 / hard", "around the critical angle: Fresnel powers, error in units of "
          "the condition-scaled tolerance 1e-12 + 8 eps |dR/dtheta|", 1.0, m_critical_fresnel, unit="tol"),
])


def build_regressions(rng, cfg):
    from .regressions import REGRESSIONS

    return [dict(req) for _, req in REGRESSIONS], {}


REGRESSION = CaseSet("hard-regressions", build_regressions, [
    Check("hard.regressions", "3 / hard", "fixed cases where a solve once went wrong (grazing waves in "
          "tensor and uniaxial media, 1e-9 rad from a binormal, next to a conical point, a tensor medium's "
          "two reflected waves both labelled slow): powers sum to 1", 1e-12, m_energy_signed_note),
])
