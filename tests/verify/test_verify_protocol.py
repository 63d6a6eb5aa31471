"""The protocol client against broken models: every failure is caught, named, and bounded in time."""
import time

import pytest

from crystalbox.verify.protocol import ModelFailure, ModelProcess, ModelSession, split_command

from verify_helpers import fixture_cmd


def _req(i):
    return {"id": f"r{i}", "wavelength_nm": 589.3, "normal": [0, 0, 1],
            "media": {"incident": {"type": "isotropic", "n": 1.0}, "transmitted": {"type": "isotropic", "n": 1.5}},
            "incident": {"wave_normal": [0, 0, -1], "stokes": [1, 0, 0, 0], "e1": [1, 0, 0]}}


@pytest.mark.parametrize("how,kind", [("crash", "crash"), ("garbage", "garbage"), ("wrong_id", "wrong_id"),
                                      ("not_object", "garbage"), ("silent", "crash"), ("hang", "timeout")])
def test_broken_models_fail_with_their_kind(how, kind):
    p = ModelProcess(fixture_cmd("broken_model.py", how), timeout=0.5, startup_timeout=0.5)
    t0 = time.perf_counter()
    with pytest.raises(ModelFailure) as info:
        p.solve([_req(i) for i in range(5)])
    p.kill()
    assert info.value.kind == kind
    assert "r0" in info.value.message
    assert time.perf_counter() - t0 < 10


def test_crash_message_carries_status_and_stderr():
    p = ModelProcess(fixture_cmd("broken_model.py", "crash"), timeout=2, startup_timeout=2)
    with pytest.raises(ModelFailure) as info:
        p.solve([_req(0)])
    assert "status 3" in info.value.message and "crashing on purpose" in info.value.message


def test_pipelined_batch_does_not_deadlock():
    # 50000 requests written by one thread while the answers are read: far beyond any pipe buffer
    p = ModelProcess(fixture_cmd("broken_model.py", "error_all"), timeout=10, startup_timeout=10)
    out = p.solve([_req(i) for i in range(50000)])
    p.close()
    assert len(out) == 50000 and out[-1]["id"] == "r49999" and "error" in out[0]


def test_session_restarts_once_after_a_failure_then_gives_up():
    # answers one request per process, then hangs: the first failure earns one restart, the second none
    s = ModelSession(fixture_cmd("broken_model.py", "answer_then_hang", "1"), timeout=0.5, startup_timeout=5)
    t0 = time.perf_counter()
    kinds = []
    for _ in range(4):
        with pytest.raises(ModelFailure) as info:
            s.solve([_req(0), _req(1)])
        kinds.append(info.value.kind)
    s.close()
    assert kinds == ["timeout", "timeout", "given_up", "given_up"]
    assert s.starts == 2 and len(s.failures) == 2 and s.valid_answers == 2 and not s.never_answered
    assert "restarted for the next test" in s.failures[0] and "not restarted again" in s.failures[1]
    assert time.perf_counter() - t0 < 2 * 0.5 + 8  # two timeouts, two python starts


def test_session_does_not_restart_a_model_that_never_answered():
    s = ModelSession(fixture_cmd("broken_model.py", "garbage"), timeout=1, startup_timeout=1)
    kinds = []
    for _ in range(2):
        with pytest.raises(ModelFailure) as info:
            s.solve([_req(0)])
        kinds.append(info.value.kind)
    s.close()
    assert kinds == ["garbage", "given_up"] and s.starts == 1 and s.never_answered


def test_session_run_bound_cuts_a_slow_model_short():
    # 0.3 s per answer, 40 requests: 12 s of work against a 1.5 s bound
    s = ModelSession(fixture_cmd("broken_model.py", "slow", "0.3"), timeout=5, startup_timeout=5,
                     max_seconds=1.5)
    t0 = time.perf_counter()
    with pytest.raises(ModelFailure) as info:
        s.solve([_req(i) for i in range(40)])
    assert info.value.kind == "deadline" and "1.5 s" in info.value.message
    assert time.perf_counter() - t0 < 1.5 + 1.0
    with pytest.raises(ModelFailure) as info:
        s.solve([_req(0)])
    s.close()
    assert info.value.kind == "deadline" and info.value.message.startswith("not run")
    assert s.starts == 1 and s.valid_answers >= 1


def test_waiting_is_reported_while_the_model_is_silent(monkeypatch):
    from crystalbox.verify import protocol

    monkeypatch.setattr(protocol, "WAIT_NOTICE_S", 0.25)
    heard = []
    p = ModelProcess(fixture_cmd("broken_model.py", "hang"), timeout=0.6, startup_timeout=0.5)
    with pytest.raises(ModelFailure) as info:
        p.solve([_req(0)], on_wait=heard.append)
    p.kill()
    assert info.value.kind == "timeout" and "1.1 s of its start" in info.value.message
    assert heard == [0.25, 0.5, 0.75, 1.0]


def test_missing_executable_is_a_start_failure():
    with pytest.raises(ModelFailure) as info:
        ModelProcess(["/nonexistent/model-binary"], timeout=1)
    assert info.value.kind == "start"


def test_split_command():
    assert split_command("python -m crystalbox interface") == ["python", "-m", "crystalbox", "interface"]
    assert split_command("'my model' --x 'a b'") == ["my model", "--x", "a b"]
