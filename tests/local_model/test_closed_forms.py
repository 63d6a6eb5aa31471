"""The local model in float64 against closed forms (Born & Wolf ch. 1 and 15) and the values they give
for glass and calcite (calcite's indices: Ghosh 1999, data/materials/calcite.toml)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from lm_cases import ARAGONITE, BIAXIAL, CALCITE_589, binormal_axes, f64, solve_np

REL = 1e-12
N_O, N_E = CALCITE_589[1], CALCITE_589[0]


def fresnel(n1, n2, theta):
    """Closed-form power coefficients (R_s, R_p, T_s, T_p) of an isotropic interface."""
    ci = np.cos(theta)
    st = n1 / n2 * np.sin(theta)
    tir = st >= 1
    ct = np.sqrt(np.clip(1 - st**2, 0, None))
    rs = (n1 * ci - n2 * ct) / (n1 * ci + n2 * ct)
    rp = (n2 * ci - n1 * ct) / (n2 * ci + n1 * ct)
    Rs = np.where(tir, 1.0, rs**2)
    Rp = np.where(tir, 1.0, rp**2)
    return Rs, Rp, 1 - Rs, 1 - Rp, tir


def iso_case(n1, n2, theta, stokes):
    m = theta.size
    s = np.stack([np.sin(theta), np.zeros(m), -np.cos(theta)], 1)
    e1 = np.tile([0.0, 1.0, 0.0], (m, 1))  # s direction
    I = np.tile(np.eye(3), (m, 1, 1))
    return solve_np(f64(), (n1,) * 3, I, (n2,) * 3, I, s, stokes=stokes, e1=e1)


@pytest.mark.parametrize("n1,n2", [(1.0, 1.5), (1.5, 1.0), (1.0, 2.4), (1.6584, 1.0), (1.33, 1.52)])
def test_isotropic_fresnel(n1, n2):
    theta = np.radians(np.concatenate([np.linspace(0, 89.9, 400), [89.999, 89.99999]]))
    Rs, Rp, Ts, Tp, tir = fresnel(n1, n2, theta)
    for stokes, R, T in (((1, 1, 0, 0), Rs, Ts), ((1, -1, 0, 0), Rp, Tp)):
        sol, pw, tot = iso_case(n1, n2, theta, stokes)
        refl = pw[0] + pw[1]
        trans = pw[2] + pw[3]
        np.testing.assert_allclose(refl, R, rtol=REL, atol=1e-15)
        np.testing.assert_allclose(trans, T, rtol=1e-10, atol=1e-14)
        np.testing.assert_array_equal(np.asarray(sol.total_internal_reflection), tir)
        np.testing.assert_allclose(tot, 1.0, atol=1e-13)


def test_glass_45_published_values():
    # Fresnel's equations (Born & Wolf §1.5): glass n = 1.5 from air at 45 deg: R_s = 0.092013, R_p = 0.008466
    th = np.radians([45.0])
    _, pw, _ = iso_case(1.0, 1.5, th, (1, 1, 0, 0))
    assert abs(pw[0, 0] + pw[1, 0] - 0.092013) < 5e-7
    _, pw, _ = iso_case(1.0, 1.5, th, (1, -1, 0, 0))
    assert abs(pw[0, 0] + pw[1, 0] - 0.008466) < 5e-7


def test_snell_reflection_law_and_coplanarity():
    rng = np.random.default_rng(3)
    m = 2000
    n1, n2 = 1.2, 1.7
    s = rng.normal(size=(m, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    s[:, 2] = -np.abs(s[:, 2])
    I = np.tile(np.eye(3), (m, 1, 1))
    sol, _, _ = solve_np(f64(), (n1,) * 3, I, (n2,) * 3, I, s)
    r = np.array([np.asarray(c) for c in sol.wave("reflected", "fast").wave_normal]).T
    t = np.array([np.asarray(c) for c in sol.wave("transmitted", "fast").wave_normal]).T
    Nz = np.array([0, 0, 1.0])
    np.testing.assert_allclose(r, s - 2 * (s @ Nz)[:, None] * Nz, atol=1e-14)
    sin_i = np.linalg.norm(np.cross(s, Nz), axis=1)
    sin_t = np.linalg.norm(np.cross(t, Nz), axis=1)
    np.testing.assert_allclose(n1 * sin_i, n2 * sin_t, rtol=REL)
    # coplanarity: the transmitted wave normal lies in the plane of s and N
    plane = np.cross(s, Nz)
    assert np.max(np.abs(np.einsum("ij,ij->i", plane, t))) < 1e-14


def test_total_internal_reflection_polarization():
    # glass -> air beyond the critical angle: |r| = 1; pure s or p stays linear; 45-deg linear becomes
    # elliptical with the phase difference tan(Δ/2) = cos θ sqrt(sin²θ − n²) / sin²θ (Born & Wolf 1.5 (60)).
    n1, n2 = 1.5, 1.0
    theta = np.radians(np.linspace(42.5, 89.0, 60))
    n = n2 / n1
    delta = 2 * np.arctan(np.cos(theta) * np.sqrt(np.sin(theta) ** 2 - n**2) / np.sin(theta) ** 2)
    sol, pw, tot = iso_case(n1, n2, theta, (1, 0, 1, 0))
    assert np.all(np.asarray(sol.total_internal_reflection))
    np.testing.assert_allclose(tot, 1, atol=1e-14)
    from crystalbox.renderer import localmodel as lm

    P = f64()
    S = lm.iso_stokes(sol, "reflected", tuple(P.Float(np.full(theta.size, x)) for x in (1, 0, 1, 0)))
    S = np.array([np.asarray(x) for x in S])
    np.testing.assert_allclose(S[0], 1, atol=1e-14)
    np.testing.assert_allclose(S[1], 0, atol=1e-14)
    np.testing.assert_allclose(np.abs(S[3]), np.abs(np.sin(delta)), atol=1e-12)
    np.testing.assert_allclose(S[2], np.cos(delta), atol=1e-12)
    for st in ((1, 1, 0, 0), (1, -1, 0, 0)):
        S = lm.iso_stokes(sol, "reflected", tuple(P.Float(np.full(theta.size, x)) for x in st))
        S = np.array([np.asarray(x) for x in S])
        np.testing.assert_allclose(S[3], 0, atol=1e-14)  # stays linear (the paper's erratum)


def test_brewster_angle():
    # theta_B = arctan(n2/n1): no reflected p; s is reflected with R_s = 0.1479 for n = 1.5 (Born & Wolf §1.5)
    for n1, n2 in ((1.0, 1.5), (1.5, 1.0), (1.0, 1.6584)):
        th = np.array([math.atan(n2 / n1)])
        _, pw, _ = iso_case(n1, n2, th, (1, -1, 0, 0))
        assert pw[0, 0] + pw[1, 0] < 1e-28
    _, pw, _ = iso_case(1.0, 1.5, np.array([math.atan(1.5)]), (1, 1, 0, 0))
    assert abs(pw[0, 0] + pw[1, 0] - 0.1479) < 1e-4


def _uniaxial_axes(c):
    """Rows (e axis = c, two o axes) for a negative uniaxial medium sorted (n_e, n_o, n_o)."""
    c = np.asarray(c, float) / np.linalg.norm(c)
    ref = np.array([0, 1.0, 0]) if abs(c[1]) < 0.9 else np.array([1.0, 0, 0])
    x = np.cross(ref, c)
    x /= np.linalg.norm(x)
    return np.array([c, x, np.cross(c, x)])


def test_uniaxial_o_wave_snell_and_e_wave_index():
    rng = np.random.default_rng(5)
    m = 3000
    C = rng.normal(size=(m, 3))
    C /= np.linalg.norm(C, axis=1, keepdims=True)
    R = np.array([_uniaxial_axes(c) for c in C])
    s = rng.normal(size=(m, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    s[:, 2] = -np.abs(s[:, 2])
    I = np.tile(np.eye(3), (m, 1, 1))
    sol, _, tot = solve_np(f64(), (1.0,) * 3, I, CALCITE_589, R, s)
    np.testing.assert_allclose(tot, 1, atol=1e-13)
    Nz = np.array([0, 0, 1.0])
    sin_i = np.linalg.norm(np.cross(s, Nz), axis=1)
    o = sol.wave("transmitted", "slow")   # calcite is negative: o is the slow wave
    e = sol.wave("transmitted", "fast")
    to = np.array([np.asarray(x) for x in o.wave_normal]).T
    te = np.array([np.asarray(x) for x in e.wave_normal]).T
    np.testing.assert_allclose(N_O * np.linalg.norm(np.cross(to, Nz), axis=1), sin_i, rtol=REL, atol=1e-15)
    np.testing.assert_allclose(np.asarray(o.n), N_O, rtol=REL)
    cos_t = np.einsum("ij,ij->i", te, C)
    n_e_theta = 1 / np.sqrt(cos_t**2 / N_O**2 + (1 - cos_t**2) / N_E**2)
    np.testing.assert_allclose(np.asarray(e.n), n_e_theta, rtol=REL)
    # o-wave polarization is normal to the principal plane (wave normal, optic axis)
    Eo = np.array([np.asarray(x.re) for x in o.E]).T
    assert np.max(np.abs(np.einsum("ij,ij->i", Eo, C))) < 1e-13
    assert np.max(np.abs(np.einsum("ij,ij->i", Eo, to))) < 1e-13
    # e-wave ray: tan θ_ray = (n_o/n_e)² tan θ_wave (angles from the optic axis)
    re = np.array([np.asarray(x) for x in e.ray]).T
    cw = np.abs(np.einsum("ij,ij->i", te, C))
    cr = np.abs(np.einsum("ij,ij->i", re, C))
    ok = (cw > 1e-3) & (cw < 1 - 1e-3)
    tan_w = np.sqrt(1 - cw**2) / cw
    tan_r = np.sqrt(1 - cr**2) / cr
    np.testing.assert_allclose(tan_r[ok], (N_O / N_E) ** 2 * tan_w[ok], rtol=1e-10)


def test_calcite_walk_off_published():
    # walk-off 6.232 deg at 589.3 nm for a wave normal at 45 deg to the optic axis (tan ρ =
    # (n_o² − n_e²) / (n_o² + n_e²) there, Born & Wolf ch. 15, with Ghosh 1999's indices)
    c = np.array([math.sin(math.radians(45)), 0, math.cos(math.radians(45))])
    R = _uniaxial_axes(c)[None]
    I = np.eye(3)[None]
    sol, _, _ = solve_np(f64(), (1.0,) * 3, I, CALCITE_589, R, np.array([[0, 0, -1.0]]),
                         e1=np.array([[1.0, 0, 0]]))
    e = sol.wave("transmitted", "fast")
    ray = np.array([float(np.asarray(x)[0]) for x in e.ray])
    walk = math.degrees(math.acos(-ray[2]))
    assert abs(walk - 6.232) < 5e-4
    expected = math.degrees(math.atan((N_O / N_E) ** 2) - math.radians(45))
    assert abs(walk - expected) < 1e-9


@pytest.mark.parametrize("n,chi_deg", [(BIAXIAL, 8.17), (ARAGONITE, 2.00)])
def test_internal_conical_refraction_cone(n, chi_deg):
    """Normal incidence along a binormal: rays of the two transmitted waves lie on the cone of apex χ,
    tan χ = n_β² √((n_α⁻² − n_β⁻²)(n_β⁻² − n_γ⁻²)); linear input puts all power in one wave; the
    incident polarization angle moves the ray around the cone."""
    chi = math.atan(n[1] ** 2 * math.sqrt((n[0] ** -2 - n[1] ** -2) * (n[1] ** -2 - n[2] ** -2)))
    assert abs(math.degrees(chi) - chi_deg) < 5e-3  # the cone's apex to the digits quoted
    R = binormal_axes(n)
    m = 181
    psi = np.linspace(0, math.pi, m)
    e1 = np.stack([np.cos(psi), np.sin(psi), np.zeros(m)], 1)
    # use the protocol server's degenerate handling, which diagonalises the coherency
    import json

    from crystalbox.verify.server import handle_line

    angles = []
    for k in range(0, m, 10):
        req = {"id": k, "normal": [0, 0, 1],
               "media": {"incident": {"type": "isotropic", "n": 1.0},
                         "transmitted": {"type": "biaxial", "n": list(n), "axes": R.tolist()}},
               "incident": {"wave_normal": [0, 0, -1], "stokes": [1, 1, 0, 0], "e1": e1[k].tolist()}}
        resp = handle_line(json.dumps(req))
        t = [w for w in resp["waves"] if w["kind"] == "transmitted"]
        assert len(t) == 2
        main = max(t, key=lambda w: w["power"])
        assert min(w["power"] for w in t) < 1e-12  # linear input: all power in one wave
        ray = np.array(main["ray"])
        angles.append(math.acos(-ray[2]))
        assert abs(sum(w["power"] for w in resp["waves"]) - 1) < 1e-13
    angles = np.array(angles)
    assert abs(angles.max() - chi) < 1e-9 and angles.min() < 1e-9
