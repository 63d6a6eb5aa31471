"""Random and hard interface cases for the local model, as Dr.Jit lanes (shared by tests and benchmarks)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

import crystalbox  # noqa: F401  (sets up libLLVM)
from crystalbox.jit import precision
from crystalbox.renderer import localmodel as lm

CALCITE_589 = (1.48613, 1.65834, 1.65834)   # (n_e, n_o, n_o): negative uniaxial, sorted ascending
BIAXIAL = (1.3, 1.4, 1.5)
ARAGONITE = (1.530, 1.680, 1.685)


def random_rotations(rng, m):
    q = rng.normal(size=(m, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def lanes(P, a):
    return tuple(P.Float(np.ascontiguousarray(a[:, i])) for i in range(a.shape[1]))


def medium_lanes(P, n, R):
    """Medium with principal indices ``n`` (ascending) and principal axes = rows of R[m] (m lanes)."""
    m = R.shape[0]
    axes = tuple(lanes(P, R[:, j, :]) for j in range(3))
    return lm.medium(P, tuple(P.Float(np.full(m, x)) for x in n), axes, isotropic=(n[0] == n[2]),
                     uniaxial=UNIAXIAL_FAST_PATH and (n[0] == n[1] or n[1] == n[2]) and n[0] != n[2])


#: use the local model's closed-form path for uniaxial media (as the tracer does); the tests run with
#: it, and the general path is exercised by the biaxial media and by UNIAXIAL_FAST_PATH = False runs
UNIAXIAL_FAST_PATH = True


def downward_directions(rng, m):
    v = rng.normal(size=(m, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v[:, 2] = -np.abs(v[:, 2])
    return v


def solve_np(P, n_inc, R_inc, n_trn, R_trn, s, mode=None, stokes=(1.0, 0.0, 0.0, 0.0), e1=None,
             checked=False, report=None):
    """Solve for arrays; returns (sol, powers[4, m] as NumPy, total as NumPy).

    ``checked``: through ``localmodel.solve_checked`` (lanes failing the energy check re-solved in
    float64); ``sol`` then carries ``valid`` and ``incident_ray`` only.
    """
    import drjit as dr

    m = s.shape[0]
    A = medium_lanes(P, n_inc, R_inc)
    B = medium_lanes(P, n_trn, R_trn)
    N = (P.Float(np.zeros(m)), P.Float(np.zeros(m)), P.Float(np.ones(m)))
    kw = {}
    if e1 is not None:
        kw["e1"] = lanes(P, e1)
    st = tuple(P.Float(np.full(m, x)) for x in stokes) if A.isotropic is True else None
    if checked:
        ps, valid, ray = lm.solve_checked(P, A, B, N, lanes(P, s), mode=mode, report=report, **kw,
                                          outputs=lambda so: ([lm.power(so, w, st) for w in so.waves],
                                                              so.valid, so.incident_ray))
        sol = SimpleNamespace(valid=valid, incident_ray=ray)
    else:
        sol = lm.solve(P, A, B, N, lanes(P, s), mode=mode, **kw)
        ps = [lm.power(sol, w, st) for w in sol.waves]
    dr.eval(ps)
    pw = np.array([np.asarray(p) for p in ps])
    return sol, pw, pw.sum(0)


def near_axis_directions(axis, angles, rng):
    """Unit vectors at the given angles (rad) from ``axis``, random azimuth, pointing down (z < 0)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    if axis[2] > 0:
        axis = -axis
    ref = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(axis, ref)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    phi = rng.uniform(0, 2 * math.pi, len(angles))
    d = (np.cos(angles)[:, None] * axis + np.sin(angles)[:, None] * (np.cos(phi)[:, None] * u
                                                                       + np.sin(phi)[:, None] * v))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def binormal_axes(n):
    """Principal axes (rows α, β, γ) that put binormal b1 = cos V z + sin V x along world −z... i.e. the
    plate normal (world z) is along a binormal."""
    V = math.atan2(math.sqrt(1 / n[0] ** 2 - 1 / n[1] ** 2), math.sqrt(1 / n[1] ** 2 - 1 / n[2] ** 2))
    c, s = math.cos(V), math.sin(V)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def f64():
    return precision("float64")


def f32():
    return precision("float32")
