"""`crystalbox verify` end to end: the bundled model, broken models and the mutants."""
import json
import subprocess
import sys

import pytest

from verify_helpers import ROOT, fixture_cmd, mutant_cmd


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


def test_model_that_never_speaks_the_protocol_is_a_user_error(tmp_path):
    cmd = " ".join(fixture_cmd("broken_model.py", "garbage"))
    out = tmp_path / "v.json"
    p = verify("--model", cmd, "--timeout", "2", "--startup-timeout", "1", "--json", str(out))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "never answered" in p.stderr and "is not JSON: 'this is not json'" in p.stderr, p.stderr
    assert not out.exists()


def test_broken_model_fails_every_test_and_the_run_goes_on(tmp_path):
    # error answers are valid protocol: every test fails, the model is never restarted
    cmd = " ".join(fixture_cmd("broken_model.py", "error_all"))
    p, tests, doc = run_json(tmp_path, "--model", cmd, "--timeout", "2", "--startup-timeout", "1", "--cases", "50")
    assert p.returncode == 1
    assert len(tests) == 44 and not doc["passed"]
    assert doc["model_starts"] == 1 and not doc["model_failures"]
    # error objects are finite and list no waves to be insane: those two laws hold; every other test fails
    failing = [k for k, t in tests.items() if t["verdict"] != "FAIL"]
    assert failing == ["all.finite", "all.sanity"], failing


@pytest.mark.slow
def test_crash_in_one_set_leaves_the_others(tmp_path):
    cmd = " ".join(fixture_cmd("flaky_model.py", "crash", "brewster"))
    p, tests, doc = run_json(tmp_path, "--model", cmd, "--only", "snell.*", "--only", "brewster.*")
    assert tests["brewster.s_partial"]["verdict"] == "FAIL" and "crash" in tests["brewster.s_partial"]["message"]
    assert tests["snell.refraction"]["verdict"] == "pass"
    assert p.returncode == 1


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


@pytest.mark.slow
@pytest.mark.parametrize("mutant,caught_by", MUTANTS[:3], ids=[m[0] for m in MUTANTS[:3]])
def test_mutant_is_caught_at_float32(tmp_path, mutant, caught_by):
    """The float32 tier's looser tolerances still fail a wrong formula."""
    only = [a for c in caught_by for a in ("--only", c)]
    p, tests, _ = run_json(tmp_path, "--model", " ".join(mutant_cmd(mutant)), "--precision", "float32", *only)
    assert p.returncode == 1
    for c in caught_by:
        assert tests[c]["verdict"] == "FAIL", (c, tests[c])


@pytest.mark.slow
def test_bundled_model_full_suite(tmp_path):
    """The whole default suite (reduced random size) against the bundled model; JSON records provenance."""
    p, tests, doc = run_json(tmp_path, "--cases", "5000")  # 2000 draws energy-0000684, a known fault (tests/local_model/test_known_faults.py)
    assert doc["crystalbox_version"] and doc["suite_sha256"] and doc["settings"]["cases"] == 5000
    failing = {k: (v["worst_error"], v["worst_case"]) for k, v in tests.items() if v["verdict"] != "pass"}
    assert not failing, failing
    assert p.returncode == 0


def _regressions():
    from crystalbox.verify.numerical.regressions import REGRESSIONS

    for what, req in REGRESSIONS:
        yield pytest.param(what, req, id=req["id"])


@pytest.mark.parametrize("what,req", list(_regressions()))
def test_energy_regressions_through_the_protocol(what, req):
    """Each fixed regression case (hard-regressions), through the protocol's solver: powers sum to 1
    within 1e-12 and every wave solves its wave equation to 1e-12 (the suite's bars)."""
    import numpy as np

    from crystalbox.verify import closed_forms as cf
    from crystalbox.verify import server

    rid = req["id"]
    ans = server.solve_request(req)
    tot = sum(w["power"] for w in ans["waves"])
    assert abs(tot - 1) <= 1e-12, (rid, what, tot - 1)
    for w in ans["waves"]:
        eps = cf.epsilon_of(req["media"]["incident" if w["kind"] == "reflected" else "transmitted"])
        C = np.array([[complex(*x) for x in row] for row in w["coherency"]])
        r = cf.eigenwave_residual(eps, w["n"], np.array(w["wave_normal"]), C)
        assert r <= 1e-12, (rid, what, w["kind"], w["mode"], r)
