"""Solves checked lane by lane: float32 lanes that fail energy conservation are re-solved in float64.

See :func:`solve_checked`; docs/local-model.md gives the measured rates and costs.
"""
from __future__ import annotations

import drjit as dr

from . import cmath as cm
from .boundary import Settings, Solution, solve
from .cmath import C
from .media import MediumArrays
from .powers import power, power_row


#: default bar of :func:`solve_checked` (a fifth of the local model's float32 energy bar, 1e-5)
CHECK_TOLERANCE = 2e-6


def solve_checked(P, incident: MediumArrays, transmitted: MediumArrays, normal, wave_normal, *,
                  outputs, e1=None, mode=None, settings: Settings | None = None,
                  tolerance: float = CHECK_TOLERANCE, report: dict | None = None):
    """``outputs(solve(...))`` with every lane whose powers fail energy conservation re-solved in float64.

    Why: float32 keeps the powers within ~1e-6 of summing to 1 for most lanes, but for incidence
    from inside a crystal two conditionings amplify its rounding past the 1e-5 bar in 2e-4..2e-3 of
    random cases (a partner wave near its cut-off, an incident ray near grazing; see
    docs/local-model.md). Energy conservation is a necessary condition of a correct solution and
    costs four powers to check, so each lane checks it: lanes off by more than ``tolerance`` (or not
    finite) are gathered, solved again in float64 from the same float32 inputs (axes
    re-orthonormalised in float64, so the float64 problem is one consistent medium), and their
    outputs replace the float32 ones. Lanes that pass keep their float32 results.

    ``outputs``: a function of a :class:`Solution` returning the arrays the caller needs (a
    Dr.Jit array or a tuple / list / dict of them, :class:`C` allowed); evaluated once per
    precision, so nothing else of the float32 solution is stored. Returns that structure, in
    ``P``'s types. For float64 ``P`` this is ``outputs(solve(...))``. ``report`` (a dict), if given,
    receives ``lanes`` and ``resolved_in_float64`` (how many lanes were re-solved).

    The check needs no Stokes vector: for isotropic incidence all four Stokes rows of the summed
    powers are checked ((1, 0, 0, 0) for any incident state).
    """
    settings = settings or Settings.for_precision(P)
    sol = solve(P, incident, transmitted, normal, wave_normal, e1=e1, mode=mode, settings=settings)
    out = outputs(sol)
    if P.name != "float32":
        if report is not None:
            report.update(lanes=dr.width(sol.incident_flux), resolved_in_float64=0)
        return out
    err = _energy_defect(sol)
    flag = sol.valid & ~(err <= tolerance)
    leaves = _leaves(out)
    dr.eval(flag, *leaves)
    idx = dr.compress(flag)
    n_bad = dr.width(idx)
    if report is not None:
        report.update(lanes=dr.width(flag), resolved_in_float64=n_bad)
    if n_bad == 0:
        return out
    from ...jit import precision

    P64 = precision("float64")
    g = lambda x: _gather64(P64, x, idx)  # noqa: E731
    A = _medium64(P64, incident, idx)
    B = _medium64(P64, transmitted, idx)
    N64 = tuple(g(c) for c in normal)
    s64 = tuple(g(c) for c in wave_normal)
    e164 = None if e1 is None else tuple(g(c) for c in e1)
    mode64 = mode if (mode is None or isinstance(mode, int)) else dr.gather(type(mode), mode, idx)
    sol64 = solve(P64, A, B, N64, s64, e1=e164, mode=mode64)
    out64 = outputs(sol64)
    # lane i of the full set is lane pos[i] of the re-solved set
    pos = dr.prefix_sum(dr.select(flag, P.UInt(1), P.UInt(0)))  # exclusive
    return _merge(out, out64, flag, pos)


def _energy_defect(sol: Solution):
    """max |(summed powers) − (1, 0, 0, 0)| over the Stokes rows (isotropic incidence) or |sum − 1|."""
    if sol.incident_isotropic:
        rows = [power_row(sol, w) for w in sol.waves]
        tot = [rows[0][j] + rows[1][j] + rows[2][j] + rows[3][j] for j in range(4)]
        err = dr.abs(tot[0] - 1)
        for j in (1, 2, 3):
            err = dr.maximum(err, dr.abs(tot[j]))
        # (NaN compares false: dr.maximum could drop it, so carry it explicitly)
        return dr.select(dr.isfinite(tot[0] + tot[1] + tot[2] + tot[3]), err, dr.inf)
    tot = power(sol, sol.waves[0]) + power(sol, sol.waves[1]) + power(sol, sol.waves[2]) + power(sol, sol.waves[3])
    return dr.abs(tot - 1)


def _gather64(P64, x, idx):
    """Lanes ``idx`` of a float32 (or width-1) array, as float64."""
    if isinstance(x, (int, float)) or dr.width(x) == 1:
        return P64.Float(x)
    return P64.Float(dr.gather(type(x), x, idx))


def _orthonormalize(axes):
    a = cm.normalize(axes[0])
    b = cm.normalize(cm.madd(axes[1], a, -cm.dot(axes[1], a)))
    c = cm.madd(axes[2], a, -cm.dot(axes[2], a))
    c = cm.normalize(cm.madd(c, b, -cm.dot(c, b)))
    return (a, b, c)


def _medium64(P64, med: MediumArrays, idx) -> MediumArrays:
    g = lambda x: _gather64(P64, x, idx)  # noqa: E731
    eta = tuple(g(e) for e in med.eta)
    axes = _orthonormalize(tuple(tuple(g(c) for c in a) for a in med.axes))
    iso = med.isotropic
    if not isinstance(iso, bool):
        iso = iso if dr.width(iso) == 1 else dr.gather(type(iso), iso, idx)
    return MediumArrays(eta, axes, iso, med.uniaxial)


def _leaves(tree):
    """The Dr.Jit arrays of an output structure (arrays, C, tuples, lists, dicts)."""
    if isinstance(tree, C):
        return [tree.re, tree.im]
    if isinstance(tree, (tuple, list)):
        return [x for t in tree for x in _leaves(t)]
    if isinstance(tree, dict):
        return [x for t in tree.values() for x in _leaves(t)]
    if isinstance(tree, (bool, int, float)) or tree is None:
        return []
    return [tree]


def _merge(a, b, flag, pos):
    """``a`` with the flagged lanes taken from ``b`` (``b``'s lane ``pos[i]`` for lane i)."""
    if isinstance(a, C):
        return C(_merge(a.re, b.re, flag, pos), _merge(a.im, b.im, flag, pos))
    if isinstance(a, (tuple, list)):
        return type(a)(_merge(x, y, flag, pos) for x, y in zip(a, b))
    if isinstance(a, dict):
        return {k: _merge(a[k], b[k], flag, pos) for k in a}
    if isinstance(a, (bool, int, float)) or a is None:
        return a
    T = type(a)
    bb = T(b) if type(b) is not T else b
    if dr.width(bb) == 1:
        return dr.select(flag, bb, a)
    return dr.select(flag, dr.gather(T, bb, pos, flag), a)
