"""Sensors: which backward ray leaves each pixel sample.

Every perspective sensor is reduced to one form, an OpenCV camera: intrinsics
``fx, fy, cx, cy`` (pixels), image size ``W x H``, a pose (camera-to-world
rotation whose columns are the camera axes x = image right, y = image down,
z = forward, and the centre of projection), and an optional aperture.

* :func:`paper_pinhole` -- Debelov & Kozlov section 4.3.4: a camera obscura
  with a screen ``sw x sh`` at distance ``zn`` behind the hole and an
  ``M x N`` matrix, so ``fx = zn M / sw``, ``fy = zn N / sh``, ``c = (M/2, N/2)``;
  a hole of diameter ``R > 0`` (no lens) blurs by sampling the hole.
* :func:`thin_lens` -- aperture radius, focus distance (a lens focused at that
  distance, Kolb/Cook thin-lens model).
* :func:`opencv_camera` -- ``K`` and ``R, t`` (world -> camera:
  ``X_c = R X_w + t``), the form :mod:`crystalbox.align` estimates.
* :class:`Conoscope` -- an angular image: image radius ``r`` maps to the
  direction at ``theta`` from the axis with ``sin theta = NA r / r_max``,
  azimuth = image azimuth, rays through a small field disk around the focus.

:meth:`~Camera.generate` makes rays for arrays of pixel samples (Dr.Jit,
vectorised). :meth:`Camera.mitsuba_sensor` gives the equivalent Mitsuba
``perspective`` / ``thinlens`` sensor for parity tests, with ``fov_axis='x'``,
``fov = 2 atan(W / 2 fx)`` and principal point offsets
``((W/2 - cx)/W, (H/2 - cy)/H)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UserError


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world rotation (columns: right, down, forward) looking from ``position`` at ``target``."""
    p, t, u = (np.asarray(v, float) for v in (position, target, up))
    f = t - p
    if np.linalg.norm(f) == 0:
        raise UserError("camera position and target coincide", field="camera.target")
    f = f / np.linalg.norm(f)
    r = np.cross(f, u)
    if np.linalg.norm(r) < 1e-9:
        raise UserError("camera 'up' is parallel to the viewing direction", field="camera.up")
    r = r / np.linalg.norm(r)
    d = np.cross(f, r)  # image down
    return np.stack([r, d, f], axis=1)


