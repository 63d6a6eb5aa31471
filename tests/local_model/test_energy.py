"""Energy conservation of the local model over many random cases, hard ones included.

The bar: lossless powers sum to 1 within 1e-12 (float64) and 1e-5 (float32) over >= 1e6
random cases, near-degenerate ones included, with no NaN or Inf. CI runs 13 media pairs x 2^18
float64 cases (3.4e6) plus the hard sets, every one at the bar. Float32 inside crystals meets its
bar through localmodel.solve_checked (lanes failing the energy check are re-solved in float64); the
plain float32 kernel's level is bounded as a regression guard.
"""
from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from lm_cases import (ARAGONITE, BIAXIAL, CALCITE_589, binormal_axes, downward_directions, f32, f64,
                      near_axis_directions, random_rotations, solve_np)

AIR = (1.0, 1.0, 1.0)
GLASS = (1.5, 1.5, 1.5)
M = 2**18  # lanes per float64 pair and mode: 13 pairs x 2^18 = 3.4e6 cases


def run(P, a, b, mode, m, seed, directions=None):
    rng = np.random.default_rng(seed)
    s = downward_directions(rng, m) if directions is None else directions
    sol, pw, tot = solve_np(P, a, random_rotations(rng, m), b, random_rotations(rng, m), s, mode=mode,
                            stokes=(1.0, 0.3, -0.4, 0.5))
    valid = np.asarray(sol.valid)
    return tot, valid, sol


PAIRS_F64 = [
    ("air-glass", AIR, GLASS, None), ("glass-air", GLASS, AIR, None),
    ("air-calcite", AIR, CALCITE_589, None), ("air-biaxial", AIR, BIAXIAL, None),
    ("air-aragonite", AIR, ARAGONITE, None),
    ("calcite-air fast", CALCITE_589, AIR, +1), ("calcite-air slow", CALCITE_589, AIR, -1),
    ("biaxial-air fast", BIAXIAL, AIR, +1),
    ("calcite-calcite fast", CALCITE_589, CALCITE_589, +1),
    ("aragonite-calcite fast", ARAGONITE, CALCITE_589, +1),
    ("calcite-calcite slow", CALCITE_589, CALCITE_589, -1), ("biaxial-air slow", BIAXIAL, AIR, -1),
    ("aragonite-calcite slow", ARAGONITE, CALCITE_589, -1),
]


@pytest.mark.parametrize("name,a,b,mode", PAIRS_F64, ids=[p[0] for p in PAIRS_F64])
def test_energy_float64(name, a, b, mode):
    tot, valid, _ = run(f64(), a, b, mode, M, zlib.crc32(name.encode()))
    assert np.all(np.isfinite(tot))
    err = np.abs(tot - 1)[valid]
    # measured over 2^20..2^21 cases per pair (seeds off these): isotropic incidence <= 1.3e-15,
    # anisotropic <= 2.8e-13 (aragonite -> calcite slow); the slow modes are the hard ones (cut-offs,
    # grazing rays, an index-matched ordinary wave, conical points)
    assert err.max() <= 1e-12, f"{name}: max |sum - 1| = {err.max():.3g}"


@pytest.mark.parametrize("name,a,b,mode", [p for p in PAIRS_F64 if p[3] is None],
                         ids=[p[0] for p in PAIRS_F64 if p[3] is None])
