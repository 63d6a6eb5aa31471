"""Section 3.2: Brewster's angle.

At theta_B = arctan(n2/n1) unpolarized light reflects fully s-polarized at right angles to
the refracted ray (statement 1) and p light is not reflected (statement 2); s light is
partly reflected and the refracted wave exists, so the paper's statement 3 is false
(docs/errata.md), as is its formula (3) for theta_B.
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from .cases import iso_cases
from .framework import CaseSet, Check, missing, take

BREWSTER_PAIRS = [(1.0, 1.5), (1.5, 1.0), (1.0, 1.33), (1.0, 2.4), (1.33, 1.52), (1.52, 1.33)]


def build_brewster(rng, cfg):
    reqs, data = iso_cases(rng, BREWSTER_PAIRS, lambda n1, n2: [cf.brewster_angle(n1, n2)],
                            ["unpolarized", "p", "s", "random"], "brewster")
    return reqs, data


def _sel_state(c, names):
    st = np.array(c.data["state"])
    return np.flatnonzero(np.isin(st, names))


def m_brewster_unpolarized(c):
    b = c.b
    sel = _sel_state(c, ["unpolarized", "random"])
    r = b.pick(0)[sel]
    s = c.data["exp"]["s"][sel]
    ss = s[:, :, None] * s[:, None, :]
    C = take(b.C, r)
    err = np.maximum(cf.norm((C - ss).reshape(len(sel), 9)), 1 - cf.degree_of_polarization(C))
    return err + missing(r), [b.ids[i] for i in sel]


def m_brewster_right_angle(c):
    b = c.b
    sel = _sel_state(c, ["unpolarized", "s", "random"])
    r, t = b.pick(0)[sel], b.pick(1)[sel]
    err = np.abs(cf.dot(take(b.ray, r), take(b.ray, t))) + missing(r) + missing(t)
    return err, [b.ids[i] for i in sel]


def m_brewster_p(c):
    b = c.b
    sel = _sel_state(c, ["p"])
    r, t = b.pick(0)[sel], b.pick(1)[sel]
    R = np.where(r >= 0, take(b.power, r), 0.0)  # an absent reflected wave is a zero one
    err = np.maximum(R, np.abs(take(b.power, t) - 1) + missing(t))
    return err, [b.ids[i] for i in sel]


def m_brewster_s(c):
    b = c.b
    sel = _sel_state(c, ["s"])
    n1, n2 = c.data["n1"][sel], c.data["n2"][sel]
    Rs = ((n1**2 - n2**2) / (n1**2 + n2**2)) ** 2  # r_s at theta_B + theta_t = 90 deg
    r, t = b.pick(0)[sel], b.pick(1)[sel]
    err = np.abs(take(b.power, r) - Rs) + missing(r)
    err = np.maximum(err, np.abs(take(b.power, t) - (1 - Rs)) + missing(t))
    return err, [b.ids[i] for i in sel]


def m_brewster_s_published(c):
    b = c.b
    sel = np.flatnonzero((c.data["n1"] == 1.0) & (c.data["n2"] == 1.5) & (np.array(c.data["state"]) == "s"))
    r = b.pick(0)[sel]
    # the figure of docs/errata.md (the Fresnel equations at theta_B = 56.31 deg for n = 1.5): R_s = 0.1479
    return np.abs(take(b.power, r) - 0.1479) + missing(r), [b.ids[i] for i in sel]


BREWSTER = CaseSet("brewster", build_brewster, [
    Check("brewster.unpolarized", "3.2 st.1", "unpolarized light at theta_B = arctan(n2/n1): the reflected "
          "wave is fully polarized perpendicular to the plane of incidence", 1e-12, m_brewster_unpolarized,
          erratum="formula (3) of the paper reads arctan(n1/n2)"),
    Check("brewster.right_angle", "3.2 st.1", "at theta_B the reflected and refracted rays are at a right "
          "angle", 1e-12, m_brewster_right_angle),
    Check("brewster.p_no_reflection", "3.2 st.2", "p-polarized input at theta_B: no reflected wave, "
          "refracted power equals the incident power", 1e-12, m_brewster_p),
    Check("brewster.s_partial", "3.2 st.3*", "s-polarized input at theta_B is partly reflected, "
          "R_s = ((n1^2-n2^2)/(n1^2+n2^2))^2, and the refracted wave exists (statement 3 is FALSE)",
          1e-12, m_brewster_s, erratum="statement 3 says the refracted ray vanishes and R = 1"),
    Check("brewster.s_published", "3.2 st.3*", "glass n = 1.5: R_s = 0.1479 at theta_B = 56.31 deg "
          "(published)", 5e-5, m_brewster_s_published, published=True),
])
