"""Polarizer sheets and area lamps against Malus's law.

A white area lamp seen through a polarizer (axis along world x) and an analyzer at 60 deg:
S0 = (1/2) cos^2(60 deg) Y_lamp, and the light leaves along the analyzer's axis:
S1/S0 = cos(2 psi), S2/S0 = sin(2 psi) on the output basis (e1 = image right, e2 = image up
at the centre). Crossed sheets with extinction x transmit x Y_lamp (each passes the other's
axis component with x).
"""
from __future__ import annotations

import math

import numpy as np

import crystalbox  # noqa: F401


def _scene(angle2_deg, extinction=0.0):
    from crystalbox.camera import Camera
    from crystalbox.renderer.world import PolarizerSheet, RenderScene, Surface

    lamp = Surface("lamp", np.array([-50.0, -50.0, -100.0]), np.array([100.0, 0, 0]),
                   np.array([0, 100.0, 0]), spectrum="D65")
    assert lamp.normal[2] > 0  # emits up, towards the camera
    sheets = []
    for z, ang in ((-40.0, 0.0), (-20.0, angle2_deg)):
        a = math.radians(ang)
        sheets.append(PolarizerSheet(f"p{ang}", np.array([-30.0, -30.0, z]), np.array([60.0, 0, 0]),
                                     np.array([0, 60.0, 0]), np.array([math.cos(a), math.sin(a), 0]),
                                     extinction))
    # camera above looking down, image right = world x, image up = world y
    cam = Camera.looking_at(8, 8, 5.0, (0.0, 0.0, 50.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    return RenderScene([], [lamp], cam, polarizers=sheets)


def test_malus_law_and_output_polarization():
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings

    st = TraceSettings(max_depth=4)
    rs = _scene(60.0)
    img, _ = render(rs, st, spp=64, seed=0)
    bare = _scene(60.0)
    bare.polarizers = []
    ref, _ = render(bare, st, spp=64, seed=0)
    Y = ref[..., 3].mean()
    S0, S1, S2, S3 = (img[..., k].mean() for k in (3, 4, 5, 6))
    np.testing.assert_allclose(S0 / Y, 0.5 * math.cos(math.radians(60)) ** 2, rtol=1e-4)
    # the camera looks down: image up = world +y; e2 = k x e1 with k = +z (towards the camera)
    np.testing.assert_allclose(S1 / S0, math.cos(math.radians(120)), atol=1e-4)
    np.testing.assert_allclose(S2 / S0, math.sin(math.radians(120)), atol=1e-4)
    assert abs(S3) < 1e-6


def test_crossed_polarizers_leak_the_extinction():
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings

    st = TraceSettings(max_depth=4)
    img, _ = render(_scene(90.0, extinction=1e-3), st, spp=16, seed=0)
    bare = _scene(90.0)
    bare.polarizers = []
    ref, _ = render(bare, st, spp=16, seed=0)
    np.testing.assert_allclose(img[..., 3].mean() / ref[..., 3].mean(), 1e-3, rtol=1e-3)
