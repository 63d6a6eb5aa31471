"""Birefringent doubling through the top face of a calcite rhomb.

Looking straight down through the top face (normal incidence, near-orthographic camera)
at a fine random texture, the image is the sum of the o-image and the e-image, shifted
on the floor by ``d = h tan(walk-off)`` along the projection of the optic axis, with
``tan theta_ray = (n_o/n_e)^2 tan theta_wave`` (Born & Wolf §15.3.3), theta_wave = angle
between the wave normal (the face normal) and the optic axis (44.6 deg for a cleavage
face), h the rhomb's thickness. The two shifts are measured by cross-correlating the
rendered image with the image of the bare texture.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from renderer_scenes import xcorr_peaks


@pytest.mark.slow
def test_texture_doubling_matches_walk_off():
    from crystalbox.camera import Camera
    from crystalbox.renderer import spectral as sp
    from crystalbox.optics import Medium, axes_from_optic_axis, load_material
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings
    from crystalbox.renderer.world import Crystal, RenderScene, Surface
    from crystalbox.scenes.geometry import rhombohedron

    poly, c = rhombohedron((40.0, 32.0, 22.0))
    tris, _ = poly.triangulate()
    V = poly.vertices + np.array([0.0, 0.0, 0.01])
    h = V[:, 2].max() - V[:, 2].min()
    top = poly.faces[poly.face_index("top")]
    centre = V[list(top)].mean(axis=0)
    calcite = Medium(load_material("calcite"), axes_from_optic_axis(c))
    rng = np.random.default_rng(0)
    L = 120.0  # floor 120 mm square, 0.25 mm texels of random grey
    tex = rng.uniform(0.05, 1.0, (480, 480, 1)).repeat(3, axis=2).astype(np.float32)
    floor = Surface("floor", np.array([-L / 2, -L / 2, 0.0]), np.array([L, 0, 0]),
                    np.array([0, L, 0]), texture=tex)
    W = 112
    span = 16.0  # mm seen across, at the floor, from 1500 mm
    cam = Camera.looking_at(W, W, math.degrees(2 * math.atan(span / 2 / 1500.0)),
                            position=(centre[0], centre[1], 1500.0),
                            target=(centre[0], centre[1], 0.0), up=(0.0, 1.0, 0.0))
    st = TraceSettings(max_depth=6, spectral=sp.SpectralSettings(mode="fixed", wavelengths_nm=(589.3,)))
    with_crystal, _ = render(RenderScene([Crystal("rhomb", V, tris, calcite)], [floor], cam),
                             st, spp=16, seed=1)
    bare, _ = render(RenderScene([], [floor], cam), st, spp=4, seed=2)
    # cross-correlation peaks, sub-pixel-refined by a parabola along each axis
    xc, (p1, p2), (r1, r2) = xcorr_peaks(with_crystal[..., 3], bare[..., 3], 2)
    # the two peaks are the two images: similar heights (each about half the light)
    assert xc[p2] > 0.5 * xc[p1]
    sep_px = np.array([p2[1] - p1[1], p2[0] - p1[0]], float)  # (x, y) in pixels
    # prediction at 589.3 nm
    n_o, _, n_e = (float(x) for x in load_material("calcite").principal_indices(589.3))
    theta_wave = math.acos(abs(c[2]))
    walk = math.atan((n_o / n_e) ** 2 * math.tan(theta_wave)) - theta_wave
    d_mm = h * math.tan(walk)
    px_per_mm = cam.fx / 1500.0
    predicted = d_mm * px_per_mm
    sep = r2 - r1
    print(f"doubling: measured {np.linalg.norm(sep):.3f} px, predicted {predicted:.3f} px "
          f"(h = {h:.3f} mm, walk-off {math.degrees(walk):.3f} deg, d = {d_mm:.3f} mm)")
    assert abs(np.linalg.norm(sep) / predicted - 1) < 0.05, (sep, predicted, sep_px)
    # along the optic axis' projection on the face (image x = world x, image y = -world y)
    c_img = np.array([c[0], -c[1]])
    cosang = abs(np.dot(sep, c_img)) / (np.linalg.norm(sep) * np.linalg.norm(c_img))
    assert cosang > 0.98, (sep, c_img)
