"""The numerical test suite: the paper's section 3, energy conservation and the hard cases.

Debelov & Kozlov (section 3) treat a renderer's *local model* as a procedure: an incident
wave, an interface normal and two media in; reflected and refracted waves with
directions, powers and polarization states out. This module holds the catalogue of tests
on that procedure. Each :class:`Check` has an id, the paper section it comes from, the
statement it tests, a tolerance, and reports the worst error over its cases.

Requests are grouped in *case sets* (:class:`CaseSet`); a set is sent to the model in one
pipelined batch (chained sets send a second batch built from the first answers: the
parallel exit through a second face), and all of its checks run on the answers. Every
answer of every set is also checked against the laws that hold for any lossless
interface (the ``all.*`` rows): finite numbers, energy, phase matching, the wave
equation of each medium and the Poynting direction of each wave.

Expected values come from :mod:`crystalbox.verify.closed_forms` and from published
numbers (``physics-facts.md``), never from the model under test.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import closed_forms as cf
from .batch import Batch, MalformedResponse
from .protocol import ModelFailure

EPS = np.finfo(float).eps

#: Calcite at 589.3 nm (Ghosh 1999, physics-facts.md).
CALCITE = (1.65834, 1.48613)
#: Published walk-off of calcite at 589.3 nm for a wave normal at 45 deg to the axis.
CALCITE_WALKOFF_DEG = 6.232
#: The paper's hypothetical biaxial crystal.
HYPOTHETICAL = (1.3, 1.4, 1.5)
ARAGONITE = (1.530, 1.680, 1.685)
WAVELENGTH = 589.3


# ============================================================================ data model


@dataclass
class Outcome:
    """Result of one check: worst error over its cases and how many exceeded the tolerance."""

    worst: float = 0.0
    cases: int = 0
    failures: int = 0
    worst_case: str | None = None
    message: str = ""

    def merge(self, other: "Outcome") -> "Outcome":
        if other.worst > self.worst or (self.worst_case is None and other.worst_case is not None):
            self.worst, self.worst_case = other.worst, other.worst_case
        self.cases += other.cases
        self.failures += other.failures
        if other.message and not self.message:
            self.message = other.message
        return self


@dataclass
class Check:
    id: str
    section: str
    statement: str
    tolerance: float
    measure: Callable  # (Context) -> (errors array, case ids)
    erratum: str | None = None
    unit: str = ""


@dataclass
class Context:
    """What a check sees: the batch (and the chained second batch) and the set's data."""

    b: Batch
    data: dict
    b2: Batch | None = None


@dataclass
class CaseSet:
    name: str
    build: Callable  # (rng, config) -> (requests, data)
    checks: list[Check]
    follow_up: Callable | None = None  # (Batch, data) -> requests of the second stage
    chunks: Callable | None = None  # (config) -> number of chunks (random sets)


@dataclass
class Config:
    cases: int = 5000  # random cases for energy conservation
    seed: int = 20260114
    chunk: int = 50000


@dataclass
class Result:
    check: Check
    outcome: Outcome
    set_name: str

    @property
    def passed(self) -> bool:
        o = self.outcome
        return (not o.message or o.message.startswith("note:")) and o.failures == 0 and o.cases > 0

    def as_dict(self) -> dict:
        o = self.outcome
        return {"id": self.check.id, "section": self.check.section, "statement": self.check.statement,
                "tolerance": self.check.tolerance, "unit": self.check.unit,
                "worst_error": (o.worst if math.isfinite(o.worst) else str(o.worst)),
                "worst_case": o.worst_case, "cases": o.cases, "failures": o.failures,
                "verdict": "pass" if self.passed else "FAIL", "message": o.message,
                "erratum": self.check.erratum, "case_set": self.set_name}


def evaluate(err, ids, tol) -> Outcome:
    """Outcome of per-item errors (NaN counts as infinite) against ``tol``."""
    err = np.asarray(err, dtype=float).ravel()
    ids = list(ids)
    if err.size == 0:
        return Outcome(cases=0, message="no cases")
    err = np.where(np.isnan(err), np.inf, err)
    i = int(np.argmax(err))
    return Outcome(worst=float(err[i]), cases=int(err.size), failures=int(np.sum(err > tol)),
                   worst_case=str(ids[i]))


# ============================================================================ request helpers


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


def _idx_err(b, idx):
    """inf where a wanted wave is missing."""
    return np.where(idx < 0, np.inf, 0.0)


def _safe(a, idx):
    return a[np.maximum(idx, 0)]


# ============================================================================ 3.1 / 3.2 isotropic sets

ISO_PAIRS = [(1.0, 1.5), (1.5, 1.0), (1.0, 2.4), (2.4, 1.0), (1.33, 1.52), (1.52, 1.33), (1.0, 1.0001)]


def _iso_cases(rng, pairs, angles_fn, states, prefix):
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


