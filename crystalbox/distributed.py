"""The one place crystalbox meets a Dask distributed cluster (docs/distributed.md).

``--dask ADDRESS`` (a running scheduler, e.g. ``tcp://10.0.0.5:8786``) or ``--dask local[:N]``
(a :class:`distributed.LocalCluster` of N worker processes, one thread each; N defaults to the
machine's cores) on ``render``, ``study``, ``verify`` and ``compare``. Without the flag nothing
here is imported and every command runs in its own process as before.

:func:`connect` opens the client: a bounded connect timeout (an unreachable scheduler is a
:class:`~crystalbox.errors.UserError` within :data:`CONNECT_TIMEOUT_S` seconds), then every
worker's environment is checked (crystalbox importable, its libLLVM found) and a bad worker is
named in the message. :class:`JobProgress` prints one line for the whole job: tasks done of
the total and the workers alive. The units of work themselves live with their rooms
(``renderer/distributed.py``: render passes; study points; verify case batches).
"""
from __future__ import annotations

import asyncio
import os
import re
import sys
import time
from concurrent.futures import CancelledError
from contextlib import contextmanager

from .errors import UserError

#: seconds to reach a scheduler before giving up (a cluster on a network answers in far less)
CONNECT_TIMEOUT_S = 10.0
#: seconds for the workers of a fresh local cluster to start (each imports crystalbox)
LOCAL_START_TIMEOUT_S = 120.0
#: a run whose client has lost its scheduler for this long stops (the client reconnects meanwhile)
LOST_SCHEDULER_S = 10.0

_LOCAL = re.compile(r"local(?::(\d+))?")


class SchedulerLost(UserError):
    """The scheduler went away (or stopped answering) in the middle of a job, or a task killed
    every worker it was given to: what was merged so far is kept (a render's checkpoint)."""

    #: the work source failed, not the input: callers keep what they merged and say so
    lost_source = True


def dask_spec(text: str) -> str:
    """argparse type of ``--dask``: ``local``, ``local:N`` (N >= 1) or a scheduler address."""
    import argparse

    text = text.strip()
    m = _LOCAL.fullmatch(text)
    if m:
        if m.group(1) is not None and int(m.group(1)) < 1:
            raise argparse.ArgumentTypeError(f"expected local:N with N >= 1 workers, got {text!r}")
        return text
    if not text or text.startswith("local"):
        raise argparse.ArgumentTypeError(
            f"expected 'local', 'local:N' or a scheduler address such as tcp://HOST:8786, got {text!r}")
    return text if "://" in text else "tcp://" + text


def add_argument(parser) -> None:
    """The ``--dask`` option, worded the same on every command."""
    parser.add_argument(
        "--dask", metavar="ADDRESS", type=dask_spec, default=None,
        help="run the work as tasks on Dask distributed: a scheduler's address (tcp://HOST:8786) "
             "or local[:N] for N local worker processes, one thread each (default N: the cores); "
             "results are identical to the plain run (docs/distributed.md)")


def local_workers(spec: str) -> int | None:
    """N of ``local[:N]`` (the cores when N is left out), None for a scheduler address."""
    m = _LOCAL.fullmatch(spec)
    if not m:
        return None
    return int(m.group(1)) if m.group(1) else (os.cpu_count() or 1)


def _probe():
    """Runs on each worker: whether crystalbox imports and finds its libLLVM there.

    Returned as plain data (the driver words the message); never raises, so one bad worker
    cannot hide the others."""
    import os as _os
    import socket
    import sys as _sys

    out = {"host": socket.gethostname(), "pid": _os.getpid(), "python": _sys.executable,
           "problem": None}
    try:
        import crystalbox
        from crystalbox import _llvm

        out["crystalbox"] = crystalbox.__version__
        out["llvm"] = _llvm.require()
    except ImportError as exc:
        out["problem"] = (f"crystalbox cannot be imported ({exc}): install it in the worker's "
                          "environment (pip install crystalbox, the same version as the driver's)")
    except Exception as exc:  # LLVMNotFound and anything the import itself raises
        out["problem"] = f"{type(exc).__name__}: {exc}"
    return out


