"""Helpers for the align tests: cameras of known pose, simulated photos with their truth."""
from __future__ import annotations

import numpy as np

import crystalbox  # noqa: F401  (libLLVM before drjit)
from crystalbox.align.solve import aligner_camera
from crystalbox.camera import Camera, intrinsic_matrix, look_at


def look_at_camera(eye, target, f, W, H, cx=None, cy=None, k1=0.0, k2=0.0) -> Camera:
    """The aligner's camera at ``eye`` looking at ``target`` with world z up (image y down)."""
    eye = np.asarray(eye, float)
    R = look_at(eye, target)
    return aligner_camera(f, (W - 1) / 2 if cx is None else cx, (H - 1) / 2 if cy is None else cy,
                          W, H, k1, k2, R, -R @ eye)


def rotation_error_deg(R1, R2) -> float:
    c = (np.trace(np.asarray(R1) @ np.asarray(R2).T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def errors(cam: Camera, true_R, true_centre, true_f, target) -> dict:
    """Rotation error (deg), camera-position error (fraction of the camera distance to
    ``target``), focal-length error (fraction)."""
    dist = np.linalg.norm(np.asarray(true_centre) - np.asarray(target))
    return {"rot_deg": rotation_error_deg(cam.R, true_R),
            "pos_rel": float(np.linalg.norm(cam.centre - np.asarray(true_centre)) / dist),
            "f_rel": float(abs(cam.fx / true_f - 1))}


def wide_sim_camera(seed: int, W: int, H: int, box_mm):
    """A simulator camera that frames the whole box from the open front, so
    the walls' top edges show: random azimuth, elevation, distance, focal length,
    principal point offset (sigma 6 px) and barrel distortion."""
    rng = np.random.default_rng(100 + seed)
    X, Y, Z = box_mm
    centre = np.array([X / 2, Y / 2, 40.0])
    az = np.radians(rng.uniform(-25, 25))
    el = np.radians(rng.uniform(40, 60))
    D = rng.uniform(650, 800)
    eye = centre + D * np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
    R = look_at(eye, centre + rng.normal(0, 10, 3), up=(0, 0, 1))
    f = W * rng.uniform(1.1, 1.4)
    K = intrinsic_matrix(f, f, (W - 1) / 2 + rng.normal(0, 6), (H - 1) / 2 + rng.normal(0, 6))
    return Camera(W, H, K, (rng.uniform(-0.12, -0.02), rng.uniform(0, 0.05), 0, 0, 0), R,
                  -R @ eye), \
        float(rng.uniform(0.8, 1.6))
