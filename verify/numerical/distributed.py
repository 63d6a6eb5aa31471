"""The numerical suite on Dask (docs/distributed.md): case batches are tasks.

A task is one chunk of one case set (:func:`.suite.chunk_requests` builds it on the worker from
the seed, so only the outcomes travel). Each worker process keeps its own
:class:`~crystalbox.verify.protocol.ModelSession` for the model command, so a model that
crashes or hangs on one worker fails the batch it was answering there, with the usual message,
and the run goes on. The driver replays every chunk's outcomes in catalogue and chunk order
(:func:`.suite.replay`), so the results are those of the serial run.
"""
from __future__ import annotations

import math
from types import SimpleNamespace

from ..protocol import ModelSession, Timing
from .framework import Outcome, Result
from .laws import UNIVERSAL
from .suite import CASE_SETS, chunk_requests, law_results, n_chunks, run_chunk, set_sha256

#: per worker process: session settings -> ModelSession
_SESSIONS: dict = {}


def _session(argv, timeout, startup_timeout, max_seconds) -> ModelSession:
    key = (tuple(argv), timeout, startup_timeout, max_seconds)
    s = _SESSIONS.get(key)
    if s is None:
        s = _SESSIONS[key] = ModelSession(argv, timeout=timeout, startup_timeout=startup_timeout,
                                          max_seconds=max_seconds)
    return s


def close_sessions() -> int:
    """On a worker: stop its model processes."""
    n = len(_SESSIONS)
    while _SESSIONS:
        _SESSIONS.popitem()[1].close()
    return n


def chunk_task(n_set, chunk, cfg, wanted_ids, argv, timeout, startup_timeout, max_seconds):
    """On a worker: one chunk through this worker's model session; its ops and the session's
    counts for it."""
    try:
        from distributed import get_worker

        where = get_worker().address
    except (ImportError, ValueError):
        where = "here"
    s = _session(argv, timeout, startup_timeout, max_seconds)
    cs = CASE_SETS[n_set]
    wanted = [ch for ch in cs.checks if ch.id in wanted_ids]
    before = (s.timing.requests, s.timing.seconds, s.starts, len(s.failures), s.valid_answers)
    refused = s.refusal()
    if refused is not None:
        ops = [("set", ch.id, Outcome(worst=math.inf, message=str(refused))) for ch in wanted]
        n_req, failed, n_unsup, digest = 0, str(refused), 0, None
    else:
        reqs, data = chunk_requests(n_set, chunk, cfg)
        ops, n_req, failed, n_unsup, digest = run_chunk(s, cs, wanted, reqs, data, cfg)
    return {"ops": ops, "n_req": n_req, "failed": failed, "worker": where, "unsupported": n_unsup,
            "digest": digest,
            "requests": s.timing.requests - before[0], "seconds": s.timing.seconds - before[1],
            "starts": s.starts - before[2], "failures": s.failures[before[3]:],
            "valid": s.valid_answers - before[4]}


def run_suite_dask(client, argv, cfg, *, select=None, timeout=10.0, startup_timeout=60.0,
                   max_seconds=None, progress=True):
    """(results as :func:`.suite.run_suite` gives them, a session-like record of the counts)."""
    from ...distributed import JobProgress, run_in_order
    from .suite import replay

    select = select or (lambda _id: True)
    any_universal = any(select(ch.id) for ch in UNIVERSAL)
    plan = []  # (n_set, chunk, wanted ids)
    for n_set, cs in enumerate(CASE_SETS):
        wanted = [ch.id for ch in cs.checks if select(ch.id)]
        if wanted or any_universal:
            plan += [(n_set, c, wanted) for c in range(n_chunks(n_set, cfg))]
    line = JobProgress(client, "verify", len(plan), "case batches", enabled=progress)
    tasks = ((chunk_task, (n, c, cfg, w, list(argv), timeout, startup_timeout, max_seconds))
             for n, c, w in plan)
    universal = {ch.id: Outcome() for ch in UNIVERSAL}
    per_set: dict[int, dict] = {}
    digests: dict[int, list[str]] = {}  # the request hashes of each set's chunks, in order
    ended: set[int] = set()  # sets a failure ended (the serial run sends none of their later chunks)
    rec = SimpleNamespace(timing=Timing(), starts=0, failures=[], valid=0, workers={})
    try:
        for (n_set, _c, wanted), r in zip(plan, run_in_order(client, tasks, progress=line,
                                                              key_prefix="crystalbox-verify")):
            rec.timing.requests += r["requests"]
            rec.timing.seconds += r["seconds"]
            rec.starts += r["starts"]
            rec.failures += r["failures"]
            rec.valid += r["valid"]
            rec.workers[r["worker"]] = rec.workers.get(r["worker"], 0) + 1
            outcomes = per_set.setdefault(n_set, {cid: None for cid in wanted})
            if n_set in ended:
                continue
            if r["digest"] is not None:
                digests.setdefault(n_set, []).append(r["digest"])
            replay(r["ops"], outcomes, universal)
            if r["failed"]:
                ended.add(n_set)
    finally:
        line.end()
        # the model processes end with the run, not with the workers
        client.run(close_sessions, on_error="return")
    results = []
    hashes = {}
    for n_set, cs in enumerate(CASE_SETS):
        if n_set not in per_set:
            continue
        hashes[cs.name] = set_sha256(digests[n_set]) if digests.get(n_set) else None
        for ch in cs.checks:
            if ch.id in per_set[n_set]:
                results.append(Result(ch, per_set[n_set][ch.id] or Outcome(message="not run"),
                                      cs.name, hashes[cs.name]))
    results += law_results(universal, select, hashes)
    rec.never_answered = bool(rec.failures) and rec.valid == 0
    rec.given_up = None
    return results, rec
