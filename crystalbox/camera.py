"""The camera: one pinhole model, in OpenCV's terms, for every room of crystalbox.

Conventions (OpenCV's ``calib3d`` camera model; Bradski & Kaehler, *Learning OpenCV*,
ch. 11):

* pose: world -> camera ``X_c = R X_w + t`` (mm); camera axes x = image right, y = image
  down, z = forward (the viewing direction); the centre of projection ``C = -R^T t``;
* intrinsics ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (pixels) and the distortion
  coefficients ``dist = (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4[, tx, ty]]]])``
  (Brown-Conrady radial-tangential, with OpenCV's rational, thin-prism and tilt terms);
* pixel coordinates: the centre of the pixel in column ``j``, row ``i`` is at ``(j, i)``;
* an optional aperture for the renderer: a thin lens of ``aperture_radius`` focused at
  ``focus_distance`` (Kolb, Mitchell & Hanrahan 1995), or, with no focus distance, the
  camera obscura's hole of Debelov & Kozlov section 4.3.4.

Rotation vectors, projection (with its Jacobian), undistortion of points and of images are
OpenCV's own (``cv2.Rodrigues``, ``cv2.projectPoints``, ``cv2.undistortPoints``,
``cv2.undistort``); ``tests/test_camera.py`` checks them against Rodrigues' formula and the
Brown-Conrady model written out.

Film coordinates
----------------
A renderer addresses the film continuously: pixel ``j`` covers ``[j, j + 1)``, so its
centre is at ``j + 0.5``, half a pixel from OpenCV's. :meth:`Camera.film` gives the camera
in those coordinates (:class:`Film`, what the crystal tracer's ray generation consumes) and
:meth:`Camera.mitsuba_sensor` Mitsuba's ``perspective`` (or ``thinlens``) sensor of it:
``fov_axis = 'x'``, ``fov = 2 atan(W / 2 fx)``, principal point offsets
``((W/2 - cx_film)/W, (H/2 - cy_film)/H) = (((W-1)/2 - cx)/W, ((H-1)/2 - cy)/H)``.
:data:`FILM_OFFSET` is the one place where the two conventions meet. Neither renders lens
distortion: undistort a photo first (:meth:`Camera.undistort_image`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import UserError

#: film coordinate - OpenCV pixel coordinate: OpenCV puts pixel centres on integers, the
#: film (the tracer, Mitsuba) on half-integers
FILM_OFFSET = 0.5

#: OpenCV's distortion vector lengths (a shorter one is padded with zeros to 5)
_DIST_LENGTHS = (5, 8, 12, 14)

#: cv2.undistortPoints iterates a fixed point (OpenCV's default stops after 5 steps, short
#: of convergence under strong distortion): to 1e-10 px
_UNDISTORT_CRITERIA = (3, 40, 1e-10)  # cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World -> camera rotation ``R`` (rows: image right, image down, forward) of a camera
    at ``position`` looking at ``target``, with ``up`` towards the top of the image."""
    p, t, u = (np.asarray(v, float) for v in (position, target, up))
    f = t - p
    n = np.linalg.norm(f)
    if not n > 0:
        raise UserError("camera position and target coincide", field="camera.target")
    f = f / n
    r = np.cross(f, u)
    if np.linalg.norm(r) < 1e-9:
        raise UserError("camera 'up' is parallel to the viewing direction", field="camera.up")
    r = r / np.linalg.norm(r)
    return np.stack([r, np.cross(f, r), f])


def field_of_view_deg(extent: float, focal: float) -> float:
    """The full angle (degrees) a film of ``extent`` subtends at ``focal`` (same units)."""
    return math.degrees(2 * math.atan(extent / (2 * focal)))


