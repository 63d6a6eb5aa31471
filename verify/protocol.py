"""Client side of the interface protocol (docs/interface-protocol.md, version 1).

A *model* is any executable that reads JSON-lines requests on stdin and writes one
JSON-lines response per request, in order, on stdout. :class:`ModelProcess` starts one,
pipelines a batch of requests through it (a writer thread feeds stdin while the caller
reads stdout, so neither pipe can fill up and deadlock) and checks every answer:

* each response must arrive within ``timeout`` seconds of the previous one (the first
  one of a fresh process gets ``startup_timeout`` more, for imports and JIT compiles);
* it must be one JSON object per line with the request's ``id``.

Anything else raises :class:`ModelFailure` with a ``kind`` (``crash``, ``timeout``,
``garbage``, ``wrong_id``, ``start``) and a message for people; the process is then
killed. :class:`ModelSession` bounds what a broken model can cost a run: one failure fails
the batch it happened in, the model is restarted at most ``max_restarts`` times (default
once), later batches fail at once (``given_up``), and a ``deadline`` ends the whole run
(``deadline``). A model that fails before its first valid answer is not restarted at all
(:attr:`ModelSession.never_answered`): it does not speak the protocol, and a second try
would only double the wait.
"""
from __future__ import annotations

import json
import math
import os
import queue
import re
import shlex
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass

from ..errors import UserError

_EOF = object()

#: seconds of silence between two "waiting for the model" notices
WAIT_NOTICE_S = 5.0


def default_model_command() -> list[str]:
    """The bundled local model: ``python -m crystalbox interface`` with this interpreter."""
    return [sys.executable, "-m", "crystalbox", "interface"]


def split_command(cmd: str | list[str] | None) -> list[str]:
    """``--model CMD`` as an argv list (POSIX shell splitting); ``None``: the bundled model."""
    if cmd is None:
        return default_model_command()
    if isinstance(cmd, (list, tuple)):
        return list(cmd)
    try:
        argv = shlex.split(cmd)
    except ValueError as exc:
        raise UserError(f"cannot split the command {cmd!r}: {exc}", field="--model") from None
    if not argv:
        raise UserError("the model command is empty", field="--model")
    return argv


class ModelFailure(Exception):
    """The model did not answer a batch properly."""

    def __init__(self, kind: str, message: str, index: int | None = None):
        super().__init__(message)
        self.kind = kind
        self.message = message
        self.index = index  # request index in the batch where it happened

    def __str__(self) -> str:
        if self.kind in ("given_up", "deadline"):
            return self.message
        return f"model {self.kind}: {self.message}"


_ENCODE_FINITE = json.JSONEncoder(allow_nan=False, separators=(",", ":"), check_circular=False).encode


def _finite_json(obj):
    """Refuse NaN/Inf so no request ever carries them (the protocol's numbers are JSON numbers); a
    request is a tree of dicts and lists without cycles."""
    return _ENCODE_FINITE(obj)


#: the only ways a JSON line can hold a non-finite float: the NaN/Infinity constants, or a number
#: literal past 1.8e308 (a 3-digit exponent, or 309 digits in a row); a line without these needs no
#: walk through its parsed tree (:func:`is_finite_tree`)
_MAYBE_NONFINITE = re.compile(rb"NaN|Infinity|[eE][-+]?[0-9]{3}|[0-9]{309}")

#: pipe size asked for (Linux allows up to /proc/sys/fs/pipe-max-size, 1 MiB by default): the
#: default 64 KiB holds ~100 requests, too few for a model that answers what it has read as a batch
PIPE_BYTES = 1 << 20


def grow_pipe(fd: int) -> None:
    """Ask for a :data:`PIPE_BYTES` pipe behind ``fd`` (Linux; elsewhere, or refused: as it is)."""
    try:
        import fcntl

        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
    except (ImportError, OSError, ValueError):
        pass


