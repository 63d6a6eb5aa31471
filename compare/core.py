"""``compare``: bring a photo and a render into one space and measure where they differ.

Steps (each recorded in metrics.json):

1. **Photo -> linear sRGB.** The RAW is decoded linearly with the calibration's decode
   (:func:`crystalbox.calibrate.photo.read_linear`, 2x2 superpixels by default), divided by the white sheet's flat field (white
   balance, vignetting and the lamp's fall-off together; the white sheet = 1) and taken
   to CIE XYZ (D65) by the calibration's ``camera_to_xyz`` matrix, then to linear sRGB
   (BT.709): the space of the calibrated texture the renderer draws.
2. **Undistort** with the pose's ``K``, ``dist`` (``cv2.undistort``, same ``K``), ``K`` taken
   from the full-resolution photo the pose was solved on to the decoded image by
   :meth:`crystalbox.calibrate.photo.Photo.K_full_to_image`.
3. **Render** the calibrated scene through the solved pinhole camera (unless a render is
   given), CIE 1931 observer -> linear sRGB.
4. **Register** the residual misalignment: ECC (Evangelidis & Psarakis 2008,
   ``cv2.findTransformECC``, affine) between the sRGB-encoded luminances.
5. **Exposure:** per-channel gains ``g_c = median(render_c / photo_c)`` over the uncovered
   texture (a robust fit through the origin), applied to the photo.
6. **Maps and regions** (:mod:`.metrics`, :mod:`.regions`), metrics.json, images, report.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..colour import delta_e_2000, linear_srgb_to_lab, srgb_encode, xyz_to_linear_srgb
from ..errors import UserError
from ..paths import sha256_file, staged_output_dir


def _read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise UserError(f"the {what} file does not exist", file=str(path))
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise UserError(f"not valid JSON: {exc}", file=str(path)) from None


def load_pose(path) -> Camera:
    """The camera of a ``crystalbox align`` pose.json."""
    rec = _read_json(Path(path), "pose")
    cam = rec.get("camera")
    if not isinstance(cam, dict):
        raise UserError("no 'camera' table (expected a pose.json written by crystalbox align)",
                        file=str(path), field="camera")
    try:
        return Camera.from_dict(cam)
    except KeyError as exc:
        raise UserError(f"missing {exc.args[0]!r}", file=str(path),
                        field=f"camera.{exc.args[0]}") from None
    except UserError as exc:
        raise UserError(exc.detail, file=str(path), field=exc.field) from None
    except (ValueError, TypeError):
        raise UserError("expected K and R 3x3 and t_mm of 3 numbers", file=str(path),
                        field="camera") from None


def pose_from_scene(scene) -> Camera:
    cam = scene.camera
    if not hasattr(cam, "to_camera") or getattr(cam, "pose", None) is None:
        raise UserError("give --pose: the scene's camera has no OpenCV form",
                        file=str(scene.path), field="camera")
    return cam.to_camera()


def load_calibration(cal_dir: Path) -> dict:
    """The calibration's white balance input (for the flat field) and camera -> XYZ."""
    cal = _read_json(cal_dir / "calibration.json", "calibration")
    c2x = _read_json(cal_dir / "camera_to_xyz.json", "camera_to_xyz")
    try:
        T = np.asarray(c2x["matrix_balanced_camera_rgb_to_xyz_d65"], float)
        white = cal["inputs"]["white"]
    except KeyError as exc:
        raise UserError(f"missing {exc.args[0]!r}", file=str(cal_dir / "calibration.json"),
                        field=exc.args[0]) from None
    wpath = Path(white["path"])
    if not wpath.is_absolute():
        wpath = (cal_dir / wpath).resolve()
    if not wpath.is_file():
        raise UserError("the white-sheet photo the calibration used is not there (the flat "
                        "field is made from it)", file=str(wpath))
    from ..calibrate.photo import DECODES

    decode = cal.get("settings", {}).get("decode", "superpixel")
    if decode not in DECODES:
        raise UserError(f"unknown decode {decode!r} (expected one of {', '.join(DECODES)}): "
                        "calibrate again with this version", file=str(cal_dir / "calibration.json"),
                        field="settings.decode")
    return {"T": T, "white_path": wpath, "white_sha256": white.get("sha256"),
            "decode": decode, "dir": str(cal_dir), "record": cal}


