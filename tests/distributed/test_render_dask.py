"""Render passes on Dask (a LocalCluster of 2 worker processes) give the serial image bit for
bit: whatever order the workers finish in, when a worker is killed mid-render, and when an
interrupted render resumes on another number of workers."""
from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

import crystalbox  # noqa: F401  (libLLVM before Dr.Jit)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "renderer"))
from renderer_scenes import small_bundled  # noqa: E402

pytest.importorskip("distributed")

W, H = 24, 22
SPP, PASS_SPP, SEED = 12, 1, 11


@pytest.fixture(scope="module")
def scene():
    rs, st, _, _ = small_bundled("calcite_box", W, H, depth=4)
    return rs, st


@pytest.fixture(scope="module")
def serial(scene):
    """The single-process render: the truth every distributed one must reproduce."""
    from crystalbox.renderer.render import render

    rs, st = scene
    return render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP)


@pytest.fixture(scope="module")
def client():
    from crystalbox.distributed import connect

    with connect("local:2") as c:
        yield c


def test_distributed_render_is_the_serial_image_bit_for_bit(scene, serial, client):
    from crystalbox.renderer.render import render

    rs, st = scene
    img, meta = render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP, client=client)
    ref_img, ref = serial
    np.testing.assert_array_equal(img, ref_img)
    assert meta["spp"] == ref["spp"] == SPP
    for k in ("paths_lost", "paths_truncated_at_max_depth"):
        assert meta[k] == ref[k], k
    # both workers traced passes, and every pass was counted once
    workers = meta["distributed"]["workers"]
    assert sum(w["passes"] for w in workers.values()) == SPP // PASS_SPP
    assert len(workers) == 2


def test_a_worker_killed_mid_render_still_gives_the_identical_image(scene, serial, client):
    from crystalbox.renderer.render import render

    rs, st = scene
    pids = client.run(os.getpid)
    killed = []

    def kill_one(passes_done):
        if passes_done == 1 and not killed:
            pid = sorted(pids.values())[0]
            os.kill(pid, signal.SIGKILL)  # the nanny starts a fresh worker; Dask reschedules
            killed.append(pid)

    img, meta = render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP, client=client,
                       on_pass=kill_one)
    assert killed
    assert killed[0] not in client.run(os.getpid).values()
    np.testing.assert_array_equal(img, serial[0])
    assert meta["paths_truncated_at_max_depth"] == serial[1]["paths_truncated_at_max_depth"]


def test_an_interrupted_render_resumes_to_the_identical_image_on_any_worker_count(
        scene, serial, client, tmp_path):
    from crystalbox.renderer.render import render

    rs, st = scene
    out = tmp_path / "img.exr"
    # 5 passes on 2 workers, then the rest in this process; then the other way round
    render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP, out=out, client=client, max_passes=5)
    assert (tmp_path / "img.exr.ckpt.npz").is_file()
    img, meta = render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP, out=out)
    assert meta["resumed"]
    np.testing.assert_array_equal(img, serial[0])

    out2 = tmp_path / "img2.exr"
    render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP, out=out2, max_passes=4)
    img2, meta2 = render(rs, st, spp=SPP, seed=SEED, pass_spp=PASS_SPP, out=out2, client=client)
    assert meta2["resumed"]
    np.testing.assert_array_equal(img2, serial[0])
    assert meta2["paths_truncated_at_max_depth"] == serial[1]["paths_truncated_at_max_depth"]