def build_snell(rng, cfg):
    def angles(n1, n2):
        grid = np.radians(np.concatenate([[0.0], np.arange(2.5, 90, 7.5), [89.0]]))
        if n1 > n2:  # keep the refraction set below the critical angle (TIR has its own set)
            grid = grid[grid < cf.critical_angle(n1, n2) - 1e-3]
        top = cf.critical_angle(n1, n2) if n1 > n2 else np.pi / 2
        return list(grid) + list(rng.uniform(0, top - 1e-3, 4))
    reqs, data = _iso_cases(rng, ISO_PAIRS, angles, ["s", "p", "random", "unpolarized"], "snell")
    # the published Fresnel numbers: glass n = 1.5 from air at 45 deg
    r2, d2 = _iso_cases(rng, [(1.0, 1.5)], lambda a, b: [np.radians(45.0)], ["s", "p"], "snell-published")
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
    err = cf.norm(_safe(b.k, r) - expected) + _idx_err(b, r)
    # angle of reflection = angle of incidence, stated as angles too
    ang = np.abs(cf.angle_between(_safe(b.k, r), b.normal) - cf.angle_between(-b.k_in, b.normal))
    return np.maximum(err, ang), b.ids


def m_snell(c):
    b, exp = c.b, c.data["exp"]
    n1, n2 = c.data["n1"], c.data["n2"]
    m = len(n1)
    t = b.pick(1)[:m]
    kt = _safe(b.k, t)
    sin1 = cf.norm(np.cross(b.normal[:m], b.k_in[:m]))
    sin2 = cf.norm(np.cross(b.normal[:m], kt))
    err = np.abs(n1 * sin1 - n2 * sin2) / n1
    err = np.maximum(err, np.abs(_safe(b.n, t) - n2) / n2)
    err = np.maximum(err, cf.norm(kt - exp["k_t"]))
    return err + _idx_err(b, t), b.ids[:m]


def _pub_slice(c):
    start, d2 = c.data["published"]
    return start, d2


def m_fresnel(c):
    b = c.b
    exp = c.data["exp"]
    m = len(c.data["n1"])
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    err = np.abs(_safe(b.power, r) - exp["power_r"]) + _idx_err(b, r)
    err = np.maximum(err, np.abs(_safe(b.power, t) - exp["power_t"]) + _idx_err(b, t))
    return err, b.ids[:m]


def m_fresnel_published(c):
    b = c.b
    start, _ = _pub_slice(c)
    r = b.pick(0)[start:start + 2]
    want = np.array([0.092013, 0.008466])  # R_s, R_p (physics-facts.md)
    return np.abs(_safe(b.power, r) - want) + _idx_err(b, r), b.ids[start:start + 2]


def _coherency_error(b, idx, C_exp, p_exp):
    """Frobenius distance of the power-weighted coherencies P C (the field's coherency relative to
    the incident one): well conditioned even for nearly vanishing waves, whose unit-trace
    polarization is undefined to working precision."""
    Cm = _safe(b.C, idx) * _safe(b.power, idx)[:, None, None]
    Ce = np.nan_to_num(C_exp) * p_exp[:, None, None]
    return cf.norm((Cm - Ce).reshape(len(idx), 9)) + _idx_err(b, idx)


def _stokes_error(b, idx, S_exp, p_exp):
    S = _safe(b.stokes, idx)
    return np.max(np.abs(S - np.nan_to_num(S_exp)), axis=1) + _idx_err(b, idx)


def m_iso_polarization(c):
    b = c.b
    exp = c.data["exp"]
    m = len(c.data["n1"])
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    err = _coherency_error(b, r, exp["C_r"], exp["power_r"])
    err = np.maximum(err, _stokes_error(b, r, exp["stokes_r"], exp["power_r"]))
    has_t = ~exp["tir"]
    et = np.maximum(_coherency_error(b, t, exp["C_t"], exp["power_t"]),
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
          "R_p = 0.008466 (published)", 1e-6, m_fresnel_published),
    Check("snell.polarization", "3.1", "polarization transfer: coherency and Stokes vector of every wave "
          "from the Fresnel amplitudes", 1e-12, m_iso_polarization),
])


# ---- total internal reflection

TIR_PAIRS = [(1.5, 1.0), (1.33, 1.0), (2.4, 1.0), (1.7, 1.5), (1.0001, 1.0)]


def build_tir(rng, cfg):
    def angles(n1, n2):
        tc = cf.critical_angle(n1, n2)
        return list(np.linspace(tc + 0.01, np.radians(89.5), 7)) + list(rng.uniform(tc + 1e-3, np.pi / 2 - 1e-3, 3))
    reqs, data = _iso_cases(rng, TIR_PAIRS, angles, ["s", "p", "diag", "circular", "random"], "tir")
    # below the critical angle, the refracted wave must exist
    def below(n1, n2):
        tc = cf.critical_angle(n1, n2)
        return [tc - 0.01, tc / 2]
    r2, d2 = _iso_cases(rng, TIR_PAIRS, below, ["random"], "tir-below")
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
    return np.abs(_safe(b.power, r) - 1) + _idx_err(b, r), b.ids[:start]


