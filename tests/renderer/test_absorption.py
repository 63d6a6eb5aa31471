"""Absorption per mode (pleochroism) against Beer-Lambert.

A uniaxial plate (thickness h, optic axis in the plate along x) over a lamp, seen from
above through an analyzer: with the analyzer along x only the e-wave (E along the axis)
reaches the camera, along y only the o-wave. Their transmittance relative to the same
scene without absorption is exp(-alpha_e h) and exp(-alpha_o h) (multiple internal
reflections, ~R^2 = 0.3 %, change this by less than 0.2 %).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import crystalbox  # noqa: F401


def _render(absorbing: bool, analyzer_deg: float):
    from crystalbox.camera import Camera
    from crystalbox.optics import Medium, axes_from_optic_axis, material_from_dict
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings
    from crystalbox.renderer.world import Crystal, PolarizerSheet, RenderScene, Surface
    from crystalbox.scenes.geometry import box_polyhedron

    doc = {"kind": "uniaxial", "index": {"o": {"n": 1.66}, "e": {"n": 1.49}}}
    if absorbing:
        doc["absorption"] = {"wavelength_nm": [360.0, 830.0], "o": [0.05, 0.05], "e": [0.2, 0.2]}
    med = Medium(material_from_dict(doc), axes_from_optic_axis((1.0, 0.0, 0.0)))
    plate = box_polyhedron((100.0, 100.0, 5.0))
    tris, _ = plate.triangulate()
    lamp = Surface("lamp", np.array([-60.0, -60.0, -50.0]), np.array([120.0, 0, 0]),
                   np.array([0, 120.0, 0]), spectrum="E")
    a = math.radians(analyzer_deg)
    sheet = PolarizerSheet("analyzer", np.array([-40.0, -40.0, 20.0]), np.array([80.0, 0, 0]),
                           np.array([0, 80.0, 0]), np.array([math.cos(a), math.sin(a), 0.0]))
    cam = Camera.looking_at(8, 8, 2.0, (0.0, 0.0, 200.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    rs = RenderScene([Crystal("plate", plate.vertices, tris, med)], [lamp], cam, polarizers=[sheet])
    img, _ = render(rs, TraceSettings(max_depth=12), spp=256, seed=4)
    return img[..., 3].mean()


@pytest.mark.parametrize("analyzer_deg, alpha", [(0.0, 0.2), (90.0, 0.05)])
def test_mode_absorption_follows_beer_lambert(analyzer_deg, alpha):
    ratio = _render(True, analyzer_deg) / _render(False, analyzer_deg)
    np.testing.assert_allclose(ratio, math.exp(-alpha * 5.0), rtol=4e-3)