def photo_to_linear_srgb(photo_path, cal: dict):
    """(linear sRGB (H, W, 3), valid mask, Photo) of a photo (step 1)."""
    from ..calibrate.white import white_flat
    from ..calibrate.photo import read_linear

    img = read_linear(photo_path, decode=cal["decode"], what="photo")
    white = read_linear(cal["white_path"], decode=cal["decode"], what="white sheet")
    if white.rgb.shape != img.rgb.shape:
        raise UserError("the photo and the calibration's white sheet differ in size",
                        file=str(photo_path))
    wa = white_flat(white)
    with np.errstate(divide="ignore", invalid="ignore"):
        bal = np.where(wa["valid"][..., None], img.rgb / wa["flat"], 0.0)
    rgb = xyz_to_linear_srgb(bal @ cal["T"].T)
    return rgb.astype(np.float32), wa["valid"] & ~img.clipped, img


def render_matched(scene, camera: Camera, *, spp: int = 16, seed: int = 0,
                   progress: bool = False, client=None):
    """Render the (calibrated) scene through ``camera`` without its distortion (step 3);
    with ``client`` (Dask) its passes are tasks, the image the same bit for bit."""
    from ..renderer.settings import effects_record, settings_from_scene
    from ..renderer.render import render

    rs, st, _, _ = settings_from_scene(scene)
    rs.camera = replace(camera, dist=())
    t0 = time.perf_counter()
    img, meta = render(rs, st, spp=spp, seed=seed, progress=progress,
                       effects=effects_record(scene), client=client)
    meta["timings_s"]["wall"] = time.perf_counter() - t0
    return img[..., :3].astype(np.float32), meta


