"""The tracer's variance reduction (docs/renderer.md, "Variance reduction") is unbiased,
deterministic, and keeps the pass-spread error estimate honest.

* Bias: the paper's scene seen through the rhomb (a narrow camera on it), the estimator with
  every technique off against each technique alone and all of them combined, at independent
  seeds: per 4 x 4 block and channel, the z score of the mean difference (the variance of
  each image from the spread of its passes) stays inside the two-sided 0.1 % Bonferroni
  bound, as in test_twin.py.
* The stratified sampler: the first 2^m points of a pixel within a pass form a (0, m, 2)-net
  in pixel x, y (each elementary interval of area 2^-m holds one point: the definition of
  the Sobol' net) and the wavelength coordinate is stratified into 2^m strata; every
  coordinate is uniform over pixels.
* Determinism: a pass is a pure function of (seed, pass index): the same in any order and
  from a fresh tracer; another seed gives another image.
* ``--target-error`` on the combined estimator: the estimate from the spread of the passes
  matches the error against a reference within 20 %.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

import crystalbox  # noqa: F401
from crystalbox.study.variants import VARIANCE_OFF


def _zoomed_paper_scene(W=32, H=28):
    """calcite_box with a narrow camera on the rhomb (most pixels see through it)."""
    from renderer_scenes import small_bundled

    from crystalbox.camera import Camera

    rs, st, _, _ = small_bundled("calcite_box", W, H)
    rs.camera = Camera.looking_at(W, H, 24.0, position=(0.0, -72.0, 100.0),
                                  target=(0.0, 0.0, 11.0))
    return rs, st


def _passes(tracer, n_passes, k, seed):
    X = np.stack([tracer.render_pass(p, k, seed) / k for p in range(n_passes)])
    return X.mean(0), X.var(0, ddof=1) / n_passes


def _block_z(a, va, b, vb, blk=4):
    H, W, C = a.shape
    z = []
    for i in range(0, H - blk + 1, blk):
        for j in range(0, W - blk + 1, blk):
            d = (a - b)[i:i + blk, j:j + blk].reshape(-1, C)
            v = (va + vb)[i:i + blk, j:j + blk].reshape(-1, C)
            s = np.sqrt(v.sum(0)) / d.shape[0]
            ok = s > 0
            z.extend((d.mean(0)[ok] / s[ok]).tolist())
    z = np.asarray(z)
    return z, stats.norm.ppf(1 - 0.001 / (2 * len(z)))


@pytest.fixture(scope="module")
def old_estimate():
    from crystalbox.renderer.tracer import Tracer

    rs, st = _zoomed_paper_scene()
    tr = Tracer(rs, replace(st, **VARIANCE_OFF))
    return rs, st, _passes(tr, 16, 64, seed=101)


def _combined():
    from crystalbox.renderer.tracer import TraceSettings

    return TraceSettings().variance_reduction()


@pytest.mark.parametrize("over,gain", [
    ({"all_wavelengths": True}, None),
    ({"spectral_split": 4}, 1.5),
    ({"all_wavelengths": True, "spectral_split": 21}, 10.0),
    ({"split_depth": 3, "split_threshold": 0.2}, None),
    ({"sampler": "stratified"}, None),
    ("combined", 10.0),
], ids=["all_wavelengths", "spectral_split", "both_spectral", "split_rr", "stratified",
        "combined"])
def test_each_technique_agrees_with_the_plain_estimator(old_estimate, over, gain):
    from crystalbox.renderer.tracer import Tracer

    rs, st, (a, va) = old_estimate
    over = _combined() if over == "combined" else dict(VARIANCE_OFF, **over)
    tr = Tracer(rs, replace(st, **over))
    b, vb = _passes(tr, 8, 24, seed=202)
    ch = [0, 1, 2, 3, 4, 5]  # R G B S0 S1 S2 (S3 is zero here up to noise)
    z, bound = _block_z(a[..., ch], va[..., ch], b[..., ch], vb[..., ch])
    assert np.abs(z).max() < bound, (np.abs(z).max(), bound)
    # and overall: the mean colour agrees within 4 standard errors
    m_a, m_b = a[..., :3].mean(), b[..., :3].mean()
    se = np.sqrt(va[..., :3].sum() + vb[..., :3].sum()) / a[..., :3].size
    assert abs(m_a - m_b) < 4 * se, (m_a, m_b, se)
    if gain is not None:
        # what it is for: less noise per sample through the crystal (the wavelength choice
        # dominates there; the texture seen directly is a small part of this view)
        per_sample_a = va[..., :3].mean() * 16 * 64
        per_sample_b = vb[..., :3].mean() * 8 * 24
        assert per_sample_b * gain < per_sample_a, (per_sample_a, per_sample_b)


def test_stratified_points_are_nets_and_uniform():
    from crystalbox.renderer.sampling import stratified_points

    m = 4
    n = 1 << m
    pts = stratified_points(seed=3, pass_index=5, n_pixels=50, spp=n)
    for px in range(50):
        x, y, w = pts[:, px * n:(px + 1) * n]
        for mx in range(m + 1):
            cells = np.floor(x * (1 << mx)).astype(int) * (1 << (m - mx)) + \
                np.floor(y * (1 << (m - mx))).astype(int)
            assert len(set(cells.tolist())) == n, (px, mx)
        assert len(set(np.floor(w * n).astype(int).tolist())) == n
    many = stratified_points(seed=1, pass_index=0, n_pixels=40000, spp=3)
    for d in range(3):
        assert stats.kstest(many[d], "uniform").pvalue > 1e-4
    # another pass: other points (independent scrambles)
    assert not np.array_equal(pts, stratified_points(seed=3, pass_index=6, n_pixels=50, spp=n))


def test_passes_are_pure_functions_of_seed_and_index():
    from crystalbox.renderer.tracer import Tracer

    rs, st = _zoomed_paper_scene(16, 14)
    st = replace(st, **_combined())
    t1 = Tracer(rs, st)
    a3 = t1.render_pass(3, 2, seed=9)
    a1 = t1.render_pass(1, 2, seed=9)
    t2 = Tracer(rs, st)
    b1 = t2.render_pass(1, 2, seed=9)
    b3 = t2.render_pass(3, 2, seed=9)
    assert np.array_equal(a1, b1) and np.array_equal(a3, b3)
    assert not np.array_equal(a1, a3)
    assert not np.array_equal(a1, t2.render_pass(1, 2, seed=10))


def test_target_error_estimate_is_honest_on_the_combined_estimator():
    from crystalbox.renderer.render import render

    rs, st = _zoomed_paper_scene(24, 21)
    st = replace(st, **_combined())
    ref, _ = render(rs, st, spp=768, seed=11, pass_spp=128)
    img, meta = render(rs, st, spp=4096, seed=3, pass_spp=4, target_error=0.03)
    assert meta["stop_reason"] == "target_error" and meta["spp"] < 4096
    est = meta["estimated_relative_rmse"]
    assert est <= 0.03
    Y = img[..., 3], ref[..., 3]
    actual2 = np.mean((Y[0] - Y[1]) ** 2) / np.mean(Y[1]) ** 2
    ref_noise2 = est**2 * meta["spp"] / 768  # the reference's own noise
    actual = np.sqrt(max(actual2 - ref_noise2, 0.0))
    assert 0.8 * est < actual < 1.2 * est, (actual, est, meta["spp"])
