"""The scene as typed, immutable data (what :func:`crystalbox.scenes.load_scene` returns).

World frame and units
---------------------
One right-handed world frame; **lengths in millimetres**, wavelengths in nanometres,
angles in degrees in the file (radians nowhere in the file). ``z`` is up. A box, when
present, occupies ``[-W/2, W/2] x [-D/2, D/2] x [0, H]``: its bottom wall is the plane
``z = 0``.

Every placed object (crystal, plate, filter, screen, polarizer) has a *local frame*
and a :class:`Pose` mapping local to world coordinates, ``x_world = R @ x_local + t``.
Orientations of crystal axes are given in the local frame and move with the object.

Nothing here imports Dr.Jit or Mitsuba; arrays are NumPy float64.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..camera import Camera as CameraModel, centred_intrinsics, intrinsic_matrix
from ..errors import UserError
from ..optics import Material, Medium
from .geometry import ConvexPolyhedron, TriangleMesh, box_polyhedron
from .texture import TextureLayout

WALL_NAMES = ("bottom", "top", "front", "back", "left", "right")
#: the walls that rise from the floor (those that can have a thickness)
SIDE_WALLS = ("front", "back", "left", "right")


@dataclass(frozen=True, eq=False)
class Pose:
    """Rigid placement: ``x_world = rotation @ x_local + translation`` (mm)."""

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def point(self, p) -> np.ndarray:
        return np.asarray(p, dtype=float) @ self.rotation.T + self.translation

    def direction(self, v) -> np.ndarray:
        return np.asarray(v, dtype=float) @ self.rotation.T


# ----------------------------------------------------------------------------- box

@dataclass(frozen=True, eq=False)
class Wall:
    """One wall of the box: a one-sided emitter that radiates into the box only.

    Seen from inside it is opaque and emits unpolarized, Lambertian (uniform radiance in
    all directions, §4.3.1) light of its colour; it does not reflect. Seen from outside
    it is transparent.

    ``kind``: ``"black"`` (emits nothing), ``"rgb"`` (constant linear sRGB ``rgb``),
    ``"image"`` (the image file ``image``, linear RGB after decoding) or ``"layout"``
    (the scene's :class:`TexturePlacement`, with ``rgb`` outside the layout).
    Geometry: the wall is the rectangle ``origin + s u_axis + t v_axis`` for ``s`` in
    ``[0, size_mm[0]]``, ``t`` in ``[0, size_mm[1]]``; ``inward_normal`` points into the
    box. For ``"image"``, image column ``j`` grows with ``s`` and image row ``i`` with
    ``t`` (pixel ``(0, 0)`` at ``origin``): seen from inside the box the image reads as
    printed (``cross(u_axis, v_axis)`` is the outward normal).
    """

    name: str
    kind: str
    rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)
    image: Path | None = None
    scale: float = 1.0
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    u_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0]))
    v_axis: np.ndarray = field(default_factory=lambda: np.array([0, 1.0, 0]))
    size_mm: tuple[float, float] = (1.0, 1.0)
    inward_normal: np.ndarray = field(default_factory=lambda: np.array([0, 0, 1.0]))

    @property
    def emits(self) -> bool:
        return self.kind != "black" and self.scale > 0 and not (
            self.kind == "rgb" and max(self.rgb) == 0.0)

    @property
    def corners(self) -> np.ndarray:
        """(4, 3) corners: origin, +u, +u+v, +v (counter-clockwise about the outward normal)."""
        a, b = self.size_mm
        o, u, v = self.origin, self.u_axis, self.v_axis
        return np.array([o, o + a * u, o + a * u + b * v, o + b * v])


@dataclass(frozen=True, eq=False)
class Box:
    """The paper's box (§4.3.1): six one-sided emitting walls around a medium."""

    size_mm: tuple[float, float, float]
    medium: Material
    walls: dict[str, Wall]
    #: thickness (mm) of each side wall of the *photographed* box (``front``, ``back``,
    #: ``left``, ``right``), outward from ``size_mm`` (the inner size); the renderer's walls
    #: are emitting planes and ignore it
    wall_thickness_mm: dict[str, float] = field(
        default_factory=lambda: dict.fromkeys(SIDE_WALLS, 0.0))

    @property
    def emitting_walls(self) -> list[Wall]:
        return [w for w in self.walls.values() if w.emits]


def box_walls(size_mm) -> dict[str, dict[str, Any]]:
    """Geometry of the six walls of a ``W x D x H`` box (see :class:`Wall`).

    Each wall's ``(u_axis, v_axis)`` is the (column, row) direction of an image on it as
    seen **from inside the box**, so an image reads as printed from inside; hence
    ``cross(u_axis, v_axis)`` is the *outward* normal. The bottom wall: ``u = +x``,
    ``v = -y``, origin at ``(-W/2, +D/2, 0)`` (seen from above with +y away from the
    viewer, the image is upright).
    """
    W, D, H = size_mm
    X, Y, Z = np.eye(3)
    return {
        "bottom": dict(origin=np.array([-W / 2, D / 2, 0.0]), u_axis=X, v_axis=-Y,
                       size_mm=(W, D), inward_normal=Z),
        "top": dict(origin=np.array([-W / 2, -D / 2, H]), u_axis=X, v_axis=Y,
                    size_mm=(W, D), inward_normal=-Z),
        "front": dict(origin=np.array([W / 2, -D / 2, H]), u_axis=-X, v_axis=-Z,
                      size_mm=(W, H), inward_normal=Y),
        "back": dict(origin=np.array([-W / 2, D / 2, H]), u_axis=X, v_axis=-Z,
                     size_mm=(W, H), inward_normal=-Y),
        "left": dict(origin=np.array([-W / 2, -D / 2, H]), u_axis=Y, v_axis=-Z,
                     size_mm=(D, H), inward_normal=X),
        "right": dict(origin=np.array([W / 2, D / 2, H]), u_axis=-Y, v_axis=-Z,
                      size_mm=(D, H), inward_normal=-X),
    }


@dataclass(frozen=True, eq=False)
class TexturePlacement:
    """Where the :class:`TextureLayout` lies on a wall (the bottom wall in the paper).

    The layout's plane coordinates ``(u, v)`` (mm, origin at the outer top-left corner
    of the grey border, :mod:`crystalbox.scenes.texture`) map to the world by
    ``x = center + R(rotation_deg) @ ((u - w/2) e_u + (v - h/2) e_v)`` where ``e_u``,
    ``e_v`` are the wall's ``u_axis``, ``v_axis`` and the rotation is about the wall's
    inward normal.
    """

    layout: TextureLayout
    wall: str
    center_mm: np.ndarray  # world point on the wall
    rotation_deg: float
    e_u: np.ndarray  # world direction of the layout's u (columns)
    e_v: np.ndarray  # world direction of the layout's v (rows)

    def to_world(self, u, v) -> np.ndarray:
        """World points (mm) of layout-plane points ``(u, v)`` (arrays), shape ``(..., 3)``."""
        u = np.asarray(u, dtype=float)[..., None]
        v = np.asarray(v, dtype=float)[..., None]
        L = self.layout
        return (self.center_mm + (u - L.width_mm / 2) * self.e_u
                + (v - L.height_mm / 2) * self.e_v)

    def from_world(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Layout-plane ``(u, v)`` (mm) of world points on the wall."""
        d = np.asarray(points, dtype=float) - self.center_mm
        L = self.layout
        return d @ self.e_u + L.width_mm / 2, d @ self.e_v + L.height_mm / 2

    def cell_centers_world(self) -> np.ndarray:
        """(rows, cols, 3) world positions of the cell centres."""
        c = self.layout.cell_centers_mm()
        return self.to_world(c[..., 0], c[..., 1])

    def outer_corners_world(self) -> np.ndarray:
        """(4, 3) world positions of the border's outer corners (layout order)."""
        c = self.layout.outer_corners_mm()
        return self.to_world(c[:, 0], c[:, 1])


# ----------------------------------------------------------------------------- solids

@dataclass(frozen=True, eq=False)
class Crystal:
    """A solid crystal: convex polyhedron or closed mesh, a material and its orientation.

    ``medium`` holds the principal axes in the **world** frame (rows x, y, z of the
    crystal frame; for uniaxial media z is the optic axis). ``shape`` is in world
    coordinates (already posed); ``local_shape`` before the pose.
    """

    name: str
    material: Material
    medium: Medium
    shape_kind: str  # "planes" | "vertices" | "rhombohedron" | "mesh"
    shape: ConvexPolyhedron | TriangleMesh
    local_shape: ConvexPolyhedron | TriangleMesh
    pose: Pose
    source: Path | None = None  # mesh file, if any

    @property
    def convex(self) -> bool:
        return isinstance(self.shape, ConvexPolyhedron)

    @property
    def face_names(self) -> tuple[str, ...]:
        return self.shape.face_names

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(vertices[N, 3] mm world, faces[M, 3] int, face_id[M] int)``; triangles are
        counter-clockwise about the outward normal; ``face_names[face_id]`` names them."""
        if isinstance(self.shape, ConvexPolyhedron):
            tris, ids = self.shape.triangulate()
            return self.shape.vertices.copy(), tris, ids
        return self.shape.vertices.copy(), self.shape.triangles.copy(), self.shape.face_id.copy()

    def planes(self) -> tuple[np.ndarray, np.ndarray] | None:
        """World half-spaces ``(normals[F, 3], offsets[F])``, ``n . x <= d`` inside; None
        for a mesh."""
        if isinstance(self.shape, ConvexPolyhedron):
            return self.shape.normals.copy(), self.shape.offsets.copy()
        return None


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer of a plate: a slab of a material, ``thickness_mm`` thick.

    ``z_range_mm`` is its extent along the plate's local z (the plate normal); the
    medium's axes are in the world frame.
    """

    name: str
    material: Material
    medium: Medium
    thickness_mm: float
    z_range_mm: tuple[float, float]

    @property
    def anisotropic(self) -> bool:
        return self.material.anisotropic


@dataclass(frozen=True, eq=False)
class Plate:
    """A plane-parallel plate or a stack of layers (a petrographic thin section).

    Local frame: the plate normal is +z; the stack occupies ``z in [0, thickness]``
    with ``layers[0]`` on top (largest z); laterally ``[-w/2, w/2] x [-d/2, d/2]``
    (``size_mm = (w, d)``). ``coherent``: a thin plate whose eigenwaves recombine with
    their phase difference (interference, §4.2: the renderer's thin-plate model);
    otherwise a thick plate, traced by rays. ``edges``: ``"black"`` (absorbing lateral
    edges, as in a holder) or ``"polished"``.
    """

    name: str
    layers: tuple[Layer, ...]
    size_mm: tuple[float, float]
    pose: Pose
    coherent: bool
    edges: str

    @property
    def thickness_mm(self) -> float:
        return float(sum(layer.thickness_mm for layer in self.layers))

    @property
    def normal(self) -> np.ndarray:
        """World unit normal of the top face."""
        return self.pose.direction([0.0, 0.0, 1.0])

    @property
    def polyhedron(self) -> ConvexPolyhedron:
        """The whole stack as a box in world coordinates (faces top, bottom, side-1..4)."""
        w, d = self.size_mm
        return box_polyhedron((w, d, self.thickness_mm)).transformed(
            self.pose.rotation, self.pose.translation)

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Boundary of the whole stack, like :meth:`Crystal.mesh`."""
        poly = self.polyhedron
        tris, ids = poly.triangulate()
        return poly.vertices.copy(), tris, ids

    @property
    def face_names(self) -> tuple[str, ...]:
        return self.polyhedron.face_names

    def interfaces_z_mm(self) -> list[float]:
        """Local z of every interface, top first (len(layers) + 1 values)."""
        return [self.layers[0].z_range_mm[1]] + [layer.z_range_mm[0] for layer in self.layers]

    def without_isotropic_layers(self) -> "Plate":
        """The same plate with only its anisotropic layers (the paper, §4.2: the
        isotropic layers of a thin section may be neglected); positions kept."""
        keep = tuple(layer for layer in self.layers if layer.anisotropic)
        return replace(self, layers=keep)


@dataclass(frozen=True, eq=False)
class Hole:
    center_mm: tuple[float, float]  # local (x, y)
    radius_mm: float


@dataclass(frozen=True, eq=False)
class Filter:
    """An opaque (black, absorbing) sheet with circular pinholes (§4.1: filter F).

    Local frame: ``z in [0, thickness_mm]``, lateral ``size_mm`` centred on the origin;
    holes are cylinders through it along z.
    """

    name: str
    thickness_mm: float
    size_mm: tuple[float, float]
    holes: tuple[Hole, ...]
    pose: Pose

    def mesh(self, segments: int = 48) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closed triangle mesh (world): top (face 0), bottom (1), outer sides (2), hole
        walls (3); ``face_names`` = ("top", "bottom", "side", "hole"). Holes are polygons
        of ``segments`` sides. Only one hole is triangulated exactly; several holes are
        triangulated via a constrained fan per hole (each must be inside the sheet)."""
        return _filter_mesh(self, segments)

    face_names = ("top", "bottom", "side", "hole")


@dataclass(frozen=True, eq=False)
class Screen:
    """A matte (Lambertian) screen (§4.1: screen S). Local frame: the screen is the
    rectangle ``z = 0``, ``size_mm`` centred on the origin, lit side +z."""

    name: str
    size_mm: tuple[float, float]
    reflectance: tuple[float, float, float]
    pose: Pose

    @property
    def normal(self) -> np.ndarray:
        return self.pose.direction([0.0, 0.0, 1.0])

    @property
    def corners(self) -> np.ndarray:
        w, d = self.size_mm
        return self.pose.point([[-w / 2, -d / 2, 0], [w / 2, -d / 2, 0],
                                [w / 2, d / 2, 0], [-w / 2, d / 2, 0]])


@dataclass(frozen=True, eq=False)
class Polarizer:
    """An ideal linear polarizer (or analyzer), a thin sheet in its local plane z = 0.

    ``angle_deg``: transmission axis measured in the local xy plane from local x towards
    local y. ``extinction``: transmittance for the crossed component (0 = ideal).
    """

    name: str
    role: str  # "polarizer" | "analyzer"
    angle_deg: float
    size_mm: tuple[float, float]
    extinction: float
    pose: Pose

    @property
    def normal(self) -> np.ndarray:
        return self.pose.direction([0.0, 0.0, 1.0])

    @property
    def transmission_axis(self) -> np.ndarray:
        """World unit vector of the transmitted electric-field direction."""
        a = math.radians(self.angle_deg)
        return self.pose.direction([math.cos(a), math.sin(a), 0.0])


@dataclass(frozen=True, eq=False)
class Lamp:
    """A light source besides the box walls (unpolarized unless ``polarization`` says).

    ``kind``: ``"point"`` (isotropic point at ``position_mm``), ``"spot"`` (point
    emitting within ``cone_half_angle_deg`` of ``direction``), ``"directional"``
    (parallel light travelling along ``direction``), ``"area"`` (Lambertian rectangle
    ``size_mm`` centred at ``position_mm`` emitting towards ``direction``, optionally
    limited to ``cone_half_angle_deg``). ``spectrum``: ``"E"`` (equal energy),
    ``"D65"``, ``"A"`` (CIE illuminants) or an RGB triple; ``scale`` multiplies it.
    """

    name: str
    kind: str
    position_mm: np.ndarray
    direction: np.ndarray
    cone_half_angle_deg: float
    size_mm: tuple[float, float]
    spectrum: str | tuple[float, float, float]
    scale: float
    polarization: str  # "unpolarized" | "linear:<angle_deg>"


# ----------------------------------------------------------------------------- cameras

@dataclass(frozen=True, eq=False)
class CameraPose:
    """Camera pose in the OpenCV convention: ``x_cam = R @ x_world + t`` (mm), camera
    x right, y down, z forward (the viewing direction)."""

    R: np.ndarray
    t: np.ndarray

    @property
    def origin(self) -> np.ndarray:
        """Centre of projection in world coordinates, ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def forward(self) -> np.ndarray:
        return self.R[2].copy()


@dataclass(frozen=True, eq=False)
class Camera:
    """Base of all cameras: image size ``width_px x height_px`` (M x N)."""

    kind: str
    width_px: int
    height_px: int


def _posed(cam, K, **kw) -> CameraModel:
    """The :class:`crystalbox.camera.Camera` of a scene camera with intrinsics ``K``."""
    if cam.pose is None:
        raise UserError("the camera needs a pose", field="camera.pose")
    return CameraModel(cam.width_px, cam.height_px, K, R=cam.pose.R, t=cam.pose.t, **kw)


@dataclass(frozen=True, eq=False)
class PinholeCamera(Camera):
    """The paper's camera obscura (§4.3.4): back wall ``sw x sh`` mm at distance ``zn``
    mm behind an aperture of diameter ``R`` mm (0 for backward tracing), ``M x N`` pixels
    with ``M / N = sw / sh``. Focal length ``zn``, f-number ``zn / R``."""

    sw_mm: float = 0.0
    sh_mm: float = 0.0
    zn_mm: float = 0.0
    aperture_mm: float = 0.0
    pose: CameraPose | None = None

    def to_camera(self) -> CameraModel:
        """The camera (:mod:`crystalbox.camera`): fx = zn M / sw, fy = zn N / sh, the
        principal point at the image centre, the hole of radius R / 2."""
        fx = self.zn_mm * self.width_px / self.sw_mm
        fy = self.zn_mm * self.height_px / self.sh_mm
        return _posed(self, centred_intrinsics(self.width_px, self.height_px, fx, fy),
                      aperture_radius=self.aperture_mm / 2)


@dataclass(frozen=True, eq=False)
class ThinLensCamera(Camera):
    """Thin lens of focal length ``focal_length_mm`` with a sensor ``sensor_mm`` (w, h),
    aperture diameter ``aperture_mm`` (= f / N), focused at ``focus_distance_mm``."""

    focal_length_mm: float = 0.0
    sensor_mm: tuple[float, float] = (0.0, 0.0)
    aperture_mm: float = 0.0
    focus_distance_mm: float = 0.0
    pose: CameraPose | None = None

    def to_camera(self) -> CameraModel:
        """The camera (:mod:`crystalbox.camera`): the sensor at the image distance
        ``v = f s / (s - f)`` for focus distance s, the principal point at the image centre,
        the lens of radius f / 2N focused at s."""
        s, f = self.focus_distance_mm, self.focal_length_mm
        v = f * s / (s - f)
        fx = v * self.width_px / self.sensor_mm[0]
        fy = v * self.height_px / self.sensor_mm[1]
        return _posed(self, centred_intrinsics(self.width_px, self.height_px, fx, fy),
                      aperture_radius=self.aperture_mm / 2, focus_distance=s)


@dataclass(frozen=True, eq=False)
class OpenCVCamera(Camera):
    """A calibrated camera: OpenCV intrinsics ``fx, fy, cx, cy`` (pixels) and distortion
    ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``, pinhole projection (no aperture)."""

    fx: float = 0.0
    fy: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    distortion: tuple[float, ...] = ()
    pose: CameraPose | None = None

    def to_camera(self) -> CameraModel:
        """The camera (:mod:`crystalbox.camera`), with its distortion."""
        return _posed(self, intrinsic_matrix(self.fx, self.fy, self.cx, self.cy),
                      dist=self.distortion)


@dataclass(frozen=True, eq=False)
class ConoscopeCamera(Camera):
    """A conoscope (§4.2): each pixel is a direction, not a point. Pixel radius ``r``
    from the image centre maps to the angle ``theta`` from ``axis`` by
    ``sin(theta) = NA * r / r_max`` (``r_max`` = half the smaller image side), azimuth
    measured from ``right`` towards ``up``. The plane-wave bundle of each direction
    passes through ``focus_mm`` (in the specimen); ``axis`` points from the specimen
    towards the observer; ``theta`` is the angle in air (n = 1)."""

    na: float = 0.0
    focus_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    axis: np.ndarray = field(default_factory=lambda: np.array([0, 0, 1.0]))
    up: np.ndarray = field(default_factory=lambda: np.array([0, 1.0, 0]))

    @property
    def right(self) -> np.ndarray:
        """Image right: ``cross(forward, up)`` with ``forward = -axis``."""
        return np.cross(-self.axis, self.up)

    def pixel_directions(self) -> tuple[np.ndarray, np.ndarray]:
        """``(directions[H, W, 3], valid[H, W])``: unit direction from the specimen to the
        observer for every pixel centre; ``valid`` where ``r <= r_max``."""
        H, W = self.height_px, self.width_px
        rmax = min(H, W) / 2
        j = np.arange(W) + 0.5 - W / 2
        i = H / 2 - (np.arange(H) + 0.5)
        xx, yy = np.meshgrid(j, i)
        r = np.hypot(xx, yy)
        s = np.clip(self.na * r / rmax, 0, 1)
        c = np.sqrt(1 - s**2)
        phi = np.arctan2(yy, xx)
        d = (c[..., None] * self.axis + (s * np.cos(phi))[..., None] * self.right
             + (s * np.sin(phi))[..., None] * self.up)
        return d, r <= rmax


@dataclass(frozen=True, eq=False)
class ScreenCamera(Camera):
    """Records the irradiance arriving on a :class:`Screen`'s lit side (§4.1: "the
    image formed on screen S"), as a ``width_px x height_px`` map over its rectangle
    (column j grows with local x, row i with local -y)."""

    screen: str = ""


# ----------------------------------------------------------------------------- settings

@dataclass(frozen=True)
class Spectral:
    """Spectral sampling. ``mode``: ``"fixed"`` (the wavelengths ``wavelengths_nm``;
    the paper used 21 samples over 380-780 nm) or ``"continuous"`` (random wavelengths
    in ``range_nm`` per path)."""

    mode: str
    wavelengths_nm: tuple[float, ...] = ()
    range_nm: tuple[float, float] = (380.0, 780.0)

    @property
    def monochromatic(self) -> bool:
        return self.mode == "fixed" and len(self.wavelengths_nm) == 1

    @property
    def reference_nm(self) -> float:
        """A representative wavelength (the middle of the set or range)."""
        if self.mode == "fixed":
            w = sorted(self.wavelengths_nm)
            return float(w[len(w) // 2])
        return float(sum(self.range_nm) / 2)

    def span_nm(self) -> tuple[float, float]:
        if self.mode == "fixed":
            return (min(self.wavelengths_nm), max(self.wavelengths_nm))
        return self.range_nm


@dataclass(frozen=True)
class RenderSettings:
    """``depth``: maximum number of interactions per path (the paper: 15); ``spp``:
    samples per pixel; ``seed``: random seed; ``spectral``: :class:`Spectral`."""

    depth: int
    spp: int
    seed: int
    spectral: Spectral


@dataclass(frozen=True, eq=False)
class Scene:
    """A loaded scene (see :mod:`crystalbox.scenes` for the API summary)."""

    path: Path | None
    name: str
    description: str
    source: str
    box: Box | None
    texture: TexturePlacement | None
    crystals: tuple[Crystal, ...]
    plates: tuple[Plate, ...]
    filters: tuple[Filter, ...]
    screens: tuple[Screen, ...]
    polarizers: tuple[Polarizer, ...]
    lamps: tuple[Lamp, ...]
    camera: Camera
    render: RenderSettings
    effects_force: dict[str, bool]
    sha256: str
    document: dict = field(repr=False, default_factory=dict)

    @property
    def ambient(self) -> Material:
        """The medium around the objects (the box's, or vacuum without a box)."""
        from ..optics import load_material

        return self.box.medium if self.box is not None else load_material("vacuum")

    def media(self) -> list[tuple[str, Medium]]:
        """Every optical medium of a solid, as ``(owner, medium)`` with owner names like
        ``"crystal 'rhomb'"`` or ``"plate 'section' layer 'crystal'"``."""
        out = [(f"crystal '{c.name}'", c.medium) for c in self.crystals]
        for p in self.plates:
            out += [(f"plate '{p.name}' layer '{layer.name}'", layer.medium)
                    for layer in p.layers]
        return out

    def screen(self, name: str) -> Screen:
        for s in self.screens:
            if s.name == name:
                return s
        raise KeyError(name)


def _filter_mesh(f: Filter, segments: int):
    """Triangulate an opaque sheet with circular holes (see :meth:`Filter.mesh`)."""
    from scipy.spatial import Delaunay

    w, d = f.size_mm
    h = f.thickness_mm
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    outer = np.array([[-w / 2, -d / 2], [w / 2, -d / 2], [w / 2, d / 2], [-w / 2, d / 2]])
    rings = [np.stack([hc.center_mm[0] + hc.radius_mm * np.cos(ang),
                       hc.center_mm[1] + hc.radius_mm * np.sin(ang)], axis=1) for hc in f.holes]
    # extra points so the Delaunay triangulation of the annular region is well shaped
    pts2 = [outer] + rings
    for hc in f.holes:
        for k in (1.6, 2.5):
            pts2.append(np.stack([hc.center_mm[0] + k * hc.radius_mm * np.cos(ang + 0.5 * np.pi / segments),
                                  hc.center_mm[1] + k * hc.radius_mm * np.sin(ang + 0.5 * np.pi / segments)], 1))
    P = np.concatenate(pts2)
    keep = (np.abs(P[:, 0]) <= w / 2 + 1e-12) & (np.abs(P[:, 1]) <= d / 2 + 1e-12)
    P = P[keep]
    tri = Delaunay(P).simplices
    cen = P[tri].mean(axis=1)
    inside_hole = np.zeros(len(tri), bool)
    for hc in f.holes:
        # a triangle is in a hole when its centroid is within the inscribed polygon
        rr = np.hypot(cen[:, 0] - hc.center_mm[0], cen[:, 1] - hc.center_mm[1])
        inside_hole |= rr < hc.radius_mm * math.cos(math.pi / segments)
    tri = tri[~inside_hole]
    # orient counter-clockwise (seen from +z)
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    tri[cross < 0] = tri[cross < 0][:, ::-1]
    n = len(P)
    V = np.concatenate([np.c_[P, np.full(n, h)], np.c_[P, np.zeros(n)]])
    faces = [tri + 0, tri[:, ::-1] + n]
    ids = [np.zeros(len(tri), int), np.ones(len(tri), int)]
    # outer walls: find outer boundary points in order along the rectangle
    def wall(loop_idx, fid, same_sense):
        # a side wall along a boundary loop (counter-clockwise seen from +z); the top
        # face uses each outer-loop edge forwards and each hole-loop edge backwards, so
        # the wall must use it the other way: outer walls backwards, hole walls forwards
        outward = same_sense
        quads = []
        for k in range(len(loop_idx)):
            i0, i1 = loop_idx[k], loop_idx[(k + 1) % len(loop_idx)]
            t1 = (i0, i1, i1 + n) if outward else (i1, i0, i0 + n)
            t2 = (i0, i1 + n, i0 + n) if outward else (i1, i0 + n, i1 + n)
            quads += [t1, t2]
        faces.append(np.array(quads))
        ids.append(np.full(len(quads), fid))
    on_border = np.nonzero((np.abs(np.abs(P[:, 0]) - w / 2) < 1e-9)
                           | (np.abs(np.abs(P[:, 1]) - d / 2) < 1e-9))[0]
    ang_b = np.arctan2(P[on_border, 1], P[on_border, 0])
    wall(list(on_border[np.argsort(ang_b)]), 2, False)
    offset = 4
    for hc in f.holes:
        loop = list(range(offset, offset + segments))
        loop = [i for i in loop if keep[i]]
        idx_map = np.cumsum(keep) - 1
        wall([int(idx_map[i]) for i in loop], 3, True)
        offset += segments
    F = np.concatenate(faces)
    ids = np.concatenate(ids)
    return f.pose.point(V), F.astype(np.int64), ids.astype(np.int64)
