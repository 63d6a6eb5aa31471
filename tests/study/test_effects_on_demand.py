"""Effects on demand: for a scene WITHOUT an effect, the kernel that skips the
effect's work gives the same image as the kernel that does it, statistically.

Each pair is two renders with independent seeds; the test is block-wise: the image is cut
into 4x4 pixel blocks and in each block the pixel differences give a one-sample Student t
statistic of the difference of the two estimators (15 degrees of freedom), for R, G, B and
the luminance S0. Under "same image" every |t| stays below the Bonferroni bound of a
family-wise false-alarm rate of 1e-3; a global z of the mean luminance difference over all
pixels must stay below 4.5. ``test_block_test_detects_a_real_effect`` shows the same test
rejects when the effect is present (calcite vs its isotropic twin), so a pass is not
vacuous.

Pairs (full kernel vs reduced kernel, on a scene that lacks the effect):

* anisotropic solver: glass rhomb declared uniaxial with n_o = n_e (the local model's
  anisotropic branch: eigenwaves, modes) vs the same glass as isotropic (closed-form
  Fresnel branch);
* one wavelength per path: a constant-index glass traced with dispersion forced on
  (hero-wavelength kernel) vs off (four wavelengths share each path);
* Stokes algebra: a furnace (closed box of equal unpolarized emitters, where Kirchhoff
  makes the radiance unpolarized and equal to the emission everywhere) traced with
  Mueller matrices vs scalar powers; also compared with the closed form (emission 1);
* absorption: a glass with an all-zero absorption table (Beer-Lambert work per segment)
  vs the same glass with no table (skipped).

Thin plates: the crystal tracer does not trace plates (renderer/world.py refuses them;
coherent plates are the thin-plate model's, renderer/thinplate.py, which has no reduced
kernel), so there is no thin-plate kernel to skip; no test here.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from study_scenes import (as_degenerate_uniaxial, bundled, constant_index, furnace,
                          with_material, zero_absorption)

W, H, SPP, DEPTH = 48, 44, 192, 8
FAMILY_ALPHA = 1e-3


def same_image_statistics(a: np.ndarray, b: np.ndarray):
    """(max |t| over blocks and channels, its Bonferroni bound, global z of the luminance)."""
    from crystalbox.study.metrics import block_t_statistics

    ts = [block_t_statistics(a[..., c], b[..., c]) for c in (0, 1, 2, 3)]
    n = sum(len(t) for t in ts)
    bound = stats.t.ppf(1 - FAMILY_ALPHA / (2 * n), df=15)
    d = (a[..., 3] - b[..., 3]).ravel()
    z = d.mean() / (d.std(ddof=1) / np.sqrt(d.size))
    return max(float(np.max(np.abs(t))) for t in ts), float(bound), float(z)


def assert_same_image(a, b, what):
    tmax, bound, z = same_image_statistics(a, b)
    assert tmax < bound, f"{what}: a block differs, max |t| = {tmax:.2f} >= {bound:.2f}"
    assert abs(z) < 4.5, f"{what}: mean luminance differs, z = {z:.2f}"


def _render(rs, st, seed, spp=SPP):
    from crystalbox.renderer.render import render

    img, meta = render(rs, st, spp=spp, seed=seed)
    return img, meta


@pytest.fixture(scope="module")
def glass():
    rs, st = bundled("calcite_box_glass", W, H, zoom=2.5)
    return rs, replace(st, max_depth=DEPTH)


@pytest.mark.slow
def test_isotropic_branch_matches_anisotropic_solver_on_glass(glass):
    from crystalbox.optics import load_material

    rs, st = glass
    reduced, _ = _render(rs, st, seed=11)
    full, meta = _render(with_material(rs, as_degenerate_uniaxial(load_material("bk7"))), st,
                         seed=12)
    assert meta["paths_lost"] <= 1e-4 * W * H * SPP
    assert_same_image(full, reduced, "uniaxial n_o = n_e vs isotropic")


@pytest.mark.slow
def test_shared_wavelengths_match_hero_kernel_without_dispersion(glass):
    from crystalbox.optics import load_material

    rs, st = glass
    rs = with_material(rs, constant_index(load_material("bk7")))
    assert not rs.dispersive
    full, _ = _render(rs, replace(st, dispersion=True), seed=21)
    reduced, _ = _render(rs, replace(st, dispersion=False), seed=22)
    assert_same_image(full, reduced, "hero wavelength vs shared wavelengths")


@pytest.mark.slow
def test_scalar_powers_match_stokes_in_a_furnace():
    rs = furnace("bk7", W=32, H=32)
    _, st = bundled("calcite_box_glass", 8, 8)
    st = replace(st, max_depth=40)
    full, mf = _render(rs, st, seed=31, spp=256)
    reduced, mr = _render(rs, replace(st, polarization=False), seed=32, spp=256)
    assert_same_image(full, reduced, "Stokes vs scalar in a furnace")
    # and both are the closed form: radiance 1 everywhere, whose luminance on the fixed set
    # is the trapezoid rule of ybar over its wavelengths (1.0021 for 21 over 380-780 nm; the
    # whole-set estimator's noise is small enough to tell it from 1)
    from crystalbox.renderer.spectral import cie1931_table

    wl = st.spectral.fixed_wavelengths()
    y_closed = float(np.trapezoid(cie1931_table(wl)[1], wl)) if st.spectral.mode == "fixed" \
        else 1.0
    for img, meta in ((full, mf), (reduced, mr)):
        lost = (meta["paths_truncated_at_max_depth"] + meta["paths_lost"]) / (32 * 32 * 256)
        y = img[..., 3].mean()
        se = img[..., 3].std(ddof=1) / np.sqrt(32 * 32)
        assert abs(y - y_closed) < 5 * se + lost, (y, y_closed, se, lost)


@pytest.mark.slow
def test_lossless_kernel_matches_zero_absorption(glass):
    from crystalbox.optics import load_material

    rs, st = glass
    bk7 = load_material("bk7")
    full, _ = _render(with_material(rs, zero_absorption(bk7)), st, seed=41)
    reduced, _ = _render(with_material(rs, bk7), st, seed=42)
    assert_same_image(full, reduced, "zero absorption vs lossless")


@pytest.mark.slow
def test_block_test_detects_a_real_effect():
    """The same statistics reject when the scene has the effect: calcite vs the study's
    birefringence-off approximation (isotropic with n_o)."""
    from crystalbox.study.core import without_birefringence

    rs, st = bundled("calcite_box", W, H, zoom=2.5)
    st = replace(st, max_depth=DEPTH)
    a, _ = _render(rs, st, seed=51, spp=4 * SPP)
    b, _ = _render(without_birefringence(rs), st, seed=52, spp=4 * SPP)
    tmax, bound, _ = same_image_statistics(a, b)
    assert tmax > bound, f"birefringence not detected: max |t| {tmax:.2f} < {bound:.2f}"


def test_block_statistics_against_scipy():
    """block_t_statistics equals scipy's one-sample t test on each block's differences."""
    from crystalbox.study.metrics import block_t_statistics

    rng = np.random.default_rng(0)
    a = rng.normal(size=(9, 13))
    b = rng.normal(0.3, 2.0, size=(9, 13))
    t = block_t_statistics(a, b, block=4)
    ref = [stats.ttest_1samp((a - b)[i:i + 4, j:j + 4].ravel(), 0.0).statistic
           for i in (0, 4) for j in (0, 4, 8)]
    np.testing.assert_allclose(t, ref, rtol=1e-12)


def test_forced_off_effect_is_an_approximation_in_the_metadata():
    """A present effect the study switches off is recorded as an approximation in the
    render's own metadata; an absent one is not."""
    from crystalbox.study.core import _effects_meta, _timed_render, effect_switch, prepare

    _, rs, st, _, eff = prepare("calcite_box", (8, 8))
    d = _effects_meta(eff, ("birefringence", "conical_refraction"))
    assert d["approximations"] == ["birefringence"]  # conical refraction is absent: no approx.
    assert d["conical_refraction"]["approximation"] is False
    rs_off, st_off, _ = effect_switch("birefringence", rs, st)
    _, metas, _, _, _ = _timed_render(rs_off, st_off, 2, 0, effects=d)
    for meta in metas:
        assert meta["effects"]["approximations"] == ["birefringence"]
        assert meta["effects"]["birefringence"]["on"] is False
        assert meta["effects"]["birefringence"]["approximation"] is True
