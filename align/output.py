"""What ``crystalbox align`` writes: pose.json, the scene's camera block, the overlay.

``pose.json`` (format ``crystalbox-pose/1``) -- every length in mm, pixels in OpenCV's
convention (centre of the top-left pixel at ``(0, 0)``, ``u`` right, ``v`` down):

``camera``
    the record of :meth:`crystalbox.camera.Camera.to_dict` (read it back with
    ``Camera.from_dict``): ``width``, ``height`` (pixels of the photo as decoded at full
    resolution); ``K`` (3x3, ``fx = fy = f``, ``cx``, ``cy``); ``dist`` (OpenCV ``k1, k2,
    p1, p2, k3`` with ``p1 = p2 = k3 = 0``); ``R`` (3x3) and ``t_mm`` with ``X_cam = R
    X_world + t`` (OpenCV camera: x right, y down, z forward); ``rvec`` (Rodrigues of R);
    ``center_mm`` (``-R^T t``); ``aperture_radius_mm`` (0), ``focus_distance_mm`` (null);
    and ``fov_x_deg``, ``fov_y_deg`` (of the undistorted camera); ``mitsuba``: the
    equivalent Mitsuba ``perspective`` sensor (:meth:`~crystalbox.camera.Camera.mitsuba_sensor`:
    ``fov_axis = "x"``, ``fov``, ``principal_point_offset_x/_y``, ``to_world`` 4x4, film,
    sampler) -- it has no lens distortion: undistort the photo first
    (``Camera.undistort_image``, i.e. ``cv2.undistort`` with ``K``, ``dist``).
``reprojection_px``
    ``points`` (point features: reprojected minus detected, Euclidean), ``edges`` (edge
    samples: distance to the projected model edge along its normal), ``all``; each with
    ``median``, ``rms``, ``max``, ``n`` over the inliers used in the fit.
``points``
    every point feature: ``name``, ``world_mm``, ``pixel`` (detected or given),
    ``reprojected``, ``residual_px``, ``source`` (``detected`` or ``manual``), ``inlier``.
``edges``
    every edge feature: ``name``, ``world_mm`` (its two ends), ``samples``,
    ``inliers``, ``median_abs_px``, ``rms_px``, ``correlation_factor`` (how many of its
    samples share one sample's worth of noise: ``tau`` of
    :func:`crystalbox.align.solve.correlation_factors`).
``uncertainty_1sigma``
    1-sigma of each free parameter (``rx..tz`` rad/mm, ``f``, ``cx``, ``cy`` px, ``k1``,
    ``k2``), ``centre_mm`` (x, y, z), ``rotation_deg``, ``residual_sigma_px``: the
    Gauss-Newton covariance with correlated samples counted once per independent
    footprint; the noise part only (a bias such as a held principal point is not in it).
``photo``, ``scene``, ``points_file``
    paths and SHA-256 of the inputs, the photo's EXIF focal tags and where the starting
    focal length came from; the scene geometry the aligner used (``model``).
``settings``, ``free_parameters``, ``notes``, ``crystalbox_version``, ``status``.
``scene_camera_toml``
    the ``[camera]`` table (``kind = "opencv"``) to paste into the scene file.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..camera import Camera
from .model import AlignModel


def _stats(r: np.ndarray) -> dict:
    r = np.abs(np.asarray(r, float))
    if r.size == 0:
        return {"median": None, "rms": None, "max": None, "n": 0}
    return {"median": float(np.median(r)), "rms": float(np.sqrt(np.mean(r ** 2))),
            "max": float(r.max()), "n": int(r.size)}


def reprojection_stats(result) -> dict:
    sol = result.solution
    pr = np.linalg.norm(sol.point_residuals, axis=1)[sol.point_inliers] if len(
        sol.point_residuals) else np.zeros(0)
    er = [np.abs(r)[m] for r, m in zip(sol.edge_residuals, sol.edge_inliers)]
    er = np.concatenate(er) if er else np.zeros(0)
    return {"points": _stats(pr), "edges": _stats(er), "all": _stats(np.concatenate([pr, er]))}


def camera_toml(cam: Camera) -> str:
    """The scene format's OpenCV ``[camera]`` table for ``cam``
    (``crystalbox.scenes.schema``: kind, resolution, fx, fy, cx, cy, distortion, pose)."""
    R, t = cam.R, cam.t

    def f(x):
        return repr(float(x))
    rows = ", ".join("[" + ", ".join(f(v) for v in row) + "]" for row in R)
    lines = [
        "[camera]",
        'kind = "opencv"',
        f"resolution = [{cam.width}, {cam.height}]",
        f"fx = {f(cam.fx)}",
        f"fy = {f(cam.fy)}",
        f"cx = {f(cam.cx)}",
        f"cy = {f(cam.cy)}",
        f"distortion = [{', '.join(f(k) for k in cam.dist)}]",
        f"pose = {{ R = [{rows}], t_mm = [{', '.join(f(v) for v in t)}] }}",
    ]
    return "\n".join(lines) + "\n"


def camera_record(cam: Camera) -> dict:
    return cam.to_dict() | {"fov_x_deg": cam.fov_x_deg, "fov_y_deg": cam.fov_y_deg,
                            "mitsuba": cam.mitsuba_sensor()}


def pose_record(result, *, photo, model: AlignModel, scene_path, scene_sha256, points_file,
                settings: dict, version: str) -> dict:
    from ..paths import sha256_file
    cam = result.camera
    sol = result.solution
    pts = []
    reproj = cam.project(result.world) if len(result.world) else np.zeros((0, 2))
    for k, name in enumerate(result.point_names):
        pts.append({
            "name": name, "world_mm": np.asarray(result.world[k]).tolist(),
            "pixel": np.asarray(result.pixels[k]).tolist(), "reprojected": reproj[k].tolist(),
            "residual_px": float(np.linalg.norm(reproj[k] - result.pixels[k])),
            "source": "manual" if name.startswith("manual.") or name in result.manual_names
            else "detected",
            "inlier": bool(sol.point_inliers[k]),
        })
    edges = []
    tau = list(sol.edge_correlation) or [None] * len(sol.edge_residuals)
    for e, r, m, t in zip(result.detection.edges, sol.edge_residuals, sol.edge_inliers, tau):
        rm = np.abs(r[m])
        edges.append({"name": e.name, "world_mm": [e.a.tolist(), e.b.tolist()],
                      "samples": int(len(r)), "inliers": int(m.sum()),
                      "median_abs_px": float(np.median(rm)) if rm.size else None,
                      "rms_px": float(np.sqrt(np.mean(rm ** 2))) if rm.size else None,
                      "correlation_factor": t})
    return {
        "format": "crystalbox-pose/1",
        "crystalbox_version": version,
        "status": "ok",
        "photo": {"path": photo.path, "sha256": photo.sha256, "kind": photo.kind,
                  "width": cam.width, "height": cam.height, "exif": photo.exif,
                  "focal_start_source": result.focal_source},
        "scene": {"path": str(scene_path), "sha256": scene_sha256, "model": model.to_record(),
                  "model_sha256": model.digest(),
                  "world_frame": "the scene's: z up, floor z = 0, millimetres"},
        "points_file": None if points_file is None else
        {"path": str(points_file), "sha256": sha256_file(points_file)},
        "camera": camera_record(cam),
        "reprojection_px": reprojection_stats(result),
        "uncertainty_1sigma": result.solution.std,
        "free_parameters": list(sol.free),
        "settings": settings,
        "notes": list(result.notes),
        "points": pts,
        "edges": edges,
        "scene_camera_toml": camera_toml(cam),
    }


def write_atomic(path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file renamed into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path, obj) -> None:
    write_atomic(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")


# -- overlay ------------------------------------------------------------------------------
def _polyline(cam: Camera, a, b, n=80):
    s = np.linspace(0, 1, n)
    P = np.asarray(a)[None] + s[:, None] * (np.asarray(b) - np.asarray(a))[None]
    P = P[cam.in_front(P)]
    return cam.project(P) if len(P) else np.zeros((0, 2))


def draw_overlay(photo_rgb: np.ndarray, model: AlignModel, cam: Camera | None, detection,
                 result=None, message: str | None = None) -> np.ndarray:
    """8-bit BGR image: the photo (tone-mapped), the projected model (grid yellow, border
    cyan, box edges magenta) when a camera is known, detected points (green crosses), edge
    samples (green dots), the found outline (orange), and a status line."""
    import cv2
    from ..calibrate.texture_finder import perceptual
    img = (np.clip(perceptual(photo_rgb), 0, 1) * 255).astype(np.uint8)
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    img = np.ascontiguousarray(img[:, :, ::-1])
    sh = 4  # sub-pixel drawing: coordinates in 1/16 px

    def pl(pts, color, th=1):
        pts = np.asarray(pts, float)
        pts = pts[np.isfinite(pts).all(1) & (np.abs(pts) < 1e5).all(1)] if len(pts) else pts
        if len(pts) < 2:
            return
        p = np.round(pts * (1 << sh)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [p], False, color, th, cv2.LINE_AA, sh)

    if detection is not None and detection.quad is not None:
        q = np.vstack([detection.quad, detection.quad[:1]])
        pl(q, (0, 128, 255), 1)
    if cam is not None:
        g = model.texture_to_world(model.grid_st())
        for r in range(g.shape[0]):
            pl(_polyline(cam, g[r, 0], g[r, -1]), (0, 230, 255))
        for c in range(g.shape[1]):
            pl(_polyline(cam, g[0, c], g[-1, c]), (0, 230, 255))
        for _, a, b in model.texture_edges():
            pl(_polyline(cam, a, b), (255, 255, 0), 1)
        for _, a, b in model.box_edges(kinds=("top", "free", "floor", "crease")):
            pl(_polyline(cam, a, b), (255, 0, 255), 1)
    if detection is not None:
        for e in detection.edges:
            for u, v in e.pixels:
                cv2.circle(img, (int(round(u * 16)), int(round(v * 16))), 16, (0, 255, 0), -1,
                           cv2.LINE_AA, sh)
    if result is not None:
        for (u, v) in result.pixels:
            cv2.drawMarker(img, (int(round(u)), int(round(v))), (0, 255, 0), cv2.MARKER_CROSS, 7, 1)
    if message:
        for k, line in enumerate(message.split("\n")[:4]):
            y = 22 + 20 * k
            cv2.putText(img, line[:150], (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3,
                        cv2.LINE_AA)
            cv2.putText(img, line[:150], (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                        cv2.LINE_AA)
    return img


def write_png(path, bgr: np.ndarray) -> None:
    import cv2
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise OSError(f"cannot encode the overlay PNG for {path}")
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, path)
