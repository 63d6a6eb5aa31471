"""Sensors and the spectral pipeline against closed forms."""
from __future__ import annotations

import math

import numpy as np

import crystalbox  # noqa: F401


def test_generated_rays_reproject_to_their_pixels(mi):
    """The ray through the film point (x, y) projects to OpenCV's pixel (x - 0.5, y - 0.5):
    pixel j covers [j, j + 1) of the film, its centre is OpenCV's integer j."""
    import drjit as dr

    from crystalbox.camera import Camera
    from crystalbox.renderer import sensors

    cam = Camera(320, 200, [[500.0, 0, 170.0], [0, 500.0, 95.0], [0, 0, 1]], (),
                 [0.1, -0.2, 0.05], [5.0, -3.0, 200.0])
    px = np.array([0.5, 10.25, 300.75, 160.0])
    py = np.array([0.5, 190.5, 20.25, 100.0])
    o, d, valid, e1 = sensors.generate(mi, cam, mi.Float(px), mi.Float(py), mi.Point2f(0.5, 0.5))
    P = np.stack([np.asarray(o[i]) + 37.0 * np.asarray(d[i]) for i in range(3)], 1)
    np.testing.assert_allclose(cam.project(P), np.stack([px - 0.5, py - 0.5], 1), atol=2e-3)
    # the Stokes basis vector is transverse and along image right at the centre
    D = np.stack([np.asarray(d[i]) for i in range(3)], 1)
    E = np.stack([np.asarray(e1[i]) for i in range(3)], 1)
    np.testing.assert_allclose(np.einsum("ij,ij->i", D, E), 0, atol=1e-6)
    dr.sync_thread()


def test_paper_pinhole_intrinsics():
    from crystalbox.camera import look_at
    from crystalbox.scenes.model import CameraPose, PinholeCamera

    R = look_at((0, -72, 100), (0, 5, 8))
    scene_cam = PinholeCamera("pinhole", 480, 435, 36.0, 32.625, 26.0, 0.0,
                              CameraPose(R, -R @ np.array([0.0, -72.0, 100.0])))
    cam = scene_cam.to_camera()
    assert math.isclose(cam.fx, 26.0 * 480 / 36.0) and math.isclose(cam.fy, 26.0 * 435 / 32.625)
    fov = 2 * math.degrees(math.atan(cam.width / (2 * cam.fx)))
    assert math.isclose(fov, 2 * math.degrees(math.atan(18.0 / 26.0)))
    # the principal point at the image centre: the film's middle
    assert (cam.film().cx, cam.film().cy) == (240.0, 217.5)


def test_conoscope_radius_maps_to_sine_of_angle(mi):
    from crystalbox.renderer import sensors

    con = sensors.conoscope(101, 101, 0.85, focus=(0, 0, 0), axis=(0, 0, -1))
    r = np.array([0.0, 10.0, 25.0, 50.0])
    px = 50.5 + r
    py = np.full_like(r, 50.5)
    o, d, valid, _ = sensors.generate(mi, con, mi.Float(px), mi.Float(py), mi.Point2f(0.5, 0.5))
    D = np.stack([np.asarray(d[i]) for i in range(3)], 1)
    sin_theta = np.linalg.norm(np.cross(D, [0, 0, -1.0]), axis=1)
    np.testing.assert_allclose(sin_theta, 0.85 * np.hypot(px - 50.5, py - 50.5) / 50.5, atol=1e-6)
    assert np.all(np.asarray(valid))


def test_fixed_set_is_the_trapezoid_rule():
    from crystalbox.renderer import spectral as sp

    s = sp.SpectralSettings(mode="fixed", count=21)
    wl = s.fixed_wavelengths()
    assert len(wl) == 21 and wl[0] == 380 and wl[-1] == 780 and np.allclose(np.diff(wl), 20)
    f = np.exp(-((wl - 550) / 60) ** 2)
    assert math.isclose(np.sum(s.fixed_weights() * f), np.trapezoid(f, wl))


