"""``crystalbox study``: outputs, determinism, the cached reference, errors for people."""
from __future__ import annotations

import csv
import json

import pytest

import crystalbox  # noqa: F401


def _run(argv):
    from crystalbox.cli import main

    return main(argv)


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    rc = _run(["study", "calcite_box", "-o", str(out), "--quick", "--resolution", "16x15",
               "--quiet"])
    assert rc == 0
    return out, json.loads((out / "study.json").read_text())


@pytest.mark.slow
def test_outputs_are_complete_and_consistent(quick_study):
    out, doc = quick_study
    for name in ("study.csv", "study.json", "error_vs_time.png", "pareto.png", "index.html",
                 "reference.npz"):
        assert (out / name).stat().st_size > 0, name
    assert not list(out.glob("*.tmp*")), "temporary files left behind"
    with open(out / "study.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(doc["points"])
    assert [r["knob"] for r in rows] == [p["knob"] for p in doc["points"]]
    knobs = {p["knob"] for p in doc["points"] if p["status"] == "measured"}
    assert {"spp", "spectral", "depth", "effect", "baseline", "grid spp x spectral"} <= knobs
    # the paper's point, for scale
    paper = [p for p in doc["points"] if p["knob"] == "paper" and p["status"] == "reference"]
    assert paper and paper[0]["time_s"] == pytest.approx(14.5 * 3600)
    # a present effect forced off is an approximation; an absent one is not measured
    eff = {p["value"]: p for p in doc["points"] if p["knob"] == "effect"}
    assert eff["birefringence off"]["approximations"] == ["birefringence"]
    assert eff["conical_refraction off"]["status"] == "not present"
    assert doc["scene_hash"] and doc["crystalbox_version"] == crystalbox.__version__
    assert any(p["pareto"] for p in doc["points"])
    html = (out / "index.html").read_text()
    assert html.count("data:image/png;base64,") == 2 and "<table>" in html
    for png in ("error_vs_time.png", "pareto.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_rerun_reuses_the_reference_and_gives_the_same_errors(quick_study):
    out, first = quick_study
    assert _run(["study", "calcite_box", "-o", str(out), "--quick", "--resolution", "16x15",
                 "--quiet"]) == 0
    second = json.loads((out / "study.json").read_text())
    assert first["reference"]["reused"] is False and second["reference"]["reused"] is True
    for a, b in zip(first["points"], second["points"]):
        for k in ("rel_rmse", "delta_e_2000", "flip", "noise", "bias_z", "status"):
            assert a[k] == b[k], (a["knob"], a["value"], k)


def test_output_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "x.txt"
    f.write_text("")
    assert _run(["study", "calcite_box", "-o", str(f), "--quick"]) == 2
    err = capsys.readouterr().err
    assert "expected a folder" in err and str(f) in err


def test_bad_resolution_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        _run(["study", "calcite_box", "-o", str(tmp_path), "--resolution", "96by87"])
    assert e.value.code == 2
    assert "expected WxH" in capsys.readouterr().err


def test_pareto_front_closed_form():
    from crystalbox.study.core import Point, pareto_front

    pts = [Point("spp", str(i), "", time_s=t, rel_rmse=e)
           for i, (t, e) in enumerate([(1, 1.0), (2, 0.5), (3, 0.6), (4, 0.2), (2, 0.5)])]
    # (3, 0.6) is dominated by (2, 0.5); the two equal (2, 0.5) do not dominate each other
    assert pareto_front(pts) == [0, 1, 4, 3]


@pytest.mark.slow
def test_report_opens_with_its_verdict_and_gates(quick_study):
    """The verdict is the page's first line and study.json's; a reference noisier than a third
    of the smallest error, a renderer failure or a load that rose by more than 1 fails it."""
    import copy

    from crystalbox.compare.verdict import verdict
    from crystalbox.study.core import study_gates

    out, doc = quick_study
    html = (out / "index.html").read_text()
    body = html[html.index("<body>") + len("<body>"):].lstrip()
    assert body.startswith('<p id="verdict"') and doc["verdict"] in body.split("</p>")[0]
    assert [g["gate"] for g in doc["gates"]] == [
        "reference noise / smallest error", "settings the renderer failed on",
        "load average rise during the study"]
    least = min(p["rel_rmse"] for p in doc["points"] if p["status"] == "measured"
                and p["rel_rmse"])
    assert doc["gates"][0]["value"] == pytest.approx(
        doc["reference"]["relative_noise"] / least, abs=1e-3)
    bad = copy.deepcopy(doc)
    bad["reference"]["relative_noise"] = least
    bad["load_average"] = [0.5, 2.0]
    bad["points"][0] = dict(bad["points"][0], status="unavailable", note="renderer: out of memory")
    gates = study_gates(bad)
    assert [g["passed"] for g in gates] == [False, False, False]
    assert verdict(gates).startswith("FAIL: reference noise")