class Responses(list):
    """A model's responses, in order, with ``finite[i]``: no NaN/Inf anywhere in response ``i``."""

    def __init__(self, items=(), finite=None):
        super().__init__(items)
        self.finite = list(finite) if finite is not None else [is_finite_tree(r) for r in self]

    def extend(self, other):
        super().extend(other)
        self.finite.extend(other.finite if isinstance(other, Responses) else [is_finite_tree(r) for r in other])


@dataclass
class Timing:
    requests: int = 0
    seconds: float = 0.0


class ModelProcess:
    """One running model process."""

    def __init__(self, argv: list[str], *, timeout: float = 10.0, startup_timeout: float = 60.0,
                 env: dict | None = None, cwd: str | None = None):
        self.argv = list(argv)
        self.timeout = float(timeout)
        self.startup_timeout = float(startup_timeout)
        self._answered = 0
        self.valid_answers = 0  # JSON objects with the right id
        self._stderr = tempfile.TemporaryFile()
        try:
            self.proc = subprocess.Popen(
                self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr,
                bufsize=1 << 16, env=env, cwd=cwd, start_new_session=True)
        except (FileNotFoundError, PermissionError, OSError) as exc:
            self._stderr.close()
            raise ModelFailure("start", f"cannot start {shlex.join(self.argv)!r}: {exc}") from None
        for f in (self.proc.stdin, self.proc.stdout):
            grow_pipe(f.fileno())
        self._lines: queue.Queue = queue.Queue()
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()
        self._writer: threading.Thread | None = None
        self._write_error: BaseException | None = None

    # -- plumbing
    def _read_loop(self):
        out = self.proc.stdout
        try:
            for line in iter(out.readline, b""):
                self._lines.put(line)
        except (OSError, ValueError):
            pass
        self._lines.put(_EOF)

    def _write_all(self, lines: list[bytes]):
        try:
            stdin = self.proc.stdin
            # join in chunks: far fewer syscalls than one write per line
            chunk = 4096
            for i in range(0, len(lines), chunk):
                stdin.write(b"".join(lines[i:i + chunk]))
            stdin.flush()
        except (BrokenPipeError, OSError, ValueError) as exc:
            self._write_error = exc

    def stderr_tail(self, limit: int = 400) -> str:
        try:
            self._stderr.seek(0, os.SEEK_END)
            size = self._stderr.tell()
            self._stderr.seek(max(0, size - limit))
            text = self._stderr.read().decode("utf-8", "replace").strip()
        except (OSError, ValueError):
            return ""
        return " ".join(text.split())[-limit:]

    def _crash_message(self) -> str:
        try:
            rc = self.proc.wait(timeout=0.5)
        except subprocess.TimeoutExpired:
            rc = None
        tail = self.stderr_tail()
        what = f"exited with status {rc}" if rc is not None else "closed its output"
        return what + (f"; stderr: ...{tail}" if tail else "")

    # -- API
    def _next_line(self, wait: float, deadline: float | None, on_wait, req_id, i: int, n: int):
        """The next output line, waiting up to ``wait`` s (and not past ``deadline``, a
        ``time.monotonic()`` value); ``on_wait(seconds)`` every ``WAIT_NOTICE_S`` of silence."""
        start = time.monotonic()
        notices = 0
        while True:
            now = time.monotonic()
            left = start + wait - now
            if deadline is not None and deadline - now < left:
                left = deadline - now
                if left <= 0:
                    raise ModelFailure("deadline", f"while waiting for the answer to request {req_id!r}", i)
            if left <= 0:
                within = (f"{wait:g} s" if self._answered else
                          f"{wait:g} s of its start ({self.startup_timeout:g} s startup + {self.timeout:g} s)")
                raise ModelFailure(
                    "timeout", f"no answer to request {req_id!r} within {within} "
                    f"({i} of {n} answered in this batch)", i)
            tick = min(left, start + (notices + 1) * WAIT_NOTICE_S - now) if on_wait else left
            try:
                return self._lines.get(timeout=max(tick, 1e-3))
            except queue.Empty:
                if on_wait and time.monotonic() - start >= (notices + 1) * WAIT_NOTICE_S - 1e-3:
                    notices += 1
                    on_wait(notices * WAIT_NOTICE_S)

    def solve(self, requests: list[dict], *, deadline: float | None = None, on_wait=None) -> Responses:
        """Send ``requests`` (dicts with an ``id``) and return the responses, in order.

        ``deadline`` (a ``time.monotonic()`` value) cuts any wait short; ``on_wait(seconds)`` is
        called while the model has been silent for every further ``WAIT_NOTICE_S`` seconds."""
        if self.proc.poll() is not None:
            raise ModelFailure("crash", self._crash_message())
        try:
            lines = [(_finite_json(r) + "\n").encode() for r in requests]
        except ValueError as exc:  # a bug in the suite, not the model
            raise RuntimeError(f"suite built a non-finite request: {exc}") from None
        self._write_error = None
        self._writer = threading.Thread(target=self._write_all, args=(lines,), daemon=True)
        self._writer.start()
        responses = Responses()
        finite = responses.finite
        loads = json.loads
        maybe_nonfinite = _MAYBE_NONFINITE.search
        for i, req in enumerate(requests):
            wait = self.timeout + (self.startup_timeout if self._answered == 0 else 0.0)
            line = self._next_line(wait, deadline, on_wait, req["id"], i, len(requests))
            if line is _EOF:
                raise ModelFailure(
                    "crash", f"{self._crash_message()} before answering request {req['id']!r} "
                    f"({i} of {len(requests)} answered in this batch)", i)
            self._answered += 1
            try:
                resp = loads(line)
            except (ValueError, UnicodeDecodeError):
                text = line[:80].decode("utf-8", "replace").strip()
                raise ModelFailure("garbage", f"answer to request {req['id']!r} is not JSON: "
                                              f"{text!r}", i) from None
            if not isinstance(resp, dict):
                raise ModelFailure("garbage", f"answer to request {req['id']!r} is not a JSON "
                                              f"object: {line[:80]!r}", i)
            if resp.get("id") != req["id"]:
                raise ModelFailure("wrong_id", f"expected the answer to request {req['id']!r}, "
                                               f"got id {resp.get('id')!r}", i)
            self.valid_answers += 1
            responses.append(resp)
            finite.append(maybe_nonfinite(line) is None or is_finite_tree(resp))
        self._writer.join(timeout=self.timeout)
        return responses

    def close(self, grace: float = 2.0):
        """End the process: close its input, wait ``grace`` s, then kill its process group."""
        proc = self.proc
        try:
            if proc.stdin and not proc.stdin.closed:
                proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            self.kill()
        self._stderr.close()

    def kill(self):
        proc = self.proc
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, 9)
            except (ProcessLookupError, PermissionError):
                proc.kill()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - unkillable
            pass
        for f in (proc.stdin, proc.stdout):
            try:
                if f:
                    f.close()
            except OSError:
                pass


