"""``crystalbox interface``: the bundled local model over the interface protocol.

Reads JSON Lines on standard input (docs/interface-protocol.md), answers each
request on standard output, flushed, before reading the next, and keeps going
until its input ends. Malformed requests get an ``error`` object naming the
field; the server never stops on one.

The physics is :mod:`crystalbox.renderer.localmodel` run in float64 (the same
code the renderer runs in float32). This module only translates: JSON media to
principal indices and axes, the solver's wave slots to protocol entries, and,
for a degenerate wave normal (an optic axis or a binormal), the choice of the
two transmitted waves that diagonalise the transmitted coherency
(:func:`crystalbox.renderer.localmodel.degenerate_rebasis`).
"""
from __future__ import annotations

import json
import math
import os
import select
import sys
import time
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np


PROTOCOL_VERSION = 1


class RequestError(Exception):
    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


def _vec3(obj, field: str, unit: bool = True) -> tuple:
    """A request's 3-vector as Python floats (unit: divided by its norm, which must be 1 within 1e-6);
    Python's arithmetic, so that a request gets the same numbers however it is answered."""
    if type(obj) not in (list, tuple) or len(obj) != 3 or not all(
            type(x) in (int, float) for x in obj):
        if not isinstance(obj, (list, tuple)) or len(obj) != 3 or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in obj):
            raise RequestError("invalid_request", f"'{field}' must be an array of three numbers")
    try:
        x, y, z = float(obj[0]), float(obj[1]), float(obj[2])
    except OverflowError:
        raise RequestError("invalid_request", f"'{field}' has a non-finite component") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise RequestError("invalid_request", f"'{field}' has a non-finite component")
    if unit:
        n = math.sqrt(x * x + y * y + z * z)
        if n == 0:
            raise RequestError("invalid_request", f"'{field}' is the zero vector")
        if abs(n - 1) > 1e-6:
            raise RequestError("invalid_request", f"'{field}' must be a unit vector (its norm is {n:.9g})")
        return x / n, y / n, z / n
    return x, y, z


def _vec(obj, field: str, unit: bool = True) -> np.ndarray:
    """:func:`_vec3` as an array."""
    return np.array(_vec3(obj, field, unit))


def _dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _num(obj, field: str, minimum: float | None = None) -> float:
    if type(obj) not in (float, int) and (not isinstance(obj, (int, float)) or isinstance(obj, bool)) \
            or not math.isfinite(obj):
        raise RequestError("invalid_request", f"'{field}' must be a finite number")
    if minimum is not None and obj < minimum:
        raise RequestError("invalid_request", f"'{field}' must be >= {minimum}, got {obj}")
    return float(obj)


#: the isotropic media's principal axes (shared: nothing writes to it)
_EYE = np.eye(3)
_EYE.flags.writeable = False


def _uniaxial_axes(c: tuple) -> np.ndarray:
    """Principal axes (rows x, y, z) with z along the unit optic axis ``c``: x from the first of the
    world axes (1,0,0), (0,1,0), (0,0,1) not within 0.9 of ``c``, y = z x x."""
    ref = (1.0, 0.0, 0.0)
    if abs(c[0]) > 0.9:
        ref = (0.0, 1.0, 0.0) if abs(c[1]) < 0.9 else (0.0, 0.0, 1.0)
    d = _dot3(ref, c)
    x = [ref[j] - d * c[j] for j in range(3)]
    n = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    x = [v / n for v in x]
    y = [c[1] * x[2] - c[2] * x[1], c[2] * x[0] - c[0] * x[2], c[0] * x[1] - c[1] * x[0]]
    return x, y, list(c)


def _matrix3(obj) -> list | None:
    """A JSON 3x3 array of finite numbers as rows of Python floats, else None."""
    if type(obj) is not list or len(obj) != 3:
        return None
    rows = []
    for r in obj:
        if type(r) is not list or len(r) != 3 or not all(type(x) in (float, int) for x in r):
            return None
        try:
            row = [float(x) for x in r]
        except OverflowError:
            return None
        if not all(map(math.isfinite, row)):
            return None
        rows.append(row)
    return rows


