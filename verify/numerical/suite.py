"""The suite: its case sets in order, the requests they send, and the run over a model session.

Requests are grouped in case sets; a set is sent to the model in one pipelined batch
(a set with a ``follow_up`` sends a second batch built from the first answers: the
parallel exit through a second face), and all of its checks run on the answers. Every
answer of every set is also checked against the laws of :mod:`.laws`. Answers with an
``unsupported`` error are left out of every check and counted
(:func:`~.framework.drop_unsupported`, :attr:`~.framework.Outcome.unsupported`).
"""
from __future__ import annotations

import hashlib
import json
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
from .framework import CaseSet, Check, Config, Context, Outcome, Result, drop_unsupported, evaluate, unsupported_ids
from .hard import CRITICAL, FIG15, GRAZING, NEAR_AXIS, REGRESSION
from .laws import UNIVERSAL
from .protocol_checks import PROTOCOL
from .snell import SNELL
from .tir import TIR

#: The case sets in the order they run; a set's index is part of its seed, and the printed
#: table and the JSON list the checks in this order.
CASE_SETS = [SNELL, TIR, BREWSTER, BIREF_NORMAL, BIREF_OBLIQUE, EXIT, ENERGY, FIG15, NEAR_AXIS, GRAZING,
             CRITICAL, REGRESSION, PROTOCOL]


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


def requests_sha256(requests: list[dict], h=None):
    """Hash of requests as the suite sends them (canonical JSON, one per line); pass ``h`` to extend one."""
    h = h or hashlib.sha256()
    for r in requests:
        h.update(json.dumps(r, sort_keys=True, separators=(",", ":")).encode() + b"\n")
    return h


def _run_measure(check, ctx_or_args, raw=False, unsupported: set | None = None, cfg: Config | None = None):
    """One check on one batch; ``unsupported``: ids of its requests answered "unsupported";
    ``cfg`` gives the precision tier whose tolerance judges the errors."""
    unsupported = unsupported or set()
    batches = [ctx_or_args[0]] if raw else [ctx_or_args.b, ctx_or_args.b2] if isinstance(ctx_or_args, Context) \
        else [ctx_or_args]
    n_requests = sum(len(b) for b in batches if b is not None)
    if unsupported and n_requests <= len(unsupported):
        # every request of the batch was answered "unsupported": nothing to measure
        return Outcome(unsupported=len(unsupported))
    b2 = None if raw or not isinstance(ctx_or_args, Context) else ctx_or_args.b2
    if b2 is not None and len(b2) and all(i in unsupported for i in b2.ids):
        # a chained set is judged on its second stage, which the model does not answer
        return Outcome(unsupported=len(unsupported))
    try:
        out = check.measure(*ctx_or_args) if raw else check.measure(ctx_or_args)
    except MalformedResponse as exc:
        return Outcome(worst=math.inf, cases=1, failures=1, message=f"malformed answer: {exc}")
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        return Outcome(worst=math.inf, cases=1, failures=1,
                       message=f"answers do not fit the protocol: {type(exc).__name__}: {exc}")
    note = out[2] if len(out) > 2 else ""
    err, ids = drop_unsupported(out[0], out[1], unsupported)
    if unsupported and np.asarray(err).size == 0:
        return Outcome(unsupported=len(unsupported))
    tol = (cfg or Config()).tolerance(check)
    o = evaluate(err, ids, tol)
    o.tolerance = tol
    o.unsupported = len(unsupported)
    if note:
        o.message = note
    return o


def chunk_requests(n_set: int, chunk: int, cfg: Config):
    """The (requests, data) of one chunk of ``CASE_SETS[n_set]``, as :func:`case_set_requests`
    yields it."""
    cs = CASE_SETS[n_set]
    rng = np.random.default_rng([cfg.seed, n_set, chunk])
    return cs.build(rng, cfg, chunk) if cs.chunks else cs.build(rng, cfg)


def n_chunks(n_set: int, cfg: Config) -> int:
    cs = CASE_SETS[n_set]
    return cs.chunks(cfg) if cs.chunks else 1


def replay(ops, outcomes: dict, universal: dict) -> None:
    """Apply a chunk's outcomes (:func:`run_chunk`) to the set's and the laws' running ones,
    in the order the chunk made them, so any split of the work gives the serial figures."""
    for op, cid, o in ops:
        if op == "merge":
            outcomes[cid] = o if outcomes[cid] is None else outcomes[cid].merge(o)
        elif op == "set":
            outcomes[cid] = o
        else:  # "law"
            universal[cid].merge(o)