class ModelSession:
    """A model command that is (re)started on demand, within bounds.

    A failure fails the batch it happened in and kills the process; the next batch gets a
    fresh one, at most ``max_restarts`` times per session. After that, or when the model
    never gave one valid answer (it does not speak the protocol: see
    :attr:`never_answered`), or ``max_seconds`` after the session was made (None or 0: no
    bound), every further batch fails at once without starting anything.
    ``on_wait(seconds)`` hears of every ``WAIT_NOTICE_S`` seconds the model stays silent.
    """

    def __init__(self, command, *, timeout: float = 10.0, startup_timeout: float = 60.0,
                 batch_size: int = 20000, max_restarts: int = 1, max_seconds: float | None = None,
                 on_wait=None):
        self.argv = split_command(command)
        self.timeout = timeout
        self.startup_timeout = startup_timeout
        self.batch_size = max(1, int(batch_size))
        self.max_restarts = max(0, int(max_restarts))
        self.max_seconds = max_seconds
        self.deadline = None if not max_seconds else time.monotonic() + float(max_seconds)
        self.on_wait = on_wait
        self._proc: ModelProcess | None = None
        self.starts = 0
        self._attempts = 0  # starts tried, including those that failed
        self.valid_answers = 0  # over every process of the session
        self.failures: list[str] = []
        self.given_up: ModelFailure | None = None  # why no further batch is tried
        self.timing = Timing()

    @property
    def command(self) -> str:
        return shlex.join(self.argv)

    @property
    def never_answered(self) -> bool:
        """True when the model failed before giving any valid answer."""
        return bool(self.failures) and self.valid_answers == 0

    def _process(self) -> ModelProcess:
        if self._proc is None:
            self._attempts += 1
            self._proc = ModelProcess(self.argv, timeout=self.timeout,
                                      startup_timeout=self.startup_timeout)
            self.starts += 1
        return self._proc

    def _bound_message(self) -> str:
        return f"the run's time bound of {self.max_seconds:g} s was reached"

    def out_of_time(self) -> bool:
        return self.deadline is not None and time.monotonic() >= self.deadline

    def refusal(self) -> ModelFailure | None:
        """Why no further batch will be tried (a failure to report for it), or None."""
        if self.given_up is None and self.out_of_time():
            self.given_up = ModelFailure("deadline", self._bound_message())
        if self.given_up is None:
            return None
        if self.given_up.kind == "deadline":
            return ModelFailure("deadline", "not run: " + self.given_up.message)
        return ModelFailure("given_up", "not run: the model is not tried again after an earlier failure")

    def _refuse(self) -> None:
        why = self.refusal()
        if why is not None:
            raise why

    def solve(self, requests: list[dict]) -> Responses:
        """Answer ``requests`` (in batches of ``batch_size``); on failure restart next time, within bounds."""
        self._refuse()
        out = Responses()
        t0 = time.perf_counter()
        try:
            for i in range(0, len(requests), self.batch_size):
                proc = self._process()
                before = proc.valid_answers
                try:
                    out.extend(proc.solve(requests[i:i + self.batch_size], deadline=self.deadline,
                                          on_wait=self.on_wait))
                finally:
                    self.valid_answers += proc.valid_answers - before
        except ModelFailure as exc:
            if exc.index is not None:
                exc.index += len(out)
            self.restart()
            restarts_used = max(0, self._attempts - 1)
            if exc.kind == "deadline":
                exc.message = f"{self._bound_message()} ({exc.message})"
                self.given_up = ModelFailure("deadline", self._bound_message())
            elif self.valid_answers == 0:
                self.given_up = exc
                exc.message += "; not restarted: it never gave a valid answer"
            elif restarts_used >= self.max_restarts:
                self.given_up = exc
                exc.message += (f"; not restarted again (restarted {restarts_used} time(s), "
                                f"at most {self.max_restarts} per run)")
            else:
                exc.message += "; restarted for the next test"
            self.failures.append(str(exc))
            raise
        finally:
            self.timing.seconds += time.perf_counter() - t0
        self.timing.requests += len(requests)
        return out

    def restart(self):
        """Kill the process; the next batch starts a fresh one (if the bounds allow)."""
        if self._proc is not None:
            self._proc.kill()
            try:
                self._proc._stderr.close()
            except OSError:
                pass
            self._proc = None

    def close(self):
        if self._proc is not None:
            self._proc.close()
            self._proc = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def is_finite_tree(obj) -> bool:
    """True when every number in a parsed JSON value is finite (JSON may carry NaN/Infinity)."""
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(is_finite_tree(v) for v in obj.values())
    if isinstance(obj, list):
        return all(is_finite_tree(v) for v in obj)
    return True