def intrinsic_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """OpenCV's ``K``."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def centred_intrinsics(width: int, height: int, fx: float, fy: float | None = None) -> np.ndarray:
    """``K`` with the principal point at the centre of a ``width x height`` film."""
    return intrinsic_matrix(fx, fx if fy is None else fy, width / 2 - FILM_OFFSET,
                            height / 2 - FILM_OFFSET)


@dataclass(frozen=True, eq=False)
class Film:
    """A camera in film coordinates (module doc): a film point ``(x, y)`` is seen along the
    camera-frame direction ``((x - cx)/fx, (y - cy)/fy, 1)``, turned into the world by
    ``camera_to_world`` (columns: image right, image down, forward) from ``origin``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    camera_to_world: np.ndarray
    origin: np.ndarray
    aperture_radius: float
    focus_distance: float | None


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera in OpenCV's terms (module doc).

    ``R`` may be given as a rotation vector (3,). ``placed_at``: the centre of projection
    of a camera placed by it (:meth:`at`), kept as given so that the renderer's rays start
    exactly there (``-R^T t`` rounds); None: the centre is ``-R^T t``.
    """

    width: int
    height: int
    K: np.ndarray
    dist: tuple = ()
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    aperture_radius: float = 0.0
    focus_distance: float | None = None
    placed_at: np.ndarray | None = None

    def __post_init__(self):
        if int(self.width) != self.width or int(self.height) != self.height or not (
                self.width >= 1 and self.height >= 1):
            raise UserError(f"image size must be positive, got {self.width}x{self.height}",
                            field="camera.resolution")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        K = np.array(self.K, dtype=float)
        if K.shape != (3, 3) or K[0, 1] != 0 or K[1, 0] != 0 or tuple(K[2]) != (0.0, 0.0, 1.0):
            raise UserError("K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]",
                            field="camera.intrinsics")
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise UserError("focal lengths must be > 0", field="camera.intrinsics")
        object.__setattr__(self, "K", K)
        d = tuple(float(x) for x in self.dist)
        d = d + (0.0,) * max(0, 5 - len(d))  # (k1, k2): the other coefficients 0
        if len(d) not in _DIST_LENGTHS:
            raise UserError(f"OpenCV distortion has at most 5, or 8, 12 or 14 coefficients, "
                            f"got {len(self.dist)}", field="camera.distortion")
        object.__setattr__(self, "dist", d)
        R = np.array(self.R, dtype=float)
        if R.size == 3:
            import cv2

            R = cv2.Rodrigues(R.reshape(3, 1))[0]
        object.__setattr__(self, "R", R.reshape(3, 3))
        object.__setattr__(self, "t", np.array(self.t, dtype=float).reshape(3))
        if self.placed_at is not None:
            C = np.array(self.placed_at, dtype=float).reshape(3)
            D = -self.R.T @ self.t
            if not np.allclose(C, D, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(D).max())):
                raise ValueError(f"placed_at {C.tolist()} is not -R^T t = {D.tolist()}")
            object.__setattr__(self, "placed_at", C)
        object.__setattr__(self, "aperture_radius", float(self.aperture_radius))
        if self.aperture_radius < 0:
            raise UserError("the aperture radius must be >= 0", field="camera.aperture")
        if self.focus_distance is not None:
            object.__setattr__(self, "focus_distance", float(self.focus_distance))

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def at(cls, width: int, height: int, K, R, centre, **kw) -> "Camera":
        """The camera with rotation ``R`` (matrix or rotation vector) and centre of
        projection ``centre`` (``t = -R C``)."""
        cam = cls(width, height, K, R=R, **kw)  # R as a matrix
        C = np.array(centre, dtype=float).reshape(3)
        return replace(cam, t=-cam.R @ C, placed_at=C)

    @classmethod
    def looking_at(cls, width: int, height: int, fov_x_deg: float, position, target,
                   up=(0.0, 0.0, 1.0), **kw) -> "Camera":
        """A centred camera with square pixels and a horizontal field of view ``fov_x_deg``
        at ``position`` looking at ``target`` (:func:`look_at`)."""
        fx = width / (2 * math.tan(math.radians(fov_x_deg) / 2))
        return cls.at(width, height, centred_intrinsics(width, height, fx),
                      look_at(position, target, up), position, **kw)

    # -- parameters -----------------------------------------------------------------------
    @property
    def centre(self) -> np.ndarray:
        """The centre of projection (world, mm)."""
        return -self.R.T @ self.t if self.placed_at is None else self.placed_at

    # K's four entries by name (OpenCV's pixel units; cx, cy with pixel centres on integers)
    fx = property(lambda self: float(self.K[0, 0]))
    fy = property(lambda self: float(self.K[1, 1]))
    cx = property(lambda self: float(self.K[0, 2]))
    cy = property(lambda self: float(self.K[1, 2]))

    @property
    def rvec(self) -> np.ndarray:
        """The rotation vector of ``R`` (axis times angle, radians)."""
        import cv2

        return cv2.Rodrigues(self.R)[0].reshape(3)

    @property
    def dist_coeffs(self) -> np.ndarray:
        """``dist`` as the array OpenCV's functions take."""
        return np.array(self.dist)

    @property
    def has_distortion(self) -> bool:
        return any(x != 0 for x in self.dist)

    @property
    def fov_x_deg(self) -> float:
        return field_of_view_deg(self.width, self.fx)

    @property
    def fov_y_deg(self) -> float:
        return field_of_view_deg(self.height, self.fy)

    def resized(self, width: int, height: int, *, square_pixels: bool = False) -> "Camera":
        """The same view on a film of ``width x height`` pixels: the principal point keeps
        its place as a fraction of the film, ``fx`` scales with the width and ``fy`` with
        the height (with the width too when ``square_pixels``: a photo of another aspect
        ratio on the same sensor)."""
        sx = width / self.width
        sy = sx if square_pixels else height / self.height
        cx = (self.cx + FILM_OFFSET) / self.width * width - FILM_OFFSET
        cy = (self.cy + FILM_OFFSET) / self.height * height - FILM_OFFSET
        return replace(self, width=width, height=height,
                       K=intrinsic_matrix(self.fx * sx, self.fy * sy, cx, cy))

    def scaled(self, s: float, width: int, height: int) -> "Camera":
        """The camera of this image resampled by the factor ``s`` on both axes (film point
        ``x -> s x``) onto a ``width x height`` film: ``fx``, ``fy`` and the principal
        point's film coordinates times ``s``."""
        return replace(self, width=width, height=height, K=intrinsic_matrix(
            self.fx * s, self.fy * s, (self.cx + FILM_OFFSET) * s - FILM_OFFSET,
            (self.cy + FILM_OFFSET) * s - FILM_OFFSET))

    def crop(self, x0: float, y0: float, width: int, height: int) -> "Camera":
        """The camera's view of the ``width x height`` pixel window whose pixel ``(0, 0)`` is
        this camera's pixel ``(x0, y0)`` (the window may reach beyond the image)."""
        return replace(self, width=width, height=height,
                       K=intrinsic_matrix(self.fx, self.fy, self.cx - x0, self.cy - y0))

    def to_dict(self) -> dict:
        """JSON-ready record (OpenCV ``K``, ``dist``, ``R``, ``t_mm``, the rotation vector,
        the centre and the aperture)."""
        return {
            "model": "opencv", "width": self.width, "height": self.height,
            "K": self.K.tolist(), "dist": list(self.dist),
            "R": self.R.tolist(), "t_mm": self.t.tolist(), "rvec": self.rvec.tolist(),
            "center_mm": self.centre.tolist(),
            "aperture_radius_mm": self.aperture_radius, "focus_distance_mm": self.focus_distance,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        """Inverse of :meth:`to_dict` (``R`` or ``rvec``; the aperture optional)."""
        return cls(int(d["width"]), int(d["height"]), d["K"], tuple(d.get("dist", ())),
                   d["R"] if "R" in d else d["rvec"], d["t_mm"],
                   aperture_radius=d.get("aperture_radius_mm", 0.0),
                   focus_distance=d.get("focus_distance_mm"))

    # -- projection -----------------------------------------------------------------------
    def in_front(self, points) -> np.ndarray:
        """Whether world points (..., 3) lie in front of the camera (``Z_c > 0``)."""
        P = np.asarray(points, float)
        return P @ self.R[2] + self.t[2] > 0

    def project(self, points, jacobian: bool = False):
        """Pixels (..., 2) of world points (..., 3), with the lens distortion
        (``cv2.projectPoints``; points behind the camera are projected too: mask them with
        :meth:`in_front`).

        With ``jacobian`` the points are flattened to (N, 3) and OpenCV's derivatives come
        too, shape (2N, 10 + len(dist)): rows u0, v0, u1, ...; columns d/d(rvec) (3),
        d/dt (3), fx, fy, cx, cy, then one per distortion coefficient.
        """
        import cv2

        X = np.asarray(points, float)
        shape = X.shape[:-1]
        X = np.ascontiguousarray(X.reshape(-1, 3))
        if len(X) == 0:
            q = np.zeros((0, 2))
            return (q, np.zeros((0, 10 + len(self.dist)))) if jacobian else q.reshape(shape + (2,))
        q, J = cv2.projectPoints(X, self.R, self.t.reshape(3, 1), self.K, self.dist_coeffs)
        if jacobian:
            return q.reshape(-1, 2), np.asarray(J)
        return q.reshape(shape + (2,))

    def _normalised(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Undistorted normalised coordinates ``(x, y)`` of pixels ``(u, v)``."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        if not self.has_distortion:
            return (u - self.cx) / self.fx, (v - self.cy) / self.fy
        import cv2

        pts = np.stack([u.ravel(), v.ravel()], -1).reshape(-1, 1, 2)
        n = cv2.undistortPoints(pts, self.K, self.dist_coeffs, None, None, None,
                                _UNDISTORT_CRITERIA).reshape(u.shape + (2,))
        return n[..., 0], n[..., 1]

    def pixel_rays(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """World rays through pixel positions ``(u, v)`` (arrays, distorted pixels):
        ``(centre (3,), unit directions (..., 3))``."""
        x, y = self._normalised(u, v)
        d = np.stack([x, y, np.ones_like(x)], -1) @ self.R  # rows: R^T (x, y, 1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return self.centre, d

    def undistort_points(self, uv) -> np.ndarray:
        """Pixels (..., 2) of this camera -> where the camera without distortion (same
        ``K``) sees the same rays (``cv2.undistortPoints``)."""
        uv = np.asarray(uv, float)
        x, y = self._normalised(uv[..., 0], uv[..., 1])
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], -1)

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The image as the camera without distortion (same ``K``) would have taken it
        (``cv2.undistort``: bilinear, black outside)."""
        import cv2

        return cv2.undistort(image, self.K, self.dist_coeffs, None, self.K)

    # -- renderers --------------------------------------------------------------------
    def film(self) -> Film:
        """This camera in film coordinates (module doc), without its distortion."""
        return Film(self.width, self.height, self.fx, self.fy, self.cx + FILM_OFFSET,
                    self.cy + FILM_OFFSET, self.R.T, self.centre, self.aperture_radius,
                    self.focus_distance)

    def mitsuba_sensor(self, mi=None, *, spp: int = 16, rfilter: str = "box") -> dict:
        """Mitsuba's sensor of this camera without its distortion (module doc), for
        ``mi.load_dict`` when the ``mi`` module is given; otherwise ``to_world`` is a plain
        4x4 list (JSON-ready). Mitsuba's camera frame is x left, y up, z forward: ours
        turned 180 degrees about z, ``to_world = [R^T diag(-1, -1, 1) | C]``. Mitsuba's
        ``thinlens`` has no principal point offset: it needs a centred camera."""
        if abs(self.fx - self.fy) > 1e-6 * self.fx:
            raise UserError("Mitsuba's perspective sensor needs square pixels (fx = fy)",
                            field="camera.intrinsics")
        f = self.film()
        W, H = f.width, f.height
        M = np.eye(4)
        M[:3, :3] = f.camera_to_world @ np.diag([-1.0, -1.0, 1.0])
        M[:3, 3] = f.origin
        thin = f.aperture_radius > 0 and bool(f.focus_distance)
        offset = ((W / 2 - f.cx) / W, (H / 2 - f.cy) / H)
        if thin and max(abs(o) for o in offset) > 1e-12:
            raise UserError("Mitsuba's thin lens needs the principal point at the image centre",
                            field="camera.intrinsics")
        d = {
            "type": "thinlens" if thin else "perspective",
            "fov_axis": "x", "fov": self.fov_x_deg,
            "to_world": M.tolist() if mi is None else mi.ScalarTransform4f(M.tolist()),
            "near_clip": 1e-3, "far_clip": 1e6,
            "film": {"type": "hdrfilm", "width": W, "height": H, "rfilter": {"type": rfilter},
                     "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp},
        }
        if thin:
            d["aperture_radius"] = f.aperture_radius
            d["focus_distance"] = f.focus_distance
        else:
            d["principal_point_offset_x"], d["principal_point_offset_y"] = offset
        return d
