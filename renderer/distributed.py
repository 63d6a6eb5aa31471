"""Render passes as Dask tasks (docs/distributed.md).

A pass is a pure function of (scene, settings, pass index, spp, seed, sample offset)
(:meth:`Tracer.render_pass`), so any worker may trace any pass and the driver
(:func:`crystalbox.renderer.render.render`) merges the sums in pass order: the image is the
serial one bit for bit, whatever the worker count or the order passes finish in.

Each worker process keeps its :class:`Tracer` (and with it the Dr.Jit kernels it compiled)
in :data:`_TRACERS`, keyed by the scene's digest and the settings, so a worker pays the
start-up once per scene and settings, not once per pass. The scene travels to each worker
once (scattered), not with every task.
"""
from __future__ import annotations

import hashlib
import json
import time
from collections import OrderedDict

#: tracers kept per worker process (a study renders a few dozen settings of one scene)
MAX_TRACERS = 4

#: per worker process: tracer key -> (Tracer, seconds its construction took)
_TRACERS: OrderedDict = OrderedDict()


def tracer_key(rs, settings) -> str:
    """What a worker's cached tracer must match: the scene's digest and the settings."""
    doc = {"scene": rs.digest(), "settings": settings.to_dict()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def worker_tracer(key: str, rs, settings):
    """(this process's Tracer for ``key``, seconds spent building it in this call: 0 when cached)."""
    from .tracer import Tracer

    hit = _TRACERS.get(key)
    if hit is not None:
        _TRACERS.move_to_end(key)
        return hit, 0.0
    t = time.perf_counter()
    tracer = Tracer(rs, settings)
    built = time.perf_counter() - t
    _TRACERS[key] = tracer
    while len(_TRACERS) > MAX_TRACERS:
        _TRACERS.popitem(last=False)
    return tracer, built


def trace_pass(key: str, scene, index: int, spp: int, seed: int, offset: int) -> dict:
    """One pass on a worker: its sums, trace time, path counts and where it ran."""
    import os

    rs, settings = scene
    tracer, built = worker_tracer(key, rs, settings)
    before = dict(tracer.stats)
    t = time.perf_counter()
    sums = tracer.render_pass(index, spp, seed, sample_offset=offset)
    try:
        from distributed import get_worker

        where = get_worker().address
    except (ImportError, ValueError):
        where = f"pid {os.getpid()}"
    return {"sums": sums, "trace_s": tracer.last_trace_s, "wall_s": time.perf_counter() - t,
            "counts": {n: tracer.stats[n] - before[n] for n in before},
            "worker": where, "setup_s": built}


class DistributedPasses:
    """The pass source of :func:`~crystalbox.renderer.render.render` on a Dask client: passes
    submitted ahead (a bounded window), yielded strictly in pass order."""

    def __init__(self, client, rs, settings):
        self.client = client
        self.key = tracer_key(rs, settings)
        # once to every worker that needs it, instead of once per task
        [self.scene] = client.scatter([(rs, settings)], hash=False)
        self.workers: dict[str, dict] = {}
        self.setup_s = 0.0

    def passes(self, plan):
        from ..distributed import run_in_order

        tasks = ((trace_pass, (self.key, self.scene, *p)) for p in plan)
        for r in run_in_order(self.client, tasks, key_prefix="crystalbox-pass"):
            w = self.workers.setdefault(r["worker"], {"passes": 0, "setup_s": 0.0,
                                                      "first_pass_s": None, "trace_s": 0.0})
            w["passes"] += 1
            w["trace_s"] += r["trace_s"]
            if r["setup_s"]:
                # the pass that built the tracer also compiled the kernels
                w["setup_s"] += r["setup_s"]
                w["first_pass_s"] = r["wall_s"]
            self.setup_s = max(self.setup_s, w["setup_s"])
            yield r["sums"], r["trace_s"], r["counts"]

    def status(self) -> str:
        from ..distributed import workers_alive

        return f"  {workers_alive(self.client)} workers alive"

    def metadata(self) -> dict:
        return {"distributed": {"scheduler": self.client.scheduler.address,
                                "workers": self.workers}}
