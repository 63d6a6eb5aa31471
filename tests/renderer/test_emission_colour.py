"""An RGB-textured emitter, seen directly, renders as its own linear sRGB colour.

The box walls are RGB textures spectrally upsampled by Mitsuba; the image is formed through the CIE
1931 observer back to linear sRGB. The round trip must return the texture's colour: with continuous
spectral sampling within Monte Carlo noise, with the paper's 21 fixed samples within their quadrature
error. (A bitmap emitter without Mitsuba's D65 factor returns grey 0.5 as (0.60, 0.48, 0.45).)
"""
import numpy as np
import pytest

import crystalbox  # noqa: F401
from crystalbox.camera import Camera, centred_intrinsics
from crystalbox.renderer import spectral as sp
from crystalbox.renderer.render import render
from crystalbox.renderer.tracer import TraceSettings
from crystalbox.renderer.world import RenderScene, Surface


@pytest.mark.parametrize("rgb", [(0.5, 0.5, 0.5), (0.6, 0.3, 0.1), (0.1, 0.4, 0.2)])
@pytest.mark.parametrize("mode,tol", [("continuous", 0.01), ("fixed", 0.03)])
def test_rgb_texture_round_trip(rgb, mode, tol):
    tex = np.ones((2, 2, 3), np.float32) * np.array(rgb, np.float32)
    wall = Surface("floor", np.array([-10.0, -10, 0]), np.array([20.0, 0, 0]), np.array([0, 20.0, 0]),
                   texture=tex)
    cam = Camera.at(8, 8, centred_intrinsics(8, 8, 8.0), np.diag([1.0, -1, -1]), [0, 0, 10.0])
    img, _ = render(RenderScene([], [wall], cam), TraceSettings(spectral=sp.SpectralSettings(mode=mode)),
                    spp=128, seed=1)
    got = img[..., :3].mean((0, 1))
    np.testing.assert_allclose(got, rgb, rtol=tol, atol=0.003)
