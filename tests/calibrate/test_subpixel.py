"""The simulator's pixel integration: multi-jittered sub-pixel samples.

Truth from closed forms: a straight edge at a known place covers a known share of a pixel.
"""
import numpy as np
import pytest

from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, subpixel_offsets


@pytest.mark.parametrize("s", [1, 2, 3, 4])
def test_one_sample_per_stratum_and_per_sub_column(s):
    ox, oy = subpixel_offsets(20, 30, s, (5, 1))
    assert ox.shape == oy.shape == (20, 30, s * s)
    assert (np.abs(ox) < 0.5).all() and (np.abs(oy) < 0.5).all()
    fx, fy = ox + 0.5, oy + 0.5
    strata = np.sort(np.floor(fx * s) * s + np.floor(fy * s), axis=-1)
    assert (strata == np.arange(s * s)).all()
    for f in (fx, fy):
        assert (np.sort(np.floor(f * s * s), axis=-1) == np.arange(s * s)).all()
    # the pattern differs from pixel to pixel
    assert len(np.unique(ox[..., 0])) > 0.9 * ox[..., 0].size


@pytest.mark.parametrize("s", [2, 3])
def test_an_axis_aligned_edge_covers_its_area_on_average(s):
    """An edge along the pixel columns at phase p covers p of every pixel: the regular grid
    misses that by the same step in every pixel (why it is not used); the jittered samples
    are right on average, each pixel off by at most one sub-column (1/s²)."""
    H, W = 100, 100
    ox, _ = subpixel_offsets(H, W, s, (11, 1))
    reg, _ = subpixel_offsets(H, W, s)
    for p in (0.1, 0.37, 0.62, 0.9):
        cover = (ox + 0.5 < p).mean(-1)
        # one sample per sub-column: only the sub-column holding the edge is in doubt
        assert np.abs(cover - p).max() <= 1.0 / s ** 2 + 1e-12
        # unbiased: the mean over 10^4 pixels is within 5 standard errors (sd <= 1/(2 s²))
        assert abs(cover.mean() - p) < 5 * 0.5 / s ** 2 / np.sqrt(H * W)
        assert abs((reg + 0.5 < p).mean(-1).mean() - p) > 0.02   # the staircase


def test_same_seed_same_photo():
    st = PhotoSettings(width=64, height=48, supersample=2)
    a = simulate_shots(seed=4, settings=st, shots=("bare",))["bare"]["mosaic"]
    b = simulate_shots(seed=4, settings=st, shots=("bare",))["bare"]["mosaic"]
    c = simulate_shots(seed=5, settings=st, shots=("bare",))["bare"]["mosaic"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    # the seed draws the sub-pixel pattern too: the same camera without noise, another
    # seed, gives another photo, different only along the edges
    quiet = PhotoSettings(width=64, height=48, supersample=2, noise=False)
    s4 = simulate_shots(seed=4, settings=quiet, shots=("bare",))
    s5 = simulate_shots(seed=5, settings=quiet, camera=s4["camera"], shots=("bare",))
    a, b = s4["bare"]["signal"], s5["bare"]["signal"]
    d = np.abs(a - b).max(-1) / a.max()
    assert 0 < np.mean(d > 0.01) < 0.2      # the edges of the cells, the sheet and the walls
    assert abs(a.sum() / b.sum() - 1) < 0.01
