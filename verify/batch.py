"""Responses of one batch of protocol requests, flattened into NumPy arrays.

Every outgoing wave of every response becomes one row (``case`` says which request it
answers), so the suite's checks run vectorised over all waves at once.
"""
from __future__ import annotations

import numpy as np

from . import closed_forms as cf

KIND_CODES = {"reflected": 0, "transmitted": 1}


class MalformedResponse(Exception):
    """A response that does not follow the protocol's response schema."""


def _vec(x, what, rid):
    try:
        v = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise MalformedResponse(f"response {rid!r}: {what} is not a list of numbers") from None
    if v.shape != (3,):
        raise MalformedResponse(f"response {rid!r}: {what} must have 3 numbers, got {x!r}"[:200])
    return v


def incident_phase_index(medium: dict, epsilon: np.ndarray, wave_normal: np.ndarray,
                         incident: dict) -> float:
    """Phase index of the incident wave, from the request alone (closed forms)."""
    t = medium["type"]
    if t == "isotropic":
        return float(medium["n"])
    mode = incident.get("mode")
    if t == "uniaxial" and mode in ("o", "e"):
        if mode == "o":
            return float(medium["n_o"])
        c = cf.unit(medium["optic_axis"])
        return float(cf.extraordinary_index(medium["n_o"], medium["n_e"], cf.dot(cf.unit(wave_normal), c)))
    slow, fast = cf.phase_indices(epsilon, wave_normal)
    if mode == "slow":
        return float(slow)
    if mode == "fast":
        return float(fast)
    if t == "uniaxial":
        return float(max(medium["n_o"], medium["n_e"]) if mode == "slow" else min(medium["n_o"], medium["n_e"]))
    raise ValueError(f"unknown incident mode {mode!r}")


def epsilons(media: list[dict]) -> np.ndarray:
    """:func:`~.closed_forms.epsilon_of` of each medium, as one (m, 3, 3) array: the media of each
    type at once."""
    m = len(media)
    out = np.empty((m, 3, 3))
    by_type: dict = {}
    for i, md in enumerate(media):
        by_type.setdefault(md["type"], []).append(i)
    for t, idx in by_type.items():
        sel = [media[i] for i in idx]
        if t == "isotropic":
            n = np.array([md["n"] for md in sel], float)
            out[idx] = n[:, None, None] ** 2 * np.eye(3)
        elif t == "uniaxial":
            c = cf.unit(np.array([md["optic_axis"] for md in sel], float))
            n_o, n_e = (np.array([md[key] for md in sel], float) for key in ("n_o", "n_e"))
            out[idx] = n_o[:, None, None] ** 2 * np.eye(3) + (n_e**2 - n_o**2)[:, None, None] * (
                c[:, :, None] * c[:, None, :])
        elif t == "biaxial":
            axes = cf.unit(np.array([md["axes"] for md in sel], float))
            n = np.array([md["n"] for md in sel], float)
            out[idx] = np.einsum("mki,mk,mkj->mij", axes, n**2, axes)
        else:
            out[idx] = [cf.epsilon_of(md) for md in sel]
    return out


def incident_phase_indices(media: list[dict], eps: np.ndarray, k: np.ndarray, incident: list[dict]) -> np.ndarray:
    """:func:`incident_phase_index` of each request, the eigenwave indices of all at once."""
    m = len(media)
    n = np.empty(m)
    if m == 0:
        return n
    aniso = [i for i, md in enumerate(media) if md["type"] != "isotropic"]
    if aniso:
        slow, fast = cf.phase_indices(eps[aniso], k[aniso])
        both = dict(zip(aniso, zip(slow.tolist(), fast.tolist())))
    for i, md in enumerate(media):
        mode = incident[i].get("mode")
        if md["type"] == "isotropic":
            n[i] = md["n"]
        elif mode in ("slow", "fast"):
            n[i] = both[i][0 if mode == "slow" else 1]
        else:
            n[i] = incident_phase_index(md, eps[i], k[i], incident[i])
    return n


_NAN4, _NAN3 = [np.nan] * 4, [np.nan] * 3
_NUMBER = (float, int)


