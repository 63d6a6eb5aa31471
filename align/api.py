"""``align_photo``: the whole of ``crystalbox align`` as one call (the CLI wraps it)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UserError
from .model import AlignModel


def load_model(scene, walls=("left", "right", "back")) -> tuple[AlignModel, str, str]:
    """The aligner's geometry from a scene file (or bundled scene name), in the scene's
    world frame, through its photo scene (:func:`crystalbox.calibrate.photo_scene.photo_scene_from`);
    returns (model, path, sha256).  ``walls``: the walls the photographed box physically has
    (the photo simulator's default: left, right, back)."""
    from ..calibrate.photo_scene import photo_scene_from
    from ..scenes import load_scene
    from .model import wall_name
    try:
        walls = tuple(wall_name(w) for w in walls)
    except ValueError as exc:
        raise UserError(str(exc), field="--walls") from None
    sc = load_scene(scene)
    ps = photo_scene_from(sc)
    return AlignModel.from_photo_scene(ps, walls=walls), str(sc.path or scene), sc.sha256


def scene_focal_hint(scene, width: int, height: int) -> tuple[float, str] | None:
    """The scene camera's focal length in pixels of a ``width x height`` photo, when the
    scene has a camera with intrinsics (pinhole, thin lens, OpenCV) of the same aspect.

    The paper's protocol (section 4.3.4) sets the real lens to the virtual camera's focal
    length ``zn``, so this is a fair start and a weak prior where EXIF says nothing."""
    from ..scenes import load_scene

    cam = load_scene(scene).camera
    if not hasattr(cam, "to_camera"):  # a conoscope or another camera without a pinhole form
        return None
    K = cam.to_camera().K
    Ws, Hs = cam.width_px, cam.height_px
    if abs((width / height) / (Ws / Hs) - 1) > 0.01 or abs(K[0, 0] / K[1, 1] - 1) > 0.01:
        return None
    return float(K[0, 0] * width / Ws), f"the scene's {cam.kind} camera ({K[0, 0]:.1f} px at {Ws} px wide)"


def align_photo(photo_path, model: AlignModel, out_json, *, scene_path: str = "",
                scene_sha256: str = "", points_file=None, photometric: bool = False,
                max_reprojection_px: float | None = None, focal_px: float | None = None,
                overlay_path=None, toml_path=None, opts=None) -> dict:
    """Align one photo; write pose.json, the camera TOML and the overlay PNG.

    ``max_reprojection_px``: the RMS bound; default 0.5 px for detected features and
    1.0 px for hand-given points alone (``replace_detected``: clicks are good to about a
    pixel, and with few points the lens distortion is not fitted).

    On failure (features not found, too few points, reprojection error over
    ``max_reprojection_px``, box edges the solved camera does not explain:
    :func:`crystalbox.align.core.inconsistent_box_edges`) the overlay of what was found is
    written beside the good one's (``POSE.overlay.failed.png``) and a :class:`UserError` says
    why; pose.json, its camera TOML and overlay are then left as they were.
    """
    from .. import __version__
    from . import output as O
    from .core import AlignOptions, detect_and_solve, inconsistent_box_edges
    from ..calibrate.photo import read_linear
    from .points import load_points

    out_json = Path(out_json)
    overlay_path = Path(overlay_path) if overlay_path else out_json.with_suffix(".overlay.png")
    toml_path = Path(toml_path) if toml_path else out_json.with_suffix(".camera.toml")
    # a failed run draws what it found beside the overlay of the last good one, not over it
    failed_overlay = overlay_path.with_name(overlay_path.name.replace(".png", "") + ".failed.png")
    photo = read_linear(photo_path, decode="full")
    manual, replace = ([], False)
    if points_file is not None:
        manual, replace = load_points(points_file, model)
    opts = opts or AlignOptions()
    if max_reprojection_px is None:
        max_reprojection_px = 1.0 if replace else 0.5
    if focal_px is not None:
        f0, is_exif, src = float(focal_px), True, "--focal-px"
    elif photo.focal_px is not None:
        f0, is_exif, src = photo.focal_px, True, photo.focal_source
    else:
        f0, is_exif, src = None, False, "none"
        hint = scene_focal_hint(scene_path, photo.rgb.shape[1], photo.rgb.shape[0]) \
            if scene_path else None
        if hint is not None:  # a start only: the data decide
            f0, is_exif, src = hint[0], False, hint[1]
    if is_exif and opts.f_prior_frac is None:
        opts.f_prior_frac = 0.05  # EXIF focal lengths are rounded; a weak prior
    try:
        result = detect_and_solve(photo.rgb, model, f_guess=f0, f_is_exif=is_exif, f_source=src,
                                  manual=manual, detect=not replace, opts=opts)
    except UserError as exc:
        det = getattr(exc, "detection", None)
        O.write_png(failed_overlay, O.draw_overlay(photo.rgb, model, None, det,
                                                   message=f"FAILED: {exc.detail}"))
        raise UserError(f"{exc.detail} (overlay of what was found: {failed_overlay})",
                        file=photo.path) from None
    photometric_record = None
    if photometric:
        from .photometric import refine_photometric
        result, photometric_record = refine_photometric(photo.rgb, model, result)
    stats = O.reprojection_stats(result)
    settings = {"max_reprojection_px": max_reprojection_px, "photometric": photometric,
                "focal_px_given": focal_px, "options": dict(vars(opts)),
                "walls": list(model.walls)}
    rec = O.pose_record(result, photo=photo, model=model, scene_path=scene_path,
                        scene_sha256=scene_sha256, points_file=points_file, settings=settings,
                        version=__version__)
    rec["photometric"] = photometric_record
    worst = stats["all"]["rms"]
    bad_edges = inconsistent_box_edges(result, model)
    msg = None
    if worst is None or not np.isfinite(worst) or worst > max_reprojection_px:
        msg = (f"RMS reprojection error {worst:.3f} px (inliers) exceeds the bound "
               f"{max_reprojection_px:g} px" if worst is not None else "no residuals")
        how = "check the scene geometry, or give points with --points"
    elif bad_edges:
        name, med, scat, n = max(bad_edges, key=lambda b: max(abs(b[1]), b[2]))
        thick = ", ".join(f"{w} {t:g} mm" for w, t in model.wall_thickness.items()) or "0 mm"
        msg = (f"the box's wall edges disagree with the camera that fits the rest "
               f"({len(bad_edges)} edge(s); {name}: median offset {med:+.2f} px, scatter "
               f"{scat:.2f} px over {n} samples), so the pose cannot be trusted; a wall whose "
               f"top shows as a strip (card walls seen from above) has two edges where the "
               f"model has one (wall thickness in the model: {thick})")
        how = ("set the walls' thickness in the scene (box.wall_thickness_mm, see "
               "docs/scene-format.md), or align on the floor texture alone with "
               "--no-box-edges, or give points with --points; check --walls too")
    if msg is not None:
        O.write_png(failed_overlay, O.draw_overlay(photo.rgb, model, result.camera,
                                                   result.detection, result,
                                                   message=f"FAILED: {msg}"))
        raise UserError(f"{msg} (overlay: {failed_overlay}); {how}", file=photo.path)
    cam = result.camera
    O.write_png(overlay_path, O.draw_overlay(
        photo.rgb, model, cam, result.detection, result,
        message=(f"f = {cam.fx:.1f} px  c = ({cam.cx:.1f}, {cam.cy:.1f})  k = ({cam.dist[0]:.4f}, "
                 f"{cam.dist[1]:.4f})  median reprojection {stats['all']['median']:.3f} px")))
    rec["outputs"] = {"overlay_png": str(overlay_path), "camera_toml": str(toml_path)}
    O.write_atomic(toml_path, "# camera solved by crystalbox align from "
                   f"{Path(photo.path).name} (sha256 {photo.sha256[:12]}...)\n"
                   + rec["scene_camera_toml"])
    O.write_json(out_json, rec)
    return rec
