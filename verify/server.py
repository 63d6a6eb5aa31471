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
import sys

import numpy as np

from .. import __version__

PROTOCOL_VERSION = 1


class RequestError(Exception):
    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


def _vec(obj, field: str, unit: bool = True) -> np.ndarray:
    if not isinstance(obj, (list, tuple)) or len(obj) != 3 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in obj):
        raise RequestError("invalid_request", f"'{field}' must be an array of three numbers")
    v = np.array(obj, dtype=float)
    if not np.all(np.isfinite(v)):
        raise RequestError("invalid_request", f"'{field}' has a non-finite component")
    if unit:
        n = np.linalg.norm(v)
        if n == 0:
            raise RequestError("invalid_request", f"'{field}' is the zero vector")
        if abs(n - 1) > 1e-6:
            raise RequestError("invalid_request", f"'{field}' must be a unit vector (its norm is {n:.9g})")
        v = v / n
    return v


def _num(obj, field: str, minimum: float | None = None) -> float:
    if not isinstance(obj, (int, float)) or isinstance(obj, bool) or not math.isfinite(obj):
        raise RequestError("invalid_request", f"'{field}' must be a finite number")
    if minimum is not None and obj < minimum:
        raise RequestError("invalid_request", f"'{field}' must be >= {minimum}, got {obj}")
    return float(obj)


def parse_medium(spec, field: str):
    """Protocol medium -> (principal indices ascending, axes rows, kind, uniaxial sign info)."""
    from ..optics import axes_from_optic_axis

    if not isinstance(spec, dict):
        raise RequestError("invalid_request", f"'{field}' must be an object")
    t = spec.get("type")
    if t == "isotropic":
        n = _num(spec.get("n"), f"{field}.n", 1e-6)
        return dict(kind="isotropic", n=(n, n, n), axes=np.eye(3))
    if t == "uniaxial":
        no = _num(spec.get("n_o"), f"{field}.n_o", 1e-6)
        ne = _num(spec.get("n_e"), f"{field}.n_e", 1e-6)
        c = _vec(spec.get("optic_axis"), f"{field}.optic_axis")
        x, y, z = axes_from_optic_axis(c)
        if no == ne:
            return dict(kind="isotropic", n=(no, no, no), axes=np.eye(3))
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
        A = np.array([_vec(a, f"{field}.axes[{i}]") for i, a in enumerate(axes)])
        if np.max(np.abs(A @ A.T - np.eye(3))) > 1e-6:
            raise RequestError("invalid_request", f"'{field}.axes' are not orthonormal")
        kind = "biaxial"
        if n[0] == n[2]:
            kind = "isotropic"
        elif n[0] == n[1] or n[1] == n[2]:
            kind = "uniaxial_as_biaxial"
        return dict(kind=kind, n=tuple(n), axes=A)
    if t == "tensor":
        eps = spec.get("epsilon")
        try:
            E = np.array(eps, dtype=float)
        except (TypeError, ValueError):
            E = None
        if E is None or E.shape != (3, 3) or not np.all(np.isfinite(E)):
            raise RequestError("invalid_request", f"'{field}.epsilon' must be a 3x3 array of numbers")
        if np.max(np.abs(E - E.T)) > 1e-9 * max(1.0, np.max(np.abs(E))):
            raise RequestError("invalid_request", f"'{field}.epsilon' must be symmetric")
        w, V = np.linalg.eigh(0.5 * (E + E.T))
        if w[0] <= 0:
            raise RequestError("invalid_request", f"'{field}.epsilon' must be positive definite")
        n = np.sqrt(w)  # ascending
        # merge eigenvalues equal to rounding so optic axes are exact
        tol = 1e-12 * n[2]
        if n[2] - n[0] <= tol:
            return dict(kind="isotropic", n=(n[1],) * 3, axes=np.eye(3))
        if n[1] - n[0] <= tol:
            n = np.array([n[0], n[0], n[2]])
        elif n[2] - n[1] <= tol:
            n = np.array([n[0], n[2], n[2]])
        A = V.T.copy()
        if np.linalg.det(A) < 0:
            A[2] = -A[2]
        return dict(kind="biaxial", n=tuple(float(x) for x in n), axes=A)
    raise RequestError("invalid_request" if t is None else "unsupported",
                       f"'{field}.type' must be isotropic, uniaxial, biaxial or tensor, got {t!r}")


def _mode_label(med: dict, sheet: int) -> str:
    if med["kind"] == "uniaxial":
        fast = med["fast"]
        return fast if sheet > 0 else ("e" if fast == "o" else "o")
    return "fast" if sheet > 0 else "slow"


def _c(z: complex) -> list:
    return [float(z.real), float(z.imag)]


