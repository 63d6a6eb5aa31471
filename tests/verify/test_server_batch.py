"""The bundled server's batches: every request gets the answer it gets on its own, bit for bit, in order.

The reference is the one-at-a-time path (``crystalbox interface --no-batch``, :func:`handle_line`):
the scalar solve, whose inputs are literals that Dr.Jit evaluates as it traces, against the batch's
one kernel over all lanes of a media shape. Malformed lines and requests that get an error sit
between valid ones; a model that answers one line at a time must still pass the suite.
"""
import json
import os
import subprocess
import sys
import threading
import time

import pytest

from crystalbox.verify import server
from crystalbox.verify.numerical import Config, run_suite
from crystalbox.verify.numerical.suite import CASE_SETS, case_set_requests
from crystalbox.verify.protocol import ModelSession

from verify_helpers import ROOT, fixture_cmd

#: lines that are not JSON, not objects, or requests the model must refuse; each gets its own error
BAD_LINES = [
    "not json at all",
    "[1, 2, 3]",
    '{"id": "no-fields"}',
    '{"id": "bad-normal", "normal": [0, 0, 2], "media": {}, "incident": {}}',
    '{"id": "bad-type", "normal": [0,0,1], "media": {"incident": {"type": "magnetic"}, '
    '"transmitted": {"type": "isotropic", "n": 1}}, "incident": {"wave_normal": [0,0,-1]}}',
    '{"id": "away", "normal": [0,0,1], "media": {"incident": {"type": "isotropic", "n": 1}, '
    '"transmitted": {"type": "isotropic", "n": 1.5}}, "incident": {"wave_normal": [0,0,1], "e1": [1,0,0]}}',
    # passes every check before the solve; the solve finds the slow wave's ray flowing away
    '{"id": "ray-away", "normal": [0.6, 0, 0.8], "media": {"incident": {"type": "uniaxial", "n_o": 1.5, '
    '"n_e": 2.0, "optic_axis": [1, 0, 0]}, "transmitted": {"type": "isotropic", "n": 1}}, '
    '"incident": {"wave_normal": [0.70710678118654757, 0, -0.70710678118654757], "mode": "slow"}}',
    '{"id": 7, "normal": [0,0,1], "media": {"incident": {"type": "isotropic", "n": 1}, "transmitted": '
    '{"type": "isotropic", "n": 1.5}}, "incident": {"wave_normal": [0,0,-1], "e1": [1,0,0], "stokes": [1, 2, 0, 0]}}',
    '{"id": "truncated", "normal": [0,0',
]


