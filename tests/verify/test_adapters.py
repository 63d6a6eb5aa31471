"""The adapters (Mitsuba 3's Fresnel, pyElli's Berreman 4x4) through the protocol and the suite, and the
suite's "unsupported" status.

Each adapter answers the numerical suite through ``crystalbox verify --model``; the expected verdicts
are docs/verify.md's ("Other implementations"): Mitsuba's Fresnel agrees with the suite's closed forms
to single precision on every isotropic test and is unsupported (not failed) on the anisotropic ones;
pyElli passes the isotropic -> anisotropic tests and is unsupported elsewhere.
"""
import json
import math
import shlex
import subprocess
import sys

import numpy as np
import pytest

from verify_helpers import ROOT

pytest.importorskip("mitsuba")

MITSUBA = [sys.executable, "-m", "crystalbox.verify.adapters.mitsuba_fresnel"]
PYELLI = [sys.executable, "-m", "crystalbox.verify.adapters.pyelli"]

#: tests whose every case has an anisotropic medium on one side or the other
ANISOTROPIC = ["biref.normal.directions", "biref.normal.polarization", "biref.normal.index_power", "biref.walkoff",
               "biref.walkoff_published", "biref.oblique.o_snell", "biref.oblique.e_wave",
               "biref.oblique.polarization", "biref.exit.parallel", "biref.exit.polarization", "biref.exit.linear",
               "hard.fig15_plate", "hard.near_axis", "hard.regressions"]
#: tests whose every case is an isotropic pair
ISOTROPIC = ["snell.coplanarity", "snell.reflection_law", "snell.refraction", "snell.fresnel_powers",
             "snell.fresnel_published", "snell.polarization", "tir.no_refracted", "tir.full_reflection",
             "tir.elliptical", "tir.linear_stays_linear", "brewster.unpolarized", "brewster.right_angle",
             "brewster.p_no_reflection", "brewster.s_partial", "brewster.s_published", "hard.grazing_fresnel"]
#: Mitsuba's Python variants compute in float32 (eps 6e-8): its errors against the closed forms stay
#: below this wherever the angle itself is resolved in float32 (the worst: a nearly index-matched pair
#: n = 1.0 / 1.0001 at 89 deg, ~8e-6)
FLOAT32_BOUND = 2e-5


