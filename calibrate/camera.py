"""The simulated photo camera: OpenCV pinhole intrinsics, radial-tangential distortion, pose.

Conventions (OpenCV, so that :mod:`crystalbox.align` and ``cv2.projectPoints`` agree):

* world -> camera: ``X_cam = R @ X_world + t`` (R a rotation, t in mm);
* camera axes: x right, y down, z forward (the viewing direction);
* normalised point ``(x, y) = (X/Z, Y/Z)``, distorted by Brown-Conrady with
  ``dist = (k1, k2, p1, p2, k3)``::

      r² = x² + y²,  s = 1 + k1 r² + k2 r⁴ + k3 r⁶
      x_d = x s + 2 p1 x y + p2 (r² + 2 x²)
      y_d = y s + p1 (r² + 2 y²) + 2 p2 x y

* pixel ``u = fx x_d + cx``, ``v = fy y_d + cy``, with the centre of the top-left pixel
  at ``(0, 0)`` (OpenCV's convention).

:meth:`SimCamera.pixel_rays` inverts the distortion by fixed-point iteration (the same
scheme as OpenCV's ``undistortPoints``) and returns world-space rays, for the
simulator's per-pixel back-projection.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


def rotation_from_rodrigues(rvec) -> np.ndarray:
    """Rotation matrix of a Rodrigues vector (axis * angle in radians)."""
    rvec = np.asarray(rvec, dtype=float).reshape(3)
    theta = float(np.linalg.norm(rvec))
    if theta < 1e-15:
        return np.eye(3)
    k = rvec / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * (Kx @ Kx)


def rodrigues_from_rotation(R) -> np.ndarray:
    """Rodrigues vector of a rotation matrix (inverse of :func:`rotation_from_rodrigues`)."""
    R = np.asarray(R, dtype=float)
    cos_t = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    theta = np.arccos(cos_t)
    if theta < 1e-12:
        return np.zeros(3)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.pi - theta < 1e-6:  # near 180°: use the symmetric part
        A = (R + np.eye(3)) / 2
        axis = A[np.argmax(np.diag(A))]
        axis = axis / np.linalg.norm(axis)
        return axis * theta
    return w / (2 * np.sin(theta)) * theta


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV ``(R, t)`` of a camera at ``eye`` looking at ``target`` with world ``up``
    appearing upwards in the image (i.e. towards -y of the camera)."""
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the viewing direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


@dataclass(frozen=True, eq=False)
class SimCamera:
    """An OpenCV camera: image size, intrinsics, distortion and pose (see module doc)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        d = tuple(float(x) for x in self.dist) + (0.0,) * (5 - len(self.dist))
        object.__setattr__(self, "dist", d[:5])
        object.__setattr__(self, "R", np.asarray(self.R, dtype=float).reshape(3, 3))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=float).reshape(3))

    # -- convenience --------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def rvec(self) -> np.ndarray:
        return rodrigues_from_rotation(self.R)

    def replace(self, **kw) -> "SimCamera":
        return replace(self, **kw)

    def to_dict(self) -> dict:
        """JSON-ready description (OpenCV K, dist, R, t, rvec, centre)."""
        return {
            "model": "opencv",
            "width": self.width, "height": self.height,
            "K": self.K.tolist(), "dist": list(self.dist),
            "R": self.R.tolist(), "t": self.t.tolist(), "rvec": self.rvec.tolist(),
            "center_mm": self.center.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "SimCamera":
        K = np.asarray(d["K"], dtype=float)
        R = np.asarray(d["R"], dtype=float) if "R" in d else rotation_from_rodrigues(d["rvec"])
        return cls(int(d["width"]), int(d["height"]), K[0, 0], K[1, 1], K[0, 2], K[1, 2],
                   tuple(d.get("dist", (0, 0, 0, 0, 0))), R, np.asarray(d["t"], dtype=float))

    # -- projection ---------------------------------------------------------------------
    def distort(self, x, y):
        """Apply the Brown-Conrady model to normalised coordinates (arrays)."""
        k1, k2, p1, p2, k3 = self.dist
        r2 = x * x + y * y
        s = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * s + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * s + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return xd, yd

    def undistort(self, xd, yd, iterations: int = 20):
        """Invert :meth:`distort` by fixed-point iteration (as OpenCV undistortPoints)."""
        k1, k2, p1, p2, k3 = self.dist
        x, y = np.array(xd, dtype=float), np.array(yd, dtype=float)
        for _ in range(iterations):
            r2 = x * x + y * y
            s = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x = (xd - dx) / s
            y = (yd - dy) / s
        return x, y

    def project(self, points_world) -> np.ndarray:
        """Pixel coordinates (..., 2) of world points (..., 3) in mm, with distortion.

        Points behind the camera (Z <= 0) give NaN.
        """
        P = np.asarray(points_world, dtype=float)
        Xc = P @ self.R.T + self.t
        Z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(Z > 0, Xc[..., 0] / Z, np.nan)
            y = np.where(Z > 0, Xc[..., 1] / Z, np.nan)
        xd, yd = self.distort(x, y)
        return np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=-1)

    def pixel_rays(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """World-space rays through pixel positions ``(u, v)`` (arrays, OpenCV pixels).

        Returns ``(origin (3,), directions (..., 3) unit)``.
        """
        xd = (np.asarray(u, dtype=float) - self.cx) / self.fx
        yd = (np.asarray(v, dtype=float) - self.cy) / self.fy
        x, y = self.undistort(xd, yd)
        d_cam = np.stack([x, y, np.ones_like(x)], axis=-1)
        d_cam /= np.linalg.norm(d_cam, axis=-1, keepdims=True)
        return self.center, d_cam @ self.R  # R^T d for row vectors
