"""`crystalbox verify` against models that hang or die: each fails fast, within bounds, in words.

The bound the issue asks for is about 2 x timeout + startup seconds: the first process gets the
startup allowance and one timeout, one restart gets one more timeout. The old client restarted
the model for each of its 12 case sets and waited timeout + startup every time (841 s for
``--model 'sleep 1000'`` at the defaults), so each bound below fails it by far.
"""
import json
import subprocess
import sys
import time

import pytest

from verify_helpers import ROOT, fixture_cmd

#: seconds of slack for the interpreter's imports and for building the requests on a loaded machine
SLACK = 12.0


def verify(*args, timeout=120):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "crystalbox", "verify", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=timeout)
    return p, time.perf_counter() - t0


def _one_error_line(p):
    assert "Traceback" not in p.stderr, p.stderr
    errors = [ln for ln in p.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1, p.stderr
    return errors[0]


@pytest.mark.parametrize("model", ["sleep 1000", f"{sys.executable} -c 'import time; time.sleep(1000)'",
                                   " ".join(fixture_cmd("broken_model.py", "hang"))],
                         ids=["sleep", "python-sleeps", "reads-never-answers"])
def test_model_that_never_answers_fails_at_once(model):
    timeout, startup = 3.0, 3.0
    p, dt = verify("--model", model, "--timeout", str(timeout), "--startup-timeout", str(startup))
    assert p.returncode == 2, (p.stdout, p.stderr)
    line = _one_error_line(p)
    assert repr(model.split()[0])[1:-1] in line and "never answered" in line and "no answer" in line, line
    assert "6 s of its start" in line, line
    assert "waiting for the model (5 s)" in p.stderr, p.stderr
    assert dt < timeout + startup + SLACK, dt


def test_model_that_dies_at_once_names_its_status_and_stderr():
    model = f"{sys.executable} -c 'import sys; sys.stderr.write(\"no licence found\\n\"); sys.exit(5)'"
    p, dt = verify("--model", model, "--timeout", "3", "--startup-timeout", "3")
    assert p.returncode == 2
    line = _one_error_line(p)
    assert "never answered" in line and "status 5" in line and "no licence found" in line, line
    assert dt < SLACK, dt


@pytest.mark.parametrize("how,what", [("answer_then_hang", "no answer to request"),
                                      ("answer_then_crash", "exited with status 3")])
def test_model_that_answers_then_fails_is_restarted_once(tmp_path, how, what):
    timeout, startup = 2.0, 2.0
    model = " ".join(fixture_cmd("broken_model.py", how, "1"))
    out = tmp_path / "v.json"
    p, dt = verify("--model", model, "--timeout", str(timeout), "--startup-timeout", str(startup),
                   "--json", str(out))
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    doc = json.loads(out.read_text())
    assert doc["model_starts"] == 2 and len(doc["model_failures"]) == 2, doc["model_failures"]
    assert all(what in f for f in doc["model_failures"]), doc["model_failures"]
    tests = {t["id"]: t for t in doc["tests"]}
    assert all(t["verdict"] == "FAIL" for t in tests.values())
    assert what in tests["snell.refraction"]["message"] and what in tests["tir.no_refracted"]["message"]
    assert tests["brewster.unpolarized"]["message"].startswith("not run")
    assert f"stopped: the model {model!r} was not tried again" in p.stdout, p.stdout
    assert doc["stopped"].startswith("stopped: the model")
    assert dt < 2 * timeout + startup + SLACK, dt


def test_run_bound_stops_a_slow_model(tmp_path):
    model = " ".join(fixture_cmd("broken_model.py", "slow", "0.2"))
    out = tmp_path / "v.json"
    p, dt = verify("--model", model, "--timeout", "5", "--max-seconds", "4", "--json", str(out))
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "stopped: the run's bound of 4 s (--max-seconds) was reached" in p.stdout, p.stdout
    doc = json.loads(out.read_text())
    assert doc["settings"]["max_seconds"] == 4 and doc["model_starts"] == 1
    tests = {t["id"]: t for t in doc["tests"]}
    assert "time bound of 4 s" in tests["snell.refraction"]["message"]
    assert tests["energy.random"]["message"].startswith("not run")
    assert dt < 4 + SLACK, dt


def test_bundled_model_passes_within_the_bounds(tmp_path):
    """The bounds do not touch a model that answers: the bundled one passes a quick selection."""
    out = tmp_path / "v.json"
    p, _ = verify("--only", "snell.*", "--only", "tir.*", "--json", str(out), "--max-seconds", "600", timeout=600)
    doc = json.loads(out.read_text())
    assert p.returncode == 0 and doc["passed"] and doc["model_starts"] == 1 and not doc["model_failures"]
    assert doc["stopped"] is None