def test_energy_float32_isotropic_incidence(name, a, b, mode):
    tot, valid, _ = run(f32(), a, b, mode, M // 8, zlib.crc32(name.encode()))
    assert np.all(np.isfinite(tot))
    err = np.abs(tot - 1)[valid]
    assert err.max() <= 1e-5, f"{name}: max |sum - 1| = {err.max():.3g}"


ANISO_F32 = [p for p in PAIRS_F64 if p[3] is not None]


@pytest.mark.parametrize("name,a,b,mode", ANISO_F32, ids=[p[0] for p in ANISO_F32])
def test_energy_float32_anisotropic_incidence(name, a, b, mode):
    """float32 inside a crystal, through solve_checked: the bar (1e-5) in every lane, over 2^18 cases
    per pair (8 pairs: 2.1e6 cases). Lanes failing the check are re-solved in float64; their share
    is bounded too, so the float32 kernel itself cannot silently get worse."""
    rep = {}
    rng = np.random.default_rng(zlib.crc32(name.encode()) + 32)
    m = M
    s = downward_directions(rng, m)
    sol, pw, tot = solve_np(f32(), a, random_rotations(rng, m), b, random_rotations(rng, m), s, mode=mode,
                            checked=True, report=rep)
    valid = np.asarray(sol.valid)
    assert np.all(np.isfinite(tot))
    err = np.abs(tot - 1)[valid]
    assert err.max() <= 1e-5, f"{name}: max |sum - 1| = {err.max():.3g}"
    # measured: 0.01 % (fast modes) .. 1.7 % (aragonite -> calcite slow) re-solved
    assert 0 < rep["resolved_in_float64"] < 0.04 * m, rep


@pytest.mark.parametrize("name,a,b,mode", ANISO_F32[:3], ids=[p[0] for p in ANISO_F32[:3]])
def test_energy_float32_unchecked_level(name, a, b, mode):
    """The plain float32 kernel (no float64 re-solve): the measured level, as a regression bound.
    Near a partner's cut-off and at grazing incident rays its rounding is amplified past 1e-5 in
    up to 1.6e-3 of random cases (docs/local-model.md); 99.5 % of cases must stay within 1e-5."""
    tot, valid, sol = run(f32(), a, b, mode, M // 8, zlib.crc32(name.encode()))
    assert np.all(np.isfinite(tot))
    err = np.abs(tot - 1)[valid]
    assert np.mean(err > 1e-5) < 5e-3
    assert np.mean(err > 1e-4) < 5e-4


def test_checked_lanes_are_the_float64_solution():
    """solve_checked's re-solved lanes carry the float64 answer for the same float32 inputs (axes
    re-orthonormalised), and its other lanes the float32 answer, unchanged."""
    from crystalbox.jit import precision
    from lm_cases import lanes, medium_lanes
    from crystalbox.renderer import localmodel as lm

    P, P64 = f32(), precision("float64")
    rng = np.random.default_rng(77)
    m = 2**14
    s = downward_directions(rng, m)
    Ra, Rb = random_rotations(rng, m), random_rotations(rng, m)
    N = (P.Float(np.zeros(m)), P.Float(np.zeros(m)), P.Float(np.ones(m)))
    A, B = medium_lanes(P, CALCITE_589, Ra), medium_lanes(P, CALCITE_589, Rb)
    rep = {}
    out = lm.solve_checked(P, A, B, N, lanes(P, s), mode=-1, report=rep,
                           outputs=lambda so: [lm.power(so, w) for w in so.waves])
    plain = lm.solve(P, A, B, N, lanes(P, s), mode=-1)
    p32 = np.array([np.asarray(lm.power(plain, w)) for w in plain.waves], dtype=np.float64)
    pc = np.array([np.asarray(x) for x in out], dtype=np.float64)
    changed = np.any(pc != p32, axis=0)
    assert 0 < changed.sum() == rep["resolved_in_float64"] < m // 10
    # float64 on the float32-rounded inputs, axes orthonormalised in float64
    r32 = lambda x: np.asarray(x, np.float32).astype(np.float64)  # noqa: E731

    def orth(R):  # Gram-Schmidt in row order, as solve_checked does (another orthonormal frame
        # within 1e-7 of the rows would be a different problem: ill-conditioned lanes move by 1e-6)
        a = R[0] / np.linalg.norm(R[0])
        b = R[1] - (R[1] @ a) * a
        b /= np.linalg.norm(b)
        c = R[2] - (R[2] @ a) * a
        c -= (c @ b) * b
        return np.array([a, b, c / np.linalg.norm(c)])

    i = np.nonzero(changed)[0]
    Ra64 = np.array([orth(r32(R)) for R in Ra[i]])
    Rb64 = np.array([orth(r32(R)) for R in Rb[i]])
    eta = lambda n: tuple(float(np.float32(1.0) / (np.float32(x) * np.float32(x))) for x in n)  # noqa: E731
    n32 = tuple(float(np.float32(e) ** -0.5) for e in eta(CALCITE_589))
    _, p64, _ = solve_np(P64, n32, Ra64, n32, Rb64, r32(s[i]), mode=-1)
    np.testing.assert_allclose(pc[:, i], p64, atol=1e-6)
    assert np.max(np.abs(pc[:, i].sum(0) - 1)) < 1e-6
    np.testing.assert_array_equal(pc[:, ~changed], p32[:, ~changed])


# ----------------------------------------------------------------------------- hard cases


@pytest.mark.parametrize("n", [BIAXIAL, ARAGONITE], ids=["hypothetical", "aragonite"])
@pytest.mark.parametrize("prec,tol", [("float64", 1e-12), ("float32", 1e-5)])
def test_fig15_plate_near_binormal(n, prec, tol):
    """The paper's Fig. 15 failure: near-normal incidence on a plate cut perpendicular to a binormal.
    Wave normals 0 and 1e-9..1e-3 rad from the binormal, entering from air and leaving into air."""
    from crystalbox.jit import precision

    P = precision(prec)
    rng = np.random.default_rng(15)
    m = 20000
    ang = np.concatenate([[0.0], 10 ** rng.uniform(-9, -3, m - 1)])
    s = near_axis_directions([0, 0, -1.0], ang, rng)
    R = np.tile(binormal_axes(n), (m, 1, 1))
    I = np.tile(np.eye(3), (m, 1, 1))
    _, _, tot = solve_np(P, AIR, I, n, R, s)
    assert np.all(np.isfinite(tot))
    assert np.max(np.abs(tot - 1)) <= tol
    # inside the plate, wave normals near the binormal, leaving into air
    for mode in (+1, -1):
        sol, _, tot = solve_np(P, n, R, AIR, I, s, mode=mode)
        assert np.all(np.isfinite(tot))
        assert np.max(np.abs(tot - 1)) <= tol, f"exit side, mode {mode}"


@pytest.mark.parametrize("prec,tol", [("float64", 1e-12), ("float32", 1e-5)])
def test_near_optic_axis_uniaxial(prec, tol):
    from crystalbox.jit import precision

    P = precision(prec)
    rng = np.random.default_rng(16)
    m = 20000
    ang = 10 ** rng.uniform(-9, -3, m)
    s = near_axis_directions([0, 0, -1.0], ang, rng)
    # calcite plate cut perpendicular to the optic axis (z): axes rows (c, x, y)
    R = np.tile(np.array([[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0]]), (m, 1, 1))
    I = np.tile(np.eye(3), (m, 1, 1))
    _, _, tot = solve_np(P, AIR, I, CALCITE_589, R, s)
    assert np.max(np.abs(tot - 1)) <= tol
    for mode in (+1, -1):
        _, _, tot = solve_np(P, CALCITE_589, R, AIR, I, s, mode=mode)
        assert np.all(np.isfinite(tot))
        assert np.max(np.abs(tot - 1)) <= tol


@pytest.mark.parametrize("n1,n2", [(1.0, 1.5), (1.5, 1.0), (1.0, 1.6584)])
def test_grazing_incidence_isotropic(n1, n2):
    m = 4000
    eps = 10 ** np.random.default_rng(17).uniform(-9, -3, m)
    th = math.pi / 2 - eps
    s = np.stack([np.sin(th), np.zeros(m), -np.cos(th)], 1)
    I = np.tile(np.eye(3), (m, 1, 1))
    for prec, tol in (("float64", 1e-12), ("float32", 1e-5)):
        from crystalbox.jit import precision

        _, pw, tot = solve_np(precision(prec), (n1,) * 3, I, (n2,) * 3, I, s)
        assert np.all(np.isfinite(tot))
        assert np.max(np.abs(tot - 1)) <= tol


@pytest.mark.parametrize("b", [AIR, CALCITE_589, BIAXIAL], ids=["to-air", "to-calcite", "to-biaxial"])
def test_grazing_incidence_inside_uniaxial(b):
    """Wave normals 1e-9..1e-3 rad from the interface inside calcite (random orientations), o and e
    waves: the energy bar holds (float64 at 1e-12). Before the incident wave and its mirror partner
    took their fluxes from the sheet's slope, these reached 1e-11..1e-10 (eps / ray-cos)."""
    rng = np.random.default_rng(18)
    m = 4000
    eps = 10 ** rng.uniform(-9, -3, m)
    phi = rng.uniform(0, 2 * math.pi, m)
    th = math.pi / 2 - eps
    s = np.stack([np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), -np.cos(th)], 1)
    for mode in (+1, -1):
        sol, _, tot = solve_np(f64(), CALCITE_589, random_rotations(rng, m), b, random_rotations(rng, m), s,
                               mode=mode)
        valid = np.asarray(sol.valid)
        assert np.all(np.isfinite(tot)) and valid.sum() > m // 4
        err = np.abs(tot - 1)[valid]
        # into calcite again (another orientation) the o-wave is index-matched: the transmitted o-wave
        # grazes too and every column of the boundary system is nearly parallel; measured <= 1.3e-13
        # (projected fields and an unrefined solve leave 2.8e-9: see modes.wave_psi, Settings.refine_steps)
        assert err.max() <= 1e-12, f"mode {mode}: max |sum - 1| = {err.max():.3g}"


def test_critical_angle_neighbourhood():
    """±1e-9 rad around the critical angle, glass -> air: TIR switches exactly there, no NaN, R -> 1."""
    n1, n2 = 1.5, 1.0
    tc = math.asin(n2 / n1)
    d = np.concatenate([-np.logspace(-9, -3, 200), [0.0], np.logspace(-9, -3, 200)])
    th = tc + d
    s = np.stack([np.sin(th), np.zeros(th.size), -np.cos(th)], 1)
    I = np.tile(np.eye(3), (th.size, 1, 1))
    sol, pw, tot = solve_np(f64(), (n1,) * 3, I, (n2,) * 3, I, s)
    tir = np.asarray(sol.total_internal_reflection)
    assert np.all(tir[d > 1e-12]) and not np.any(tir[d < -1e-12])
    np.testing.assert_allclose(tot, 1, atol=1e-12)
    # the transmitted power vanishes continuously (as the square root of the distance) at the critical
    # angle: monotone in the angle, and small within 1e-9 rad of it
    T = pw[2] + pw[3]
    below = d < 0
    Tb = T[below]            # ordered from 1e-9 below to 1e-3 below the critical angle
    assert np.all(np.diff(Tb) >= -1e-15)
    assert Tb[0] < 1e-3 and np.all(T[d > 0] == 0)


def test_checked_with_broadcast_media_and_per_lane_modes():
    """solve_checked with media given once for all lanes (width-1 arrays), a per-lane mode array, and
    isotropic incidence (where the check covers every Stokes row)."""
    from crystalbox.renderer import localmodel as lm
    from lm_cases import lanes

    P = f32()
    m = 2**16
    rng = np.random.default_rng(5)
    s = downward_directions(rng, m)
    A = lm.medium(P, CALCITE_589, axes=((0.6, 0.0, 0.8), (0.0, 1.0, 0.0), (0.8, 0.0, -0.6)))
    B = lm.medium(P, AIR)
    mode = P.Int(np.where(rng.random(m) < 0.5, 1, -1).astype(np.int32))
    N = (P.Float(0.0), P.Float(0.0), P.Float(1.0))
    rep = {}
    pw, valid = lm.solve_checked(P, A, B, N, lanes(P, s), mode=mode, report=rep,
                                 outputs=lambda so: ([lm.power(so, w) for w in so.waves], so.valid))
    tot = sum(np.asarray(p, dtype=np.float64) for p in pw)
    v = np.asarray(valid)
    assert np.all(np.isfinite(tot)) and rep["resolved_in_float64"] > 0
    assert np.abs(tot - 1)[v].max() <= 2.5e-6
    S = (1.0, 0.2, 0.1, 0.0)
    pw = lm.solve_checked(P, B, A, N, lanes(P, s), e1=(P.Float(0.0), P.Float(1.0), P.Float(0.0)), report=rep,
                          outputs=lambda so: [lm.power(so, w, S) for w in so.waves])
    tot = sum(np.asarray(p, dtype=np.float64) for p in pw)
    # each Stokes row within 2e-6, so this state within 2e-6 (1 + 0.2 + 0.1)
    assert np.abs(tot - 1).max() <= 2.6e-6
