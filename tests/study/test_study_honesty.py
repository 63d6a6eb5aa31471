"""The study's numbers are honest.

* Noise of independent samples falls as 1/sqrt(spp): the slope of log(relative RMSE) against log(spp), against an
  independent reference of the same estimator (so no bias), is -0.5 within 0.05 (a Monte
  Carlo estimator's variance is s^2 / spp; the tolerance covers the scatter of seven
  points at 4-256 spp on a ~900-pixel image and the reference's own noise at 1/32 of the
  variance of the last point).
* An effect switched off costs no error where the scene lacks it: the study's squared-bias
  z score (:func:`crystalbox.study.metrics.bias_z`, from the point's own two half-renders
  and the reference's) stays below 4 in absolute value, while the same measurement flags an
  effect that is present (birefringence on calcite_box at 256 spp: z > 6).
* The relative-noise estimate from two half-renders agrees with the actual RMSE against a
  reference of the same estimator (their ratio within 10 %).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from study_scenes import (as_degenerate_uniaxial, bundled, constant_index, furnace,
                          with_material)

W, H, DEPTH = 32, 29, 8


def _reference(rs, st, spp=8192, seed=999):
    from crystalbox.study.core import _timed_render
    from crystalbox.study.metrics import relative_noise

    ref, _, _, _, var = _timed_render(rs, st, spp, seed)
    return ref, var, relative_noise(var, ref)


def _point(rs, st, ref, spp=128, seed=5):
    from crystalbox.study.core import Point, _measure

    pt = Point("effect", "test", "test")
    return _measure(pt, rs, st, spp, seed, ref[0], ref[1], ref[2])


@pytest.fixture(scope="module")
def calcite():
    rs, st = bundled("calcite_box", W, H, zoom=2.5)
    st = replace(st, max_depth=DEPTH)
    return rs, st, _reference(rs, st)


@pytest.mark.slow
def test_noise_falls_as_inverse_sqrt_spp(calcite):
    from crystalbox.study.core import _timed_render
    from crystalbox.study.metrics import relative_rmse

    rs, st, (ref, _, _) = calcite
    # independent samples: stratified ones (the default) fall faster within a pass, which is
    # their purpose; the reference is unbiased either way
    st = replace(st, sampler="independent")
    spps = np.array([4, 8, 16, 32, 64, 128, 256])
    err = []
    for i, s in enumerate(spps):
        img, _, _, _, _ = _timed_render(rs, st, int(s), seed=10 + i)
        err.append(relative_rmse(img, ref))
    slope = np.polyfit(np.log(spps), np.log(err), 1)[0]
    assert abs(slope + 0.5) < 0.05, f"log RMSE vs log spp slope {slope:.3f}, expected -0.5"


@pytest.mark.slow
def test_noise_estimate_matches_rmse_against_unbiased_reference(calcite):
    rs, st, ref = calcite
    pt = _point(rs, st, ref, spp=128)
    expected = np.sqrt(pt.noise**2 + ref[2] ** 2)
    assert abs(pt.rel_rmse / expected - 1) < 0.10, (pt.rel_rmse, pt.noise, ref[2])


@pytest.mark.slow
def test_bias_flags_a_present_effect(calcite):
    from crystalbox.study.core import effect_switch

    rs, st, ref = calcite
    rs_off, st_off, _ = effect_switch("birefringence", rs, st)
    pt = _point(rs_off, st_off, ref, spp=256)
    assert pt.bias_z > 6, f"birefringence off on calcite not flagged: bias z {pt.bias_z:.2f}"


@pytest.mark.slow
def test_birefringence_off_costs_nothing_without_birefringence():
    """Glass declared uniaxial with n_o = n_e: the study's birefringence switch (isotropic
    with n_o) changes the kernel, not the physics."""
    from crystalbox.optics import load_material
    from crystalbox.study.core import effect_switch

    rs, st = bundled("calcite_box_glass", W, H, zoom=2.5)
    st = replace(st, max_depth=DEPTH)
    rs = with_material(rs, as_degenerate_uniaxial(load_material("bk7")))
    ref = _reference(rs, st, spp=4096)
    rs_off, st_off, _ = effect_switch("birefringence", rs, st)
    assert not rs_off.anisotropic
    pt = _point(rs_off, st_off, ref)
    assert abs(pt.bias_z) < 4, f"bias z {pt.bias_z:.2f} (rel RMSE {pt.rel_rmse:.4f}, noise {pt.noise:.4f})"


@pytest.mark.slow
def test_dispersion_off_costs_nothing_without_dispersion():
    from crystalbox.optics import load_material
    from crystalbox.study.core import effect_switch

    rs, st = bundled("calcite_box_glass", W, H, zoom=2.5)
    st = replace(st, max_depth=DEPTH, dispersion=True)  # the hero-wavelength kernel
    rs = with_material(rs, constant_index(load_material("bk7")))
    ref = _reference(rs, st, spp=4096)
    rs_off, st_off, _ = effect_switch("dispersion", rs, st)
    pt = _point(rs_off, st_off, ref)
    assert abs(pt.bias_z) < 4, f"bias z {pt.bias_z:.2f}"


@pytest.mark.slow
def test_polarization_off_costs_nothing_in_a_furnace():
    from crystalbox.study.core import effect_switch

    rs = furnace("bk7", W=24, H=24)
    _, st = bundled("calcite_box_glass", 8, 8)
    st = replace(st, max_depth=40)
    ref = _reference(rs, st, spp=4096)
    rs_off, st_off, _ = effect_switch("polarization", rs, st)
    pt = _point(rs_off, st_off, ref)
    assert abs(pt.bias_z) < 4, f"bias z {pt.bias_z:.2f}"