def _set_jit_threads(n: int):
    """Runs on each local worker: share the machine's cores among the workers' Dr.Jit pools
    (each pool would otherwise start one thread per core)."""
    import crystalbox  # noqa: F401  (DRJIT_LIBLLVM_PATH before Dr.Jit loads)
    import drjit as dr

    dr.set_thread_count(n)
    return n


def check_workers(client, version: str) -> dict:
    """``{worker address: probe}`` for every worker; UserError naming each worker that lacks
    crystalbox (or runs another version) or its libLLVM."""
    # a local function is sent by value, so it runs even where crystalbox does not import
    probe = _by_value(_probe)
    answers = client.run(probe, on_error="return")
    bad = []
    for addr, a in sorted(answers.items()):
        if isinstance(a, BaseException):
            bad.append(f"{addr}: {type(a).__name__}: {a}")
        elif a.get("problem"):
            bad.append(f"{addr} (host {a['host']}, pid {a['pid']}, {a['python']}): {a['problem']}")
        elif a.get("crystalbox") != version:
            bad.append(f"{addr} (host {a['host']}): crystalbox {a.get('crystalbox')}, the driver has "
                       f"{version}: results would differ; install the same version on every worker")
    if bad:
        raise UserError("a Dask worker cannot run crystalbox: " + "; ".join(bad), field="--dask")
    return answers


def _by_value(fn):
    """``fn`` as a closure cloudpickle serialises by value (its code travels, not its name)."""
    import types

    out = types.FunctionType(fn.__code__, {"__builtins__": __builtins__}, fn.__name__)
    out.__qualname__ = out.__module__ = "<crystalbox worker check>"
    return out


