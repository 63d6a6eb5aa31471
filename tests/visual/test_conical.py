"""Internal conical refraction (Debelov & Kozlov §4.1) by the forward light tracer.

Independent values: the closed-form ring (visual_measure.conical_ring_expected, the eta
tensor directly: d tan chi = 2.870 mm), the coaxial-disk etendue, the normal-incidence
Fresnel reflectance along the binormal. Mutants (crystal turned off the binormal, n_alpha and
n_gamma exchanged) must fail the ring checks, so the checks can fail.
"""
import math

import numpy as np
import pytest

import crystalbox  # noqa: F401  (sets the LLVM path before drjit)
from crystalbox.errors import UserError
from crystalbox.renderer import lighttrace as lt
from crystalbox.scenes.loader import load_scene
from crystalbox.verify import visual as v

RAYS = 400_000
PX = 96


def test_disk_pair_etendue_limits():
    R = 0.05
    # far apart: two small areas, G -> A1 A2 / h^2
    h = 200.0
    assert lt.disk_pair_etendue(R, h) == pytest.approx((math.pi * R * R) ** 2 / h ** 2, rel=1e-6)
    # touching: every direction of the hemisphere, G -> pi A
    assert lt.disk_pair_etendue(R, 1e-9) == pytest.approx(math.pi * math.pi * R * R, rel=1e-6)
    # one disk much smaller: G = A1 * pi sin^2(theta) with tan(theta) = R2 / h
    r1, r2, h = 1e-4, 1.0, 2.0
    assert lt.disk_pair_etendue(r1, h, r2) == pytest.approx(
        math.pi * r1 * r1 * math.pi * r2 * r2 / (h * h + r2 * r2), rel=1e-6)


def test_non_bench_scene_is_refused_with_the_field():
    sc = load_scene("conoscopy_calcite")
    with pytest.raises(UserError) as e:
        lt.bench_from_scene(sc)
    assert e.value.field is not None


def _render(bench):
    return lt.trace(bench, RAYS, seed=1)


@pytest.fixture(scope="module")
def base():
    sc = load_scene("conical_refraction")
    bench = lt.bench_from_scene(sc, resolution=(PX, PX))
    res = _render(bench)
    return sc, bench, res, v.conical_expected(sc)


@pytest.mark.slow
def test_ring_diameter_offset_double_ring_and_energy(base):
    sc, bench, res, exp = base
    assert exp["diameter_mm"] == pytest.approx(20.0 * math.tan(math.radians(8.17)), rel=2e-3)
    m = v.conical_measure(res.image, res.pixel_mm[0])
    ver = v.conical_verdicts(m, exp)
    assert ver["diameter_ok"], (m["diameter"], exp["diameter_mm"])
    assert ver["azimuth_ok"], (m["centroid"], exp["offset_mm"])
    assert ver["double_ring_ok"], m
    en = v.conical_energy(res.tallies, exp, RAYS, float(sc.lamps[0].scale))
    assert en["ok"], en
    # the hole's power: Monte Carlo over the two disks against the closed form
    assert abs(en["hole_power_rel_error"]) < 1e-3
    # the entry face alone reflects R (binomial noise, 5 sigma)
    R = exp["reflectance_normal"]
    assert abs(en["reflected_entry_fraction"] - R) < 5 * math.sqrt(R * (1 - R) / RAYS) + 1e-4


@pytest.mark.slow
def test_turned_plate_turns_the_ring_by_30_deg(base):
    _, _, res, _ = base
    sc30 = load_scene("conical_refraction_30")
    res30 = _render(lt.bench_from_scene(sc30, resolution=(PX, PX)))
    turn = v.vm.rotation_between(res.image, res30.image, r_max_frac=0.99)
    assert abs(turn - 30.0) <= v.CONICAL_TURN_TOL_DEG, turn
    m30 = v.conical_measure(res30.image, res30.pixel_mm[0])
    assert v.conical_verdicts(m30, v.conical_expected(sc30))["azimuth_ok"], m30["centroid"]


def _ring_checks_pass(bench, exp):
    res = _render(bench)
    try:
        m = v.conical_measure(res.image, res.pixel_mm[0])
    except ValueError:  # no double ring at all
        return False, None
    ver = v.conical_verdicts(m, exp)
    return ver["diameter_ok"] and ver["double_ring_ok"], m


@pytest.mark.slow
@pytest.mark.parametrize("mutant", ["tilted_10deg", "n_alpha_n_gamma_swapped"])
def test_mutants_fail_the_ring_checks(base, mutant):
    _, bench, _, exp = base
    if mutant == "tilted_10deg":
        bad = bench.turned_crystal([0.0, 1.0, 0.0], 10.0)
    else:
        bad = lt.replace(bench, axes=bench.axes[[2, 1, 0]])
    ok, m = _ring_checks_pass(bad, exp)
    assert not ok, m