def run_chunk(session, cs: CaseSet, wanted, reqs, data, cfg: Config):
    """One chunk of a case set through ``session``: (ops to :func:`replay`, requests sent,
    the failure that ends the set or "", requests answered "unsupported", the chunk's
    :func:`requests_sha256` hex digest)."""
    ops = []
    n_req = len(reqs)
    digest = requests_sha256(reqs).hexdigest()
    try:
        resp = session.solve(reqs)
        unsup = unsupported_ids(reqs, resp) - set(cs.judged)
        if cs.raw:
            for ch in wanted:
                ops.append(("merge", ch.id, _run_measure(ch, (reqs, resp), raw=True, unsupported=unsup, cfg=cfg)))
            return ops, n_req, "", len(unsup), digest
        b = Batch(reqs, resp)
        b2 = None
        if cs.follow_up:
            reqs2 = cs.follow_up(b, data)
            n_req += len(reqs2)
            b2 = Batch(reqs2, session.solve(reqs2))
            unsup = unsup | unsupported_ids(reqs2, b2.responses)
        ctx = Context(b, data, b2)
        checked = [("merge", ch.id, _run_measure(ch, ctx, unsupported=unsup, cfg=cfg)) for ch in wanted]
        laws = []
        for bb in (b, b2):
            if bb is None or len(bb) == 0:
                continue
            bu = unsupported_ids(bb.requests, bb.responses)
            laws += [("law", ch.id, _run_measure(ch, bb, unsupported=bu, cfg=cfg)) for ch in UNIVERSAL]
        return ops + checked + laws, n_req, "", len(unsup), digest
    except ModelFailure as exc:
        ops = [("set", ch.id, Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                      message=str(exc))) for ch in wanted]
        ops.append(("law", "all.answered", Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                                   worst_case=cs.name, message=f"[{cs.name}] {exc}")))
        return ops, n_req, str(exc), 0, digest
    except MalformedResponse as exc:
        # every request got its one answer line, so the model is still in step: no restart
        ops = [("set", ch.id, Outcome(worst=math.inf, cases=len(reqs), failures=len(reqs),
                                      message=f"malformed answer: {exc}")) for ch in wanted]
        return ops, n_req, f"malformed answer: {exc}", 0, digest


def set_sha256(chunk_digests: list[str]) -> str:
    """A case set's hash (16 hex digits): over its chunks' request hashes, in chunk order, so a
    run that builds the chunks on several machines gives the serial run's hash."""
    return hashlib.sha256("".join(chunk_digests).encode()).hexdigest()[:16]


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
    hashes: dict[str, str] = {}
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
        n_unsupported = 0
        digests = []
        for reqs, data in _built_ahead(case_set_requests(n_set, cfg)):
            ops, n, failed, n_unsup, digest = run_chunk(session, cs, wanted, reqs, data, cfg)
            n_req += n
            n_unsupported += n_unsup
            digests.append(digest)
            replay(ops, outcomes, universal)
            if failed:
                break
        hashes[cs.name] = set_sha256(digests)
        for ch in wanted:
            results[ch.id] = Result(ch, outcomes[ch.id] or Outcome(message="not run"), cs.name, hashes[cs.name])
        if progress:
            progress(f"{cs.name}: {n_req} requests in {time.perf_counter() - t0:.2f} s"
                     + (f", {n_unsupported} answered unsupported" if n_unsupported else "")
                     + (f": FAIL, {failed}" if failed else ""))
    out = [results[ch.id] for cs in CASE_SETS for ch in cs.checks if ch.id in results]
    return out + law_results(universal, select, hashes)


def law_results(universal: dict, select, hashes: dict[str, str]) -> list[Result]:
    """The selected laws' results (checked on every answer), after the case sets'; ``hashes``:
    the hash of each set run, in catalogue order (the laws' hash is over them)."""
    all_hash = hashlib.sha256("".join(h for h in hashes.values() if h).encode()).hexdigest()[:16]
    out = []
    for ch in UNIVERSAL:
        if select(ch.id):
            o = universal[ch.id]
            if o.cases == 0 and not o.message and not o.unsupported:
                o.message = "no answers to check"
            out.append(Result(ch, o, "all", all_hash))
    return out
