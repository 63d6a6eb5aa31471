"""`crystalbox verify --visual`'s report: a verdict first, a table of figures with units and
sensible digits, one overlay of what was measured per test, and FAIL where a tolerance is missed."""
import json
import re
import subprocess
import sys
import time

import pytest

from verify_helpers import ROOT

N_TESTS = 11  # rings, layers, melatopes, two rotations, Michel-Levy, five conical


def test_numbers_are_written_for_people():
    from crystalbox.verify.visual_report import fmt

    assert fmt(0.91406388593887) == "0.91406"
    assert fmt(-29.999607623544932) == "-30"
    assert fmt(2.8718431) == "2.8718"
    assert fmt(4.6440982844897505e-06) == "4.644e-06"
    assert fmt(None) == "—" and fmt(5) == "5" and fmt(0.0) == "0"


def test_verdict_line_names_the_failures():
    from crystalbox.verify.visual_report import verdict_line

    t = [{"id": "a", "verdict": "pass"}, {"id": "b", "verdict": "FAIL"}, {"id": "c", "verdict": "blocked"}]
    assert verdict_line(t[:1]) == "all 1 visual tests pass"
    assert verdict_line(t) == "FAIL: 1 of 3 visual tests fail: b; blocked (not run): c"


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("visual")
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "crystalbox", "verify", "--visual", "--quick", "-o", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=1200)
    return p, out, time.perf_counter() - t0


@pytest.mark.slow
def test_quick_report_opens_with_the_verdict_and_a_table_with_units(quick_report):
    p, out, _ = quick_report
    assert p.returncode == 0, p.stdout + p.stderr
    doc = json.loads((out / "report.json").read_text())
    assert len(doc["tests"]) == N_TESTS and doc["size"] == "quick"
    verdict = f"all {N_TESTS} visual tests pass"
    assert doc["verdict"] == verdict and p.stdout.splitlines()[0] == verdict
    html = (out / "report.html").read_text()
    assert html.split("<body>", 1)[1].startswith(f'<p class="verdict pass">{verdict}</p>')
    assert ("<th>figure</th><th>measured</th><th>expected</th><th>tolerance</th><th>unit</th>"
            "<th>verdict</th>") in html
    for unit in ("px", "mm", "°", "%", "ΔE2000"):
        assert f"<td>{unit}</td>" in html, unit
    nums = re.findall(r'<td class="num">([^<]*)</td>', html)
    assert len(nums) > 2 * N_TESTS
    significant = [re.sub(r"\D", "", x.split("e")[0]).lstrip("0") for x in nums]
    assert all(len(d) <= 5 for d in significant), nums
    # progress: one line per test as it finished
    for t in doc["tests"]:
        assert f"  {t['id']}: pass\n" in p.stderr, t["id"]
    # one overlay of what was measured per test, inlined in the HTML and beside it
    for t in doc["tests"]:
        assert t["overlay"] == f"{t['id']}.overlay.png"
        assert (out / t["overlay"]).read_bytes()[:4] == b"\x89PNG"
    assert html.count('class="overlay"') == N_TESTS


@pytest.mark.slow
def test_verdict_says_fail_when_a_tolerance_is_missed(tmp_path, monkeypatch, capsys):
    from crystalbox.verify import visual, visual_report

    monkeypatch.setattr(visual, "CONICAL_DIAMETER_TOL", 1e-9)  # no measurement is that good
    cfg = visual.Config.quick()
    monkeypatch.setattr(visual, "run", lambda _cfg, progress=None, client=None: visual.test_conical(cfg))

    class Args:
        output = str(tmp_path / "rep")
        full = quick = False
        quiet = True

    assert visual_report.run_visual(Args) == 1
    first = capsys.readouterr().out.splitlines()[0]
    doc = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert first == doc["verdict"] and first.startswith("FAIL: 1 of 5 visual tests fail: conical.ring_diameter")
    html = (tmp_path / "rep" / "report.html").read_text()
    assert html.split("<body>", 1)[1].startswith('<p class="verdict fail">FAIL: 1 of 5')
    row = re.search(r"<td>ring diameter</td>(.*?)</tr>", html).group(1)
    assert "<td>mm</td>" in row and ">FAIL</td>" in row
    assert (tmp_path / "rep" / "conical.ring_diameter.overlay.png").exists()
