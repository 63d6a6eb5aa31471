"""Furnace test: inside a closed box whose walls all emit the same unpolarized radiance,
a lossless crystal must be invisible (Kirchhoff / radiance conservation), whatever its
medium. The image is compared with the empty box, rendered with another seed, by
t-statistics of the pixel differences over blocks, and the Stokes channels S1-S3 must
vanish within noise. Polarization is carried (the default), so this checks the whole
reciprocal Mueller chain of docs/renderer.md, not just the power bookkeeping.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from renderer_scenes import box_with_crystal

from crystalbox.optics import rotation_matrix


def _blocks_t(D, b=6):
    t = []
    H, W = D.shape
    for i in range(0, H - b + 1, b):
        for j in range(0, W - b + 1, b):
            d = D[i:i + b, j:j + b].ravel()
            s = d.std(ddof=1)
            if s == 0 and d.mean() == 0:
                # the same light exactly (no crystal seen there: the whole fixed set carries
                # no wavelength noise on a uniform emitter)
                t.append(0.0)
                continue
            t.append(d.mean() / (s / np.sqrt(d.size)))
    return np.asarray(t)


@pytest.mark.slow
@pytest.mark.parametrize("material", ["bk7", "calcite", "hypothetical_biaxial"])
def test_lossless_crystal_vanishes_in_a_furnace(material):
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings

    R = rotation_matrix((1.0, 2.0, 3.0), 37.0)  # principal axes off the faces
    rs = box_with_crystal(material, R)
    empty = box_with_crystal(material, R)
    empty.crystals = []
    st = TraceSettings(max_depth=40)
    img, meta = render(rs, st, spp=128, seed=1)
    ref, _ = render(empty, st, spp=128, seed=2)
    # paths trapped by total internal reflection beyond 40 events would darken it
    assert meta["paths_truncated_at_max_depth"] <= 5
    # numerical leaks at edges (medium bookkeeping vs geometry) are dropped: must be rare
    assert meta["paths_lost"] <= 1e-4 * img.shape[0] * img.shape[1] * 128
    D = img[..., 3] - ref[..., 3]
    t = _blocks_t(D)
    bound = stats.t.ppf(1 - 0.001 / (2 * len(t)), df=35)
    assert np.max(np.abs(t)) < bound, (material, np.max(np.abs(t)))
    n = D.size
    assert abs(D.mean()) < 5 * D.std(ddof=1) / np.sqrt(n)
    # the light stays unpolarized on average: S1..S3 (luminance units) vanish
    for k in (4, 5, 6):
        s = img[..., k]
        assert abs(s.mean()) < 5 * s.std(ddof=1) / np.sqrt(n) + 1e-4, (material, k, s.mean())