def m_tir_elliptical(c):
    b = c.b
    exp = c.data["exp"]
    start, _ = c.data["below"]
    st = np.array(c.data["state"][:start])
    sel = np.flatnonzero(np.isin(st, ["diag", "circular", "random"]))
    r = b.pick(0)[sel]
    circ_m = cf.circularity(_safe(b.C, r), _safe(b.k, r))
    circ_e = cf.circularity(exp["C_r"][sel], exp["k_r"][sel])
    err = np.maximum(np.abs(circ_m - circ_e), _coherency_error(b, r, exp["C_r"][sel], exp["power_r"][sel]))
    return err, [b.ids[i] for i in sel]


def m_tir_linear(c):
    b = c.b
    exp = c.data["exp"]
    start, _ = c.data["below"]
    st = np.array(c.data["state"][:start])
    sel = np.flatnonzero(np.isin(st, ["s", "p"]))
    r = b.pick(0)[sel]
    C = _safe(b.C, r)
    err = np.maximum(cf.circularity(C, _safe(b.k, r)), 1 - cf.degree_of_polarization(C))
    err = np.maximum(err, _coherency_error(b, r, exp["C_r"][sel], exp["power_r"][sel]))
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


# ---- Brewster

BREWSTER_PAIRS = [(1.0, 1.5), (1.5, 1.0), (1.0, 1.33), (1.0, 2.4), (1.33, 1.52), (1.52, 1.33)]


def build_brewster(rng, cfg):
    reqs, data = _iso_cases(rng, BREWSTER_PAIRS, lambda n1, n2: [cf.brewster_angle(n1, n2)],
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
    C = _safe(b.C, r)
    err = np.maximum(cf.norm((C - ss).reshape(len(sel), 9)), 1 - cf.degree_of_polarization(C))
    return err + _idx_err(b, r), [b.ids[i] for i in sel]


def m_brewster_right_angle(c):
    b = c.b
    sel = _sel_state(c, ["unpolarized", "s", "random"])
    r, t = b.pick(0)[sel], b.pick(1)[sel]
    err = np.abs(cf.dot(_safe(b.ray, r), _safe(b.ray, t))) + _idx_err(b, r) + _idx_err(b, t)
    return err, [b.ids[i] for i in sel]


def m_brewster_p(c):
    b = c.b
    sel = _sel_state(c, ["p"])
    r, t = b.pick(0)[sel], b.pick(1)[sel]
    R = np.where(r >= 0, _safe(b.power, r), 0.0)  # an absent reflected wave is a zero one
    err = np.maximum(R, np.abs(_safe(b.power, t) - 1) + _idx_err(b, t))
    return err, [b.ids[i] for i in sel]


def m_brewster_s(c):
    b = c.b
    sel = _sel_state(c, ["s"])
    n1, n2 = c.data["n1"][sel], c.data["n2"][sel]
    Rs = ((n1**2 - n2**2) / (n1**2 + n2**2)) ** 2  # r_s at theta_B + theta_t = 90 deg
    r, t = b.pick(0)[sel], b.pick(1)[sel]
    err = np.abs(_safe(b.power, r) - Rs) + _idx_err(b, r)
    err = np.maximum(err, np.abs(_safe(b.power, t) - (1 - Rs)) + _idx_err(b, t))
    return err, [b.ids[i] for i in sel]


def m_brewster_s_published(c):
    b = c.b
    sel = np.flatnonzero((c.data["n1"] == 1.0) & (c.data["n2"] == 1.5) & (np.array(c.data["state"]) == "s"))
    r = b.pick(0)[sel]
    # the published pair (physics-facts.md): R_s = 0.1479 at theta_B = 56.31 deg for n = 1.5
    return np.abs(_safe(b.power, r) - 0.1479) + _idx_err(b, r), [b.ids[i] for i in sel]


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
          "(published)", 5e-5, m_brewster_s_published),
])


# ============================================================================ 3.3 birefringence

UNIAXIALS = [CALCITE, (1.5443, 1.5534), (1.5, 2.0)]  # calcite (negative), quartz-like, strong positive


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
    err = np.maximum.reduce([cf.norm(_safe(b.k, o) - b.k_in), cf.norm(_safe(b.k, e) - b.k_in),
                             cf.norm(_safe(b.k, r) + b.k_in), cf.norm(_safe(b.ray, o) - b.k_in),
                             np.abs(cf.dot(_safe(b.ray, e), d["m"])), cf.norm(_safe(b.ray, e) - d["ray_e"])])
    return err + _idx_err(b, o) + _idx_err(b, e) + _idx_err(b, r), b.ids


def _fraction_along(C, v):
    """Fraction of a unit-trace coherency's power along real unit vector v."""
    return np.einsum("ni,nij,nj->n", v, C, v).real


def m_biref_normal_pol(c):
    b, d = c.b, c.data
    o, e = b.pick(1, "o"), b.pick(1, "e")
    err = np.maximum(1 - _fraction_along(_safe(b.C, o), d["m"]), _fraction_along(_safe(b.C, e), d["m"]))
    return err + _idx_err(b, o) + _idx_err(b, e), b.ids


def m_biref_normal_index_power(c):
    b, d = c.b, c.data
    o, e, r = b.pick(1, "o"), b.pick(1, "e"), b.pick(0)
    err = np.maximum.reduce([np.abs(_safe(b.n, o) - d["n_o"]), np.abs(_safe(b.n, e) - d["n_th"]),
                             np.abs(_safe(b.power, o) - d["P_o"]), np.abs(_safe(b.power, e) - d["P_e"]),
                             np.abs(_safe(b.power, r) - d["R"])])
    return err + _idx_err(b, o) + _idx_err(b, e) + _idx_err(b, r), b.ids


