"""Acceptance on the photo simulator's RAW files, truth known.

The simulator (crystalbox.calibrate.simulate, written independently of the aligner) makes
the DNG a user would shoot: camera spectral sensitivities, lamp, printed inks, Bayer
mosaic, shot and read noise, vignetting, radial distortion, defocus.  These photos carry
no EXIF focal length, so the focal length starts from the plane homography.

Bounds: rotation <= 0.05 deg, camera position <= 0.1 % of the camera distance,
focal length <= 0.2 %, median reprojection error <= 0.3 px.  They hold when the wall
silhouettes are in the frame (non-coplanar features fix the principal point); with the
texture alone the principal point is unobservable and the looser bounds of the planar
test are what one photo can give (see docs/align.md).
"""
import pytest

from align_synth import errors, wide_sim_camera

from crystalbox.align.core import detect_and_solve
from crystalbox.align.model import AlignModel
from crystalbox.align.output import reprojection_stats
from crystalbox.calibrate.photo import read_linear

W, H = 1200, 800


def _shoot(tmp_path, seed, camera=None, defocus=1.2):
    from crystalbox.calibrate.photo_scene import PhotoScene
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
    ps = PhotoScene.default(W, H)
    st = PhotoSettings(width=W, height=H, defocus_px=defocus)
    shots = simulate_shots(ps, seed=seed, settings=st, camera=camera, shots=("bare",))
    write_shots(shots, tmp_path / f"shot{seed}")
    return ps, shots["camera"], read_linear(tmp_path / f"shot{seed}" / "bare.dng", decode="full")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2, 3])
def test_simulated_raw_with_the_walls_in_view(tmp_path, seed):
    from crystalbox.calibrate.photo_scene import PhotoScene
    cam, defocus = wide_sim_camera(seed, W, H, PhotoScene.default(W, H).box_mm)
    ps, truth, photo = _shoot(tmp_path, seed, camera=cam, defocus=defocus)
    assert photo.focal_px is None  # no EXIF: the start is the plane homography
    r = detect_and_solve(photo.rgb, AlignModel.from_photo_scene(ps))
    e = errors(r.camera, truth.R, truth.centre, truth.fx, ps.texture_center_world)
    assert not r.coplanar
    assert e["rot_deg"] <= 0.05, e
    assert e["pos_rel"] <= 0.001, e
    assert e["f_rel"] <= 0.002, e
    st = reprojection_stats(r)
    assert st["points"]["median"] <= 0.3 and st["all"]["median"] <= 0.3, st


@pytest.mark.slow
def test_simulated_raw_walls_in_view_noise_limited(tmp_path, seed=1):
    """Seed 1's view (one side wall and the back wall in the frame) is determined by the
    sensor's noise to about the goals: align's own 1-sigma is 0.045 deg, 0.08 % of the
    distance, 0.08 % of the focal length, and the same camera with other noise draws
    measured 0.047-0.115 deg, 0.026-0.29 %, 0.015-0.29 % (jittered and regular sub-pixel
    samples alike).  The goals cannot be asked of it; the errors must stay within 4 times
    what align reports as its uncertainty (measured: 0.9x, 2.3x, 2.3x; the total errors
    against the 1-sigma's norms, which a calibrated estimate exceeds more often than a
    single coordinate's)."""
    import numpy as np

    from crystalbox.calibrate.photo_scene import PhotoScene
    cam, defocus = wide_sim_camera(seed, W, H, PhotoScene.default(W, H).box_mm)
    ps, truth, photo = _shoot(tmp_path, seed, camera=cam, defocus=defocus)
    r = detect_and_solve(photo.rgb, AlignModel.from_photo_scene(ps))
    e = errors(r.camera, truth.R, truth.centre, truth.fx, ps.texture_center_world)
    u = r.solution.std
    dist = np.linalg.norm(truth.centre - ps.texture_center_world)
    assert not r.coplanar
    assert e["rot_deg"] <= 4 * u["rotation_deg"], (e, u)
    assert e["pos_rel"] <= 4 * np.linalg.norm(u["centre_mm"]) / dist, (e, u)
    assert e["f_rel"] <= 4 * u["f"] / truth.fx, (e, u)
    st = reprojection_stats(r)
    assert st["points"]["median"] <= 0.3 and st["all"]["median"] <= 0.3, st


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 3])
def test_simulated_raw_texture_only(tmp_path, seed):
    """The simulator's own camera frames the texture only: all features on the floor, the
    principal point (true offsets of a few pixels) held at the image centre.  Measured
    (seeds 0-3): rotation 0.023-0.067 deg, position 0.08-0.15 %, focal length 0.07-0.16 %."""
    ps, truth, photo = _shoot(tmp_path, seed)
    r = detect_and_solve(photo.rgb, AlignModel.from_photo_scene(ps))
    e = errors(r.camera, truth.R, truth.centre, truth.fx, ps.texture_center_world)
    assert r.coplanar
    assert e["rot_deg"] <= 0.1, e
    assert e["pos_rel"] <= 0.0025, e
    assert e["f_rel"] <= 0.0025, e
    assert reprojection_stats(r)["all"]["median"] <= 0.3
