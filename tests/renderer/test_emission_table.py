"""The fixed set's light per texel (renderer/branching.py, ``_emission_table``) is the light
the emitters themselves give: a pass of the paper's scene (a textured floor, black walls,
the rhomb) with the table equals, to float32 rounding, the same pass evaluated by Mitsuba's
emitters at each lane's own (u, v) and every wavelength of the set."""
from __future__ import annotations

import numpy as np

import crystalbox  # noqa: F401


def test_tabulated_light_is_the_emitters_light():
    from crystalbox.renderer.tracer import Tracer
    from renderer_scenes import small_bundled

    rs, st, _, _ = small_bundled("calcite_box", 40, 36)
    tr = Tracer(rs, st)
    assert tr._emission is not None  # the floor's texture and the black walls are tabulated
    table = tr.render_pass(0, 3, seed=4)
    tr._emission = None  # the emitters evaluated per lane, four wavelengths at a time
    direct = tr.render_pass(0, 3, seed=4)
    assert np.abs(direct[..., :3]).sum() > 0
    np.testing.assert_allclose(table, direct, rtol=1e-6, atol=1e-7 * np.abs(direct).max())
