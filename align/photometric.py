"""Optional photometric refinement (``crystalbox align --photometric``).

After the geometric fit, render the bare scene (:func:`crystalbox.align.bare.render_bare`:
the box with its textured floor, the virtual cell colours) through the camera at a
reduced size and minimise the image difference over the pose and the focal length with
nlopt's derivative-free LN_BOBYQA (Powell 2009), the principal point and distortion kept
from the geometric fit.

The virtual texture's colours are not the photo's (inks, lamp spectrum, camera
sensitivities; paper section 4.3.3), and the lamp lights the floor unevenly, so the
difference is taken between *high-passed* images (each minus its Gaussian blur,
sigma = 3 px of the small image) with a per-channel gain fitted in closed form at every
evaluation, over the texture's area (the projected texture, eroded by two pixels, at the
starting pose -- fixed, so the cost is smooth): ``cost = min_g sum (hp(photo) -
g_c hp(render))^2 / sum hp(photo)^2``.  The refinement is kept only when it lowers that
cost; its record says by how much and how far it moved the camera.
"""
from __future__ import annotations

import numpy as np

from ..camera import Camera
from .bare import render_bare
from .model import AlignModel
from . import solve as S


def _highpass(img, sigma=3.0):
    import cv2
    img = np.asarray(img, np.float32)
    return img - cv2.GaussianBlur(img, (0, 0), sigma)


def refine_photometric(photo_rgb: np.ndarray, model: AlignModel, result, *, scale: float | None = None,
                       max_eval: int = 400, supersample: int = 2):
    """Returns (result with the refined camera, record dict)."""
    import cv2
    import nlopt

    if model.cell_rgb is None:
        return result, {"status": "skipped: the scene gives no cell colours"}
    cam = result.camera
    H0, W0 = photo_rgb.shape[:2]
    if scale is None:
        scale = min(1.0, 320.0 / max(W0, H0))
    W, H = max(16, int(round(W0 * scale))), max(16, int(round(H0 * scale)))
    s = W / W0
    photo = cv2.resize(np.asarray(photo_rgb, np.float32), (W, H), interpolation=cv2.INTER_AREA)
    photo = photo / max(float(np.percentile(photo, 99.5)), 1e-12)
    hp_photo = _highpass(photo)
    border = model.border_rgb or (0.2, 0.2, 0.2)

    def render(c: Camera):
        return render_bare(model, c, cell_rgb=model.cell_rgb, border_rgb=border,
                           floor_rgb=(0, 0, 0), supersample=supersample).astype(np.float32)

    # the mask: the texture at the starting pose, eroded
    c0 = cam.scaled(s, W, H)
    ind = render_bare(model, c0, cell_rgb=np.ones_like(model.cell_rgb), border_rgb=(1, 1, 1),
                      floor_rgb=(0, 0, 0), supersample=1)[..., 0]
    mask = cv2.erode((ind > 0.5).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    if mask.sum() < 200:
        return result, {"status": "skipped: the texture covers too few pixels at this size"}
    denom = float((hp_photo[mask] ** 2).sum())

    def cost_of(c: Camera) -> float:
        hp_r = _highpass(render(c))
        a, b = hp_photo[mask], hp_r[mask]
        g = (a * b).sum(0) / np.maximum((b * b).sum(0), 1e-12)
        return float(((a - g * b) ** 2).sum() / denom)

    p0 = S.params(cam)
    # rotation (rad), translation (mm), log focal length: steps about a tenth of a pixel
    dist = float(np.linalg.norm(cam.centre - model.texture_to_world(
        np.asarray(model.texture_size_mm) / 2)))
    step = np.array([2e-4] * 3 + [0.1 * dist / cam.fx * 2] * 3 + [2e-4])

    def cam_of(x):
        p = p0.copy()
        p[0:6] += x[0:6] * step[0:6]
        p[6] = p0[6] * np.exp(x[6] * step[6])
        c = S.with_params(cam, p)
        return c.scaled(s, W, H), c

    evals = [0]

    def objective(x, grad):
        evals[0] += 1
        return cost_of(cam_of(np.asarray(x))[0])

    c_start = objective(np.zeros(7), np.zeros(0))
    opt = nlopt.opt(nlopt.LN_BOBYQA, 7)
    opt.set_min_objective(objective)
    opt.set_lower_bounds(-50.0 * np.ones(7))
    opt.set_upper_bounds(50.0 * np.ones(7))
    opt.set_initial_step(2.0 * np.ones(7))
    opt.set_xtol_abs(0.01)
    opt.set_maxeval(max_eval)
    try:
        x = opt.optimize(np.zeros(7))
    except Exception:  # noqa: BLE001 -- nlopt's SWIG errors: keep the start
        x = np.zeros(7)
    c_end = objective(x, np.zeros(0))
    new_cam = cam_of(x)[1]
    dR = cam.R.T @ new_cam.R
    rec = {
        "method": "nlopt LN_BOBYQA on high-passed, gain-matched bare-scene renders",
        "image_size": [W, H], "evaluations": evals[0],
        "cost_start": c_start, "cost_end": c_end,
        "rotation_change_deg": float(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))),
        "centre_change_mm": float(np.linalg.norm(new_cam.centre - cam.centre)),
        "focal_change_rel": float(new_cam.fx / cam.fx - 1),
    }
    if not (c_end < c_start):
        rec["status"] = "kept the geometric solution (no lower photometric cost found)"
        return result, rec
    rec["status"] = "applied"
    rp, re = S.residuals(new_cam, result.world, result.pixels, result.detection.edges)
    sol = result.solution
    sol.camera, sol.point_residuals, sol.edge_residuals = new_cam, rp, re
    result.camera = new_cam
    result.notes.append(f"photometric refinement applied: cost {c_start:.4g} -> {c_end:.4g}, "
                        f"rotation {rec['rotation_change_deg']:.4f} deg, centre "
                        f"{rec['centre_change_mm']:.3f} mm, f {100 * rec['focal_change_rel']:.3f} %")
    return result, rec
