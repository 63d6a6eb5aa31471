"""The suite: its case sets in order, the requests they send, and the run over a model session.

Requests are grouped in case sets; a set is sent to the model in one pipelined batch
(a set with a ``follow_up`` sends a second batch built from the first answers: the
parallel exit through a second face), and all of its checks run on the answers. Every
answer of every set is also checked against the laws of :mod:`.laws`.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable

import numpy as np

from ..batch import Batch, MalformedResponse
from ..protocol import ModelFailure
from .birefringence import BIREF_NORMAL, BIREF_OBLIQUE, EXIT
from .brewster import BREWSTER
from .energy import ENERGY
from .framework import CaseSet, Check, Config, Context, Outcome, Result, evaluate
from .hard import CRITICAL, FIG15, GRAZING, NEAR_AXIS
from .laws import UNIVERSAL
from .protocol_checks import PROTOCOL
from .snell import SNELL
from .tir import TIR

#: The case sets in the order they run; a set's index is part of its seed, and the printed
#: table and the JSON list the checks in this order.
CASE_SETS = [SNELL, TIR, BREWSTER, BIREF_NORMAL, BIREF_OBLIQUE, EXIT, ENERGY, FIG15, NEAR_AXIS, GRAZING,
             CRITICAL, PROTOCOL]


def case_set_requests(n_set: int, cfg: Config):
    """The requests of case set ``CASE_SETS[n_set]`` as the suite sends them: (requests, data) per
    chunk, each chunk built from its own seed ``[cfg.seed, n_set, chunk]``."""
    cs = CASE_SETS[n_set]
    for chunk in range(cs.chunks(cfg) if cs.chunks else 1):
        rng = np.random.default_rng([cfg.seed, n_set, chunk])
        yield cs.build(rng, cfg, chunk) if cs.chunks else cs.build(rng, cfg)


def _built_ahead(chunks):
    """The items of ``chunks`` in order, the next one built in a thread while this one is answered
    (the model's process computes while this one builds: a random set's chunks are independent)."""
    it = iter(chunks)
    box: dict = {}

    def build():
        try:
            box["item"] = next(it)
        except StopIteration:
            box["done"] = True
        except BaseException as exc:  # raised where the item is taken, as it would have been
            box["error"] = exc

    worker = threading.Thread(target=build, daemon=True)
    worker.start()
    while True:
        worker.join()
        if "done" in box:
            return
        if "error" in box:
            raise box["error"]
        item = box.pop("item")
        worker = threading.Thread(target=build, daemon=True)
        worker.start()
        yield item


def catalogue() -> list[tuple[CaseSet | None, Check]]:
    """Every check of the suite with its case set (None for the laws checked on every answer)."""
    return [(cs, ch) for cs in CASE_SETS for ch in cs.checks] + [(None, ch) for ch in UNIVERSAL]


def _run_measure(check, ctx_or_args, raw=False):
    try:
        out = check.measure(*ctx_or_args) if raw else check.measure(ctx_or_args)
    except MalformedResponse as exc:
        return Outcome(worst=math.inf, cases=1, failures=1, message=f"malformed answer: {exc}")
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        return Outcome(worst=math.inf, cases=1, failures=1,
                       message=f"answers do not fit the protocol: {type(exc).__name__}: {exc}")
    note = out[2] if len(out) > 2 else ""
    o = evaluate(out[0], out[1], check.tolerance)
    if note:
        o.message = note
    return o


def run_suite(session, cfg: Config | None = None, *, select: Callable[[str], bool] | None = None,
              progress: Callable[[str], None] | None = None) -> list[Result]:
    """Run the catalogue against a :class:`~crystalbox.verify.protocol.ModelSession`.

    ``select(check_id)`` limits the run to some checks (their case sets are still sent
    whole). Returns one :class:`Result` per check, in catalogue order; a model failure
    fails the checks of the set it happened in, and the run goes on: the session decides
    whether a fresh process serves the next set or the remaining sets fail at once.
    """
    cfg = cfg or Config()
    select = select or (lambda _id: True)
    results: dict[str, Result] = {}
    universal = {ch.id: Outcome() for ch in UNIVERSAL}
    any_universal = any(select(ch.id) for ch in UNIVERSAL)
    told_refusal = False
    for n_set, cs in enumerate(CASE_SETS):
        wanted = [ch for ch in cs.checks if select(ch.id)]
        if not wanted and not any_universal:
            continue
        refused = session.refusal() if hasattr(session, "refusal") else None
        if refused is not None:
            # the session will not answer: fail the set without building its requests
            for ch in wanted:
                results[ch.id] = Result(ch, Outcome(worst=math.inf, message=str(refused)), cs.name)
            if progress and not told_refusal:
                progress(f"{cs.name} and the sets after it: FAIL, {refused}")
            told_refusal = True
            continue
        outcomes = {ch.id: None for ch in wanted}
        failed = ""
        t0 = time.perf_counter()
        n_req = 0
        for reqs, data in _built_ahead(case_set_requests(n_set, cfg)):
            n_req += len(reqs)
            try:
                resp = session.solve(reqs)
                if cs.raw:
                    for ch in wanted:
                        o = _run_measure(ch, (reqs, resp), raw=True)
                        outcomes[ch.id] = o if outcomes[ch.id] is None else outcomes[ch.id].merge(o)
                    continue
                b = Batch(reqs, resp)
                b2 = None
                if cs.follow_up:
                    reqs2 = cs.follow_up(b, data)
                    n_req += len(reqs2)
                    b2 = Batch(reqs2, session.solve(reqs2))
                ctx = Context(b, data, b2)
                for ch in wanted:
                    o = _run_measure(ch, ctx)
                    outcomes[ch.id] = o if outcomes[ch.id] is None else outcomes[ch.id].merge(o)
                for bb in (b, b2):
                    if bb is None:
                        continue
                    for ch in UNIVERSAL:
                        universal[ch.id].merge(_run_measure(ch, bb))
            except ModelFailure as exc:
                for ch in wanted:
                    outcomes[ch.id] = Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                              message=str(exc))
                universal["all.answered"].merge(Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                                        worst_case=cs.name, message=f"[{cs.name}] {exc}"))
                failed = str(exc)
                break
            except MalformedResponse as exc:
                # every request got its one answer line, so the model is still in step: no restart
                for ch in wanted:
                    outcomes[ch.id] = Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                              message=f"malformed answer: {exc}")
                failed = f"malformed answer: {exc}"
                break
        for ch in wanted:
            results[ch.id] = Result(ch, outcomes[ch.id] or Outcome(message="not run"), cs.name)
        if progress:
            progress(f"{cs.name}: {n_req} requests in {time.perf_counter() - t0:.2f} s"
                     + (f": FAIL, {failed}" if failed else ""))
    out = [results[ch.id] for cs in CASE_SETS for ch in cs.checks if ch.id in results]
    for ch in UNIVERSAL:
        if select(ch.id):
            o = universal[ch.id]
            if o.cases == 0 and not o.message:
                o.message = "no answers to check"
            out.append(Result(ch, o, "all"))
    return out
