"""Effects on demand: where a scene lacks an effect, the reduced kernel gives the
same image as the full one, statistically (block t-statistics of the differences).

A crystal of constant indices does not disperse: tracing it with the hero-wavelength
kernel (dispersion on: one wavelength per path after the first crystal interface) and with
the shared-wavelength kernel (four per path) must agree.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from renderer_scenes import small_bundled, zoom_on_crystal


@pytest.mark.slow
def test_hero_wavelength_kernel_matches_shared_wavelengths_without_dispersion():
    from crystalbox.optics import Medium, load_material
    from crystalbox.renderer.render import render

    rs, st, _, _ = small_bundled("calcite_box", 48, 44)
    rs = zoom_on_crystal(rs, 2.5)
    rs.crystals[0].medium = Medium(load_material("aragonite"), rs.crystals[0].medium.axes)
    full, _ = render(rs, replace(st, dispersion=True, max_depth=8), spp=128, seed=1)
    reduced, _ = render(rs, replace(st, dispersion=False, max_depth=8), spp=128, seed=2)
    D = full[..., 3] - reduced[..., 3]
    t = []
    for i in range(0, 44 - 3, 4):
        for j in range(0, 48 - 3, 4):
            d = D[i:i + 4, j:j + 4].ravel()
            if d.std() > 0:
                t.append(d.mean() / (d.std(ddof=1) / 4))
    t = np.asarray(t)
    assert np.max(np.abs(t)) < stats.t.ppf(1 - 0.001 / (2 * len(t)), df=15)
    assert abs(full[..., 3].mean() / reduced[..., 3].mean() - 1) < 0.01
