"""The optional photometric refinement, on a ray-cast photo of known pose."""
import numpy as np
import pytest

from align_synth import errors, look_at_camera

from crystalbox.align import solve as S
from crystalbox.align.bare import render_bare
from crystalbox.align.core import detect_and_solve
from crystalbox.align.model import AlignModel
from crystalbox.align.photometric import refine_photometric


@pytest.mark.slow
def test_photometric_refinement_pulls_a_perturbed_camera_back():
    import cv2
    rng = np.random.default_rng(0)
    M = AlignModel(box_min=(0, 0, 0), box_max=(300, 250, 150), cells=(12, 9), cell_mm=12.0,
                   texture_origin=(40.0, 30.0, 0.0), walls=("x0", "y1", "x1"),
                   cell_rgb=rng.uniform(0.03, 0.8, (9, 12, 3)))
    W, H = 600, 400
    truth = look_at_camera([150, -300, 400], [150, 125, 30], W * 1.2, W, H, k1=-0.05)
    img = render_bare(M, truth, border_rgb=(0.2,) * 3, floor_rgb=(0.5,) * 3, supersample=4)
    # the photo's colours are not the virtual ones: a per-channel gain and a lamp fall-off
    yy, xx = np.mgrid[0:H, 0:W]
    img = img * np.array([0.9, 1.0, 0.7]) * (1 - 0.3 * ((xx - W / 2) ** 2 + (yy - H / 2) ** 2)
                                             / (W / 2) ** 2)[..., None]
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0)
    img = np.clip(img + rng.normal(0, 1, img.shape) * np.sqrt(2e-5 * img + 1e-7), 0, None)
    r = detect_and_solve(img, M)
    p = S.params(r.camera)
    p[0] += 0.003  # 0.17 deg about the camera's x axis
    p[4] += 2.0  # and 2 mm
    r.camera = S.with_params(r.camera, p)
    before = errors(r.camera, truth.R, truth.centre, truth.fx, [150, 125, 0])
    r2, rec = refine_photometric(img, M, r)
    after = errors(r2.camera, truth.R, truth.centre, truth.fx, [150, 125, 0])
    assert rec["status"] == "applied" and rec["cost_end"] < rec["cost_start"]
    assert after["rot_deg"] < 0.8 * before["rot_deg"], (before, after)
    assert after["pos_rel"] < 0.8 * before["pos_rel"], (before, after)
