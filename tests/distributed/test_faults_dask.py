"""Faults of the cluster said in words: no scheduler at the address (a bounded wait), and a
scheduler that disappears mid-render (the checkpoint holds every pass merged so far, and the
resumed render is the uninterrupted image)."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import crystalbox  # noqa: F401

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "renderer"))
from renderer_scenes import small_bundled  # noqa: E402

pytest.importorskip("distributed")


def test_no_scheduler_at_the_address_is_a_clear_error_within_a_bounded_time():
    from crystalbox.distributed import CONNECT_TIMEOUT_S, connect
    from crystalbox.errors import UserError

    t = time.monotonic()
    with pytest.raises(UserError) as exc:
        with connect("tcp://127.0.0.1:1"):
            pass
    took = time.monotonic() - t
    assert "cannot reach a Dask scheduler at tcp://127.0.0.1:1" in str(exc.value)
    assert exc.value.field == "--dask"
    # the connect timeout, plus the client's own set-up on a busy machine
    assert took < CONNECT_TIMEOUT_S + 30, took


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(argv, log):
    return subprocess.Popen([sys.executable, "-m", *argv], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def test_a_scheduler_that_disappears_leaves_a_checkpoint_of_every_merged_pass(tmp_path):
    from crystalbox.distributed import connect
    from crystalbox.errors import UserError
    from crystalbox.renderer.render import render

    rs, st, _, _ = small_bundled("calcite_box", 24, 22, depth=4)
    whole, _ = render(rs, st, spp=30, seed=3, pass_spp=1)
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "cluster.log", "w")
    sched = _start(["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
                    "--no-dashboard"], log)
    worker = None
    try:
        for _ in range(120):  # the scheduler listens
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        worker = _start(["distributed.cli.dask_worker", addr, "--nthreads", "1", "--nworkers",
                         "1", "--no-dashboard"], log)
        out = tmp_path / "img.exr"
        merged = []

        def kill_scheduler(passes_done):
            merged.append(passes_done)
            if passes_done == 3:
                os.kill(sched.pid, signal.SIGKILL)

        with pytest.raises(UserError) as exc:
            with connect(addr) as client:
                render(rs, st, spp=30, seed=3, pass_spp=1, out=out, client=client,
                       on_pass=kill_scheduler)
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        log.close()
    msg = str(exc.value)
    assert "the Dask scheduler" in msg and "were merged" in msg, msg
    assert str(out) + ".ckpt.npz" in msg, msg
    with np.load(str(out) + ".ckpt.npz", allow_pickle=False) as z:
        assert int(z["passes_done"]) == merged[-1] >= 3
    img, meta = render(rs, st, spp=30, seed=3, pass_spp=1, out=out)
    assert meta["resumed"]
    np.testing.assert_array_equal(img, whole)


class _OneWorker:
    """A client whose one worker is this process (``run`` calls the function here)."""

    def run(self, fn, *args, on_error="raise"):
        try:
            return {"tcp://10.0.0.9:4242": fn(*args)}
        except Exception as exc:
            if on_error != "return":
                raise
            return {"tcp://10.0.0.9:4242": exc}


def test_a_worker_without_its_libllvm_is_named_in_the_message(monkeypatch):
    from crystalbox import __version__, _llvm
    from crystalbox.distributed import check_workers
    from crystalbox.errors import UserError

    def missing():
        raise _llvm.LLVMNotFound("no libLLVM >= 16 found (found: none)")

    monkeypatch.setattr(_llvm, "require", missing)
    with pytest.raises(UserError) as exc:
        check_workers(_OneWorker(), __version__)
    msg = str(exc.value)
    assert "tcp://10.0.0.9:4242" in msg and "pid" in msg, msg
    assert "LLVMNotFound: no libLLVM >= 16" in msg, msg


def test_a_worker_with_another_crystalbox_version_is_refused():
    from crystalbox.distributed import check_workers
    from crystalbox.errors import UserError

    with pytest.raises(UserError) as exc:
        check_workers(_OneWorker(), "0.0.0-not-this-one")
    assert "tcp://10.0.0.9:4242" in str(exc.value) and "same version" in str(exc.value)
