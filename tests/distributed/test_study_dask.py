"""The study on Dask (2 local worker processes): the same table as the serial study, but for
the times, which each worker measured for its own points."""
from __future__ import annotations

import json

import pytest

import crystalbox  # noqa: F401

pytest.importorskip("distributed")

#: columns that are measurements of the clock (they vary with the machine and its load)
TIMES = {"time_s", "compile_s", "paths_per_s", "pareto"}


def _study(out, extra):
    from crystalbox.cli import main

    argv = ["study", "calcite_box", "-o", str(out), "--quick", "--resolution", "8x8",
            "--reference-spp", "64", "--baseline-spp", "4", "--quiet", *extra]
    assert main(argv) == 0
    return json.loads((out / "study.json").read_text())


@pytest.mark.slow
def test_distributed_study_table_equals_the_serial_one_but_for_times(tmp_path):
    serial = _study(tmp_path / "serial", [])
    dist = _study(tmp_path / "dask", ["--dask", "local:2"])
    assert dist["reference"]["key"] == serial["reference"]["key"]
    assert dist["reference"]["relative_noise"] == serial["reference"]["relative_noise"]
    rows_s, rows_d = serial["points"], dist["points"]
    assert [r["value"] for r in rows_d] == [r["value"] for r in rows_s]
    measured = 0
    for a, b in zip(rows_s, rows_d):
        for col in a:
            if col in TIMES or (a["knob"] == "paper" and col == "time_s"):
                continue
            if a["knob"] == "paper" and a["status"] == "extrapolated":
                continue  # scaled from the baseline's time
            assert a[col] == b[col], (a["knob"], a["value"], col)
        measured += a["status"] == "measured"
    assert measured >= 10
    workers = set(dist["distributed"]["point_workers"].values())
    assert len(workers) == 2 and "here" not in workers