@contextmanager
def connect(spec: str, *, stream=None):
    """A :class:`distributed.Client` for ``spec`` (``local[:N]`` or an address), its workers
    checked; the local cluster (if any) is closed on exit.

    An address with no scheduler behind it is a UserError after at most
    :data:`CONNECT_TIMEOUT_S` seconds; a scheduler without workers waits for one as long."""
    import logging

    from . import __version__

    try:
        import distributed
    except ImportError:
        raise UserError("--dask needs Dask distributed: pip install 'dask[distributed]'",
                        field="--dask") from None
    stream = stream or sys.stderr
    n_local = local_workers(spec)
    # what goes wrong is said once, in words (UserError); Dask's own log would add tracebacks
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.ERROR)
    cluster = None
    client = None
    try:
        if n_local is not None:
            cluster = distributed.LocalCluster(
                n_workers=n_local, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR, timeout=LOCAL_START_TIMEOUT_S)
            client = distributed.Client(cluster, timeout=LOCAL_START_TIMEOUT_S)
            client.run(_set_jit_threads, max(1, (os.cpu_count() or 1) // n_local))
        else:
            try:
                client = distributed.Client(spec, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError) as exc:
                raise UserError(f"cannot reach a Dask scheduler at {spec} within "
                                f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {exc}); start one "
                                "(dask scheduler) or use --dask local[:N]", field="--dask") from None
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
            except (TimeoutError, OSError):
                raise UserError(f"the Dask scheduler at {spec} has no workers (waited "
                                f"{CONNECT_TIMEOUT_S:g} s): start some with dask worker {spec}",
                                field="--dask") from None
        info = check_workers(client, __version__)
        where = "local cluster" if cluster is not None else spec
        print(f"dask: {where}, {len(info)} worker(s) ready", file=stream, flush=True)
        yield client
    finally:
        # a lost scheduler makes closing slow and loud; the job has already said what happened
        log.setLevel(logging.CRITICAL + 1)
        if client is not None:
            try:
                client.close(timeout=5)
            except Exception:
                pass
        if cluster is not None:
            try:
                cluster.close(timeout=10)
            except Exception:
                pass
        log.setLevel(level)


@contextmanager
def optional(spec: str | None, *, stream=None):
    """:func:`connect` for ``spec``, or None (the plain in-process run) when it is None."""
    if spec is None:
        yield None
        return
    with connect(spec, stream=stream) as client:
        yield client


def workers_alive(client) -> int:
    try:
        return len(client.nthreads())
    except Exception:
        return 0


def check_scheduler(client, since: list) -> None:
    """Raise :class:`SchedulerLost` once the client has been cut from its scheduler for
    :data:`LOST_SCHEDULER_S`; ``since`` holds the moment it was first seen cut ([None])."""
    status = str(getattr(client, "status", "running"))
    if status == "running":
        since[0] = None
        return
    now = time.monotonic()
    if since[0] is None:
        since[0] = now
    if status in ("closed", "closing") or now - since[0] >= LOST_SCHEDULER_S:
        raise SchedulerLost(f"the Dask scheduler {client.scheduler.address if client.scheduler else ''} "
                            f"stopped answering (client {status})", field="--dask")


class JobProgress:
    """One progress line for a whole distributed job: ``LABEL: done/total UNIT, W workers``;
    rewritten in place on a terminal, one line per update (at most one a second) in a log."""

    def __init__(self, client, label: str, total: int, unit: str, *, stream=None,
                 enabled: bool = True, min_interval_s: float = 1.0):
        self.client, self.label, self.total, self.unit = client, label, total, unit
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval_s = min_interval_s
        self._last = -1e9
        self._width = 0

    def text(self, done: int, extra: str = "") -> str:
        return (f"{self.label}: {done}/{self.total} {self.unit} done, "
                f"{workers_alive(self.client)} workers alive" + (f", {extra}" if extra else ""))

    def update(self, done: int, extra: str = "") -> None:
        now = time.monotonic()
        if not self.enabled or (done < self.total and now - self._last < self.min_interval_s):
            return
        self._last = now
        t = self.text(done, extra)
        if self.tty:
            print("\r" + t + " " * max(0, self._width - len(t)), end="", file=self.stream, flush=True)
            self._width = len(t)
        else:
            print(t, file=self.stream, flush=True)

    def end(self) -> None:
        if self.tty and self._width:
            print(file=self.stream, flush=True)
        self._width = 0


def run_in_order(client, tasks, *, progress: JobProgress | None = None, window: int | None = None,
                 key_prefix: str = "crystalbox"):
    """Yield ``fn(*args)`` for each ``(fn, args)`` of ``tasks``, **in the order given**, whatever
    order the workers finish in; at most ``window`` tasks in flight (default: 2 per worker + 2).

    Closing the generator early cancels what is still in flight. A scheduler gone for
    :data:`LOST_SCHEDULER_S` raises :class:`SchedulerLost`; a task's own exception is raised
    when its turn comes (a worker killed under it is Dask's to retry elsewhere)."""
    import distributed

    tasks = iter(enumerate(tasks))
    window = window or 2 * max(1, workers_alive(client)) + 2
    inflight: dict[int, distributed.Future] = {}
    nxt = 0
    done = 0
    exhausted = False
    lost = [None]
    try:
        while True:
            while not exhausted and len(inflight) < window:
                try:
                    i, (fn, args) = next(tasks)
                except StopIteration:
                    exhausted = True
                    break
                inflight[i] = client.submit(fn, *args, pure=False, key=f"{key_prefix}-{i}-{_token()}")
            if nxt not in inflight:
                return
            fut = inflight[nxt]
            while True:
                try:
                    distributed.wait([fut], timeout=1.0)
                except TimeoutError:
                    pass
                except (OSError, CancelledError, asyncio.CancelledError) as exc:
                    raise SchedulerLost(_lost_words(exc), field="--dask") from None
                if fut.done():
                    break
                check_scheduler(client, lost)
                if progress:
                    progress.update(done)
            if fut.status == "cancelled":
                check_scheduler(client, [time.monotonic() - LOST_SCHEDULER_S])
            try:
                value = fut.result()
            except (OSError, CancelledError, asyncio.CancelledError) as exc:
                # CommClosedError (an OSError): the scheduler went while sending the result
                raise SchedulerLost(_lost_words(exc), field="--dask") from None
            except distributed.KilledWorker as exc:
                raise SchedulerLost(f"task {nxt} killed every worker it ran on ({exc})",
                                    field="--dask") from None
            del inflight[nxt]
            nxt += 1
            done += 1
            if progress:
                progress.update(done)
            yield value
    finally:
        for f in inflight.values():
            try:
                f.cancel()
            except Exception:
                pass


def _lost_words(exc) -> str:
    why = ("the connection was lost" if isinstance(exc, (CancelledError, OSError))
           or "connection" in str(exc).lower() else type(exc).__name__)
    return f"the Dask scheduler went away ({why})"


def _token() -> str:
    return os.urandom(4).hex()
