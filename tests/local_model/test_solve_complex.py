"""cmath.solve_complex, the local model's 4x4 boundary solve, against 40-digit arithmetic.

The refined solve must be componentwise backward stable (Oettli-Prager backward error
max_i |b - A x|_i / (|A| |x| + |b|)_i at a few eps, Skeel 1980): the boundary systems of grazing waves
have rows whose entries differ by many orders (components that vanish with q), and a perturbation
relative to the row's largest entry would change what those small entries mean.
"""
from __future__ import annotations

import mpmath as mp
import numpy as np

from lm_cases import f64


def _systems(rng, m, spread):
    """m random complex 4x4 systems whose entries are scaled by 10^U(-spread, 0) independently, so
    that rows mix large and tiny entries, and right-hand sides with two columns."""
    A = (rng.normal(size=(m, 4, 4)) + 1j * rng.normal(size=(m, 4, 4))) * 10 ** rng.uniform(-spread, 0, (m, 4, 4))
    B = (rng.normal(size=(m, 4, 2)) + 1j * rng.normal(size=(m, 4, 2))) * 10 ** rng.uniform(-spread, 0, (m, 4, 2))
    return A, B


def _solve(A, B, refine):
    import drjit as dr

    from crystalbox.renderer.localmodel import cmath as cm
    from crystalbox.renderer.localmodel.cmath import C

    P = f64()
    F = P.Float
    Ac = [[C(F(A[:, r, c].real), F(A[:, r, c].imag)) for c in range(4)] for r in range(4)]
    Bc = [[C(F(B[:, r, c].real), F(B[:, r, c].imag)) for c in range(B.shape[2])] for r in range(4)]
    X = cm.solve_complex(Ac, Bc, refine=refine)
    dr.eval(X)
    return np.array([[np.asarray(X[r][c].re) + 1j * np.asarray(X[r][c].im) for c in range(B.shape[2])]
                     for r in range(4)]).transpose(2, 0, 1)


def _backward_error(A, B, X):
    """Componentwise (Oettli-Prager) backward error per system, residual in 40 digits."""
    out = []
    with mp.workdps(40):
        for a, b, x in zip(A, B, X):
            worst = mp.mpf(0)
            for c in range(b.shape[1]):
                for i in range(4):
                    r = mp.mpc(b[i, c]) - mp.fsum(mp.mpc(a[i, j]) * mp.mpc(x[j, c]) for j in range(4))
                    scale = mp.fsum(abs(mp.mpc(a[i, j])) * abs(mp.mpc(x[j, c])) for j in range(4)) + abs(mp.mpc(b[i, c]))
                    worst = max(worst, abs(r) / scale)
            out.append(float(worst))
    return np.array(out)


def test_refined_solve_is_componentwise_backward_stable():
    rng = np.random.default_rng(4)
    A, B = _systems(rng, 300, 8)
    plain = _backward_error(A, B, _solve(A, B, 0))
    refined = _backward_error(A, B, _solve(A, B, 1))
    eps = 2.0**-52
    # measured: plain 3.7e-12 (rows mixing 1 and 1e-8 entries), refined 2.1e-16
    assert refined.max() <= 16 * eps, refined.max()
    assert plain.max() > 1e3 * refined.max()   # the test can tell the two apart


def test_solution_agrees_with_numpy_on_well_scaled_systems():
    rng = np.random.default_rng(5)
    A, B = _systems(rng, 200, 0)
    X = _solve(A, B, 1)
    ref = np.linalg.solve(A, B)
    assert np.max(np.abs(X - ref) / np.abs(ref).max(axis=(1, 2), keepdims=True)) < 1e-10


def test_singular_system_stays_finite():
    A = np.zeros((1, 4, 4), complex)
    A[0, 0, 0] = 1.0
    B = np.ones((1, 4, 1), complex)
    for refine in (0, 1):
        assert np.all(np.isfinite(_solve(A, B, refine)))
