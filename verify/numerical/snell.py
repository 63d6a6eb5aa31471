"""Section 3.1: Snell's law, the law of reflection, the Fresnel powers and polarization transfer.

Isotropic interfaces from both sides (including a nearly index-matched pair) below the
critical angle, for s, p, partially polarized and unpolarized input; expectations from the
closed-form Fresnel equations (:func:`crystalbox.verify.closed_forms.isotropic_interface`).
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from .cases import iso_cases
from .framework import CaseSet, Check, coherency_error, missing, take

ISO_PAIRS = [(1.0, 1.5), (1.5, 1.0), (1.0, 2.4), (2.4, 1.0), (1.33, 1.52), (1.52, 1.33), (1.0, 1.0001)]


def build_snell(rng, cfg):
    def angles(n1, n2):
        grid = np.radians(np.concatenate([[0.0], np.arange(2.5, 90, 7.5), [89.0]]))
        if n1 > n2:  # keep the refraction set below the critical angle (TIR has its own set)
            grid = grid[grid < cf.critical_angle(n1, n2) - 1e-3]
        top = cf.critical_angle(n1, n2) if n1 > n2 else np.pi / 2
        return list(grid) + list(rng.uniform(0, top - 1e-3, 4))
    reqs, data = iso_cases(rng, ISO_PAIRS, angles, ["s", "p", "random", "unpolarized"], "snell")
    # the published Fresnel numbers: glass n = 1.5 from air at 45 deg
    r2, d2 = iso_cases(rng, [(1.0, 1.5)], lambda a, b: [np.radians(45.0)], ["s", "p"], "snell-published")
    data["published"] = (len(reqs), d2)
    return reqs + r2, data


def _plane_normal(b):
    """Unit normal of the plane of incidence per case (NaN at normal incidence)."""
    v = np.cross(b.normal, b.k_in)
    nv = cf.norm(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((nv > 1e-300)[:, None], v / nv[:, None], np.nan)


def m_coplanar(c):
    b = c.b
    pn = _plane_normal(b)
    sel = ~np.isnan(pn[b.case, 0])
    err = np.maximum(np.abs(cf.dot(b.k, pn[b.case])), np.abs(cf.dot(b.ray, pn[b.case])))[sel]
    return err, [b.ids[i] for i in b.case[sel]]


def m_reflection_law(c):
    b = c.b
    r = b.pick(0)
    expected = b.k_in - 2 * cf.dot(b.k_in, b.normal)[:, None] * b.normal
    err = cf.norm(take(b.k, r) - expected) + missing(r)
    # angle of reflection = angle of incidence, stated as angles too
    ang = np.abs(cf.angle_between(take(b.k, r), b.normal) - cf.angle_between(-b.k_in, b.normal))
    return np.maximum(err, ang), b.ids


def m_snell(c):
    b, exp = c.b, c.data["exp"]
    n1, n2 = c.data["n1"], c.data["n2"]
    m = len(n1)
    t = b.pick(1)[:m]
    kt = take(b.k, t)
    sin1 = cf.norm(np.cross(b.normal[:m], b.k_in[:m]))
    sin2 = cf.norm(np.cross(b.normal[:m], kt))
    err = np.abs(n1 * sin1 - n2 * sin2) / n1
    err = np.maximum(err, np.abs(take(b.n, t) - n2) / n2)
    err = np.maximum(err, cf.norm(kt - exp["k_t"]))
    return err + missing(t), b.ids[:m]


def _pub_slice(c):
    start, d2 = c.data["published"]
    return start, d2


def m_fresnel(c):
    b = c.b
    exp = c.data["exp"]
    m = len(c.data["n1"])
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    err = np.abs(take(b.power, r) - exp["power_r"]) + missing(r)
    err = np.maximum(err, np.abs(take(b.power, t) - exp["power_t"]) + missing(t))
    return err, b.ids[:m]


def m_fresnel_published(c):
    b = c.b
    start, _ = _pub_slice(c)
    r = b.pick(0)[start:start + 2]
    want = np.array([0.092013, 0.008466])  # R_s, R_p: the Fresnel equations to 6 digits (Born & Wolf §1.5.3)
    return np.abs(take(b.power, r) - want) + missing(r), b.ids[start:start + 2]


def _stokes_error(b, idx, S_exp, p_exp):
    S = take(b.stokes, idx)
    return np.max(np.abs(S - np.nan_to_num(S_exp)), axis=1) + missing(idx)


def m_iso_polarization(c):
    b = c.b
    exp = c.data["exp"]
    m = len(c.data["n1"])
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    err = coherency_error(b, r, exp["C_r"], exp["power_r"])
    err = np.maximum(err, _stokes_error(b, r, exp["stokes_r"], exp["power_r"]))
    has_t = ~exp["tir"]
    et = np.maximum(coherency_error(b, t, exp["C_t"], exp["power_t"]),
                    _stokes_error(b, t, exp["stokes_t"], exp["power_t"]))
    err = np.maximum(err, np.where(has_t, et, 0.0))
    return err, b.ids[:m]


SNELL = CaseSet("snell", build_snell, [
    Check("snell.coplanarity", "3.1", "incident, reflected and refracted waves (normals and rays) lie in "
          "the plane of incidence with the interface normal", 1e-12, m_coplanar),
    Check("snell.reflection_law", "3.1", "angle of reflection equals angle of incidence: "
          "k_r = k - 2 (k.N) N", 1e-12, m_reflection_law),
    Check("snell.refraction", "3.1", "Snell's law n1 sin a1 = n2 sin a2 (eq. 1), transmitted index n2",
          1e-12, m_snell),
    Check("snell.fresnel_powers", "3.1", "reflected and refracted powers follow the Fresnel equations "
          "(s, p, partially polarized and unpolarized input)", 1e-12, m_fresnel),
    Check("snell.fresnel_published", "3.1", "glass n = 1.5 from air at 45 deg: R_s = 0.092013, "
          "R_p = 0.008466 (published)", 1e-6, m_fresnel_published, published=True),
    Check("snell.polarization", "3.1", "polarization transfer: coherency and Stokes vector of every wave "
          "from the Fresnel amplitudes", 1e-12, m_iso_polarization),
])
