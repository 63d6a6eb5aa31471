"""The suite's framework: checks, case sets, outcomes and verdicts, and the measure helpers.

A :class:`Check` states one property of the local model with a tolerance; its ``measure``
turns the answers of a :class:`CaseSet` (a :class:`Context`) into one error per case.
:func:`evaluate` reduces those errors to an :class:`Outcome` (worst error, worst case,
failures over the tolerance), and a :class:`Result` gives the status: ``pass``, ``fail``,
``unsupported`` or ``not_run``.

Cases the model answers with an ``unsupported`` error (docs/interface-protocol.md,
"Errors") are left out of every measure (:func:`drop_unsupported`): a check is judged on the
cases the model claims to answer, and it is ``unsupported`` when none is left.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import closed_forms as cf
from ..batch import Batch


@dataclass
class Outcome:
    """Result of one check: worst error over its cases and how many exceeded the tolerance."""

    worst: float = 0.0
    cases: int = 0
    failures: int = 0
    worst_case: str | None = None
    message: str = ""
    #: requests of the check's case set (for the ``all.*`` laws: of the run) answered "unsupported"
    unsupported: int = 0
    #: the tolerance the errors were judged against (the check's own, or its precision tier's)
    tolerance: float | None = None

    def merge(self, other: "Outcome") -> "Outcome":
        if other.worst > self.worst or (self.worst_case is None and other.worst_case is not None):
            self.worst, self.worst_case = other.worst, other.worst_case
        self.cases += other.cases
        self.failures += other.failures
        self.unsupported += other.unsupported
        if self.tolerance is None:
            self.tolerance = other.tolerance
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
    #: a published figure: its tolerance is the figure's quoted digits, the same at every precision
    published: bool = False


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
    raw: bool = False  # measures take (requests, responses) instead of a Context
    #: request ids an "unsupported" answer does not excuse (an invalid request must be called invalid)
    judged: tuple[str, ...] = ()


#: Precision tiers: (machine epsilon, tolerance floor). The suite's tolerances are stated for a
#: model that works in float64. A float32 model (Mitsuba's Python variants, most GPU renderers)
#: rounds every input and step to 6e-8; the suite's grazing cases (cos theta down to 1e-3) amplify
#: that by up to 1/cos theta, to about 6e-5. The float32 tier raises dimensionless and angle
#: tolerances below 1e-4 to 1e-4: above what float32 rounding reaches, and still some 100x below
#: the errors of a wrong formula (an s/p or o/e swap, a lost phase: 1e-2 and more). Published
#: figures (their own units), exact checks (tolerance 0) and condition-scaled ones keep their own.
PRECISIONS = {"float64": (float(np.finfo(np.float64).eps), 0.0),
              "float32": (float(np.finfo(np.float32).eps), 1e-4)}


@dataclass
class Config:
    cases: int = 5000  # random cases for energy conservation
    seed: int = 20260114
    chunk: int = 50000
    precision: str = "float64"  # the model's arithmetic: a key of PRECISIONS

    @property
    def eps(self) -> float:
        return PRECISIONS[self.precision][0]

    def tolerance(self, check: "Check") -> float:
        """The tolerance ``check`` is judged against at this precision tier."""
        floor = PRECISIONS[self.precision][1]
        if not check.published and check.unit in ("", "rad") and 0.0 < check.tolerance < floor:
            return floor
        return check.tolerance


@dataclass
class Result:
    check: Check
    outcome: Outcome
    set_name: str
    case_set_sha256: str | None = None

    @property
    def status(self) -> str:
        """``pass``, ``fail``, ``unsupported`` (every case the check would judge was answered
        "unsupported") or ``not_run`` (the run stopped before the check's cases were answered)."""
        o = self.outcome
        if o.message.startswith("not run"):
            return "not_run"
        clean = not o.message or o.message.startswith("note:")
        if clean and o.cases == 0 and o.unsupported > 0:
            return "unsupported"
        return "pass" if clean and o.failures == 0 and o.cases > 0 else "fail"

    @property
    def tolerance(self) -> float:
        return self.check.tolerance if self.outcome.tolerance is None else self.outcome.tolerance

    @property
    def passed(self) -> bool:
        return self.status == "pass"

    @property
    def ok(self) -> bool:
        """Not held against the model: passed, or not answerable by it."""
        return self.status in ("pass", "unsupported")

    def as_dict(self) -> dict:
        o = self.outcome
        status = self.status
        verdict = {"pass": "pass", "fail": "FAIL", "unsupported": "unsupported", "not_run": "FAIL"}[status]
        return {"id": self.check.id, "section": self.check.section, "statement": self.check.statement,
                "tolerance": self.tolerance, "unit": self.check.unit, "status": status,
                "worst_error": (None if status == "unsupported" else
                                o.worst if math.isfinite(o.worst) else str(o.worst)),
                "worst_case": o.worst_case, "cases": o.cases, "failures": o.failures,
                "unsupported_requests": o.unsupported,
                "verdict": verdict, "message": o.message,
                "erratum": self.check.erratum, "case_set": self.set_name, "case_set_sha256": self.case_set_sha256}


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


def unsupported_ids(requests, responses) -> set:
    """Ids of the requests answered with an ``unsupported`` error."""
    out = set()
    for req, resp in zip(requests, responses):
        err = resp.get("error") if isinstance(resp, dict) else None
        if isinstance(err, dict) and err.get("code") == "unsupported":
            out.add(req.get("id"))
    return out


def _from_unsupported(case_id, ids: set) -> bool:
    """True for a request id in ``ids``, or an id derived from one by suffixes (``exit-003-o`` from
    ``exit-003``: the measures name chained cases so)."""
    s = str(case_id)
    while True:
        if s in ids:
            return True
        if "-" not in s:
            return False
        s = s.rsplit("-", 1)[0]


def drop_unsupported(err, ids, unsupported: set):
    """The measure's (errors, case ids) without the cases that come from an unsupported request."""
    if not unsupported:
        return err, ids
    ids = list(ids)
    keep = np.array([not _from_unsupported(i, unsupported) for i in ids], dtype=bool)
    err = np.asarray(err, dtype=float).ravel()
    return err[keep], [i for i, k in zip(ids, keep) if k]


# ---------------------------------------------------------------------------- measure helpers
# A measure maps a :class:`Context` to (errors, case ids[, note]); wave indices from
# ``Batch.pick`` are -1 where the model gave no such wave.


def missing(idx):
    """inf where a wanted wave is missing."""
    return np.where(idx < 0, np.inf, 0.0)


def take(a, idx):
    """``a`` at wave indices ``idx``; a missing wave (-1) reads wave 0, its error comes from :func:`missing`."""
    return a[np.maximum(idx, 0)]


def coherency_error(b, idx, C_exp, p_exp):
    """Frobenius distance of the power-weighted coherencies P C (the field's coherency relative to
    the incident one): well conditioned even for nearly vanishing waves, whose unit-trace
    polarization is undefined to working precision."""
    Cm = take(b.C, idx) * take(b.power, idx)[:, None, None]
    Ce = np.nan_to_num(C_exp) * p_exp[:, None, None]
    return cf.norm((Cm - Ce).reshape(len(idx), 9)) + missing(idx)


def m_energy(c):
    """Powers of all outgoing waves sum to 1 (the energy check, shared by several case sets)."""
    b = c.b
    return np.where(b.answered, np.abs(b.power_sum() - 1), np.inf), b.ids