def m_walkoff(c):
    b, d = c.b, c.data
    e = b.pick(1, "e")
    ang = cf.angle_between(_safe(b.ray, e), _safe(b.k, e))
    return np.abs(ang - d["walkoff"]) + _idx_err(b, e), b.ids


def m_walkoff_published(c):
    b, d = c.b, c.data
    sel = np.flatnonzero((d["n_o"] == CALCITE[0]) & (np.abs(d["beta"] - np.radians(45)) < 1e-15))
    e = b.pick(1, "e")[sel]
    ang = np.degrees(cf.angle_between(_safe(b.ray, e), _safe(b.k, e)))
    return np.abs(ang - CALCITE_WALKOFF_DEG) + _idx_err(b, e), [b.ids[i] for i in sel]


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
          "walk-off 6.232 deg (published)", 5e-4, m_walkoff_published, unit="deg"),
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
    ko = _safe(b.k, o)
    snell = np.abs(d["n1"] * cf.norm(np.cross(b.normal, b.k_in)) - d["n_o"] * cf.norm(np.cross(b.normal, ko)))
    err = np.maximum.reduce([cf.norm(ko - d["w"]["k_o"]), np.abs(_safe(b.n, o) - d["n_o"]), snell])
    return err + _idx_err(b, o), b.ids


def m_e_wave(c):
    b, d = c.b, c.data
    e = b.pick(1, "e")
    w = d["w"]
    err = np.maximum.reduce([cf.norm(_safe(b.k, e) - w["k_e"]), np.abs(_safe(b.n, e) - w["n_e"]),
                             cf.norm(_safe(b.ray, e) - w["ray_e"])])
    return err + _idx_err(b, e), b.ids


def m_oblique_pol(c):
    b, d = c.b, c.data
    o, e = b.pick(1, "o"), b.pick(1, "e")
    errs = []
    for idx, want_along in ((o, True), (e, False)):
        kc = np.cross(_safe(b.k, idx), d["c"])
        ok = cf.norm(kc) > 1e-6
        f = _fraction_along(_safe(b.C, idx), cf.unit(np.where(ok[:, None], kc, 1.0)))
        errs.append(np.where(ok, (1 - f) if want_along else f, 0.0) + _idx_err(b, idx))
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


