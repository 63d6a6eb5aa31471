"""What every adapter shares: reading a protocol request, the serve loop, the version answer.

An adapter wraps another implementation of the plane-wave interface problem so that the
suite can run it through the interface protocol (docs/interface-protocol.md). It validates
a request as the bundled model does (the same messages, from :mod:`..server`), answers
``unsupported`` for what the wrapped implementation cannot do, and converts between the
protocol's frame and bases and the implementation's own.

The polarization conversions here are written out on purpose rather than taken from
:mod:`..closed_forms`: the suite's expected values come from there, and an adapter that
shared them would hide a convention error in either.
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import numpy as np

from ..server import PROTOCOL_VERSION, RequestError, coherency_json, _num, _vec, parse_geometry


class Unsupported(RequestError):
    """The wrapped implementation cannot answer this (valid) request."""

    def __init__(self, message: str):
        super().__init__("unsupported", message)


@dataclass
class Request:
    """A validated request: unit ``normal`` and ``k`` (incident wave normal), the media as
    :func:`~crystalbox.verify.server.parse_medium` gives them plus their JSON, and either the
    isotropic input (``stokes``, ``e1``) or the anisotropic one (``mode``, ``power``)."""

    id: object
    normal: np.ndarray
    k: np.ndarray
    incident: dict
    transmitted: dict
    incident_json: dict
    transmitted_json: dict
    stokes: np.ndarray | None = None
    e1: np.ndarray | None = None
    mode: str | None = None
    power: float = 1.0


def parse_request(req) -> Request:
    """Validate ``req`` (RequestError ``invalid_request`` naming the field)."""
    normal, m_in, m_out, inc, k = parse_geometry(req)
    out = Request(req.get("id"), normal, k, m_in, m_out, req["media"]["incident"], req["media"]["transmitted"])
    if m_in["kind"] != "isotropic":
        out.mode = inc.get("mode")
        out.power = _num(inc.get("power", 1.0), "incident.power", 0.0)
        return out
    stokes = inc.get("stokes", [1, 0, 0, 0])
    if not isinstance(stokes, list) or len(stokes) != 4:
        raise RequestError("invalid_request", "'incident.stokes' must be [S0, S1, S2, S3]")
    st = np.array([_num(v, f"incident.stokes[{i}]") for i, v in enumerate(stokes)])
    if st[0] <= 0 or st[1] ** 2 + st[2] ** 2 + st[3] ** 2 > st[0] ** 2 * (1 + 1e-9):
        raise RequestError("invalid_request", "'incident.stokes' must have S0 > 0 and S1²+S2²+S3² <= S0²")
    if inc.get("e1") is None:
        raise RequestError("invalid_request", "'incident.e1' is required for an isotropic incident medium")
    e1 = _vec(inc.get("e1"), "incident.e1")
    if abs(np.dot(e1, k)) > 1e-6:
        raise RequestError("invalid_request", "'incident.e1' must be orthogonal to 'incident.wave_normal'")
    out.stokes, out.e1 = st, e1
    return out


# ---------------------------------------------------------------------------- polarization


def jones_coherency(stokes) -> np.ndarray:
    """2x2 coherency <E E^H> on (e1, e2) of a Stokes vector (the protocol's convention:
    S2 = 2 Re(E1* E2), S3 = 2 Im(E1* E2))."""
    S0, S1, S2, S3 = stokes
    return 0.5 * np.array([[S0 + S1, S2 - 1j * S3], [S2 + 1j * S3, S0 - S1]])


def stokes_of(J) -> list[float]:
    """Inverse of :func:`jones_coherency`."""
    return [float((J[0, 0] + J[1, 1]).real), float((J[0, 0] - J[1, 1]).real),
            float(2 * J[1, 0].real), float(2 * J[1, 0].imag)]


def change_basis(J, old, new) -> np.ndarray:
    """A 2x2 coherency on the real transverse basis ``old`` (rows) re-expressed on ``new``."""
    B = np.asarray(new, float) @ np.asarray(old, float).T
    return B @ J @ B.T


def s_direction(normal, k, e1_incident) -> np.ndarray:
    """The protocol's e1 of an isotropic wave: normalize(normal x k); the incident e1 at normal
    incidence. Made exactly orthogonal to the normal: near normal incidence normal x k is mostly
    rounding and would tilt a frame built on it."""
    v = np.cross(normal, k)
    if np.linalg.norm(v) < 1e-12:
        v = np.asarray(e1_incident, float)
    v = v - np.dot(v, normal) * normal
    return v / np.linalg.norm(v)


def iso_wave(kind, k, n, power, J_sp, s) -> dict:
    """A protocol entry for a wave in an isotropic medium, from its coherency ``J_sp`` on (s, k x s)."""
    k = np.asarray(k, float)
    p = np.cross(k, s)
    tr = float(np.trace(J_sp).real)
    Jn = J_sp / tr if tr > 0 else J_sp
    basis = np.array([s, p])
    C = basis.T @ Jn @ basis
    return {"kind": kind, "mode": "iso", "wave_normal": [float(x) for x in k], "ray": [float(x) for x in k],
            "n": float(n), "power": float(power), "stokes": [power * x for x in stokes_of(Jn)],
            "e1": [float(x) for x in s], "coherency": coherency_json(C)}


# ---------------------------------------------------------------------------- serving


def handle_line(line: str, solve, version: dict) -> dict:
    """One request line -> one answer: the version request, the solver's answer, or an error object."""
    try:
        req = json.loads(line)
    except json.JSONDecodeError as exc:
        return {"id": None, "error": {"code": "invalid_request",
                                      "message": f"not valid JSON: {exc.msg} (column {exc.colno})"}}
    rid = req.get("id") if isinstance(req, dict) else None
    if isinstance(req, dict) and req.get("version_info") is True:
        return dict({"id": rid}, **version, protocol=PROTOCOL_VERSION)
    try:
        return dict({"id": rid}, **solve(parse_request(req)))
    except RequestError as exc:
        return {"id": rid, "error": {"code": exc.code, "message": exc.message}}
    except Exception as exc:  # keep serving; the suite counts this as a failure, not as unsupported
        return {"id": rid, "error": {"code": "internal_error", "message": f"{type(exc).__name__}: {exc}"}}


def serve(solve, version: dict, argv=None, stdin=None, stdout=None) -> int:
    """The JSON Lines loop: answer each non-blank line, flushed, until the input ends.
    ``--version-info`` prints ``version`` (with the protocol version) and returns."""
    argv = sys.argv[1:] if argv is None else argv
    stdout = stdout or sys.stdout
    if argv == ["--version-info"]:
        print(json.dumps(dict(version, protocol=PROTOCOL_VERSION)), file=stdout)
        return 0
    if argv:
        print(f"error: unexpected arguments {' '.join(argv)!r} (the adapter takes none but --version-info; "
              "it reads protocol requests on stdin)", file=sys.stderr)
        return 2
    for line in stdin or sys.stdin:
        if not line.strip():
            continue
        stdout.write(json.dumps(handle_line(line, solve, version)) + "\n")
        stdout.flush()
    return 0