def test_white_emitter_gives_white(mi):
    """RGB (1, 1, 1) on a wall, seen directly, renders as linear sRGB (1, 1, 1) (D65 white)
    within the spectral quadrature error of the paper's 21 wavelengths."""
    from crystalbox.camera import Camera
    from crystalbox.renderer import spectral as sp
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings
    from crystalbox.renderer.world import RenderScene, Surface

    wall = Surface("w", np.array([-50.0, -50.0, 0.0]), np.array([100.0, 0, 0]),
                   np.array([0, 100.0, 0]), rgb=(1.0, 1.0, 1.0))
    cam = Camera.looking_at(8, 8, 20.0, (0, 0, 50.0), (0, 0, 0), up=(0, 1, 0))
    for mode in ("fixed", "continuous"):
        st = TraceSettings(spectral=sp.SpectralSettings(mode=mode))
        img, _ = render(RenderScene([], [wall], cam), st, spp=256, seed=0)
        np.testing.assert_allclose(img[..., :3].mean((0, 1)), 1.0, atol=0.03)
        np.testing.assert_allclose(img[..., 3].mean(), 1.0, atol=0.01)  # S0 = Y


def test_texture_row_zero_lies_at_v_zero(mi):
    """A wall texture's row 0 is at the wall's origin edge (v = 0), column 0 at u = 0
    (the Surface / scene-format convention), seen through a camera whose projection the
    first test checks."""
    from crystalbox.camera import Camera
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings
    from crystalbox.renderer.world import RenderScene, Surface

    tex = np.zeros((4, 4, 3), np.float32)
    tex[0] = (1, 0, 0)       # row 0 red
    tex[-1] = (0, 0, 1)      # last row blue
    tex[:, 0] += (0, 1, 0)   # column 0 green
    L = 100.0
    s = Surface("floor", np.array([-L / 2, -L / 2, 0.0]), np.array([L, 0, 0]), np.array([0, L, 0]),
                texture=tex)
    cam = Camera.looking_at(16, 16, 90.0, (0, 0, 50.0), (0, 0, 0), up=(0, 1, 0))
    img, _ = render(RenderScene([], [s], cam), TraceSettings(), spp=16, seed=0)

    def at(P):
        u, v = cam.project(np.array([P]))[0]
        return img[int(round(v)), int(round(u)), :3]

    assert np.argmax(at((0.0, -40.0, 0.0))) == 0   # v = 0.1: row 0, red
    assert np.argmax(at((0.0, 40.0, 0.0))) == 2    # v = 0.9: last row, blue
    assert np.argmax(at((-40.0, 0.0, 0.0))) == 1   # u = 0.1: column 0, green


def test_conoscope_matches_the_scene_formats_pixel_directions(mi):
    """The scene model (crystalbox.scenes.model.ConoscopeCamera.pixel_directions) defines
    the light's direction, specimen -> observer, of every pixel centre; the backward rays
    are the opposite directions."""
    from crystalbox.renderer import sensors
    from crystalbox.renderer.world import camera_from_scene
    from crystalbox.scenes.loader import load_scene

    scene_cam = load_scene("conoscopy_calcite").camera
    cam = camera_from_scene(scene_cam).resized(41, 41)
    from dataclasses import replace

    ref_dirs, valid = replace(scene_cam, width_px=41, height_px=41).pixel_directions()
    jj, ii = np.meshgrid(np.arange(41) + 0.5, np.arange(41) + 0.5)
    o, d, ok, _ = sensors.generate(mi, cam, mi.Float(jj.ravel()), mi.Float(ii.ravel()),
                                   mi.Point2f(0.5, 0.5))
    D = np.stack([np.asarray(d[i]) for i in range(3)], 1).reshape(41, 41, 3)
    np.testing.assert_allclose(D[valid], -ref_dirs[valid], atol=1e-5)
