"""Sensors: which backward ray leaves each pixel sample (Dr.Jit, vectorised).

* a :class:`crystalbox.camera.Camera` (pinhole, thin lens, the paper's camera obscura):
  :func:`camera_rays` traces its :class:`~crystalbox.camera.Film` -- the camera in the
  tracer's continuous pixel coordinates (pixel ``j`` covers ``[j, j + 1)``); with an
  aperture the rays start on the lens (thin lens, focused at ``focus_distance``) or in
  the hole (camera obscura, no focus distance);
* :class:`Conoscope` -- an angular image: image radius ``r`` maps to the direction at
  ``theta`` from the axis with ``sin theta = NA r / r_max``, azimuth = image azimuth,
  rays through a small field disk around the focus.

:func:`generate` makes the rays of either for arrays of pixel samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera, look_at
from ..errors import UserError


def _rotate(mi, Rm, v):
    """``Rm @ v`` for a 3x3 nested list of floats and a Dr.Jit vector."""
    return mi.Vector3f(Rm[0][0] * v.x + Rm[0][1] * v.y + Rm[0][2] * v.z,
                       Rm[1][0] * v.x + Rm[1][1] * v.y + Rm[1][2] * v.z,
                       Rm[2][0] * v.x + Rm[2][1] * v.y + Rm[2][2] * v.z)


def generate(mi, camera, px, py, u_lens):
    """Backward rays for pixel samples of a :class:`~crystalbox.camera.Camera` or a
    :class:`Conoscope`: ``px, py`` continuous pixel coordinates (Float), ``u_lens`` a
    Point2f in [0, 1)^2. Returns ``(origin, direction, valid, e1)`` with ``e1`` the image-x
    axis made transverse to the ray (the Stokes basis of the output: e1 = image right,
    e2 = k x e1 with k = -direction, image up at the centre)."""
    if isinstance(camera, Camera):
        return camera_rays(mi, camera.film(), px, py, u_lens)
    return camera.generate(mi, px, py, u_lens)


def camera_rays(mi, film, px, py, u_lens):
    """:func:`generate` for a :class:`~crystalbox.camera.Film`."""
    import drjit as dr

    dx = (px - film.cx) / film.fx
    dy = (py - film.cy) / film.fy
    d_cam = mi.Vector3f(dx, dy, 1.0)
    o_cam = mi.Vector3f(0.0)
    if film.aperture_radius > 0:
        disk = mi.warp.square_to_uniform_disk_concentric(u_lens) * film.aperture_radius
        lens = mi.Vector3f(disk.x, disk.y, 0.0)
        if film.focus_distance:  # thin lens: all rays of a pixel meet at the focus plane
            focus = d_cam * film.focus_distance
            d_cam = focus - lens
        # camera obscura with a hole: rays from the pixel's screen point through the hole,
        # i.e. the same direction as the pinhole ray, offset by the hole sample
        o_cam = lens
    d_cam = dr.normalize(d_cam)
    R = film.camera_to_world
    Rm = [[float(R[i, j]) for j in range(3)] for i in range(3)]
    direction = _rotate(mi, Rm, d_cam)
    origin = _rotate(mi, Rm, o_cam) + mi.Vector3f(*[float(x) for x in film.origin])
    xcam = mi.Vector3f(Rm[0][0], Rm[1][0], Rm[2][0])
    e1 = dr.normalize(xcam - dr.dot(xcam, direction) * direction)
    valid = mi.Bool(True)
    return mi.Point3f(origin), direction, valid, e1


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

    def generate(self, mi, px, py, u_lens):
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
        direction = _rotate(mi, Rm, d_cam)
        field_pt = _rotate(mi, Rm, mi.Vector3f(disk.x, disk.y, 0.0)) + mi.Vector3f(
            *[float(v) for v in self.focus])
        origin = field_pt - direction * self.working_distance
        xcam = mi.Vector3f(Rm[0][0], Rm[1][0], Rm[2][0])
        e1 = xcam - dr.dot(xcam, direction) * direction
        e1 = dr.normalize(dr.select(dr.norm(e1) > 1e-6, e1, mi.Vector3f(Rm[0][1], Rm[1][1], Rm[2][1])))
        return mi.Point3f(origin), direction, valid, e1


def conoscope(width: int, height: int, numerical_aperture: float, focus, axis, up=(0.0, 1.0, 0.0),
              field_radius: float = 0.05, working_distance: float = 10.0) -> Conoscope:
    """Conoscope looking along ``axis`` (towards the specimen) at ``focus``."""
    focus = np.asarray(focus, float)
    R = look_at(focus - np.asarray(axis, float), focus, up).T
    return Conoscope(width, height, numerical_aperture, focus, R, field_radius, working_distance)