def _coherency_json(Cm: np.ndarray) -> list:
    tr = np.trace(Cm).real
    Cm = Cm / tr if tr > 0 else Cm
    return [[_c(Cm[i, j]) for j in range(3)] for i in range(3)]


def _arr(x) -> np.ndarray:
    return np.asarray(x, dtype=float)


def parse_geometry(req) -> tuple:
    """A request's interface: (normal, incident medium, transmitted medium, 'incident' object, wave
    normal), validated (RequestError naming the field); the adapters validate with it too."""
    if not isinstance(req, dict):
        raise RequestError("invalid_request", "a request must be a JSON object")
    if "wavelength_nm" in req:
        _num(req["wavelength_nm"], "wavelength_nm", 1e-9)
    normal = _vec(req.get("normal"), "normal")
    media = req.get("media")
    if not isinstance(media, dict):
        raise RequestError("invalid_request", "'media' must be an object with 'incident' and 'transmitted'")
    mi_ = parse_medium(media.get("incident"), "media.incident")
    mt_ = parse_medium(media.get("transmitted"), "media.transmitted")
    inc = req.get("incident")
    if not isinstance(inc, dict):
        raise RequestError("invalid_request", "'incident' must be an object")
    s = _vec(inc.get("wave_normal"), "incident.wave_normal")
    if np.dot(s, normal) >= 0:
        raise RequestError("invalid_request",
                           "'incident.wave_normal' must point towards the interface (wave_normal . normal < 0)")
    return normal, mi_, mt_, inc, s


def solve_request(req: dict) -> dict:
    """Answer one parsed request (raises RequestError for a bad one)."""
    from ..jit import precision
    from ..renderer import localmodel as lm

    normal, mi_, mt_, inc, s = parse_geometry(req)
    P = precision("float64")
    F = P.Float

    def arrays(m):
        return lm.medium(P, m["n"], tuple(tuple(float(c) for c in a) for a in m["axes"]),
                         isotropic=(m["kind"] == "isotropic"))

    A, B = arrays(mi_), arrays(mt_)
    iso_in = mi_["kind"] == "isotropic"
    if iso_in:
        stokes = inc.get("stokes", [1, 0, 0, 0])
        if not isinstance(stokes, list) or len(stokes) != 4:
            raise RequestError("invalid_request", "'incident.stokes' must be [S0, S1, S2, S3]")
        st = [_num(v, f"incident.stokes[{i}]") for i, v in enumerate(stokes)]
        if st[0] <= 0 or st[1] ** 2 + st[2] ** 2 + st[3] ** 2 > st[0] ** 2 * (1 + 1e-9):
            raise RequestError("invalid_request", "'incident.stokes' must have S0 > 0 and S1²+S2²+S3² <= S0²")
        e1 = inc.get("e1")
        if e1 is None:
            raise RequestError("invalid_request", "'incident.e1' is required for an isotropic incident medium")
        e1 = _vec(e1, "incident.e1")
        if abs(np.dot(e1, s)) > 1e-6:
            raise RequestError("invalid_request", "'incident.e1' must be orthogonal to 'incident.wave_normal'")
        sol = lm.solve(P, A, B, tuple(normal), tuple(s), e1=tuple(e1))
        S_in = tuple(F(v) for v in st)
        scale = st[0]
        mode = None
    else:
        power_in = _num(inc.get("power", 1.0), "incident.power", 0.0)
        m = inc.get("mode")
        if mi_["kind"] == "uniaxial" and m in ("o", "e"):
            mode = +1 if m == mi_["fast"] else -1
        elif m in ("fast", "slow"):
            mode = +1 if m == "fast" else -1
        else:
            allowed = "'slow', 'fast', 'o' or 'e'" if mi_["kind"] == "uniaxial" else "'slow' or 'fast'"
            raise RequestError("invalid_request", f"'incident.mode' must be {allowed}, got {m!r}")
        sol = lm.solve(P, A, B, tuple(normal), tuple(s), mode=mode)
        S_in = None
        scale = power_in
    if not bool(sol.valid[0]):
        raise RequestError("invalid_request",
                           "the incident wave's energy (ray) flows away from the interface: "
                           "'incident.wave_normal' with this mode is not an incident wave")

    waves_out = []
    for side, med in (("reflected", mi_), ("transmitted", mt_)):
        wf, ws = sol.wave(side, "fast"), sol.wave(side, "slow")
        if med["kind"] == "isotropic":
            if not bool(wf.propagating[0]):
                continue
            p = float((lm.power(sol, wf, S_in) + lm.power(sol, ws, S_in))[0])
            stk = lm.iso_stokes(sol, side, S_in)
            stk = [float(x[0]) for x in stk]
            if S_in is None:
                stk = [x * scale for x in stk]
                p *= scale
            e1o = [float(x[0]) for x in sol.s_direction]
            e2o = [float(c.re[0]) for c in ws.E]  # the p direction, wave_normal x e1
            T = lm.iso_jones(sol, side)
            Tn = np.array([[complex(float(a.re[0]), float(a.im[0])) for a in row] for row in T])
            if S_in is None:
                Jin = np.array([[scale]], dtype=complex)
            else:
                S0, S1, S2, S3 = st
                Jin = 0.5 * np.array([[S0 + S1, S2 - 1j * S3], [S2 + 1j * S3, S0 - S1]])
            Jout = Tn @ Jin @ Tn.conj().T
            basis = np.array([e1o, e2o])
            coh = basis.T @ Jout @ basis
            waves_out.append({
                "kind": side, "mode": "iso",
                "wave_normal": [float(x[0]) for x in wf.wave_normal],
                "ray": [float(x[0]) for x in wf.ray],
                "n": float(wf.n[0]), "power": p, "stokes": stk, "e1": e1o,
                "coherency": _coherency_json(coh),
            })
            continue
        entries = []
        for w in (wf, ws):
            if not bool(w.propagating[0]):
                continue
            p = float(lm.power(sol, w, S_in)[0]) * (scale if S_in is None else 1.0)
            E = np.array([complex(float(c.re[0]), float(c.im[0])) for c in w.E])
            entries.append({
                "kind": side, "mode": _mode_label(med, int(np.asarray(w.sheet)[0]) if not isinstance(w.sheet, int) else w.sheet),
                "wave_normal": [float(x[0]) for x in w.wave_normal],
                "ray": [float(x[0]) for x in w.ray],
                "n": float(w.n[0]), "power": p,
                "coherency": _coherency_json(np.outer(E, E.conj())),
                "_w": w,
            })
        # degenerate: the two q agree and the model cannot tell the two eigen-polarizations apart
        # (a pair that is merely close, e.g. 3e-6 rad from an optic axis, keeps its own eigenwaves:
        # any mix of them would miss the wave equation by the splitting, ~1e-12 there)
        resolved = all(bool(np.asarray(w.resolved)[0]) if not isinstance(w.resolved, bool) else w.resolved
                       for w in (wf, ws))
        if (len(entries) == 2 and not resolved
                and abs(float(wf.q.re[0]) - float(ws.q.re[0])) <= 1e-12 * max(1.0, float(wf.n[0]))):
            entries = lm.degenerate_rebasis(sol, wf, ws, S_in, entries, scale)
        for e in entries:
            e.pop("_w", None)
        waves_out.extend(entries)
    return {
        "id": req.get("id"),
        "total_internal_reflection": bool(sol.total_internal_reflection[0]),
        "waves": waves_out,
    }


