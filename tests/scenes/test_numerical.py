"""data/scenes/numerical_tests.toml: generated, loadable, with published numbers."""
import math

import pytest
import tomllib

import crystalbox  # noqa: F401
from crystalbox.scenes import numerical as N


def test_committed_file_is_the_generator_output():
    text = N.default_path().read_text()
    assert tomllib.loads(text) == tomllib.loads(__import__("tomli_w").dumps(N.build()))


def test_expected_values_match_published_numbers():
    # the figures as usually quoted: glass 1.5 at 45 deg R_s = 0.092013, R_p = 0.008466;
    # R_s = 0.1479 at Brewster's angle 56.31 deg; calcite walk-off 6.232 deg at 45 deg
    rs, rp = N.fresnel_rs_rp(1.0, 1.5, 45.0)
    assert rs == pytest.approx(0.092013, abs=1e-6) and rp == pytest.approx(0.008466, abs=1e-6)
    tb = math.degrees(math.atan(1.5))
    assert tb == pytest.approx(56.31, abs=0.01)
    assert N.fresnel_rs_rp(1.0, 1.5, tb)[0] == pytest.approx(0.1479, abs=1e-4)
    assert N.fresnel_rs_rp(1.0, 1.5, tb)[1] == pytest.approx(0.0, abs=1e-15)
    assert N.walk_off_deg(1.65834, 1.48613, 45.0) == pytest.approx(6.232, abs=1e-3)
    # maximum walk-off 6.270 deg at 41.87 deg
    best = max((N.walk_off_deg(1.65834, 1.48613, a / 100), a / 100) for a in range(3000, 5000))
    assert best[0] == pytest.approx(6.270, abs=1e-3) and best[1] == pytest.approx(41.87, abs=0.02)


def test_tests_are_well_formed_protocol_requests():
    tests = N.load_numerical_tests()
    sections = {t["section"] for t in tests}
    assert sections == {"3.1", "3.2", "3.3"}
    for t in tests:
        reqs = t.get("requests") or [s["request"] for s in t["steps"]]
        for r in reqs:
            assert set(r) >= {"id", "wavelength_nm", "normal", "media", "incident"}
            wn = r["incident"]["wave_normal"]
            if isinstance(wn, list):
                assert sum(a * b for a, b in zip(wn, r["normal"])) < 0  # into the interface
                assert math.isclose(sum(a * a for a in wn), 1.0, rel_tol=1e-12)