def ecc_register(photo, render, mask, *, iterations: int = 200):
    """Affine warp aligning ``photo`` to ``render`` (ECC on encoded luminance), applied."""
    import cv2

    def lum(x):
        return srgb_encode(x @ np.array([0.2126, 0.7152, 0.0722])).astype(np.float32)

    warp = np.eye(2, 3, dtype=np.float32)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, 1e-6)
    try:
        cc, warp = cv2.findTransformECC(lum(render), lum(photo), warp, cv2.MOTION_AFFINE, crit,
                                        mask.astype(np.uint8), 5)
        ok = True
    except cv2.error as exc:  # did not converge: keep the identity, say so
        cc, ok = float("nan"), False
        note = str(exc).strip().splitlines()[-1]
    H, W = render.shape[:2]
    flags = cv2.INTER_LINEAR + cv2.WARP_INVERSE_MAP
    out = cv2.warpAffine(photo, warp, (W, H), flags=flags, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0)
    valid = cv2.warpAffine(np.ones((H, W), np.uint8), warp, (W, H), flags=flags,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
    rec = {"method": "cv2.findTransformECC, MOTION_AFFINE, gaussFiltSize 5",
           "converged": ok, "correlation": float(cc), "warp": warp.tolist(),
           "shift_px": [float(warp[0, 2]), float(warp[1, 2])]}
    if not ok:
        rec["note"] = note
    return out, valid, rec


def match_defocus(photo, render, mask, sigmas=(0.0, 0.5, 0.8, 1.1, 1.5, 2.0, 2.6, 3.3)):
    """Blur the render like the photo: the Gaussian sigma (pixels) that minimises the mean squared
    difference over ``mask`` (the uncovered texture, where the two should agree). Returns
    (sigma, blurred render). The photo's own blur is the lens's defocus; blurring the render also
    averages its Monte Carlo noise the way the defocus averaged the photo's."""
    import cv2

    if not np.any(mask):
        return 0.0, render
    best = (np.inf, 0.0, render)
    for s in sigmas:
        r = render if s == 0 else cv2.GaussianBlur(render.astype(np.float32), (0, 0), s)
        err = float(np.mean(np.square(photo[mask] - r[mask])))
        if err < best[0]:
            best = (err, float(s), r)
    return best[1], best[2]


def exposure_gains(photo, render, mask):
    """Per-channel gains photo -> render: median ratio over ``mask`` (step 5)."""
    m = mask & (photo.min(-1) > 1e-4) & (render.min(-1) > 1e-4)
    if m.sum() < 50:
        raise UserError(f"only {int(m.sum())} pixels of uncovered texture to match the "
                        "exposure on; check the pose and the scene")
    g = np.median(render[m] / photo[m], axis=0)
    return g, int(m.sum())


def compare(photo, scene, out_dir, *, render_path=None, pose_path=None, calibration=None,
            spp: int = 16, seed: int = 0, progress: bool = True, force: bool = True,
            title: str = "crystalbox compare", client=None) -> dict:
    """Run the comparison (module doc); writes ``out_dir`` atomically; returns metrics."""

    from .. import __version__
    from ..scenes import load_scene
    from . import metrics as M
    from .regions import region_labels
    from .report import write_report
    from .verdict import gates, verdict

    timings = {}
    t_all = time.perf_counter()
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if progress else (lambda s: None)
    photo = Path(photo)
    sc = load_scene(scene)
    scene_path = Path(sc.path) if sc.path else Path(scene)
    cal_dir = Path(calibration) if calibration else scene_path.parent
    if not (cal_dir / "calibration.json").is_file():
        raise UserError("no calibration.json there: give --calibration DIR (the output of "
                        "crystalbox calibrate)", file=str(cal_dir))
    cal = load_calibration(cal_dir)
    pose = load_pose(pose_path) if pose_path else pose_from_scene(sc)

    t0 = time.perf_counter()
    say("compare: decoding the photo (flat field, camera -> XYZ -> linear sRGB)")
    rgb, valid, img = photo_to_linear_srgb(photo, cal)
    if tuple(img.full_size) != (pose.width, pose.height):
        raise UserError(f"the pose is for a {pose.width}x{pose.height} photo but this one "
                        f"is {img.full_size[0]}x{img.full_size[1]}",
                        file=str(pose_path or scene_path), field="camera.width")
    H, W = rgb.shape[:2]
    cam = replace(pose, width=W, height=H, K=img.K_full_to_image(pose.K))
    und = cam.undistort_image(rgb)
    und_valid = cam.undistort_image(valid.astype(np.uint8) * 255) > 254
    cam = replace(cam, dist=())  # the camera of the undistorted photo
    timings["photo"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if render_path:
        from ..renderer.output import read_exr

        rimg, names, rmeta = read_exr(render_path)
        try:
            ren = np.stack([rimg[..., names.index(c)] for c in "RGB"], -1)
        except ValueError:
            raise UserError("the render has no R, G, B channels", file=str(render_path)) from None
        if ren.shape[:2] != (H, W):
            raise UserError(f"the render is {ren.shape[1]}x{ren.shape[0]}, the undistorted photo "
                            f"{W}x{H}: render at the photo's decoded size", file=str(render_path))
        render_rec = {"path": str(render_path), "sha256": sha256_file(render_path), "metadata": rmeta}
    else:
        say(f"compare: rendering the matched scene ({W}x{H}, {spp} spp)")
        ren, rmeta = render_matched(sc, cam, spp=spp, seed=seed, progress=progress,
                                    client=client)
        render_rec = {"path": None, "metadata": rmeta}
    timings["render"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    labels, regions = region_labels(sc, cam)
    tex0 = (labels == 1) & und_valid
    say("compare: registering (ECC) and matching the exposure")
    g0, _ = exposure_gains(und, ren, tex0)
    reg, reg_valid, ecc = ecc_register(und * g0, ren, und_valid)
    ok = reg_valid
    gains, n_fit = exposure_gains(reg, ren, (labels == 1) & ok)
    reg = reg * gains
    gains = gains * g0
    # the photo is slightly defocused (the paper recommends it); the render is sharp and noisy:
    # give the render the photo's blur, measured on the uncovered texture
    sigma_px, ren = match_defocus(reg, ren, (labels == 1) & ok)
    timings["register"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    say("compare: difference maps (CIEDE2000, SSIM, FLIP)")
    maps = {"delta_e_2000": delta_e_2000(linear_srgb_to_lab(reg), linear_srgb_to_lab(ren)),
            "ssim": M.ssim_map(reg, ren),
            "flip": M.flip_map(reg, ren), "signed_difference": reg - ren}
    stats = M.region_stats(maps, labels, regions, ok)
    timings["metrics"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all

    try:
        from ..scenes.effects import analyze
        effects = analyze(sc).to_dict()
    except Exception as exc:  # informative only
        effects = {"error": str(exc)}
    record = {
        "format": "crystalbox-compare/1", "crystalbox_version": __version__,
        "inputs": {"photo": {"path": str(photo), "sha256": img.sha256},
                   "scene": {"path": str(scene_path), "sha256": sc.sha256},
                   "pose": None if not pose_path else {"path": str(pose_path),
                                                       "sha256": sha256_file(pose_path)},
                   "calibration": {"dir": cal["dir"], "white": str(cal["white_path"]),
                                   "white_sha256": cal["white_sha256"],
                                   "camera_to_xyz_d65": cal["T"].tolist()},
                   "render": render_rec},
        "settings": {"decode": cal["decode"], "working_size": [W, H], "spp": spp,
                     "seed": seed, "K": cam.K.tolist(), "dist": list(pose.dist),
                     "colour_space": "linear sRGB (BT.709, D65); CIELAB with the white "
                                     "sheet as Y = 1", "region_margin_px": 3},
        "effects": effects,
        "registration": ecc,
        "defocus": {"render_blur_sigma_px": sigma_px,
                    "fit": "Gaussian sigma minimising the squared photo-render difference over the "
                           "uncovered texture"},
        "exposure": {"gains_rgb": gains.tolist(), "fit": "per-channel median of render/photo "
                     "over the uncovered texture", "pixels": n_fit},
        "regions": stats,
        "summary": summary_line(stats),
        "timings_s": timings,
    }
    record["gates"] = gates(record, W, _pose_rms(pose_path))
    record["verdict"] = verdict(record["gates"])
    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        raise UserError("output directory exists", file=str(out_dir))
    with staged_output_dir(out_dir, prefix=".compare-", replace=False) as tmp:
        write_report(tmp, record, photo=reg, render=ren, maps=maps, labels=labels,
                     regions=regions, valid=ok, title=title)
        (tmp / "metrics.json").write_text(json.dumps(record, indent=1, default=_json_default))
    return record


def _pose_rms(pose_path) -> float | None:
    """The RMS reprojection error a pose.json records (align's), or None."""
    if not pose_path:
        return None
    rec = _read_json(Path(pose_path), "pose")
    try:
        return float(rec["reprojection_px"]["all"]["rms"])
    except (KeyError, TypeError, ValueError):
        return None


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def summary_line(stats: dict) -> str:
    """"uncovered texture: ΔE 0.9; top face: ΔE 1.8; side faces: ΔE 9.5" (medians)."""
    parts = []
    for key in ["uncovered texture", "top face", "side faces"] + sorted(stats):
        if key in stats and key not in [p[0] for p in parts]:
            parts.append((key, stats[key]["delta_e_2000"]["median"]))
    return "; ".join(f"{k}: \u0394E {v:.2f}" for k, v in parts[:3] + [
        p for p in parts[3:] if p[0] != "all faces"])
