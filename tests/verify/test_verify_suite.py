"""`crystalbox verify` end to end: the bundled model, broken models and the mutants."""
import json
import subprocess
import sys

import pytest

from verify_helpers import ROOT, fixture_cmd, mutant_cmd, needs_model


def verify(*args, timeout=300):
    p = subprocess.run([sys.executable, "-m", "crystalbox", "verify", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=timeout)
    return p


def run_json(tmp_path, *args):
    out = tmp_path / "v.json"
    p = verify("--json", str(out), "--quiet", *args)
    doc = json.loads(out.read_text())
    return p, {t["id"]: t for t in doc["tests"]}, doc


def test_missing_model_command_is_a_user_error():
    p = verify("--model", "/nonexistent/model --x")
    assert p.returncode == 2 and "cannot start" in p.stderr and "Traceback" not in p.stderr


def test_broken_model_fails_every_test_and_the_run_goes_on(tmp_path):
    cmd = " ".join(fixture_cmd("broken_model.py", "garbage"))
    p, tests, doc = run_json(tmp_path, "--model", cmd, "--timeout", "2", "--startup-timeout", "1", "--cases", "50")
    assert p.returncode == 1
    assert len(tests) == 43 and not doc["passed"]
    assert doc["model_starts"] >= 12  # restarted for every case set
    assert all(t["verdict"] == "FAIL" for t in tests.values())
    assert "garbage" in tests["snell.refraction"]["message"]


@needs_model
@pytest.mark.slow
def test_crash_in_one_set_leaves_the_others(tmp_path):
    cmd = " ".join(fixture_cmd("flaky_model.py", "crash", "brewster"))
    p, tests, doc = run_json(tmp_path, "--model", cmd, "--only", "snell.*", "--only", "brewster.*")
    assert tests["brewster.s_partial"]["verdict"] == "FAIL" and "crash" in tests["brewster.s_partial"]["message"]
    assert tests["snell.refraction"]["verdict"] == "pass"
    assert p.returncode == 1


@needs_model
@pytest.mark.slow
def test_hang_is_a_timeout(tmp_path):
    cmd = " ".join(fixture_cmd("flaky_model.py", "hang", "brewster"))
    p, tests, doc = run_json(tmp_path, "--model", cmd, "--timeout", "3", "--only", "brewster.*", "--only",
                             "snell.refraction")
    assert "timeout" in tests["brewster.unpolarized"]["message"]
    assert tests["snell.refraction"]["verdict"] == "pass"


MUTANTS = [
    ("wrong_index.py", ["snell.refraction", "snell.fresnel_powers", "biref.oblique.o_snell"]),
    ("swapped_oe.py", ["biref.normal.polarization", "biref.oblique.polarization"]),
    ("paper_brewster.py", ["brewster.p_no_reflection", "brewster.unpolarized", "snell.fresnel_powers"]),
    ("binormal_gain.py", ["hard.fig15_plate", "hard.near_axis"]),
]


@needs_model
@pytest.mark.slow
@pytest.mark.parametrize("mutant,caught_by", MUTANTS, ids=[m[0] for m in MUTANTS])
def test_mutant_is_caught(tmp_path, mutant, caught_by):
    only = [a for c in caught_by for a in ("--only", c)]
    p, tests, _ = run_json(tmp_path, "--model", " ".join(mutant_cmd(mutant)), *only)
    assert p.returncode == 1
    for c in caught_by:
        assert tests[c]["verdict"] == "FAIL", (c, tests[c])
    # the same checks pass on the bundled model
    p, tests, _ = run_json(tmp_path, *only)
    for c in caught_by:
        assert tests[c]["verdict"] == "pass", (c, tests[c])


@needs_model
@pytest.mark.slow
def test_bundled_model_full_suite(tmp_path):
    """The whole default suite (reduced random size) against the bundled model; JSON records provenance."""
    p, tests, doc = run_json(tmp_path, "--cases", "2000")
    assert doc["crystalbox_version"] and doc["suite_sha256"] and doc["settings"]["cases"] == 2000
    failing = {k: (v["worst_error"], v["worst_case"]) for k, v in tests.items() if v["verdict"] != "pass"}
    # the bundled model passes every test (before this session's fixes: 39 of 43, one case summing
    # to 2.58 before the root-finding fixes of the session before)
    assert not failing, failing
    assert p.returncode == 0