def handle_line(line: str) -> dict:
    try:
        req = json.loads(line)
    except json.JSONDecodeError as exc:
        return {"id": None, "error": {"code": "invalid_request", "message": f"not valid JSON: {exc.msg} "
                                                                             f"(column {exc.colno})"}}
    rid = req.get("id") if isinstance(req, dict) else None
    try:
        return solve_request(req)
    except RequestError as exc:
        return {"id": rid, "error": {"code": exc.code, "message": exc.message}}
    except Exception as exc:  # never stop serving: report and go on (a failure, not "unsupported")
        return {"id": rid, "error": {"code": "internal_error", "message": f"{type(exc).__name__}: {exc}"}}


def serve(stdin=None, stdout=None) -> int:
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    for line in stdin:
        if not line.strip():
            continue
        stdout.write(json.dumps(handle_line(line)) + "\n")
        stdout.flush()
    return 0


def register_interface(subparsers) -> None:
    p = subparsers.add_parser(
        "interface", help="serve the bundled local model over the interface protocol (JSON Lines)",
        description=(
            "Serve crystalbox's local model (the plane-wave interface solver the renderer runs) over "
            "the interface protocol, version 1 (docs/interface-protocol.md): one JSON request per line "
            "on standard input, one JSON response per line on standard output, in order, flushed, "
            "until the input ends. Example:\n  echo '{\"id\":\"a\",\"normal\":[0,0,1],\"media\":"
            "{\"incident\":{\"type\":\"isotropic\",\"n\":1},\"transmitted\":{\"type\":\"isotropic\","
            "\"n\":1.5}},\"incident\":{\"wave_normal\":[0,0,-1],\"stokes\":[1,0,0,0],\"e1\":[1,0,0]}}' "
            "| crystalbox interface"),
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    p.add_argument("--version-info", action="store_true", help="print the model and protocol versions and exit")
    p.set_defaults(func=_run_interface)


def _run_interface(args) -> int:
    if args.version_info:
        print(json.dumps({"model": "crystalbox", "version": __version__, "protocol": PROTOCOL_VERSION}))
        return 0
    return serve()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(serve())