@dataclass(frozen=True)
class Camera:
    """A perspective camera in OpenCV form (see module doc)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rotation: np.ndarray            # camera-to-world, columns x right, y down, z forward
    position: np.ndarray            # centre of projection (mm)
    aperture_radius: float = 0.0    # mm; 0 = pinhole
    focus_distance: float | None = None  # thin lens focus (mm); None with aperture > 0 = pinhole hole
    kind: str = "pinhole"

    def __post_init__(self):
        if self.width < 1 or self.height < 1:
            raise UserError(f"image size must be positive, got {self.width}x{self.height}",
                            field="camera.resolution")
        if not (self.fx > 0 and self.fy > 0):
            raise UserError("focal lengths must be > 0", field="camera.intrinsics")

    def resized(self, width: int, height: int) -> "Camera":
        """The same view at another resolution (intrinsics scaled)."""
        sx, sy = width / self.width, height / self.height
        return Camera(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy,
                      self.rotation, self.position, self.aperture_radius, self.focus_distance,
                      self.kind)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "width": self.width, "height": self.height,
                "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "rotation": np.asarray(self.rotation).tolist(),
                "position": np.asarray(self.position).tolist(),
                "aperture_radius": self.aperture_radius, "focus_distance": self.focus_distance}

    def project(self, points) -> np.ndarray:
        """World points (N, 3) -> pixel coordinates (N, 2) (pixel centres at i + 0.5)."""
        X = (np.atleast_2d(points) - self.position) @ self.rotation  # camera coords
        return np.stack([self.fx * X[:, 0] / X[:, 2] + self.cx, self.fy * X[:, 1] / X[:, 2] + self.cy], 1)

    # ------------------------------------------------------------------ Dr.Jit
    def generate(self, mi, px, py, u_film, u_lens):
        """Backward rays for pixel samples.

        ``px, py``: continuous pixel coordinates (Float), ``u_lens``: Point2f in
        [0, 1)^2. Returns ``(origin, direction, valid, e1)`` with ``e1`` the image-x
        axis made transverse to the ray (the Stokes basis of the output: e1 = image
        right, e2 = k x e1 with k = -direction, image up at the centre).
        """
        import drjit as dr

        R = self.rotation
        dx = (px - self.cx) / self.fx
        dy = (py - self.cy) / self.fy
        d_cam = mi.Vector3f(dx, dy, 1.0)
        o_cam = mi.Vector3f(0.0)
        if self.aperture_radius > 0:
            disk = mi.warp.square_to_uniform_disk_concentric(u_lens) * self.aperture_radius
            lens = mi.Vector3f(disk.x, disk.y, 0.0)
            if self.focus_distance:  # thin lens: all rays of a pixel meet at the focus plane
                focus = d_cam * self.focus_distance
                d_cam = focus - lens
            # camera obscura with a hole: rays from the pixel's screen point through the hole,
            # i.e. the same direction as the pinhole ray, offset by the hole sample
            o_cam = lens
        d_cam = dr.normalize(d_cam)
        Rm = [[float(R[i, j]) for j in range(3)] for i in range(3)]

        def rot(v):
            return mi.Vector3f(Rm[0][0] * v.x + Rm[0][1] * v.y + Rm[0][2] * v.z,
                               Rm[1][0] * v.x + Rm[1][1] * v.y + Rm[1][2] * v.z,
                               Rm[2][0] * v.x + Rm[2][1] * v.y + Rm[2][2] * v.z)

        direction = rot(d_cam)
        origin = rot(o_cam) + mi.Vector3f(*[float(x) for x in self.position])
        xcam = mi.Vector3f(Rm[0][0], Rm[1][0], Rm[2][0])
        e1 = dr.normalize(xcam - dr.dot(xcam, direction) * direction)
        valid = mi.Bool(True)
        return mi.Point3f(origin), direction, valid, e1

    def mitsuba_sensor(self, spp: int = 16, rfilter: str = "box") -> dict:
        """Equivalent Mitsuba sensor dict (perspective or thinlens), for parity renders."""
        from ..jit import mitsuba

        mi = mitsuba()
        W, H = self.width, self.height
        fov = math.degrees(2 * math.atan(W / (2 * self.fx)))
        # Mitsuba's camera frame: x left, y up, z forward = ours rotated 180 deg about z
        R = np.asarray(self.rotation) @ np.diag([-1.0, -1.0, 1.0])
        M = np.eye(4)
        M[:3, :3] = R
        M[:3, 3] = self.position
        d = {
            "type": "thinlens" if (self.aperture_radius > 0 and self.focus_distance) else "perspective",
            "fov_axis": "x", "fov": fov,
            "principal_point_offset_x": (W / 2 - self.cx) / W,
            "principal_point_offset_y": (H / 2 - self.cy) / H,
            "to_world": mi.ScalarTransform4f(M.tolist()),
            "near_clip": 1e-3, "far_clip": 1e6,
            "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": rfilter},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp},
        }
        if d["type"] == "thinlens":
            d["aperture_radius"] = self.aperture_radius
            d["focus_distance"] = self.focus_distance
        if abs(self.fx - self.fy) > 1e-6 * self.fx:
            raise UserError("Mitsuba's perspective sensor needs square pixels (fx = fy)",
                            field="camera.intrinsics")
        return d


def paper_pinhole(sw: float, sh: float, zn: float, M: int, N: int, position, target,
                  up=(0.0, 0.0, 1.0), R: float = 0.0) -> Camera:
    """The paper's camera obscura (section 4.3.4): screen sw x sh (mm) at zn behind the hole, M x N pixels."""
    if abs(M / N - sw / sh) > 1e-3 * (sw / sh):
        raise UserError(f"M/N = {M}/{N} must equal sw/sh = {sw}/{sh} (the paper's condition)",
                        field="camera.resolution")
    if not (zn > 0 and sw > 0 and sh > 0):
        raise UserError("sw, sh and zn must be > 0 mm", field="camera")
    return Camera(M, N, zn * M / sw, zn * N / sh, M / 2, N / 2, look_at(position, target, up),
                  np.asarray(position, float), aperture_radius=R / 2, focus_distance=None,
                  kind="paper_pinhole")


def thin_lens(width: int, height: int, fov_x_deg: float, position, target, up=(0.0, 0.0, 1.0),
              aperture_radius: float = 0.0, focus_distance: float | None = None) -> Camera:
    """A thin-lens camera (pinhole when aperture_radius = 0) with a horizontal field of view."""
    fx = width / (2 * math.tan(math.radians(fov_x_deg) / 2))
    if aperture_radius > 0 and not focus_distance:
        focus_distance = float(np.linalg.norm(np.asarray(target, float) - np.asarray(position, float)))
    return Camera(width, height, fx, fx, width / 2, height / 2, look_at(position, target, up),
                  np.asarray(position, float), aperture_radius, focus_distance,
                  kind="thin_lens" if aperture_radius > 0 else "pinhole")


