"""The tracer can run the local model in float64 (its kernels stay in float32): the image agrees with
the float32 one to the float32 solve's rounding, and the float64 path really runs."""
import dataclasses

import numpy as np

import crystalbox  # noqa: F401


def test_float64_local_model_in_the_tracer():
    from crystalbox.renderer.settings import settings_from_scene
    from crystalbox.renderer.render import render
    from crystalbox.scenes.loader import load_scene

    rs, st, _, _ = settings_from_scene(load_scene("calcite_box"))
    rs.camera = rs.camera.resized(48, 44)
    a, ma = render(rs, dataclasses.replace(st, precision="float32"), spp=16, seed=1)
    b, mb = render(rs, dataclasses.replace(st, precision="float64"), spp=16, seed=1)
    assert mb["settings"]["precision"] == "float64"
    d = np.abs(a[..., :3] - b[..., :3])
    # same random numbers, so the same paths except where a float32 rounding flips a choice
    assert np.mean(d > 1e-3) < 0.02
    assert d.max() > 0  # not the same code