def _eigh(matrices: list) -> list:
    """(eigenvalues ascending, eigenvector columns) of each symmetric part 0.5 (E + E^T), as lists:
    one LAPACK call per matrix, the same numbers whether the matrices come one or many at a time."""
    E = np.array(matrices, dtype=float).reshape(-1, 3, 3)
    w, V = np.linalg.eigh(0.5 * (E + np.swapaxes(E, 1, 2)))
    return list(zip(w.tolist(), V.tolist()))


def tensor_eigen(reqs: list) -> dict:
    """The eigen-decompositions of every tensor medium of ``reqs`` that is a 3x3 array of finite
    numbers, in one call (:func:`_eigh`), keyed by the medium object's ``id`` for :func:`parse_medium`."""
    specs, mats = [], []
    for req in reqs:
        media = req.get("media") if isinstance(req, dict) else None
        if not isinstance(media, dict):
            continue
        for spec in (media.get("incident"), media.get("transmitted")):
            if isinstance(spec, dict) and spec.get("type") == "tensor":
                E = _matrix3(spec.get("epsilon"))
                if E is not None:
                    specs.append(spec)
                    mats.append(E)
    return dict(zip(map(id, specs), _eigh(mats))) if mats else {}


def parse_medium(spec, field: str, eig: dict | None = None):
    """Protocol medium -> (principal indices ascending, axes rows, kind, uniaxial sign info);
    ``eig``: tensor media's eigen-decompositions made ahead (:func:`tensor_eigen`)."""
    if not isinstance(spec, dict):
        raise RequestError("invalid_request", f"'{field}' must be an object")
    t = spec.get("type")
    if t == "isotropic":
        n = _num(spec.get("n"), f"{field}.n", 1e-6)
        return dict(kind="isotropic", n=(n, n, n), axes=_EYE)
    if t == "uniaxial":
        no = _num(spec.get("n_o"), f"{field}.n_o", 1e-6)
        ne = _num(spec.get("n_e"), f"{field}.n_e", 1e-6)
        c = _vec3(spec.get("optic_axis"), f"{field}.optic_axis")
        if no == ne:
            return dict(kind="isotropic", n=(no, no, no), axes=_EYE)
        x, y, z = _uniaxial_axes(c)
        if ne > no:  # positive: o is fast
            return dict(kind="uniaxial", n=(no, no, ne), axes=np.array([x, y, z]), fast="o")
        return dict(kind="uniaxial", n=(ne, no, no), axes=np.array([z, x, y]), fast="e")
    if t == "biaxial":
        n = spec.get("n")
        if not isinstance(n, list) or len(n) != 3:
            raise RequestError("invalid_request", f"'{field}.n' must be [n_alpha, n_beta, n_gamma]")
        n = [_num(v, f"{field}.n[{i}]", 1e-6) for i, v in enumerate(n)]
        if not (n[0] <= n[1] <= n[2]):
            raise RequestError("invalid_request", f"'{field}.n' must be in increasing order, got {n}")
        axes = spec.get("axes")
        if not isinstance(axes, list) or len(axes) != 3:
            raise RequestError("invalid_request", f"'{field}.axes' must be three unit vectors")
        A = [_vec3(a, f"{field}.axes[{i}]") for i, a in enumerate(axes)]
        if max(abs(_dot3(A[i], A[j]) - (i == j)) for i in range(3) for j in range(i, 3)) > 1e-6:
            raise RequestError("invalid_request", f"'{field}.axes' are not orthonormal")
        kind = "biaxial"
        if n[0] == n[2]:
            kind = "isotropic"
        elif n[0] == n[1] or n[1] == n[2]:
            kind = "uniaxial_as_biaxial"
        return dict(kind=kind, n=tuple(n), axes=np.array(A))
    if t == "tensor":
        E = _matrix3(spec.get("epsilon"))
        if E is None:
            raise RequestError("invalid_request", f"'{field}.epsilon' must be a 3x3 array of numbers")
        big = max(1.0, max(abs(x) for row in E for x in row))
        if max(abs(E[i][j] - E[j][i]) for i, j in ((0, 1), (0, 2), (1, 2))) > 1e-9 * big:
            raise RequestError("invalid_request", f"'{field}.epsilon' must be symmetric")
        w, V = eig[id(spec)] if eig and id(spec) in eig else _eigh([E])[0]
        if w[0] <= 0:
            raise RequestError("invalid_request", f"'{field}.epsilon' must be positive definite")
        n = [math.sqrt(x) for x in w]  # ascending
        # merge eigenvalues equal to rounding so optic axes are exact
        tol = 1e-12 * n[2]
        if n[2] - n[0] <= tol:
            return dict(kind="isotropic", n=(n[1],) * 3, axes=_EYE)
        if n[1] - n[0] <= tol:
            n = [n[0], n[0], n[2]]
        elif n[2] - n[1] <= tol:
            n = [n[0], n[2], n[2]]
        a = [[V[0][j], V[1][j], V[2][j]] for j in range(3)]  # the eigenvectors as rows
        det = (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
               + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
        if det < 0:
            a[2] = [-x for x in a[2]]
        return dict(kind="biaxial", n=tuple(n), axes=np.array(a))
    raise RequestError("invalid_request" if t is None else "unsupported",
                       f"'{field}.type' must be isotropic, uniaxial, biaxial or tensor, got {t!r}")


def _mode_label(med: dict, sheet: int) -> str:
    if med["kind"] == "uniaxial":
        fast = med["fast"]
        return fast if sheet > 0 else ("e" if fast == "o" else "o")
    return "fast" if sheet > 0 else "slow"


def coherency_json(Cm: np.ndarray) -> list:
    """One 3x3 coherency as the protocol writes it: normalised to unit trace where the trace is
    positive, as ``[re, im]`` pairs (the batch's :meth:`coherency` does the same per lane)."""
    tr = np.trace(Cm).real
    Cm = Cm / tr if tr > 0 else Cm
    return [[[float(Cm[i, j].real), float(Cm[i, j].imag)] for j in range(3)] for i in range(3)]


def _incident_coherency(p) -> np.ndarray:
    """The incident wave's coherency on its basis: its Stokes vector's 2x2, or its power."""
    if p.st is None:
        return np.array([[p.scale]], dtype=complex)
    S0, S1, S2, S3 = p.st
    return 0.5 * np.array([[S0 + S1, S2 - 1j * S3], [S2 + 1j * S3, S0 - S1]])


@dataclass
class Parsed:
    """A request that passed every check made before the solve (:func:`parse_request`)."""

    rid: object
    normal: np.ndarray
    mi: dict                 # incident medium, from :func:`parse_medium`
    mt: dict                 # transmitted medium
    s: np.ndarray            # incident wave normal
    st: list | None          # incident Stokes vector (isotropic incidence), else None
    e1: np.ndarray | None    # incident e1 (isotropic incidence)
    mode: int | None         # +1 fast / -1 slow (anisotropic incidence)
    scale: float             # S0 (isotropic incidence) or the incident power

    def key(self) -> tuple:
        """What the solve specialises on when it is traced: requests with one key share a kernel."""
        return (_static_flags(self.mi), _static_flags(self.mt), self.mode)


def _static_flags(m: dict) -> tuple:
    """(isotropic, uniaxial): the medium's flags as :func:`~crystalbox.renderer.localmodel.medium`
    derives them from one request's Python numbers."""
    n = m["n"]
    iso = m["kind"] == "isotropic"
    return iso, (not iso) and (n[0] == n[1] or n[1] == n[2]) and n[0] != n[2]


def parse_geometry(req, eig: dict | None = None) -> tuple:
    """A request's interface: (normal, incident medium, transmitted medium, 'incident' object, wave
    normal), validated (RequestError naming the field); the adapters validate with it too."""
    if not isinstance(req, dict):
        raise RequestError("invalid_request", "a request must be a JSON object")
    if "wavelength_nm" in req:
        _num(req["wavelength_nm"], "wavelength_nm", 1e-9)
    normal = _vec3(req.get("normal"), "normal")
    media = req.get("media")
    if not isinstance(media, dict):
        raise RequestError("invalid_request", "'media' must be an object with 'incident' and 'transmitted'")
    mi_ = parse_medium(media.get("incident"), "media.incident", eig)
    mt_ = parse_medium(media.get("transmitted"), "media.transmitted", eig)
    inc = req.get("incident")
    if not isinstance(inc, dict):
        raise RequestError("invalid_request", "'incident' must be an object")
    s = _vec3(inc.get("wave_normal"), "incident.wave_normal")
    if _dot3(s, normal) >= 0:
        raise RequestError("invalid_request",
                           "'incident.wave_normal' must point towards the interface (wave_normal . normal < 0)")
    return np.array(normal), mi_, mt_, inc, np.array(s)


def parse_request(req, eig: dict | None = None) -> Parsed:
    """Check one decoded request (raises RequestError naming the first bad field); ``eig``: see
    :func:`parse_medium`."""
    normal, mi_, mt_, inc, s = parse_geometry(req, eig)
    if mi_["kind"] == "isotropic":
        stokes = inc.get("stokes", [1, 0, 0, 0])
        if not isinstance(stokes, list) or len(stokes) != 4:
            raise RequestError("invalid_request", "'incident.stokes' must be [S0, S1, S2, S3]")
        st = [_num(v, f"incident.stokes[{i}]") for i, v in enumerate(stokes)]
        if st[0] <= 0 or st[1] ** 2 + st[2] ** 2 + st[3] ** 2 > st[0] ** 2 * (1 + 1e-9):
            raise RequestError("invalid_request", "'incident.stokes' must have S0 > 0 and S1²+S2²+S3² <= S0²")
        e1 = inc.get("e1")
        if e1 is None:
            raise RequestError("invalid_request", "'incident.e1' is required for an isotropic incident medium")
        e1 = _vec3(e1, "incident.e1")
        if abs(_dot3(e1, s)) > 1e-6:
            raise RequestError("invalid_request", "'incident.e1' must be orthogonal to 'incident.wave_normal'")
        return Parsed(req.get("id"), normal, mi_, mt_, s, st, np.array(e1), None, st[0])
    power_in = _num(inc.get("power", 1.0), "incident.power", 0.0)
    m = inc.get("mode")
    if mi_["kind"] == "uniaxial" and m in ("o", "e"):
        mode = +1 if m == mi_["fast"] else -1
    elif m in ("fast", "slow"):
        mode = +1 if m == "fast" else -1
    else:
        allowed = "'slow', 'fast', 'o' or 'e'" if mi_["kind"] == "uniaxial" else "'slow' or 'fast'"
        raise RequestError("invalid_request", f"'incident.mode' must be {allowed}, got {m!r}")
    return Parsed(req.get("id"), normal, mi_, mt_, s, None, None, mode, power_in)


def _lanes(ps: list[Parsed], vectorized: bool):
    """The solve's inputs for requests of one :meth:`Parsed.key`: ``lanes(get, k)`` gives the ``k``
    numbers of ``get(p)`` (flattened) as Python numbers for one request (the solve sees literals,
    as when it answers one request at a time), else as ``k`` arrays of one lane per request."""
    from ..jit import aligned

    if not vectorized:
        (p,) = ps

        def one(get, k):
            v = get(p)
            v = v.reshape(k) if isinstance(v, np.ndarray) else v
            return tuple(v[j] for j in range(k))

        return one
    from ..jit import precision

    F = precision("float64").Float

    def lanes(get, k):
        a = np.array([get(p) for p in ps], dtype=float).reshape(len(ps), k)
        return tuple(F(aligned(a[:, j])) for j in range(k))

    return lanes


def solve_parsed(ps: list[Parsed], vectorized: bool = True) -> list:
    """Answer requests that share one :meth:`Parsed.key`, in one solve over their lanes (or, with
    ``vectorized=False``, the one request in ``ps`` with the scalar solve). One entry per request:
    the response, or the exception it gets.

    A lone request's solve runs on literals, which Dr.Jit evaluates as it traces, in correctly
    rounded IEEE arithmetic; a batch's runs in a kernel. Without fast-math flags (which let LLVM
    contract and reassociate) the kernel does the same arithmetic, so a request gets the same
    answer, bit for bit, either way."""
    import drjit as dr

    with dr.scoped_set_flag(dr.JitFlag.FastMath, False):
        return _solve_parsed(ps, vectorized)


def _solve_parsed(ps: list[Parsed], vectorized: bool) -> list:
    from ..jit import precision
    from ..renderer import localmodel as lm

    P = precision("float64")
    lane = _lanes(ps, vectorized)
    p0 = ps[0]
    (iso_i, uni_i), (iso_t, uni_t), mode = p0.key()

    def arrays(side, iso, uni):
        n = lane(lambda p: getattr(p, side)["n"], 3)
        ax = lane(lambda p: getattr(p, side)["axes"], 9)
        axes = tuple(tuple(ax[3 * a + c] for c in range(3)) for a in range(3))
        return lm.medium(P, n, axes, isotropic=iso, uniaxial=uni if vectorized else None)

    A, B = arrays("mi", iso_i, uni_i), arrays("mt", iso_t, uni_t)
    normal, s = lane(lambda p: p.normal, 3), lane(lambda p: p.s, 3)
    if iso_i:
        sol = lm.solve(P, A, B, normal, s, e1=lane(lambda p: p.e1, 3))
        S_in = lane(lambda p: p.st, 4)
        if not vectorized:
            S_in = tuple(P.Float(v) for v in S_in)
    else:
        sol = lm.solve(P, A, B, normal, s, mode=mode)
        S_in = None
    lanes = _SolvedLanes(lm, sol, S_in, (iso_i, iso_t), ps)
    out = []
    for i, p in enumerate(ps):
        try:
            out.append(lanes.answer(p, i))
        except Exception as exc:  # this request's error (or an internal one), as when answered alone
            out.append(exc)
    return out


class _Vec:
    """A complex 3-vector of one lane as the degenerate rebasis reads it (``c.re[0]``, ``c.im[0]``)."""

    __slots__ = ("re", "im")

    def __init__(self, re, im):
        self.re, self.im = re, im


class _Lists(dict):
    """Arrays as Python lists (floats and bools, lane by lane), each converted when first read."""

    def __init__(self, arrays: dict):
        super().__init__()
        self.arrays = arrays

    def __missing__(self, key):
        v = self[key] = self.arrays[key].tolist()
        return v


class _SolvedLanes:
    """A solve's results as NumPy arrays (one evaluation of every lane), and each lane's response."""

    def __init__(self, lm, sol, S_in, iso, ps):
        import drjit as dr

        m = len(ps)
        self.lm, self.sol, self.S_in, self.m, self.ps = lm, sol, S_in, m, ps
        self._coh: dict = {}
        todo = {}

        def put(key, x):
            todo[key] = x

        def cplx(key, c):
            put(key + (".re",), c.re)
            put(key + (".im",), c.im)

        put(("valid",), sol.valid)
        put(("tir",), sol.total_internal_reflection)
        put(("flux_in",), sol.incident_flux)
        for c in range(3):
            put(("normal", c), sol.normal[c])
            put(("sdir", c), sol.s_direction[c])
        for side, iso_side in zip(("reflected", "transmitted"), iso):
            wf, ws = sol.wave(side, "fast"), sol.wave(side, "slow")
            if iso_side:
                put((side, "p"), lm.power(sol, wf, S_in) + lm.power(sol, ws, S_in))
                for j, x in enumerate(lm.iso_stokes(sol, side, S_in)):
                    put((side, "stokes", j), x)
                for r, row in enumerate(lm.iso_jones(sol, side)):
                    for k, a in enumerate(row):
                        cplx((side, "T", r, k), a)
            for slot, w in (("fast", wf), ("slow", ws)):
                key = (side, slot)
                put(key + ("prop",), w.propagating)
                put(key + ("n",), w.n)
                put(key + ("q",), w.q.re)
                if not isinstance(w.sheet, int):
                    put(key + ("sheet",), w.sheet)
                if not isinstance(w.resolved, bool):
                    put(key + ("resolved",), w.resolved)
                if not iso_side:
                    put(key + ("power",), lm.power(sol, w, S_in))
                for c in range(3):
                    put(key + ("k_hat", c), w.wave_normal[c])
                    put(key + ("ray", c), w.ray[c])
                    cplx(key + ("E", c), w.E[c])
                    cplx(key + ("H", c), w.H[c])
                    cplx(key + ("k", c), w.k[c])
                for j, a in enumerate(w.amplitudes):
                    cplx(key + ("amp", j), a)
        dr.eval(*[x for x in todo.values() if not isinstance(x, (bool, int, float))])
        self.a = {}
        for key, x in todo.items():
            v = np.asarray(x) if not isinstance(x, (bool, int, float)) else np.array([x])
            self.a[key] = np.broadcast_to(v, (m,)) if v.shape != (m,) else v
        self.lists = _Lists(self.a)

    def _complex(self, *key) -> np.ndarray:
        z = np.empty(self.m, complex)
        z.real, z.imag = self.a[key + (".re",)], self.a[key + (".im",)]
        return z

    def coherency(self, i, side, slot) -> list:
        """Lane ``i``'s coherency of a wave (``slot`` "iso": the isotropic wave of ``side``, from its
        Jones matrix and the incident coherency), normalised to unit trace where the trace is
        positive, as ``[re, im]`` pairs; computed for every lane at the first call (NumPy's
        stacked products do each lane's arithmetic as its own 2-D product would)."""
        key = (side, slot)
        if key not in self._coh:
            if slot == "iso":
                cols = len(self.sol.wave(side, "fast").amplitudes)
                T = np.empty((self.m, 2, cols), complex)
                for r in range(2):
                    for k in range(cols):
                        T[:, r, k] = self._complex(side, "T", r, k)
                Jin = np.array([_incident_coherency(p) for p in self.ps])
                B = np.empty((self.m, 2, 3))
                for c in range(3):
                    B[:, 0, c] = self.a[("sdir", c)]
                    B[:, 1, c] = self.a[(side, "slow", "E", c, ".re")]
                C = np.transpose(B, (0, 2, 1)) @ (T @ Jin @ np.conj(T).transpose(0, 2, 1)) @ B
            else:
                E = np.stack([self._complex(side, slot, "E", c) for c in range(3)], axis=1)
                C = E[:, :, None] * np.conj(E)[:, None, :]
            tr = np.trace(C, axis1=1, axis2=2).real
            with np.errstate(all="ignore"):
                C = np.where((tr > 0)[:, None, None], C / tr[:, None, None], C)
            self._coh[key] = np.stack([C.real, C.imag], axis=-1).tolist()  # each lane's [re, im] pairs
        return self._coh[key][i]

    def f(self, i, *key) -> float:
        return self.lists[key][i]

    def v3(self, i, *key) -> list:
        return [self.lists[key + (c,)][i] for c in range(3)]

    def _shim(self, i, side, slot):
        """One lane of a wave slot, with the fields :func:`degenerate_rebasis` reads."""
        w = self.sol.wave(side, slot)

        def vec(name, count):
            return [_Vec(self.a[(side, slot, name, c, ".re")][i:i + 1],
                         self.a[(side, slot, name, c, ".im")][i:i + 1]) for c in range(count)]

        amp = [_Vec(self.a[(side, slot, "amp", j, ".re")][i:i + 1], self.a[(side, slot, "amp", j, ".im")][i:i + 1])
               for j in range(len(w.amplitudes))]
        return SimpleNamespace(side=w.side, E=vec("E", 3), H=vec("H", 3), k=vec("k", 3), amplitudes=amp)

    def answer(self, p: Parsed, i: int) -> dict:
        lm, a = self.lm, self.lists
        if not a[("valid",)][i]:
            raise RequestError("invalid_request",
                               "the incident wave's energy (ray) flows away from the interface: "
                               "'incident.wave_normal' with this mode is not an incident wave")
        S_in, scale = p.st, p.scale
        waves_out = []
        for side, med in (("reflected", p.mi), ("transmitted", p.mt)):
            if med["kind"] == "isotropic":
                if not a[(side, "fast", "prop")][i]:
                    continue
                pw = self.f(i, side, "p")
                stk = [self.f(i, side, "stokes", j) for j in range(4)]
                if S_in is None:
                    stk = [x * scale for x in stk]
                    pw *= scale
                e1o = self.v3(i, "sdir")
                waves_out.append({
                    "kind": side, "mode": "iso",
                    "wave_normal": self.v3(i, side, "fast", "k_hat"),
                    "ray": self.v3(i, side, "fast", "ray"),
                    "n": self.f(i, side, "fast", "n"), "power": pw, "stokes": stk, "e1": e1o,
                    "coherency": self.coherency(i, side, "iso"),
                })
                continue
            entries = []
            for slot in ("fast", "slow"):
                if not a[(side, slot, "prop")][i]:
                    continue
                pw = self.f(i, side, slot, "power") * (scale if S_in is None else 1.0)
                w = self.sol.wave(side, slot)
                sheet = int(a[(side, slot, "sheet")][i]) if not isinstance(w.sheet, int) else w.sheet
                entries.append({
                    "kind": side, "mode": _mode_label(med, sheet),
                    "wave_normal": self.v3(i, side, slot, "k_hat"),
                    "ray": self.v3(i, side, slot, "ray"),
                    "n": self.f(i, side, slot, "n"), "power": pw,
                    "coherency": self.coherency(i, side, slot),
                })
            # degenerate: the two q agree and the model cannot tell the two eigen-polarizations apart
            # (a pair that is merely close, e.g. 3e-6 rad from an optic axis, keeps its own eigenwaves:
            # any mix of them would miss the wave equation by the splitting, ~1e-12 there)
            resolved = all(a[(side, slot, "resolved")][i] if (side, slot, "resolved") in self.a
                           else self.sol.wave(side, slot).resolved for slot in ("fast", "slow"))
            if (len(entries) == 2 and not resolved
                    and abs(self.f(i, side, "fast", "q") - self.f(i, side, "slow", "q"))
                    <= 1e-12 * max(1.0, self.f(i, side, "fast", "n"))):
                sol1 = SimpleNamespace(normal=[self.a[("normal", c)][i:i + 1] for c in range(3)],
                                       incident_flux=self.a[("flux_in",)][i:i + 1])
                entries = lm.degenerate_rebasis(sol1, self._shim(i, side, "fast"), self._shim(i, side, "slow"),
                                                S_in, entries, scale)
            waves_out.extend(entries)
        return {
            "id": p.rid,
            "total_internal_reflection": a[("tir",)][i],
            "waves": waves_out,
        }


def solve_request(req: dict) -> dict:
    """Answer one decoded request with the scalar solve (raises RequestError for a bad one)."""
    (out,) = solve_parsed([parse_request(req)], vectorized=False)
    if isinstance(out, RequestError):
        raise out
    return out


def _error(rid, exc: Exception) -> dict:
    if isinstance(exc, RequestError):
        return {"id": rid, "error": {"code": exc.code, "message": exc.message}}
    # never stop serving: report and go on (a failure, never "unsupported")
    return {"id": rid, "error": {"code": "internal_error", "message": f"{type(exc).__name__}: {exc}"}}


def _decode(line: str) -> tuple[bool, object]:
    """(True, the decoded request) or (False, the error response to a line that is not JSON)."""
    try:
        return True, json.loads(line)
    except json.JSONDecodeError as exc:
        return False, {"id": None, "error": {"code": "invalid_request", "message": f"not valid JSON: {exc.msg} "
                                                                                   f"(column {exc.colno})"}}


def handle_line(line: str) -> dict:
    """The response to one request line, answered on its own (the scalar solve)."""
    ok, req = _decode(line)
    if not ok:
        return req
    try:
        return solve_request(req)
    except Exception as exc:
        return _error(req.get("id") if isinstance(req, dict) else None, exc)


def answer_lines(lines: list[str]) -> list[dict]:
    """The responses to non-blank request lines, in their order: the requests that pass the checks
    are grouped by :meth:`Parsed.key` and each group is solved over its lanes at once."""
    out: list = [None] * len(lines)
    groups: dict = {}
    decoded = []
    for i, line in enumerate(lines):
        ok, req = _decode(line)
        if ok:
            decoded.append((i, req))
        else:
            out[i] = req
    eig = tensor_eigen([req for _, req in decoded])
    for i, req in decoded:
        try:
            p = parse_request(req, eig)
        except Exception as exc:
            out[i] = _error(req.get("id") if isinstance(req, dict) else None, exc)
            continue
        groups.setdefault(p.key(), []).append((i, p))
    for items in groups.values():
        ps = [p for _, p in items]
        try:
            answers = solve_parsed(ps)
        except Exception:  # the group's solve itself failed: each request on its own says why
            answers = []
            for p in ps:
                try:
                    answers.extend(solve_parsed([p], vectorized=False))
                except Exception as exc:
                    answers.append(exc)
        for (i, p), ans in zip(items, answers):
            out[i] = _error(p.rid, ans) if isinstance(ans, Exception) else ans
    return out


#: most request lines answered as one batch (lines read ahead of the answers)
MAX_BATCH = 8192
#: a batch's lines are answered in parts of about this many seconds each (the part's size follows
#: the time per line measured so far, at least _MIN_PART lines: each part traces the solve once per
#: media shape, ~15 in the suite's mix, tens of ms each), so that a loaded machine keeps each
#: answer's wait below a client's timeout (crystalbox verify: 10 s by default)
BATCH_SECONDS = 3.0
_MIN_PART = 2048
_READ_BYTES = 1 << 20  # one read: the pipe's size (protocol.PIPE_BYTES)
#: how long to wait for more lines after a large read, before answering what has come
_STREAM_WAIT_S = 0.02


def _batches(stdin, max_batch: int):
    """Lists of non-blank request lines: every complete line that has come, up to ``max_batch``.
    It waits while no complete line is there, and up to :data:`_STREAM_WAIT_S` for more after a
    large read (a client streaming its requests), never for a client that waits for its answers.
    Lines end at LF, CR or CRLF."""
    try:
        fd = stdin.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if fd is None:  # a file-like object without a descriptor (tests): its lines, max_batch at a time
        lines = []
        for line in stdin:
            if line.strip():
                lines.append(line)
            if len(lines) >= max_batch:
                yield lines
                lines = []
        if lines:
            yield lines
        return
    from .protocol import grow_pipe

    grow_pipe(fd)
    tail, eof = b"", False
    while not eof or tail:
        chunks, count, wait = [tail], tail.count(b"\n"), 0.0
        while not eof and (count == 0 or (count < max_batch and select.select([fd], [], [], wait)[0])):
            chunk = os.read(fd, _READ_BYTES)
            if not chunk:
                eof = True
            else:
                chunks.append(chunk)
                count += chunk.count(b"\n")
                # a read of 64 KiB or more: a writer is streaming (the pipe holds 1 MiB), more is on
                # its way; a trickle of lines is answered at once
                wait = _STREAM_WAIT_S if len(chunk) >= 1 << 16 else 0.0
        data = b"".join(chunks)
        cut = len(data) if eof else data.rfind(b"\n") + 1
        data, tail = data[:cut], data[cut:]
        lines = []
        raws = data.split(b"\n")
        for j, raw in enumerate(raws):
            if j == len(raws) - 1 and not raw:
                break
            try:  # each line keeps its end, as a text stream reads it (JSON errors give its columns)
                text = raw.decode("utf-8") + ("\n" if j < len(raws) - 1 else "")
            except UnicodeDecodeError as exc:
                lines.append(exc)
                continue
            parts = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
            lines.extend(t + "\n" for t in parts[:-1] if t.strip())
            if parts[-1].strip():
                lines.append(parts[-1])
        for i in range(0, len(lines), max_batch):
            yield lines[i:i + max_batch]
        if eof:
            return


def serve(stdin=None, stdout=None, *, batch: bool = True, max_batch: int = MAX_BATCH) -> int:
    """Answer request lines from ``stdin`` on ``stdout`` until the input ends.

    ``batch``: answer every complete line read so far as one vectorized batch (up to ``max_batch``
    lines, in parts of about :data:`BATCH_SECONDS`); else each line on its own, flushed, before the
    next is read. The answers are the same."""
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    if not batch:
        for line in stdin:
            if not line.strip():
                continue
            stdout.write(json.dumps(handle_line(line)) + "\n")
            stdout.flush()
        return 0
    max_batch = max(1, int(max_batch))
    size = min(max_batch, _MIN_PART)
    for lines in _batches(stdin, max_batch):
        i = 0
        while i < len(lines):
            part = lines[i:i + size]
            t0 = time.perf_counter()
            stdout.write(_answer_block(part))
            stdout.flush()
            if len(part) >= _MIN_PART // 4:  # long enough for its time per line to tell
                per_line = (time.perf_counter() - t0) / len(part)
                size = int(min(max_batch, max(_MIN_PART, BATCH_SECONDS / per_line)))
            i += len(part)
    return 0


#: json.dumps's output; an answer is a fresh tree of dicts and lists, so no check for cycles
_ENCODE = json.JSONEncoder(check_circular=False).encode


def _answer_block(lines: list) -> str:
    """The answer lines to ``lines`` (request lines, or the UnicodeDecodeError of a line)."""
    answers = iter(answer_lines([x for x in lines if isinstance(x, str)]))
    out = []
    for x in lines:
        if isinstance(x, str):
            out.append(_ENCODE(next(answers)))
        else:
            out.append(json.dumps({"id": None, "error": {"code": "invalid_request",
                                                         "message": f"not valid UTF-8: {x.reason} "
                                                                    f"(byte {x.start + 1})"}}))
    return "\n".join(out) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(serve())
