"""Section 3.1: total internal reflection.

Beyond the critical angle arcsin(n2/n1) there is no refracted wave and the reflected power
is the incident one; the reflected wave is elliptical only when the input has both s and p
components (the Fresnel phase difference of Born & Wolf §1.5.4). The paper's condition (2)
and its unconditional "elliptical" are corrected in docs/errata.md.
"""
from __future__ import annotations

import numpy as np

from .. import closed_forms as cf
from .cases import iso_cases
from .framework import CaseSet, Check, coherency_error, missing, take

TIR_PAIRS = [(1.5, 1.0), (1.33, 1.0), (2.4, 1.0), (1.7, 1.5), (1.0001, 1.0)]


def build_tir(rng, cfg):
    def angles(n1, n2):
        tc = cf.critical_angle(n1, n2)
        return list(np.linspace(tc + 0.01, np.radians(89.5), 7)) + list(rng.uniform(tc + 1e-3, np.pi / 2 - 1e-3, 3))
    reqs, data = iso_cases(rng, TIR_PAIRS, angles, ["s", "p", "diag", "circular", "random"], "tir")
    # below the critical angle, the refracted wave must exist
    def below(n1, n2):
        tc = cf.critical_angle(n1, n2)
        return [tc - 0.01, tc / 2]
    r2, d2 = iso_cases(rng, TIR_PAIRS, below, ["random"], "tir-below")
    data["below"] = (len(reqs), len(r2))
    return reqs + r2, data


def m_tir_no_refracted(c):
    b = c.b
    start, cnt = c.data["below"]
    nt = b.count(1)
    above = np.arange(len(b)) < start
    err = np.where(above, (nt > 0) | ~b.tir, (nt == 0) | b.tir).astype(float)
    err = np.where(b.answered, err, np.inf)
    return err, b.ids


def m_tir_full(c):
    b = c.b
    start, _ = c.data["below"]
    r = b.pick(0)[:start]
    return np.abs(take(b.power, r) - 1) + missing(r), b.ids[:start]


def m_tir_elliptical(c):
    b = c.b
    exp = c.data["exp"]
    start, _ = c.data["below"]
    st = np.array(c.data["state"][:start])
    sel = np.flatnonzero(np.isin(st, ["diag", "circular", "random"]))
    r = b.pick(0)[sel]
    circ_m = cf.circularity(take(b.C, r), take(b.k, r))
    circ_e = cf.circularity(exp["C_r"][sel], exp["k_r"][sel])
    err = np.maximum(np.abs(circ_m - circ_e), coherency_error(b, r, exp["C_r"][sel], exp["power_r"][sel]))
    return err, [b.ids[i] for i in sel]


def m_tir_linear(c):
    b = c.b
    exp = c.data["exp"]
    start, _ = c.data["below"]
    st = np.array(c.data["state"][:start])
    sel = np.flatnonzero(np.isin(st, ["s", "p"]))
    r = b.pick(0)[sel]
    C = take(b.C, r)
    err = np.maximum(cf.circularity(C, take(b.k, r)), 1 - cf.degree_of_polarization(C))
    err = np.maximum(err, coherency_error(b, r, exp["C_r"][sel], exp["power_r"][sel]))
    return err, [b.ids[i] for i in sel]


TIR = CaseSet("tir", build_tir, [
    Check("tir.no_refracted", "3.1", "beyond the critical angle arcsin(n2/n1), n1 > n2: no refracted wave "
          "and the TIR flag set; below it the refracted wave exists", 0.0, m_tir_no_refracted,
          erratum="condition (2) of the paper reads arcsin(n1/n2)"),
    Check("tir.full_reflection", "3.1", "totally reflected power equals the incident power", 1e-12, m_tir_full),
    Check("tir.elliptical", "3.1", "mixed s and p input: the totally reflected wave is elliptically "
          "polarized, with the Fresnel phase difference (|S3|/S0 and coherency)", 1e-12, m_tir_elliptical),
    Check("tir.linear_stays_linear", "3.1", "pure s or pure p input stays linearly polarized after total "
          "internal reflection (S3 = 0)", 1e-12, m_tir_linear,
          erratum="the paper says the reflected wave is elliptical without this condition"),
])
