"""Sub-pixel locators against closed forms, and detection on ray-cast images of known pose."""
import numpy as np
import pytest

from align_synth import errors, look_at_camera

from crystalbox.align import features as F
from crystalbox.calibrate import texture_finder as TF
from crystalbox.align.bare import pixel_rays, render_bare
from crystalbox.align.core import detect_and_solve
from crystalbox.align.model import AlignModel


def _step_image(x0, angle_deg, blur, size=64, levels=(0.1, 0.6)):
    """A straight step edge through (x0, 32) at ``angle_deg`` from vertical, each pixel the
    area fraction of the bright side (exact for a vertical edge, else 32 x 32 sub-samples),
    then Gaussian blur."""
    import cv2
    n = 32
    off = (np.arange(n) + 0.5) / n - 0.5
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    a = np.radians(angle_deg)
    nrm = np.array([np.cos(a), -np.sin(a)])
    if angle_deg == 0:  # exact area fraction
        cov = np.clip(xx + 0.5 - x0, 0, 1)
    else:
        cov = np.zeros((size, size))
        for dy in off:
            for dx in off:
                cov += ((xx + dx - x0) * nrm[0] + (yy + dy - 32) * nrm[1]) > 0
        cov /= n * n
    img = levels[0] + (levels[1] - levels[0]) * cov
    if blur > 0:
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur)
    return np.repeat(img[:, :, None], 3, axis=2).astype(np.float32), nrm


@pytest.mark.parametrize("x0", [30.0, 30.3, 30.5, 30.8])
@pytest.mark.parametrize("angle", [0.0, 17.0])
@pytest.mark.parametrize("blur", [0.0, 1.5])
def test_area_edge_locator_is_unbiased_on_a_blurred_step(x0, angle, blur):
    img, nrm = _step_image(x0, angle, blur)
    # start 1.3 px off the edge, along rows 20..44
    ys = np.arange(20.0, 45.0)
    xs = x0 + (ys - 32) * np.tan(np.radians(angle)) + 1.3
    pos, ok = F.sample_edges(img, np.stack([xs, ys], 1), np.tile(nrm, (len(ys), 1)), 4.0)
    assert ok.all()
    d = (pos[:, 0] - x0) * nrm[0] + (pos[:, 1] - 32) * nrm[1]
    # per sample within a few hundredths of a pixel (an unblurred slanted edge leaves the
    # bilinear profile a little ripple), and no bias along the edge
    assert np.abs(d).max() < (0.02 if blur > 0 else 0.05)
    assert abs(d.mean()) < 0.01


def test_multichannel_corner_refinement_on_a_symmetric_x_junction():
    import cv2
    size = 64
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    c = np.array([31.37, 32.81])
    # exact area fractions of the two colours of an axis-aligned X junction at c
    fx = np.clip(xx + 0.5 - c[0], 0, 1)
    fy = np.clip(yy + 0.5 - c[1], 0, 1)
    a = (fx * (1 - fy) + (1 - fx) * fy)[..., None]
    img = (a * np.array([0.8, 0.3, 0.5]) + (1 - a) * np.array([0.1, 0.5, 0.2])).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    grad = TF.gradients(img)
    p, strength = TF.refine_corners(grad, np.array([[30.0, 34.0]]), np.array([6.0]))
    assert np.linalg.norm(p[0] - c) < 0.02
    assert strength[0] > 0


MODEL = AlignModel(box_min=(0, 0, 0), box_max=(300, 250, 150), cells=(12, 9), cell_mm=12.0,
                   texture_origin=(40.0, 30.0, 0.0), texture_u=(1, 0, 0), texture_v=(0, 1, 0),
                   walls=("x0", "y1", "x1"),
                   cell_rgb=np.random.default_rng(3).uniform(0.03, 0.8, (9, 12, 3)))


def test_pixel_rays_invert_the_distorted_projection():
    cam = look_at_camera([330, -250, 330], [130, 130, 30], 900, 300, 200, cx=152.0, cy=97.0,
                         k1=-0.1, k2=0.05)
    C, d = pixel_rays(cam, 1)
    q = cam.project((C + 7.0 * d).reshape(-1, 3)).reshape(200, 300, 2)
    U, V = np.meshgrid(np.arange(300), np.arange(200))
    assert np.abs(q - np.stack([U, V], -1)).max() < 1e-6


@pytest.mark.parametrize("seed", [0, 1])
def test_detect_and_solve_on_ray_cast_photos(seed):
    """An independent image formation (ray casting of the box through OpenCV's undistortion),
    blurred and noisy: the aligner must recover pose, focal length and distortion."""
    import cv2
    rng = np.random.default_rng(seed)
    W, H = 900, 600
    eye = np.array([150, -330, 420]) + rng.normal(0, 30, 3)
    truth = look_at_camera(eye, [150, 125, 30], W * rng.uniform(1.1, 1.3), W, H,
                           cx=(W - 1) / 2 + rng.normal(0, 5), cy=(H - 1) / 2 + rng.normal(0, 5),
                           k1=rng.uniform(-0.12, -0.03), k2=rng.uniform(0, 0.05))
    img = render_bare(MODEL, truth, border_rgb=(0.2, 0.2, 0.2), floor_rgb=(0.5, 0.5, 0.5),
                      wall_rgb={"x0": (0.03,) * 3, "y1": (0.045,) * 3, "x1": (0.02,) * 3},
                      supersample=4)
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.2)
    img = np.clip(img + rng.normal(0, 1, img.shape) * np.sqrt(2e-5 * img + 1e-7), 0, None)
    r = detect_and_solve(img, MODEL)
    e = errors(r.camera, truth.R, truth.centre, truth.fx, [150, 125, 0])
    assert e["rot_deg"] < 0.05, e
    assert e["pos_rel"] < 0.001, e
    assert e["f_rel"] < 0.002, e
    assert abs(r.camera.dist[0] - truth.dist[0]) < 0.01
    assert np.median(np.linalg.norm(r.solution.point_residuals, axis=1)) < 0.3
    assert any(e.name.startswith("wall.") for e in r.detection.edges)


def test_photo_without_texture_fails_with_the_reason():
    from crystalbox.errors import UserError
    img = np.random.default_rng(0).uniform(0, 0.01, (200, 300, 3)).astype(np.float32)
    with pytest.raises(UserError, match="not found"):
        detect_and_solve(img, MODEL)
