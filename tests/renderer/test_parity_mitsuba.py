"""Parity of the crystal tracer with Mitsuba's own ``path`` integrator on the isotropic twin.

The statistical test: for every pixel the difference D = ours - Mitsuba's has mean
zero if both are unbiased estimators of the same image, whatever the noise. Over a
block of pixels, the t-statistic of D's mean is then ~ N(0, 1) (blocks of 64 pixels);
the test rejects on any |t| beyond a Bonferroni bound, or on a chi-square of all
blocks' t far from its expectation.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from renderer_scenes import small_bundled, zoom_on_crystal


def _mitsuba_path(mi, rs, spp, seed, max_depth):
    from crystalbox.renderer.world import build_mitsuba

    import drjit as dr

    scene, info = build_mitsuba(mi, rs, twin_path=True)
    sensor = mi.load_dict(rs.camera.mitsuba_sensor(mi, spp=spp))
    integ = mi.load_dict({"type": "path", "max_depth": max_depth + 1, "rr_depth": 1000})
    img = mi.render(scene, sensor=sensor, integrator=integ, seed=seed, spp=spp)
    dr.sync_thread()
    del info
    return np.asarray(img, np.float64)


@pytest.mark.slow
def test_isotropic_twin_matches_mitsuba_path(mi):
    from dataclasses import replace

    from crystalbox.renderer import spectral as sp
    from crystalbox.renderer.render import render

    rs, settings, _, _ = small_bundled("calcite_box_glass", 64, 58)
    rs = zoom_on_crystal(rs, 2.5)  # the rhomb fills the view
    # Mitsuba's dielectric has one index: render the twin at n(589.3 nm), continuous wavelengths
    settings = replace(settings, dispersion=False,
                       spectral=sp.SpectralSettings(mode="continuous"), max_depth=12)
    spp = 96
    ours, _ = render(rs, settings, spp=spp, seed=3)
    ref = _mitsuba_path(mi, rs, spp, seed=11, max_depth=settings.max_depth)
    Y_w = np.array([0.2126, 0.7152, 0.0722])
    a = ours[..., :3] @ Y_w
    b = ref[..., :3] @ Y_w
    # global agreement first (a wrong camera or texture orientation fails here)
    assert abs(a.mean() / b.mean() - 1) < 0.02, (a.mean(), b.mean())
    D = a - b
    H, W = D.shape
    t = []
    for i in range(0, H - 7, 8):
        for j in range(0, W - 7, 8):
            d = D[i:i + 8, j:j + 8].ravel()
            s = d.std(ddof=1)
            if s == 0:  # e.g. a black block in both
                assert np.all(d == 0)
                continue
            t.append(d.mean() / (s / np.sqrt(d.size)))
    t = np.asarray(t)
    bound = stats.t.ppf(1 - 0.001 / (2 * len(t)), df=63)
    assert np.max(np.abs(t)) < bound, (np.max(np.abs(t)), bound)
    chi2 = float(np.sum(t**2))
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], df=len(t))
    assert lo * 0.9 < chi2 < hi * 1.2, (chi2, lo, hi)
    # and per colour channel, globally
    for c in range(3):
        assert abs(ours[..., c].mean() / ref[..., c].mean() - 1) < 0.03