def _waves_fast(answered):
    """The waves' columns when every field has its plain JSON type and shape, else None; the same
    numbers as :func:`_waves_checked`, converted column by column instead of wave by wave."""
    case, kind, mode, k, ray, n, power, coh, stokes, e1 = ([] for _ in range(10))
    for i, waves in answered:
        for w in waves:
            if type(w) is not dict:
                return None
            try:
                code = KIND_CODES.get(w.get("kind"))
            except TypeError:  # an unhashable kind
                return None
            if code is None:
                return None
            case.append(i)
            kind.append(code)
            mode.append(str(w.get("mode")))
            k.append(w.get("wave_normal"))
            ray.append(w.get("ray"))
            n.append(w.get("n"))
            power.append(w.get("power"))
            coh.append(w.get("coherency"))
            st = w.get("stokes")
            stokes.append(st if isinstance(st, list) and len(st) == 4 else _NAN4)
            ev = w.get("e1")
            e1.append(ev if isinstance(ev, list) and len(ev) == 3 else _NAN3)
    m = len(case)
    if not all(type(x) in _NUMBER for x in n) or not all(type(x) in _NUMBER for x in power):
        return None
    try:
        n, power = np.array(n, dtype=float), np.array(power, dtype=float)
        k = np.array(k, dtype=float)
        ray = np.array(ray, dtype=float)
        a = np.array(coh, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return None
    if k.shape != (m, 3) or ray.shape != (m, 3) or a.shape != (m, 3, 3, 2):
        return None
    return case, kind, mode, k, ray, n, power, a[..., 0] + 1j * a[..., 1], stokes, e1


def _waves_checked(answered, ids):
    """The waves' columns, wave by wave; MalformedResponse names the first field that is wrong."""
    case, kind, mode, k, ray, n, power, C, stokes, e1 = ([] for _ in range(10))
    for i, waves in answered:
        rid = ids[i]
        for j, w in enumerate(waves):
            where = f"waves[{j}]"
            if not isinstance(w, dict):
                raise MalformedResponse(f"response {rid!r}: {where} is not an object")
            if w.get("kind") not in KIND_CODES:
                raise MalformedResponse(f"response {rid!r}: {where}.kind must be 'reflected' or "
                                        f"'transmitted', got {w.get('kind')!r}")
            case.append(i)
            kind.append(KIND_CODES[w["kind"]])
            mode.append(str(w.get("mode")))
            k.append(_vec(w.get("wave_normal"), f"{where}.wave_normal", rid))
            ray.append(_vec(w.get("ray"), f"{where}.ray", rid))
            try:
                n.append(float(w["n"]))
                power.append(float(w["power"]))
            except (KeyError, TypeError, ValueError):
                raise MalformedResponse(f"response {rid!r}: {where} needs numbers 'n' and 'power'") from None
            coh = w.get("coherency")
            try:
                a = np.asarray(coh, dtype=float)
                if a.shape != (3, 3, 2):
                    raise ValueError
            except (TypeError, ValueError):
                raise MalformedResponse(f"response {rid!r}: {where}.coherency must be 3x3 "
                                        f"[re, im] pairs") from None
            C.append(a[..., 0] + 1j * a[..., 1])
            st = w.get("stokes")
            stokes.append(st if isinstance(st, list) and len(st) == 4 else _NAN4)
            ev = w.get("e1")
            e1.append(ev if isinstance(ev, list) and len(ev) == 3 else _NAN3)
    return case, kind, mode, k, ray, n, power, C, stokes, e1


class Batch:
    """Requests and their parsed responses.

    Per case: ``normal``, ``k_in``, ``n_in``, ``eps_in``, ``eps_out``, ``iso_in``,
    ``iso_out``, ``tir`` (the model's flag), ``error`` (message of an error answer or
    None), ``finite`` (no NaN/Inf anywhere in the answer).
    Per wave: ``case``, ``kind`` (0 reflected, 1 transmitted), ``mode``, ``k``, ``ray``,
    ``n``, ``power``, ``C`` (unit-trace coherency), ``stokes`` and ``e1`` (NaN when absent).
    """

    def __init__(self, requests: list[dict], responses: list[dict]):
        from .protocol import is_finite_tree

        self.requests = requests
        self.responses = responses
        m = len(requests)
        self.ids = [r["id"] for r in requests]
        self.normal = np.array([r["normal"] for r in requests], dtype=float).reshape(m, 3)
        self.normal = cf.unit(self.normal) if m else self.normal
        self.k_in = np.array([r["incident"]["wave_normal"] for r in requests], float).reshape(m, 3)
        self.k_in = cf.unit(self.k_in) if m else self.k_in
        media_in = [r["media"]["incident"] for r in requests]
        self.eps_in = epsilons(media_in)
        self.eps_out = epsilons([r["media"]["transmitted"] for r in requests])
        self.iso_in = np.array([md["type"] == "isotropic" for md in media_in], bool)
        self.iso_out = np.array([r["media"]["transmitted"]["type"] == "isotropic" for r in requests], bool)
        self.n_in = incident_phase_indices(media_in, self.eps_in, self.k_in, [r["incident"] for r in requests])
        self.tir = np.zeros(m, bool)
        self.error: list[str | None] = [None] * m
        self.finite = np.ones(m, bool)
        known_finite = getattr(responses, "finite", None)  # protocol.Responses checked them as they came
        answered: list[tuple[int, list]] = []
        no_waves = None  # the first response with neither waves nor an error
        for i, resp in enumerate(responses):
            if not (known_finite[i] if known_finite is not None else is_finite_tree(resp)):
                self.finite[i] = False
            if "error" in resp:
                err = resp["error"]
                self.error[i] = (f"{err.get('code')}: {err.get('message')}" if isinstance(err, dict)
                                 else str(err))
                continue
            waves = resp.get("waves")
            if not isinstance(waves, list):
                no_waves = i
                break
            self.tir[i] = bool(resp.get("total_internal_reflection", False))
            answered.append((i, waves))
        parsed = _waves_fast(answered)
        if parsed is None:  # something off the common path: wave by wave, naming the first fault
            parsed = _waves_checked(answered, self.ids)
        if no_waves is not None:
            raise MalformedResponse(f"response {self.ids[no_waves]!r} has no 'waves' list (nor an 'error')")
        case, kind, mode, k, ray, n, power, C, stokes, e1 = parsed
        self.case = np.array(case, dtype=np.int64)
        self.kind = np.array(kind, dtype=np.int8)
        self.mode = np.array(mode, dtype=object)
        self.k = np.array(k, float).reshape(-1, 3)
        self.ray = np.array(ray, float).reshape(-1, 3)
        self.n = np.array(n, float)
        self.power = np.array(power, float)
        self.C = np.array(C, complex).reshape(-1, 3, 3)
        self.stokes = np.array(stokes, float).reshape(-1, 4)
        self.e1 = np.array(e1, float).reshape(-1, 3)
        self.answered = np.array([e is None for e in self.error], bool)

    def __len__(self):
        return len(self.requests)

    @property
    def waves(self) -> int:
        return len(self.case)

    def wave_eps(self) -> np.ndarray:
        """Permittivity of the medium each wave travels in."""
        return np.where((self.kind == 0)[:, None, None], self.eps_in[self.case], self.eps_out[self.case])

    def wave_iso(self) -> np.ndarray:
        return np.where(self.kind == 0, self.iso_in[self.case], self.iso_out[self.case])

    def power_sum(self) -> np.ndarray:
        return np.bincount(self.case, weights=self.power, minlength=len(self))

    def count(self, kind: int, mode: str | None = None) -> np.ndarray:
        sel = self.kind == kind
        if mode is not None:
            sel &= self.mode == mode
        return np.bincount(self.case[sel], minlength=len(self))

    def pick(self, kind: int, mode: str | None = None) -> np.ndarray:
        """Index of the (first) wave of that kind/mode for each case, -1 where there is none."""
        sel = np.flatnonzero((self.kind == kind) & ((self.mode == mode) if mode is not None else True))
        idx = np.full(len(self), -1, dtype=np.int64)
        # first occurrence per case: assign in reverse order
        idx[self.case[sel[::-1]]] = sel[::-1]
        return idx