def opencv_camera(K, R, t, width: int, height: int) -> Camera:
    """Camera from OpenCV intrinsics ``K`` and extrinsics ``X_c = R X_w + t``."""
    K = np.asarray(K, float)
    R = np.asarray(R, float)
    if R.shape == (3,) or R.size == 3:  # a Rodrigues vector
        import cv2

        R, _ = cv2.Rodrigues(np.asarray(R, float).reshape(3))
    t = np.asarray(t, float).reshape(3)
    return Camera(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], R.T, -R.T @ t, kind="opencv")


@dataclass(frozen=True)
class Conoscope:
    """An angular (conoscopic) image of the light passing a focus point.

    Image radius r (pixels from the centre, r_max = min(W, H)/2) maps to a
    direction at theta from the axis with ``sin theta = NA r / r_max``, the light's
    direction (specimen -> observer) tilted towards the pixel's side of the image; rays
    pass through a disk of ``field_radius`` (mm) about ``focus`` normal to the
    axis, starting ``working_distance`` in front of it. Pixels outside r_max are
    not sampled (black).
    """

    width: int
    height: int
    numerical_aperture: float
    focus: np.ndarray
    rotation: np.ndarray  # columns: image right, image down, axis (towards the specimen)
    field_radius: float = 0.05
    working_distance: float = 10.0
    kind: str = "conoscope"

    def __post_init__(self):
        if not (0 < self.numerical_aperture <= 1):
            raise UserError(f"NA must be in (0, 1] in air, got {self.numerical_aperture}",
                            field="camera.numerical_aperture")

    def resized(self, width: int, height: int) -> "Conoscope":
        return Conoscope(width, height, self.numerical_aperture, self.focus, self.rotation,
                         self.field_radius, self.working_distance)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "width": self.width, "height": self.height,
                "numerical_aperture": self.numerical_aperture,
                "focus": np.asarray(self.focus).tolist(),
                "rotation": np.asarray(self.rotation).tolist(),
                "field_radius": self.field_radius, "working_distance": self.working_distance}

    def direction_of(self, px, py):
        """NumPy: unit camera-frame direction of the backward ray (NaN outside r_max)."""
        r_max = min(self.width, self.height) / 2
        x = self.width / 2 - np.asarray(px, float)
        y = self.height / 2 - np.asarray(py, float)
        s = self.numerical_aperture * np.hypot(x, y) / r_max
        with np.errstate(invalid="ignore", divide="ignore"):
            phi = np.arctan2(y, x)
            c = np.sqrt(1 - s**2)
        out = np.stack([s * np.cos(phi), s * np.sin(phi), c], -1)
        out[np.hypot(x, y) > r_max] = np.nan
        return out

    def generate(self, mi, px, py, u_film, u_lens):
        import drjit as dr

        r_max = min(self.width, self.height) / 2
        x = px - self.width / 2
        y = py - self.height / 2
        r = dr.sqrt(x * x + y * y)
        valid = r <= r_max
        s = dr.minimum(self.numerical_aperture * r / r_max, 1.0)
        rs = dr.select(r > 0, 1.0 / dr.select(r > 0, r, 1.0), 0.0)
        # a pixel right of (above) the centre sees light travelling towards the observer
        # tilted right (up): the backward ray is tilted the other way
        d_cam = mi.Vector3f(-s * x * rs, -s * y * rs, dr.safe_sqrt(1 - s * s))
        disk = mi.warp.square_to_uniform_disk_concentric(u_lens) * self.field_radius
        Rm = [[float(self.rotation[i, j]) for j in range(3)] for i in range(3)]

        def rot(v):
            return mi.Vector3f(Rm[0][0] * v.x + Rm[0][1] * v.y + Rm[0][2] * v.z,
                               Rm[1][0] * v.x + Rm[1][1] * v.y + Rm[1][2] * v.z,
                               Rm[2][0] * v.x + Rm[2][1] * v.y + Rm[2][2] * v.z)

        direction = rot(d_cam)
        field_pt = rot(mi.Vector3f(disk.x, disk.y, 0.0)) + mi.Vector3f(*[float(v) for v in self.focus])
        origin = field_pt - direction * self.working_distance
        xcam = mi.Vector3f(Rm[0][0], Rm[1][0], Rm[2][0])
        e1 = xcam - dr.dot(xcam, direction) * direction
        e1 = dr.normalize(dr.select(dr.norm(e1) > 1e-6, e1, mi.Vector3f(Rm[0][1], Rm[1][1], Rm[2][1])))
        return mi.Point3f(origin), direction, valid, e1


def conoscope(width: int, height: int, numerical_aperture: float, focus, axis, up=(0.0, 1.0, 0.0),
              field_radius: float = 0.05, working_distance: float = 10.0) -> Conoscope:
    """Conoscope looking along ``axis`` (towards the specimen) at ``focus``."""
    focus = np.asarray(focus, float)
    R = look_at(focus - np.asarray(axis, float), focus, up)
    return Conoscope(width, height, numerical_aperture, focus, R, field_radius, working_distance)