def _mixed_lines(energy_cases=1200, every=2, bad_every=29):
    """Requests of every case set (every ``every``-th), energy cases, and BAD_LINES between them."""
    lines = []
    for n_set in range(len(CASE_SETS)):
        for reqs, _ in case_set_requests(n_set, Config(cases=energy_cases)):
            step = 1 if CASE_SETS[n_set].name == "energy-random" else every
            lines += [json.dumps(r) + "\n" for r in reqs[::step]]
    out = []
    for i, line in enumerate(lines):
        out.append(line)
        if i % bad_every == 0:
            out.append(BAD_LINES[(i // bad_every) % len(BAD_LINES)] + "\n")
    return out


@pytest.fixture(scope="module")
def mixed():
    lines = _mixed_lines()
    return lines, [json.dumps(server.handle_line(x)) for x in lines]


def test_batched_answers_are_the_lone_answers_bit_for_bit(mixed):
    lines, alone = mixed
    assert len(lines) > 2000
    batched = [json.dumps(r) for r in server.answer_lines(lines)]
    assert len(batched) == len(alone)
    differ = [i for i, (a, b) in enumerate(zip(alone, batched)) if a != b]
    assert not differ, f"{len(differ)} answers differ, first at line {differ[0]}: {lines[differ[0]][:120]}"
    # the mix holds what it should: answers of every shape, and each kind of error
    kinds = {tuple(sorted({w['mode'] for w in json.loads(a).get('waves', [])})) for a in alone}
    assert {("iso",), ("e", "iso", "o"), ("fast", "iso", "slow")} <= kinds
    messages = " ".join(json.loads(a)["error"]["message"] for a in alone if '"error"' in a)
    for fragment in ("not valid JSON", "must be a JSON object", "'normal' must be", "must be a unit vector",
                     "'media.incident.type' must be", "must point towards the interface",
                     "energy (ray) flows away", "S1²+S2²+S3² <= S0²"):
        assert fragment in messages, fragment


def test_order_and_ids_follow_the_lines(mixed):
    lines, _ = mixed
    out = server.answer_lines(lines)
    for line, resp in zip(lines, out):
        try:
            req = json.loads(line)
        except ValueError:
            assert resp["id"] is None and resp["error"]["message"].startswith("not valid JSON")
            continue
        assert resp["id"] == (req.get("id") if isinstance(req, dict) else None)


def test_a_bad_line_in_a_batch_gets_its_own_error_in_place():
    good = json.dumps({"id": "g", "normal": [0, 0, 1],
                       "media": {"incident": {"type": "isotropic", "n": 1.0},
                                 "transmitted": {"type": "isotropic", "n": 1.5}},
                       "incident": {"wave_normal": [0, 0, -1], "stokes": [1, 0, 0, 0], "e1": [1, 0, 0]}})
    out = server.answer_lines([good, "{oops", good.replace('"g"', '"h"'), "[]"])
    assert [r["id"] for r in out] == ["g", None, "h", None]
    assert "error" in out[1] and "error" in out[3] and "waves" in out[0] and "waves" in out[2]
    # normal incidence glass: R = ((1.5 - 1) / (1.5 + 1))^2 = 0.04 (Fresnel)
    assert out[0]["waves"][0]["power"] == pytest.approx(0.04, abs=1e-15)


def _interface(*args):
    return subprocess.Popen([sys.executable, "-m", "crystalbox", "interface", *args], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, cwd="/", text=True)


def test_the_command_gives_the_no_batch_answers(mixed):
    lines, _ = mixed
    # CRLF ends, a blank line, the last line without its newline: the batched reader splits them as
    # a text stream does
    sample = lines[::7]
    text = "".join(sample[:40]) + "\n  \n" + "".join(x.replace("\n", "\r\n") for x in sample[40:80]) \
        + "".join(sample[80:]).rstrip("\n")
    answers = []
    for args in ((), ("--no-batch",)):
        p = _interface(*args)
        out, _ = p.communicate(text, timeout=600)
        assert p.returncode == 0
        answers.append(out.splitlines())
    assert len(answers[0]) == len(sample)
    assert answers[0] == answers[1]


def test_a_client_that_waits_for_each_answer_gets_it():
    # the batched server answers what it has: it never waits for more lines than have come
    p = _interface()
    try:
        for i in range(3):
            req = {"id": i, "normal": [0, 0, 1], "media": {"incident": {"type": "isotropic", "n": 1.0},
                                                           "transmitted": {"type": "isotropic", "n": 1.5 + i}},
                   "incident": {"wave_normal": [0, 0, -1], "e1": [1, 0, 0]}}
            p.stdin.write(json.dumps(req) + "\n")
            p.stdin.flush()
            got = []
            reader = threading.Thread(target=lambda: got.append(p.stdout.readline()), daemon=True)
            reader.start()
            reader.join(timeout=60)
            assert got and json.loads(got[0])["id"] == i
    finally:
        p.kill()
        p.wait()


def test_reader_splits_lines_across_reads_and_refuses_bad_utf8():
    r, w = os.pipe()
    pieces = [b'{"id": 1', b'}\n{"id"', b': 2}\r\n', b'\xff\xfe\n', b'\n{"id": 3}']

    def feed():
        for piece in pieces:
            os.write(w, piece)
            time.sleep(0.05)
        os.close(w)

    threading.Thread(target=feed, daemon=True).start()
    with os.fdopen(r, "rb") as stream:
        lines = [x for batch in server._batches(stream, 2) for x in batch]
    assert [x for x in lines if isinstance(x, str)] == ['{"id": 1}\n', '{"id": 2}\n', '{"id": 3}']
    assert isinstance(lines[2], UnicodeDecodeError)


def test_a_slow_one_line_at_a_time_model_passes():
    # answers each request on its own, 1 ms after reading it, then reads the next
    session = ModelSession(fixture_cmd("one_at_a_time_model.py", "0.001"), timeout=30, startup_timeout=60)
    try:
        results = run_suite(session, Config(cases=50), select=lambda i: i.startswith(("snell.", "tir.")))
    finally:
        session.close()
    assert results and all(r.passed for r in results), [r.as_dict() for r in results if not r.passed]
    assert session.starts == 1 and not session.failures
