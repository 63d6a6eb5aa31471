"""The numerical suite on Dask (2 local worker processes, each with its own model process):
the same results as the serial run, chunk for chunk; a model that dies on its worker fails the
batches it was answering with the usual message, and the run goes on."""
from __future__ import annotations

import sys

import pytest

import crystalbox  # noqa: F401

pytest.importorskip("distributed")

BUNDLED = [sys.executable, "-m", "crystalbox", "interface"]
PATTERNS = ("snell.*", "energy.*", "biref.exit.*", "all.*")
#: three energy chunks, so the chunks of one set run on both workers
CFG = dict(cases=3000, chunk=1000, seed=7)


def _select(check_id):
    import fnmatch

    return any(fnmatch.fnmatchcase(check_id, p) for p in PATTERNS)


@pytest.fixture(scope="module")
def client():
    from crystalbox.distributed import connect

    with connect("local:2") as c:
        yield c


@pytest.mark.slow
def test_distributed_results_equal_the_serial_ones(client):
    from crystalbox.verify import numerical
    from crystalbox.verify.numerical.distributed import run_suite_dask
    from crystalbox.verify.protocol import ModelSession

    cfg = numerical.Config(**CFG)
    session = ModelSession(BUNDLED)
    try:
        serial = numerical.run_suite(session, cfg, select=_select)
    finally:
        session.close()
    dist, rec = run_suite_dask(client, BUNDLED, cfg, select=_select, progress=False)
    assert [r.as_dict() for r in dist] == [r.as_dict() for r in serial]
    assert rec.timing.requests == session.timing.requests
    assert len(rec.workers) == 2 and not rec.failures
    assert all(r.passed for r in serial), [r.check.id for r in serial if not r.passed]


def test_a_model_that_dies_fails_its_batches_not_the_run(client, tmp_path):
    from crystalbox.verify import numerical
    from crystalbox.verify.numerical.distributed import run_suite_dask

    # the bundled model, but one that exits after its first answer on every process
    script = tmp_path / "dies.py"
    script.write_text(
        "import subprocess, sys\n"
        "p = subprocess.Popen([sys.executable, '-m', 'crystalbox', 'interface'],"
        " stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)\n"
        "line = sys.stdin.readline()\n"
        "p.stdin.write(line); p.stdin.flush()\n"
        "sys.stdout.write(p.stdout.readline()); sys.stdout.flush()\n"
        "p.kill()\n")
    cfg = numerical.Config(**CFG)
    dist, rec = run_suite_dask(client, [sys.executable, str(script)], cfg, select=_select,
                               progress=False, timeout=5, startup_timeout=30)
    by_id = {r.check.id: r for r in dist}
    # the first batch on a worker gets one answer, then the model is gone: the usual words
    assert not by_id["snell.refraction"].passed
    assert not by_id["all.answered"].passed
    assert rec.failures and all(("exited with status" in f or "closed its output" in f
                                 or "not run" in f) for f in rec.failures), rec.failures
    assert any("exited with status" in f or "closed its output" in f for f in rec.failures)
    assert len(dist) == len([1 for _, ch in numerical.catalogue() if _select(ch.id)])


def test_a_visual_step_on_a_worker_gives_the_results_and_images_of_this_process(client):
    """verify --visual's unit of work is a step (one or more visual tests); the cheapest one,
    the Michel-Levy colours, on a worker and here."""
    import numpy as np

    from crystalbox.distributed import run_in_order
    from crystalbox.verify import visual

    cfg = visual.Config.quick()
    k = [label for label, _ in visual._steps(cfg, {})].index("Michel-Levy colours")
    [remote] = list(run_in_order(client, [(visual.step_task, (k, cfg))]))
    here = visual.step_task(k, cfg)
    assert [r.id for r in remote] == [r.id for r in here]
    for a, b in zip(remote, here):
        da, db = a.as_dict(), b.as_dict()
        da.pop("seconds"), db.pop("seconds")
        assert da == db
        for name in a.images:
            np.testing.assert_array_equal(a.images[name], b.images[name])
