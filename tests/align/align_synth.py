"""Helpers for the align tests: cameras of known pose, simulated photos with their truth."""
from __future__ import annotations

import numpy as np

import crystalbox  # noqa: F401  (libLLVM before drjit)
from crystalbox.align.camera import Camera


def look_at_camera(eye, target, f, W, H, cx=None, cy=None, k1=0.0, k2=0.0) -> Camera:
    """An OpenCV camera at ``eye`` looking at ``target`` with world z up (image y down)."""
    import cv2
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return Camera(f, (W - 1) / 2 if cx is None else cx, (H - 1) / 2 if cy is None else cy,
                  k1, k2, cv2.Rodrigues(R)[0].ravel(), -R @ eye, W, H)


def rotation_error_deg(R1, R2) -> float:
    c = (np.trace(np.asarray(R1) @ np.asarray(R2).T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def errors(cam: Camera, true_R, true_centre, true_f, target) -> dict:
    """Rotation error (deg), camera-position error (fraction of the camera distance to
    ``target``), focal-length error (fraction)."""
    dist = np.linalg.norm(np.asarray(true_centre) - np.asarray(target))
    return {"rot_deg": rotation_error_deg(cam.R, true_R),
            "pos_rel": float(np.linalg.norm(cam.centre - np.asarray(true_centre)) / dist),
            "f_rel": float(abs(cam.f / true_f - 1))}


def wide_sim_camera(seed: int, W: int, H: int, box_mm):
    """A simulator camera (SimCamera) that frames the whole box from the open front, so
    the walls' top edges show: random azimuth, elevation, distance, focal length,
    principal point offset (sigma 6 px) and barrel distortion."""
    from crystalbox.calibrate.camera import SimCamera, look_at
    rng = np.random.default_rng(100 + seed)
    X, Y, Z = box_mm
    centre = np.array([X / 2, Y / 2, 40.0])
    az = np.radians(rng.uniform(-25, 25))
    el = np.radians(rng.uniform(40, 60))
    D = rng.uniform(650, 800)
    eye = centre + D * np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
    R, t = look_at(eye, centre + rng.normal(0, 10, 3), up=(0, 0, 1))
    f = W * rng.uniform(1.1, 1.4)
    return SimCamera(W, H, f, f, (W - 1) / 2 + rng.normal(0, 6), (H - 1) / 2 + rng.normal(0, 6),
                     (rng.uniform(-0.12, -0.02), rng.uniform(0, 0.05), 0, 0, 0), R, t), \
        float(rng.uniform(0.8, 1.6))