def verify(tmp_path, model, *args):
    out = tmp_path / "v.json"
    p = subprocess.run([sys.executable, "-m", "crystalbox", "verify", "--model", shlex.join(model), "--json",
                        str(out), "--quiet", *args], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert "Traceback" not in p.stderr, p.stderr
    doc = json.loads(out.read_text())
    return p, {t["id"]: t for t in doc["tests"]}, doc


def ask(model, requests):
    lines = "".join(json.dumps(r) + "\n" for r in requests)
    p = subprocess.run(model, input=lines, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    return [json.loads(line) for line in p.stdout.splitlines()]


def iso_request(rid, n1, n2, theta, e1_is_s):
    """From n1 into n2 at theta, normal +z, plane of incidence x-z, Stokes (1, 1, 0, 0): all power on
    e1, which is s = normalize(N x k) = +y or p = k x s."""
    k = [math.sin(theta), 0.0, -math.cos(theta)]
    s = [0.0, 1.0, 0.0]
    p = [math.cos(theta), 0.0, math.sin(theta)]
    return {"id": rid, "wavelength_nm": 589.3, "normal": [0, 0, 1],
            "media": {"incident": {"type": "isotropic", "n": n1}, "transmitted": {"type": "isotropic", "n": n2}},
            "incident": {"wave_normal": k, "stokes": [1, 1, 0, 0], "e1": s if e1_is_s else p}}


def test_mitsuba_fresnel_by_hand():
    """Independent numbers: glass n = 1.5 from air. At 45 deg, sin = cos = 1/sqrt2 and
    n cos_t = sqrt(n^2 - 1/2) = sqrt(1.75), so r_s = (1 - sqrt3.5)/(1 + sqrt3.5), R_s = 0.0920134,
    and R_p = R_s^2 (Abeles' identity at 45 deg) = 0.0084665; at Brewster's angle arctan 1.5, R_p = 0.
    Transmitted: 1 - R, along Snell's sin_t = sin_i / 1.5."""
    th45, thB = math.radians(45.0), math.atan(1.5)
    reqs = [iso_request("s45", 1.0, 1.5, th45, True), iso_request("p45", 1.0, 1.5, th45, False),
            iso_request("pB", 1.0, 1.5, thB, False), iso_request("sB", 1.0, 1.5, thB, True)]
    ans = {a["id"]: a for a in ask(MITSUBA, reqs)}
    Rs = ((1 - math.sqrt(3.5)) / (1 + math.sqrt(3.5))) ** 2
    assert abs(Rs - 0.0920134) < 1e-7
    waves = {rid: {w["kind"]: w for w in a["waves"]} for rid, a in ans.items()}
    assert abs(waves["s45"]["reflected"]["power"] - Rs) < 1e-6
    assert abs(waves["p45"]["reflected"]["power"] - Rs ** 2) < 1e-6
    assert waves["pB"]["reflected"]["power"] < 1e-12
    assert abs(waves["pB"]["transmitted"]["power"] - 1) < 1e-12
    # s at Brewster's angle: R_s = ((n^2 - 1)/(n^2 + 1))^2 = (1.25/3.25)^2 (theta_B + theta_t = 90 deg)
    assert abs(waves["sB"]["reflected"]["power"] - (1.25 / 3.25) ** 2) < 1e-6
    for rid in ans:
        t, r = waves[rid]["transmitted"], waves[rid]["reflected"]
        assert abs(t["power"] + r["power"] - 1) < 1e-6
        th = th45 if rid.endswith("45") else thB
        assert abs(t["wave_normal"][0] - math.sin(th) / 1.5) < 1e-6 and t["wave_normal"][2] < 0
        assert abs(r["wave_normal"][2] - math.cos(th)) < 1e-6


def test_mitsuba_fresnel_through_the_suite(tmp_path):
    p, tests, doc = verify(tmp_path, MITSUBA, "--cases", "200")
    assert doc["model_info"]["name"] == "mitsuba-fresnel" and "mitsuba 3" in doc["model_info"]["version"]
    for t in ANISOTROPIC:
        assert tests[t]["status"] == "unsupported" and tests[t]["verdict"] == "unsupported", tests[t]
        assert tests[t]["worst_error"] is None and tests[t]["unsupported_requests"] > 0
    # every isotropic test is answered, and right to single precision (its tolerances of 1e-12 are not met)
    for t in ISOTROPIC:
        assert tests[t]["status"] in ("pass", "fail") and tests[t]["cases"] > 0, tests[t]
        # (the grazing set also holds anisotropic cases: they are counted, not judged)
        assert (tests[t]["unsupported_requests"] > 0) == t.startswith("hard."), tests[t]
        # (a published figure is quoted to 4..6 digits: its own tolerance bounds the error there)
        bound = max(FLOAT32_BOUND, tests[t]["tolerance"])
        assert isinstance(tests[t]["worst_error"], float) and tests[t]["worst_error"] < bound, tests[t]
    # what needs no more than single precision passes
    for t in ("snell.coplanarity", "snell.fresnel_published", "tir.no_refracted", "brewster.p_no_reflection",
              "brewster.s_published", "protocol.invalid_request", "all.answered", "all.finite"):
        assert tests[t]["status"] == "pass", tests[t]
    assert tests["snell.fresnel_powers"]["worst_error"] > 1e-10  # float32, not float64: the figure is real
    # the mixed random set: judged on its isotropic pairs, the others counted
    e = tests["energy.random"]
    assert e["cases"] > 0 and e["unsupported_requests"] > 0 and e["status"] in ("pass", "fail")
    assert e["worst_error"] < FLOAT32_BOUND
    assert doc["counts"]["unsupported"] == len(ANISOTROPIC) and not doc["passed"] and p.returncode == 1
    assert doc["counts"]["fail"] == sum(t["status"] == "fail" for t in tests.values())


def test_mitsuba_fresnel_passes_at_its_own_precision(tmp_path):
    """Judged as the float32 model it is (docs/verify.md, "Precision tiers"), Mitsuba's Fresnel passes
    every isotropic test, the hard ones around the critical angle and at grazing incidence included,
    and is still unsupported on the anisotropic ones: the matrix's honest row for it."""
    p, tests, doc = verify(tmp_path, MITSUBA, "--cases", "200", "--precision", "float32")
    assert doc["settings"]["precision"] == "float32" and tests["snell.refraction"]["precision"] == "float32"
    for t in ISOTROPIC + ["hard.critical_tir", "hard.critical_energy", "hard.critical_fresnel",
                          "hard.grazing_energy", "energy.random"]:
        assert tests[t]["status"] == "pass", tests[t]
    # the tier raised the 1e-12 tolerances, not the published or exact ones
    assert tests["snell.refraction"]["tolerance"] == 1e-4
    assert tests["brewster.s_published"]["tolerance"] == 5e-5 and tests["tir.no_refracted"]["tolerance"] == 0
    for t in ANISOTROPIC:
        assert tests[t]["status"] == "unsupported", tests[t]
    assert p.returncode == 0 and doc["counts"]["fail"] == 0


def test_pyelli_through_the_suite(tmp_path):
    pytest.importorskip("elli")
    p, tests, doc = verify(tmp_path, PYELLI, "--cases", "200")
    assert doc["model_info"]["name"] == "pyelli"
    passes = ["biref.normal.directions", "biref.normal.polarization", "biref.normal.index_power", "biref.walkoff",
              "biref.walkoff_published", "biref.oblique.o_snell", "biref.oblique.e_wave",
              "biref.oblique.polarization", "hard.fig15_plate", "hard.near_axis", "protocol.invalid_request",
              "all.finite", "all.phase_matching", "all.poynting", "all.stokes"]
    for t in passes:
        assert tests[t]["status"] == "pass", tests[t]
    # isotropic pairs and anisotropic incidence (the exit face) are unsupported, not failed
    for t in ISOTROPIC + ["biref.exit.parallel", "biref.exit.polarization", "biref.exit.linear",
                         "hard.critical_tir", "hard.critical_energy", "hard.critical_fresnel"]:
        assert tests[t]["status"] == "unsupported", tests[t]
    # the protocol test's valid requests are isotropic (unsupported); its invalid one is still judged
    assert tests["protocol.invalid_request"]["cases"] == 1
    # the random set: judged on its isotropic -> anisotropic cases; pyElli's own limit is grazing incidence
    from crystalbox.verify import numerical as nm
    from crystalbox.verify.numerical.energy import ENERGY

    e = tests["energy.random"]
    assert e["cases"] > 0 and e["unsupported_requests"] > 0
    if e["status"] == "fail":
        reqs = {r["id"]: r for rr, _ in nm.case_set_requests(nm.CASE_SETS.index(ENERGY), nm.Config(cases=200))
                for r in rr}
        worst = reqs[e["worst_case"]]
        cos_i = -np.dot(worst["normal"], worst["incident"]["wave_normal"])
        assert cos_i < 1e-6, (e, worst)  # within ~1e-8 rad of grazing: pyElli's ambient matrix is singular


def test_unsupported_tests_do_not_fail_the_run(tmp_path):
    """pyElli on the Snell tests (isotropic: unsupported) and the normal-incidence birefringence tests
    (which it passes): exit status 0, the table and the JSON say 'unsupported'."""
    pytest.importorskip("elli")
    p, tests, doc = verify(tmp_path, PYELLI, "--only", "snell.*", "--only", "biref.normal.*")
    assert p.returncode == 0 and doc["passed"], p.stdout
    assert doc["counts"] == {"pass": 3, "fail": 0, "unsupported": 6, "not_run": 0}
    assert all(tests[t]["status"] == "unsupported" for t in tests if t.startswith("snell."))
    assert "3 of 3 tests pass (6 unsupported by the model)" in p.stdout, p.stdout
    assert all(len(tests[t]["case_set_sha256"]) == 16 for t in tests)


def test_pyelli_agrees_with_the_bundled_model_on_transmitted_waves():
    """Calcite at normal incidence, optic axis at 45 deg: the e and o waves' indices, powers and rays from
    pyElli's partial waves match the closed forms (n_e(45 deg), T = 4n/(1+n)^2 per half of unpolarized
    light, the walk-off of Born & Wolf ch. 15)."""
    pytest.importorskip("elli")
    no, ne = 1.65834, 1.48613
    c = [math.sqrt(0.5), 0.0, math.sqrt(0.5)]
    req = {"id": "c", "normal": [0, 0, 1], "media": {"incident": {"type": "isotropic", "n": 1.0},
           "transmitted": {"type": "uniaxial", "n_o": no, "n_e": ne, "optic_axis": c}},
           "incident": {"wave_normal": [0, 0, -1], "stokes": [1, 0, 0, 0], "e1": [1, 0, 0]}}
    (ans,) = ask(PYELLI, [req])
    w = {x["mode"] if x["kind"] == "transmitted" else "r": x for x in ans["waves"]}
    n_th = 1 / math.sqrt(0.5 / no ** 2 + 0.5 / ne ** 2)
    assert abs(w["o"]["n"] - no) < 1e-13 and abs(w["e"]["n"] - n_th) < 1e-13
    for mode, n in (("o", no), ("e", n_th)):
        assert abs(w[mode]["power"] - 0.5 * 4 * n / (1 + n) ** 2) < 1e-13
    walk = math.atan((no / ne) ** 2) - math.radians(45)  # tan(ray angle) = (n_o/n_e)^2 tan 45 deg
    ray = np.array(w["e"]["ray"])
    assert abs(math.acos(-ray[2]) - walk) < 1e-12
    assert abs(w["r"]["power"] - 0.5 * (((no - 1) / (no + 1)) ** 2 + ((n_th - 1) / (n_th + 1)) ** 2)) < 1e-13


@pytest.mark.parametrize("model", [MITSUBA, PYELLI], ids=["mitsuba", "pyelli"])
def test_adapter_protocol_behaviour(model):
    """Version answer, an invalid request named, an anisotropic incidence unsupported, bad arguments refused."""
    if model is PYELLI:
        pytest.importorskip("elli")
    bad = {"id": "bad", "media": {}, "incident": {}}
    aniso_in = {"id": "aniso", "normal": [0, 0, 1],
                "media": {"incident": {"type": "uniaxial", "n_o": 1.6, "n_e": 1.5, "optic_axis": [1, 0, 0]},
                          "transmitted": {"type": "isotropic", "n": 1.0}},
                "incident": {"wave_normal": [0, 0, -1], "mode": "o"}}
    v, b, a = ask(model, [{"id": "v", "version_info": True}, bad, aniso_in])
    assert v["protocol"] == 1 and v["model"] in ("mitsuba-fresnel", "pyelli") and v["version"]
    assert b["error"]["code"] == "invalid_request" and "normal" in b["error"]["message"]
    assert a["error"]["code"] == "unsupported"
    p = subprocess.run(model + ["--frobnicate"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 2 and p.stderr.startswith("error:") and "Traceback" not in p.stderr
