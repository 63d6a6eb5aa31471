"""The OpenCV pinhole camera with radial distortion, as the aligner solves it.

A world point ``X`` (mm) maps to the camera frame by ``X_c = R X + t`` (``R`` from the
rotation vector ``rvec`` by Rodrigues' formula), to normalised coordinates
``x = X_c[0]/X_c[2]``, ``y = X_c[1]/X_c[2]``, is distorted radially,
``x_d = x (1 + k1 r^2 + k2 r^4)`` with ``r^2 = x^2 + y^2`` (OpenCV's model with
``p1 = p2 = k3 = 0``), and lands on pixel ``u = fx x_d + cx``, ``v = fy y_d + cy``
(pixel centres at integer coordinates, OpenCV's convention).  The aligner keeps square
pixels, ``fx = fy = f``.

Mitsuba's ``perspective`` sensor of the same view (no distortion: undistort the photo
first) has ``fov_axis = 'x'``, ``fov = 2 atan(W / (2 f))``, ``principal_point_offset_x =
(W/2 - cx) / W`` and ``..._y = (H/2 - cy) / H`` -- with OpenCV's pixel-centre convention
``cx = (W - 1)/2`` is the centred camera; see :func:`mitsuba_sensor_params`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Camera:
    """Intrinsics ``f, cx, cy`` (pixels), distortion ``k1, k2`` and pose ``rvec, tvec``."""

    f: float
    cx: float
    cy: float
    k1: float
    k2: float
    rvec: np.ndarray
    tvec: np.ndarray
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.f, 0, self.cx], [0, self.f, self.cy], [0, 0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """OpenCV distortion vector ``(k1, k2, p1, p2, k3)``."""
        return np.array([self.k1, self.k2, 0.0, 0.0, 0.0])

    @property
    def R(self) -> np.ndarray:
        import cv2
        return cv2.Rodrigues(np.asarray(self.rvec, float).reshape(3, 1))[0]

    @property
    def centre(self) -> np.ndarray:
        """Camera centre in world coordinates, ``C = -R^T t``."""
        return -self.R.T @ np.asarray(self.tvec, float).reshape(3)

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        return np.asarray(X, float).reshape(-1, 3) @ self.R.T + np.asarray(self.tvec, float).reshape(3)

    def project(self, X: np.ndarray, jacobian: bool = False):
        """Pixels (N, 2) of world points ``X`` (N, 3); with ``jacobian`` also the derivatives
        d(u, v)/d(params), shape (2N, 11), rows u0, v0, u1, ..., columns in the order of
        :data:`PARAM_NAMES` (from OpenCV's ``projectPoints``, with ``fx = fy = f``)."""
        import cv2
        X = np.ascontiguousarray(np.asarray(X, float).reshape(-1, 3))
        px, J = cv2.projectPoints(X, np.asarray(self.rvec, float).reshape(3, 1),
                                  np.asarray(self.tvec, float).reshape(3, 1), self.K, self.dist)
        px = px.reshape(-1, 2)
        if not jacobian:
            return px
        # OpenCV's columns: rvec 3, tvec 3, fx, fy, cx, cy, k1, k2, p1, p2, k3
        Jo = np.asarray(J)
        out = np.empty((Jo.shape[0], len(PARAM_NAMES)))
        out[:, 0:6] = Jo[:, 0:6]
        out[:, 6] = Jo[:, 6] + Jo[:, 7]
        out[:, 7:9] = Jo[:, 8:10]
        out[:, 9:11] = Jo[:, 10:12]
        return px, out

    def params(self) -> np.ndarray:
        return np.concatenate([np.asarray(self.rvec, float).reshape(3),
                               np.asarray(self.tvec, float).reshape(3),
                               [self.f, self.cx, self.cy, self.k1, self.k2]])

    def with_params(self, p: np.ndarray) -> "Camera":
        p = np.asarray(p, float)
        return Camera(f=p[6], cx=p[7], cy=p[8], k1=p[9], k2=p[10], rvec=p[0:3].copy(),
                      tvec=p[3:6].copy(), width=self.width, height=self.height)

    def in_front(self, X: np.ndarray) -> np.ndarray:
        return self.to_camera(X)[:, 2] > 0

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The photo as the distortion-free camera ``K`` would have taken it (bilinear)."""
        import cv2
        m1, m2 = cv2.initUndistortRectifyMap(self.K, self.dist, None, self.K,
                                             (self.width, self.height), cv2.CV_32FC1)
        return cv2.remap(image, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


#: the order of the parameter vector (:meth:`Camera.params`)
PARAM_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz", "f", "cx", "cy", "k1", "k2")


def mitsuba_sensor_params(cam: Camera) -> dict:
    """Mitsuba ``perspective`` sensor settings equal to ``cam`` without its distortion.

    ``fov = 2 atan(W / 2f)`` on the x axis; the principal point offsets are fractions of
    the film size measured from the film centre, ``((W-1)/2 - cx)/W`` and
    ``((H-1)/2 - cy)/H`` (OpenCV pixel centres are integers, so the film centre is at
    ``(W-1)/2``).  Mitsuba's camera looks along +z of its to_world with +y up, while
    OpenCV's looks along +z with +y down: ``to_world = [R^T | C] diag(-1, -1, 1)``.
    """
    W, H = cam.width, cam.height
    R, C = cam.R, cam.centre
    flip = np.diag([-1.0, -1.0, 1.0])
    M = np.eye(4)
    M[:3, :3] = R.T @ flip
    M[:3, 3] = C
    return {
        "fov_axis": "x",
        "fov_deg": float(np.degrees(2 * np.arctan(W / (2 * cam.f)))),
        "principal_point_offset_x": float(((W - 1) / 2 - cam.cx) / W),
        "principal_point_offset_y": float(((H - 1) / 2 - cam.cy) / H),
        "to_world": M.tolist(),
        "film": {"width": W, "height": H},
    }