# ---- the parallel exit through a second parallel face (chained requests)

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
    pointing into the crystal, the incident medium now) and leaves into vacuum."""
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
    # cases whose o or e wave never appeared in stage 1 are failures too
    missing = [f"{b.ids[i]}-{mode}" for mode in ("o", "e") for i in np.flatnonzero(b.pick(1, mode) < 0)]
    return b, b2, d, first, modes, t, missing


def m_exit_parallel(c):
    b, b2, d, first, modes, t, missing = _exit_waves(c)
    k0 = b.k_in[first]
    err = np.maximum(cf.norm(_safe(b2.k, t) - k0), cf.norm(_safe(b2.ray, t) - k0)) + _idx_err(b2, t)
    return np.concatenate([err, np.full(len(missing), np.inf)]), list(b2.ids) + missing


def m_exit_polarization(c):
    b, b2, d, first, modes, t, missing = _exit_waves(c)
    exact = d["config"][first] != "general"
    kx = _safe(b2.k, t)
    mvec = cf.unit(np.cross(kx, d["c"][first]))
    f = _fraction_along(_safe(b2.C, t), mvec)
    dev = np.where(modes == "o", 1 - f, f) + _idx_err(b2, t)
    note = ""
    if np.any(~exact):
        note = (f"note: for a general optic-axis orientation the exit polarizations deviate from the paper's "
                f"planes by up to {np.max(dev[~exact]):.3g} in power fraction (see docs/errata.md)")
    ids = [b2.ids[i] for i in np.flatnonzero(exact)] + missing
    return np.concatenate([dev[exact], np.full(len(missing), np.inf)]), ids, note


def m_exit_linear(c):
    b, b2, d, first, modes, t, missing = _exit_waves(c)
    C = _safe(b2.C, t)
    err = np.maximum(1 - cf.degree_of_polarization(C), cf.circularity(C, _safe(b2.k, t))) + _idx_err(b2, t)
    return np.concatenate([err, np.full(len(missing), np.inf)]), list(b2.ids) + missing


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


# ============================================================================ energy conservation


def _random_indices(rng, k):
    """k sorted indices in [1.3, 2.2] at least 0.005 apart."""
    while True:
        n = np.sort(rng.uniform(1.3, 2.2, k))
        if k == 1 or np.min(np.diff(n)) > 5e-3:
            return n


def random_medium(rng, kind):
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


def _rotate_away(rng, axis, delta):
    """A unit vector at angle delta from unit ``axis`` (random direction of the offset)."""
    perp = cf.unit(np.cross(axis, cf.random_unit(rng, 1)[0]))
    return cf.unit(np.cos(delta) * axis + np.sin(delta) * perp)


def random_case(rng, rid):
    """One random lossless interface case (see :data:`ENERGY` for the mix)."""
    pair = rng.choice(["iso-aniso", "aniso-iso", "aniso-aniso", "twin", "iso-iso"], p=[.3, .3, .2, .1, .1])
    kin = rng.choice(ANISO) if pair in ("aniso-iso", "aniso-aniso", "twin") else "isotropic"
    kout = "isotropic" if pair in ("aniso-iso", "iso-iso") else rng.choice(ANISO)
    m_in = random_medium(rng, kin)
    if pair == "twin":  # the same crystal on both sides, rotated (a twin or grain boundary)
        m_out = random_medium(rng, kin)
        for key in ("n", "n_o", "n_e"):
            if key in m_in:
                m_out[key] = m_in[key]
        if kin == "tensor":
            R = cf.random_rotation(rng, 1)[0]
            m_out = tensor(R @ np.asarray(m_in["epsilon"]) @ R.T)
    else:
        m_out = random_medium(rng, kout)
    if pair == "aniso-iso" and rng.uniform() < 0.5:  # often a crystal-vacuum face from inside
        m_out = iso(1.0)
    u = rng.uniform()
    N = cf.random_unit(rng, 1)[0]
    if u < 0.2 and kin != "isotropic":  # wave normal 1e-9..1e-3 rad from an optic axis / binormal
        axes = cf.optic_axes_of(m_in)
        k = _rotate_away(rng, axes[rng.integers(len(axes))] * rng.choice([-1, 1]), 10 ** rng.uniform(-9, -3))
        if np.dot(k, N) > 0:
            N = -N
        if abs(np.dot(k, N)) < 1e-3:
            N = cf.unit(N - 0.5 * k)
    elif u < 0.3 and kout != "isotropic":  # transmitted wave normal near an axis (normal incidence)
        axes = cf.optic_axes_of(m_out)
        N = -_rotate_away(rng, axes[rng.integers(len(axes))] * rng.choice([-1, 1]), 10 ** rng.uniform(-9, -3))
        k = -N
        if len(axes) == 0:
            k = cf.unit(-N + 0.3 * cf.random_unit(rng, 1)[0])
    else:
        if u < 0.4:  # grazing
            cos_i = 10 ** rng.uniform(-9, -3)
        else:
            cos_i = rng.uniform(1e-3, 1.0)
        t = cf.unit(np.cross(N, cf.random_unit(rng, 1)[0]))
        k = cf.unit(math.sqrt(max(0.0, 1 - cos_i**2)) * t - cos_i * N)
    if kin == "isotropic":
        e1 = cf.unit(np.cross(k, cf.random_unit(rng, 1)[0]))
        return request(rid, N, m_in, m_out, k, stokes=random_stokes(rng, 1)[0], e1=e1)
    modes = ["slow", "fast"] + (["o", "e"] if kin == "uniaxial" else [])
    mode = str(rng.choice(modes))
    for _ in range(100):  # the incident energy must flow towards the interface
        if physical_incidence(m_in, N, k, mode):
            break
        N = cf.random_unit(rng, 1)[0]
    return request(rid, N, m_in, m_out, k, mode=mode)


def incident_ray(medium, k, mode):
    """Ray of the incident eigenwave (closed forms), to keep generated requests physical."""
    from .batch import incident_phase_index

    eps = cf.epsilon_of(medium)
    n = incident_phase_index(medium, eps, k, {"mode": mode})
    return cf.eigenwave_ray(eps, k, n)


def physical_incidence(medium, N, k, mode, margin=1e-6):
    """True when both the wave normal and the energy of the incident wave go towards the interface."""
    if medium["type"] == "isotropic":
        return float(np.dot(k, N)) < 0
    return float(np.dot(k, N)) < 0 and float(np.dot(incident_ray(medium, k, mode), N)) < -margin


def energy_chunks(cfg):
    return max(1, math.ceil(cfg.cases / cfg.chunk))


def build_energy(rng, cfg, chunk=0):
    start = chunk * cfg.chunk
    size = min(cfg.chunk, cfg.cases - start)
    return [random_case(rng, f"energy-{start + i:07d}") for i in range(size)], {}


def m_energy(c):
    b = c.b
    return np.where(b.answered, np.abs(b.power_sum() - 1), np.inf), b.ids


ENERGY = CaseSet("energy-random", build_energy, [
    Check("energy.random", "energy", "powers of all outgoing waves sum to 1 over random lossless cases: "
          "isotropic, uniaxial, biaxial and tensor media; vacuum-crystal, crystal-vacuum (internal reflection, "
          "TIR), crystal-crystal and twins; 20% near an optic axis or binormal, 10% grazing", 1e-12, m_energy),
], chunks=energy_chunks)


# ============================================================================ hard cases


def m_energy_signed_note(c):
    err, ids = m_energy(c)
    excess = np.max(np.where(c.b.answered, c.b.power_sum() - 1, np.inf)) if len(c.b) else 0.0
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
            k = _rotate_away(rng, ax, d)
            N = cf.unit(-k + 0.8 * cf.unit(np.cross(k, cf.random_unit(rng, 1)[0])))
            for mode in ("slow", "fast"):
                reqs.append(request(f"near-axis-{len(reqs):03d}", N, med, iso(1.0), k, mode=mode))
                reqs.append(request(f"near-axis-{len(reqs):03d}", N, med, random_medium(rng, "biaxial"), k,
                                    mode=mode))
            # from air at normal incidence onto a face whose normal is d from the axis
            N2 = -_rotate_away(rng, ax, d)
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


def m_grazing_fresnel(c):
    b, d = c.b, c.data
    m = d["n_iso"]
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    exp = d["exp"]
    err = np.abs(_safe(b.power, r) - exp["power_r"]) + _idx_err(b, r)
    et = np.abs(np.where(t >= 0, _safe(b.power, t), 0.0) - exp["power_t"])
    return np.maximum(err, et), b.ids[:m]


GRAZING = CaseSet("hard-grazing", build_grazing, [
    Check("hard.grazing_energy", "3 / hard", "grazing incidence, 1e-9..1e-3 rad from the interface, isotropic "
          "and anisotropic on both sides: powers sum to 1", 1e-12, m_energy),
    Check("hard.grazing_fresnel", "3 / hard", "grazing incidence between isotropic media: powers follow the "
          "Fresnel equations (R -> 1)", 1e-12, m_grazing_fresnel),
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
    aniso_side = []
    for crystal in UNIAXIALS[:2]:  # the o wave leaving a uniaxial crystal into air
        tc = math.asin(1 / crystal[0])
        for d in (1e-9, 1e-7, 1e-3):
            for side in (-1, 1):
                N, u = random_frame(rng, 1)
                k = cf.unit(math.sin(tc + side * d) * u[0] - math.cos(tc + side * d) * N[0])
                med = uniaxial(*crystal, cf.random_unit(rng, 1)[0])
                reqs.append(request(f"critical-{len(reqs):03d}", N[0], med, iso(1.0), k, mode="o"))
                aniso_side.append(side)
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
    tol = 1e-12 + 8 * EPS * dR
    return reqs, dict(n_iso=n_iso, exp=exp, side=side, tol=tol, aniso_side=np.array(aniso_side))


def m_critical_flag(c):
    b, d = c.b, c.data
    side = np.concatenate([d["side"], d["aniso_side"]])
    nt = b.count(1)
    above = side > 0
    err = np.where(above, (nt > 0) | ~b.tir, (nt == 0) | b.tir).astype(float)
    return np.where(b.answered, err, np.inf), b.ids


def m_critical_fresnel(c):
    b, d = c.b, c.data
    m = d["n_iso"]
    r, t = b.pick(0)[:m], b.pick(1)[:m]
    exp = d["exp"]
    err = np.abs(_safe(b.power, r) - exp["power_r"]) + _idx_err(b, r)
    err = np.maximum(err, np.abs(np.where(t >= 0, _safe(b.power, t), 0.0) - exp["power_t"]))
    return err / d["tol"], b.ids[:m]


CRITICAL = CaseSet("hard-critical", build_critical, [
    Check("hard.critical_tir", "3.1 / hard", "+-1e-9..1e-3 rad around the critical angle (isotropic pairs, and "
          "the o wave leaving calcite and quartz): TIR exactly beyond it, a refracted wave before it",
          0.0, m_critical_flag),
    Check("hard.critical_energy", "3.1 / hard", "around the critical angle: powers sum to 1", 1e-12, m_energy),
    Check("hard.critical_fresnel", "3.1 / hard", "around the critical angle: Fresnel powers, error in units of "
          "the condition-scaled tolerance 1e-12 + 8 eps |dR/dtheta|", 1.0, m_critical_fresnel, unit="tol"),
])


# ============================================================================ laws checked on every answer


def u_finite(b):
    return (~b.finite).astype(float), b.ids


def u_answered(b):
    return (~b.answered).astype(float), b.ids


def u_energy(b):
    return m_energy(Context(b, {}))


def u_phase_matching(b):
    """Tangential wave vector conserved: n k_t (out) = n_in k_in,t (generalized Snell)."""
    N = b.normal[b.case]
    kt_in = (b.n_in[:, None] * cf.tangential(b.k_in, b.normal))[b.case]
    err = cf.norm(b.n[:, None] * cf.tangential(b.k, N) - kt_in) / b.n_in[b.case]
    return err, [b.ids[i] for i in b.case]


def u_eigenwave(b):
    err = cf.eigenwave_residual(b.wave_eps(), b.n, b.k, b.C)
    return err, [b.ids[i] for i in b.case]


def u_poynting(b):
    err = cf.norm(b.ray - cf.poynting_direction(b.k, b.C))
    return err, [b.ids[i] for i in b.case]


def u_sanity(b):
    """Unit vectors, sides, non-negative powers, valid coherencies, pure states in crystals,
    the TIR flag consistent with the waves listed."""
    N = b.normal[b.case]
    side = np.where(b.kind == 0, 1.0, -1.0)
    C = b.C
    tr = np.trace(C, axis1=1, axis2=2)
    herm = cf.norm((C - np.conj(np.swapaxes(C, 1, 2))).reshape(-1, 9))
    lam_min = np.linalg.eigvalsh((C + np.conj(np.swapaxes(C, 1, 2))) / 2)[:, 0] if len(C) else np.zeros(0)
    pure = np.where(b.wave_iso(), 0.0, 1 - cf.degree_of_polarization(C))
    err = np.maximum.reduce([
        np.abs(cf.norm(b.k) - 1), np.abs(cf.norm(b.ray) - 1),
        np.maximum(0.0, -side * cf.dot(b.ray, N)),  # reflected rays back into the incident medium
        np.maximum(0.0, -b.power), np.abs(tr - 1), herm, np.maximum(0.0, -lam_min), np.abs(pure),
        np.zeros(len(b.case))]) if len(b.case) else np.zeros(0)
    flag = np.where(b.answered, (b.tir != (b.count(1) == 0)).astype(float), 0.0)
    return np.concatenate([err, flag]), [b.ids[i] for i in b.case] + list(b.ids)


def u_stokes(b):
    """Waves in isotropic media: Stokes S0 = power, on e1 = normalize(N x k) (the incident e1 at normal
    incidence), and equal to the Stokes vector of the coherency on (e1, k x e1)."""
    sel = np.flatnonzero(b.wave_iso())
    if not len(sel):
        return np.zeros(0), []
    case = b.case[sel]
    k = b.k[sel]
    N = b.normal[case]
    v = np.cross(N, k)
    nv = cf.norm(v)
    inc_e1 = np.array([b.requests[i]["incident"].get("e1", [np.nan] * 3) for i in case], float)
    e1 = b.e1[sel]
    strict = nv >= 1e-3  # e1 = normalize(N x k), known to eps/|N x k|
    e1_s = v / np.where(nv > 0, nv, 1)[:, None]
    err_e1 = np.where(strict, cf.norm(e1 - e1_s), 0.0)
    # at normal incidence: the incident e1 (either sign, as the reflected basis flips)
    normal = (nv == 0) & ~np.isnan(inc_e1[:, 0])
    err_e1 = np.where(normal, np.minimum(cf.norm(e1 - inc_e1), cf.norm(e1 + inc_e1)), err_e1)
    # in between, or without an incident e1: any unit e1 across the wave (Stokes must match it)
    free = ~strict & ~normal
    err_e1 = np.where(free, np.maximum(np.abs(cf.norm(e1) - 1), np.abs(cf.dot(e1, k))), err_e1)
    S = b.stokes[sel]
    K = cf.on_basis(b.C[sel], e1, np.cross(k, e1))
    S_exp = cf.coherency2_to_stokes(K) * b.power[sel, None]
    err = np.maximum.reduce([err_e1, np.max(np.abs(S - S_exp), axis=1), np.abs(S[:, 0] - b.power[sel])])
    return err, [b.ids[i] for i in case]


UNIVERSAL = [
    Check("all.finite", "3 / hard", "no NaN or Inf in any answer", 0.0, u_finite),
    Check("all.answered", "protocol", "every valid request is answered (no error objects)", 0.0, u_answered),
    Check("all.energy", "energy", "every answer of the suite: powers sum to 1", 1e-12, u_energy),
    Check("all.phase_matching", "3.1 / 3.3", "every outgoing wave conserves the tangential wave vector "
          "n k_t = n_in k_in,t (Snell's law, generalized)", 1e-12, u_phase_matching),
    Check("all.eigenwave", "3.3", "every wave solves its medium's wave equation "
          "n^2 (E - k (k.E)) = epsilon E (index, wave normal and field agree)", 1e-12, u_eigenwave),
    Check("all.poynting", "3.3", "every ray is the Poynting direction Re(E x H*) of the wave's own field",
          1e-12, u_poynting),
    Check("all.sanity", "protocol", "unit vectors; reflected rays go back, transmitted rays forward; powers >= 0; "
          "unit-trace Hermitian positive coherencies, pure in crystals; TIR flag iff no transmitted wave",
          1e-12, u_sanity),
    Check("all.stokes", "protocol", "isotropic waves: Stokes vector on e1 = normalize(N x k) agrees with the "
          "coherency, S0 = power", 1e-12, u_stokes),
]


# ============================================================================ protocol behaviour


def build_protocol(rng, cfg):
    N = np.array([0.0, 0.0, 1.0])
    k = cf.unit(np.array([0.3, 0.1, -0.9]))
    good = request("protocol-valid-1", N, iso(1.0), iso(1.5), k, stokes=[1, 0, 0, 0], e1=cf.perpendicular(k))
    bad = request("protocol-missing-normal", N, iso(1.0), iso(1.5), k, stokes=[1, 0, 0, 0], e1=cf.perpendicular(k))
    del bad["normal"]
    good2 = dict(good, id="protocol-valid-2")
    return [good, bad, good2], {}


def m_protocol(requests, responses):
    err = []
    for req, resp in zip(requests, responses):
        if req["id"] == "protocol-missing-normal":
            e = resp.get("error")
            ok = isinstance(e, dict) and e.get("code") == "invalid_request" and "normal" in str(e.get("message"))
        else:
            ok = "waves" in resp and "error" not in resp
        err.append(0.0 if ok else 1.0)
    return np.array(err), [r["id"] for r in requests]


PROTOCOL = CaseSet("protocol", build_protocol, [
    Check("protocol.invalid_request", "protocol", "a request without 'normal' gets an error object (code "
          "invalid_request, message naming the field) and the model keeps answering", 0.0, m_protocol),
])
PROTOCOL.raw = True


CASE_SETS = [SNELL, TIR, BREWSTER, BIREF_NORMAL, BIREF_OBLIQUE, EXIT, ENERGY, FIG15, NEAR_AXIS, GRAZING,
             CRITICAL, PROTOCOL]


def case_set_requests(n_set: int, cfg: "Config"):
    """The requests of case set ``CASE_SETS[n_set]`` as the suite sends them: (requests, data) per
    chunk, each chunk built from its own seed ``[cfg.seed, n_set, chunk]``."""
    cs = CASE_SETS[n_set]
    for chunk in range(cs.chunks(cfg) if cs.chunks else 1):
        rng = np.random.default_rng([cfg.seed, n_set, chunk])
        yield cs.build(rng, cfg, chunk) if cs.chunks else cs.build(rng, cfg)


def catalogue() -> list[tuple[CaseSet | None, Check]]:
    """Every check of the suite with its case set (None for the laws checked on every answer)."""
    return [(cs, ch) for cs in CASE_SETS for ch in cs.checks] + [(None, ch) for ch in UNIVERSAL]


# ============================================================================ running


def _run_measure(check, ctx_or_args, raw=False):
    try:
        out = check.measure(*ctx_or_args) if raw else check.measure(ctx_or_args)
    except MalformedResponse as exc:
        return Outcome(worst=math.inf, cases=1, failures=1, message=f"malformed answer: {exc}")
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        return Outcome(worst=math.inf, cases=1, failures=1,
                       message=f"answers do not fit the protocol: {type(exc).__name__}: {exc}")
    note = out[2] if len(out) > 2 else ""
    o = evaluate(out[0], out[1], check.tolerance)
    if note:
        o.message = note
    return o


def run_suite(session, cfg: Config | None = None, *, select: Callable[[str], bool] | None = None,
              progress: Callable[[str], None] | None = None) -> list[Result]:
    """Run the catalogue against a :class:`~crystalbox.verify.protocol.ModelSession`.

    ``select(check_id)`` limits the run to some checks (their case sets are still sent
    whole). Returns one :class:`Result` per check, in catalogue order; a model failure
    fails the checks of the set it happened in, and the run goes on with a fresh process.
    """
    cfg = cfg or Config()
    select = select or (lambda _id: True)
    results: dict[str, Result] = {}
    universal = {ch.id: Outcome() for ch in UNIVERSAL}
    any_universal = any(select(ch.id) for ch in UNIVERSAL)
    for n_set, cs in enumerate(CASE_SETS):
        wanted = [ch for ch in cs.checks if select(ch.id)]
        if not wanted and not any_universal:
            continue
        outcomes = {ch.id: None for ch in wanted}
        t0 = time.perf_counter()
        n_req = 0
        for reqs, data in case_set_requests(n_set, cfg):
            n_req += len(reqs)
            try:
                resp = session.solve(reqs)
                if getattr(cs, "raw", False):
                    for ch in wanted:
                        o = _run_measure(ch, (reqs, resp), raw=True)
                        outcomes[ch.id] = o if outcomes[ch.id] is None else outcomes[ch.id].merge(o)
                    continue
                b = Batch(reqs, resp)
                b2 = None
                if cs.follow_up:
                    reqs2 = cs.follow_up(b, data)
                    n_req += len(reqs2)
                    b2 = Batch(reqs2, session.solve(reqs2))
                ctx = Context(b, data, b2)
                for ch in wanted:
                    o = _run_measure(ch, ctx)
                    outcomes[ch.id] = o if outcomes[ch.id] is None else outcomes[ch.id].merge(o)
                for bb in (b, b2):
                    if bb is None:
                        continue
                    for ch in UNIVERSAL:
                        universal[ch.id].merge(_run_measure(ch, bb))
            except ModelFailure as exc:
                for ch in wanted:
                    outcomes[ch.id] = Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                              message=str(exc))
                universal["all.answered"].merge(Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                                        worst_case=cs.name, message=f"[{cs.name}] {exc}"))
                break
            except MalformedResponse as exc:
                for ch in wanted:
                    outcomes[ch.id] = Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                              message=f"malformed answer: {exc}")
                session.restart()
                break
        for ch in wanted:
            results[ch.id] = Result(ch, outcomes[ch.id] or Outcome(message="not run"), cs.name)
        if progress:
            progress(f"{cs.name}: {n_req} requests in {time.perf_counter() - t0:.2f} s")
    out = [results[ch.id] for cs in CASE_SETS for ch in cs.checks if ch.id in results]
    for ch in UNIVERSAL:
        if select(ch.id):
            o = universal[ch.id]
            if o.cases == 0 and not o.message:
                o.message = "no answers to check"
            out.append(Result(ch, o, "all"))
    return out
