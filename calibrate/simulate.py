"""The photo simulator: the three RAW shots a user takes of the paper's real scene.

Python API (for :mod:`crystalbox.calibrate` tests and for :mod:`crystalbox.align`)
----------------------------------------------------------------------------------
::

    from crystalbox.calibrate.simulate import (PhotoScene, PhotoSettings, simulate_shots,
                                               write_shots, project_points)

    scene = PhotoScene.default()                       # or PhotoScene.from_scene(path)
    shots = simulate_shots(scene, seed=3, settings=PhotoSettings(width=600, height=400))
    shots["white"]["mosaic"], shots["bare"]["mosaic"]  # uint16 Bayer (RGGB) mosaics
    shots["bare"]["signal"]                            # noise-free camera RGB (H, W, 3)
    cam = shots["camera"]                              # the TRUE camera (not the scene's)
    px = project_points(cam, scene.texture_corners_world())  # world mm -> distorted pixels
    truth = shots["truth"]                             # JSON-ready: everything used
    write_shots(shots, "out/")                         # white.dng bare.dng [crystal.dng] truth.json

* ``simulate_shots(scene, *, seed, settings, camera=None, crystal_radiance=None)``:
  ``camera`` overrides the true camera (default: the scene's camera perturbed by
  ``settings.pose_jitter_deg``, ``pose_jitter_mm``, ``focal_jitter``,
  ``principal_jitter_px``, with ``settings.distortion``). Returns a dict with ``white``,
  ``bare`` and ``crystal`` (None unless ``crystal_radiance`` is given) shots -- each
  ``{"mosaic", "signal"}`` -- and ``camera``, ``scene_camera``, ``truth``.
* ``project_points(camera, points_world)``: pixel positions through the simulated camera
  with its lens distortion (OpenCV convention, see :mod:`crystalbox.camera`); NaN behind it.
* ``crystal_radiance(context) -> (H, W, n_wavelengths)``: the crystal shot's *spectral*
  radiance image, from the crystal renderer. ``context`` holds ``camera`` (the true
  Camera), ``wavelengths`` (nm), ``supersample``, and the floor's spectral radiance
  the renderer should use for the textured bottom wall: ``cell_radiance`` (rows, cols,
  n_wl), ``border_radiance``, ``paper_radiance``, ``black_radiance`` (n_wl,) -- each the
  print's reflectance times the lamp, in the units where a white diffuser of reflectance
  1 at the texture centre has radiance 1 -- plus ``irradiance(points_world, normals)``
  (the lamp's relative irradiance) and the ``scene``. The simulator integrates the
  result against the camera's sensitivities and applies the same optics and sensor as
  for the other shots.

What is simulated (every parameter is a field of :class:`PhotoSettings`, recorded)
-----------------------------------------------------------------------------------
Geometry: a box (floor z = 0, walls present as named) seen by an OpenCV camera; per
pixel, ``supersample``² sub-pixel rays are undistorted and back-projected, intersected
with the floor and walls; the floor carries a paper sheet with the printed texture (bare
shot) or a blank sheet of the same paper (white shot); walls and the rest of the floor
are black (reflectance ``black_reflectance``).
Light: a point lamp above the texture (``lamp_height_mm``, Gaussian beam of angular
width ``lamp_beam_deg``) of spectrum ``illuminant``; Lambertian surfaces, so a surface
point's camera signal is ``E(P) ∫ lamp(λ) ρ(λ) S_k(λ) dλ`` with ``E`` the lamp's
irradiance (inverse square, cosine, beam profile). The integral is done once per
distinct reflectance (paper, border, each cell, black) and looked up per pixel -- the
same value as integrating per pixel, since the lamp's spectrum does not vary in space.
Prints: :func:`crystalbox.calibrate.spectra.print_reflectance` (CMYK inks on paper), not
the renderer's RGB upsampling. Optics: Gaussian defocus blur (``defocus_px``),
vignetting ``1 - vignetting (r / r_corner)²``, Brown-Conrady distortion. Sensor:
``camera_model`` sensitivities, RGGB Bayer mosaic, ``exposure`` (fraction of the range
the white sheet reaches at the texture centre in its brightest channel), Poisson shot
noise from ``full_well_e`` electrons at the white level, Gaussian read noise
``read_noise_dn``, ``black_level``, ``white_level``, rounding and clipping.

The truth (``truth["cells"]``)
------------------------------
The right target for "replace the virtual texture's colours with the photographed ones"
(paper §4.3.3) is what the camera sees of each printed cell relative to the white sheet
under the same lamp: the *balanced camera RGB* ``b_k = ∫L ρ_cell S_k / ∫L ρ_paper S_k``
(exact spectral integrals, no noise, no optics), and its image in CIE XYZ (D65 white,
Y = 1 for the sheet) and linear sRGB through ``T_true`` =
:func:`crystalbox.calibrate.colorimetry.camera_to_xyz_d65` of the DNG's colour matrix
and the true neutral. Geometry, vignetting, lamp fall-off, blur and noise do not enter
it; calibration has to remove them.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..camera import Camera, intrinsic_matrix, look_at
from ..errors import UserError
from ..scenes.texture import TextureLayout, default_layout, layout_from_dict
from . import colorimetry as colo
from . import spectra

WALLS = ("left", "right", "back", "front")


# ==================================================================================
# the physical scene the photos are taken of
# ==================================================================================
@dataclass(frozen=True, eq=False)
class PhotoScene:
    """The real scene, geometrically: box, paper sheet, texture placement, lamp, camera.

    World frame (mm): the box floor is ``z = 0`` over ``x in [0, box_mm[0]]``, ``y in
    [0, box_mm[1]]``; walls rise to ``z = box_mm[2]``: ``left`` (x = 0), ``right``
    (x = X), ``back`` (y = Y), ``front`` (y = 0). The texture's ``(u, v)`` plane
    (:mod:`crystalbox.scenes.texture`) is placed by ``texture_origin`` (world point of
    ``u = v = 0``) and unit vectors ``texture_u``, ``texture_v`` in the floor.
    """

    layout: TextureLayout
    box_mm: tuple = (340.0, 260.0, 160.0)
    walls: tuple = ("left", "right", "back")
    texture_origin: tuple = (70.0, 210.0, 0.0)
    texture_u: tuple = (1.0, 0.0, 0.0)
    texture_v: tuple = (0.0, -1.0, 0.0)
    sheet_mm: tuple = (297.0, 210.0)          # paper size along u, v, centred on the texture
    lamp_mm: tuple | None = None              # default: lamp_height_mm above texture centre
    camera: Camera | None = None              # the scene's (nominal) camera
    source: str = "default"
    box_min: tuple = (0.0, 0.0, 0.0)          # world position of the box's (x, y, z) minimum

    @classmethod
    def default(cls, width: int = 1200, height: int = 800, layout: TextureLayout | None = None
                ) -> "PhotoScene":
        """The paper-like set-up: 200 x 160 mm texture on an A4 sheet in a black box."""
        layout = layout or default_layout()
        X, Y = 340.0, 260.0
        centre = np.array([X / 2, Y / 2, 0.0])
        origin = centre + np.array([-layout.width_mm / 2, layout.height_mm / 2, 0.0])
        cam = default_camera(width, height, centre, layout.width_mm)
        return cls(layout=layout, box_mm=(X, Y, 160.0), texture_origin=tuple(origin),
                   camera=cam)

    @classmethod
    def from_scene(cls, scene, width: int | None = None, height: int | None = None
                   ) -> "PhotoScene":
        """Build from a scene file (path) or a loaded scene (see :func:`photo_scene_from`)."""
        return photo_scene_from(scene, width=width, height=height)

    # -- geometry helpers -----------------------------------------------------------------
    def texture_to_world(self, uv) -> np.ndarray:
        """World points (..., 3) of texture-plane points (..., 2) in mm."""
        uv = np.asarray(uv, dtype=float)
        return (np.asarray(self.texture_origin) + uv[..., :1] * np.asarray(self.texture_u)
                + uv[..., 1:2] * np.asarray(self.texture_v))

    def world_to_texture(self, P) -> np.ndarray:
        d = np.asarray(P, dtype=float) - np.asarray(self.texture_origin)
        return np.stack([d @ np.asarray(self.texture_u), d @ np.asarray(self.texture_v)], -1)

    @property
    def texture_center_world(self) -> np.ndarray:
        return self.texture_to_world([self.layout.width_mm / 2, self.layout.height_mm / 2])

    def texture_corners_world(self) -> dict:
        """World positions of the texture's features (for alignment and checks)."""
        L = self.layout
        return {
            "outer": self.texture_to_world(L.outer_corners_mm()),
            "inner": self.texture_to_world(L.inner_corners_mm()),
            "grid": self.texture_to_world(L.cell_corners_mm()),
        }

    def box_corners_world(self) -> np.ndarray:
        """(8, 3) box corners: floor (z=0) then top (z=Z), each (0,0),(X,0),(X,Y),(0,Y)."""
        X, Y, Z = self.box_mm
        base = np.array([[0, 0, 0], [X, 0, 0], [X, Y, 0], [0, Y, 0]], dtype=float)
        top = base + [0, 0, Z]
        return np.vstack([base, top]) + np.asarray(self.box_min)

    def lamp_position(self, height_mm: float) -> np.ndarray:
        if self.lamp_mm is not None:
            return np.asarray(self.lamp_mm, dtype=float)
        return self.texture_center_world + np.array([0.0, 0.0, height_mm])

    def to_dict(self) -> dict:
        return {
            "source": self.source,
            "box_mm": list(self.box_mm), "box_min_mm": list(self.box_min),
            "walls": list(self.walls),
            "texture_origin_mm": list(self.texture_origin),
            "texture_u": list(self.texture_u), "texture_v": list(self.texture_v),
            "sheet_mm": list(self.sheet_mm),
            "lamp_mm": None if self.lamp_mm is None else list(self.lamp_mm),
            "texture": self.layout.to_dict(),
            "scene_camera": None if self.camera is None else self.camera.to_dict(),
        }


def default_camera(width: int, height: int, target, texture_width_mm: float) -> Camera:
    """A camera in front of the box, 56° above the floor, framing the texture's width in
    about 80 % of the image (a 45 mm lens on an APS-C sensor at 1200 px)."""
    target = np.asarray(target, dtype=float)
    eye = target + np.array([0.0, -280.0, 420.0])
    R = look_at(eye, target, up=(0.0, 1.0, 0.0))
    dist = float(np.linalg.norm(eye - target))
    f = 0.8 * width * dist / texture_width_mm
    return Camera(width, height, intrinsic_matrix(f, f, (width - 1) / 2, (height - 1) / 2),
                  (), R, -R @ eye)


def _get(obj, *names, default=None):
    for n in names:
        if isinstance(obj, dict) and n in obj:
            return obj[n]
        if hasattr(obj, n):
            return getattr(obj, n)
    return default


def photo_scene_from(scene, width: int | None = None, height: int | None = None
                     ) -> PhotoScene:
    """A :class:`PhotoScene` from a scene: a path to a scene TOML, or a loaded scene.

    Uses :func:`crystalbox.scenes.load_scene` when it is available; otherwise reads the
    TOML's ``[texture]`` table (:func:`crystalbox.scenes.texture.layout_from_dict`) and,
    where present, ``[box] size_mm`` and an OpenCV ``[camera]`` (``K``, ``dist``, ``R``
    or ``rvec``, ``t_mm``, ``width``, ``height``). Anything missing takes the default of
    :meth:`PhotoScene.default`.
    """
    if isinstance(scene, PhotoScene):
        return scene
    where = ""
    data: Any = scene
    if isinstance(scene, (str, Path)):
        where = str(scene)
        path = Path(scene)
        if not path.is_file():
            raise UserError("scene file not found", file=where)
        loaded = None
        try:
            from ..scenes.loader import load_scene
        except ImportError:  # the scene loader is not there: read the TOML ourselves
            load_scene = None
        if load_scene is not None:
            loaded = load_scene(path)
        if loaded is not None:
            data = loaded
        else:
            import tomllib

            try:
                data = tomllib.loads(path.read_text())
            except tomllib.TOMLDecodeError as exc:
                raise UserError(f"not valid TOML: {exc}", file=where) from None
    if hasattr(data, "texture") and hasattr(data, "box") and not isinstance(data, dict):
        return _from_loaded(data, where, width, height)
    tex = _get(data, "texture")
    if tex is None:
        raise UserError("the scene has no [texture] table (the calibration needs the "
                        "texture layout)", file=where or None, field="texture")
    if isinstance(tex, TextureLayout):
        layout = tex
    elif isinstance(tex, dict):
        layout = layout_from_dict(tex, where, base_dir=Path(where).parent if where else None)
    else:
        layout = _get(tex, "layout")
        if not isinstance(layout, TextureLayout):
            raise UserError("cannot read the texture layout from the scene", file=where or None,
                            field="texture")
    box = _get(data, "box", default={}) or {}
    size = _get(box, "size_mm", "size", default=None)
    cam_d = _get(data, "camera", default=None)
    width = width or int(_get(cam_d, "width", default=1200) or 1200)
    height = height or int(_get(cam_d, "height", default=800) or 800)
    base = PhotoScene.default(width, height, layout)
    kw: dict = {"source": where or "scene object"}
    if size is not None:
        X, Y, Z = (float(v) for v in size)
        centre = np.array([X / 2, Y / 2, 0.0])
        kw.update(box_mm=(X, Y, Z),
                  texture_origin=tuple(centre + [-layout.width_mm / 2, layout.height_mm / 2, 0]))
        kw["camera"] = default_camera(width, height, centre, layout.width_mm)
    if isinstance(cam_d, dict) and "K" in cam_d and "t_mm" in cam_d:
        d = dict(cam_d)
        d.setdefault("width", width)
        d.setdefault("height", height)
        kw["camera"] = Camera.from_dict(d)
    elif isinstance(cam_d, Camera):
        kw["camera"] = cam_d
    return replace(base, **kw)


def _from_loaded(sc, where: str, width: int | None, height: int | None) -> PhotoScene:
    """Adapt a :func:`crystalbox.scenes.load_scene` scene: box, texture placement, camera."""
    tp = sc.texture
    if tp is None:
        raise UserError("the scene has no [texture] (the calibration needs the texture layout)",
                        file=where or None, field="texture")
    if tp.wall != "bottom":
        raise UserError(f"the photo simulator images a texture on the bottom wall; this one "
                        f"lies on the {tp.wall!r} wall", file=where or None,
                        field="texture.placement.wall")
    layout = tp.layout
    W, D, Hh = (float(x) for x in sc.box.size_mm)
    origin = tp.to_world(np.array(0.0), np.array(0.0))
    cam = sc.camera
    width = width or int(getattr(cam, "width_px", 1200) or 1200)
    height = height or int(getattr(cam, "height_px", 800) or 800)
    sim_cam = None
    if cam is not None and hasattr(cam, "to_camera") and getattr(cam, "pose", None) is not None:
        # one scale for both axes (the same sensor: square pixels stay square); the
        # principal point keeps its relative position
        sim_cam = cam.to_camera().resized(width, height, square_pixels=True)
    centre = tp.to_world(np.array(layout.width_mm / 2), np.array(layout.height_mm / 2))
    if sim_cam is None:
        sim_cam = default_camera(width, height, centre, layout.width_mm)
    walls = tuple(w for w in ("left", "right", "back", "front")
                  if w in sc.box.walls and w != "front")
    return PhotoScene(layout=layout, box_mm=(W, D, Hh), walls=walls or ("left", "right", "back"),
                      texture_origin=tuple(origin), texture_u=tuple(tp.e_u),
                      texture_v=tuple(tp.e_v), camera=sim_cam, source=where or "scene",
                      box_min=(-W / 2, -D / 2, 0.0))


# ==================================================================================
# settings
# ==================================================================================
@dataclass(frozen=True)
class PhotoSettings:
    """Every knob of the simulated photo (see the module doc); all recorded in truth.json."""

    width: int = 1200
    height: int = 800
    camera_model: str = "Nikon 5100 (NPL)"
    illuminant: str = "A"
    lamp_height_mm: float = 400.0
    lamp_beam_deg: float = 25.0
    paper_whiteness: float = 0.88
    paper_brightener: float = 0.04
    ink_gcr: float = 0.5
    ink_dot_gain: float = 1.15
    black_reflectance: float = 0.03
    lens_yellowing: float = 0.05      # lens transmittance falls by this much from 700 to 400 nm
    exposure: float = 0.55
    black_level: int = 512
    white_level: int = 16383
    full_well_e: float = 25000.0
    read_noise_dn: float = 2.5
    noise: bool = True
    vignetting: float = 0.35
    defocus_px: float = 1.2
    distortion: tuple = (-0.06, 0.02, 0.0, 0.0, 0.0)
    pose_jitter_deg: float = 0.5
    pose_jitter_mm: float = 3.0
    focal_jitter: float = 0.01
    principal_jitter_px: float = 4.0
    supersample: int = 3

    def to_dict(self) -> dict:
        d = asdict(self)
        d["distortion"] = list(self.distortion)
        return d

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def with_overrides(self, overrides: dict[str, str]) -> "PhotoSettings":
        """Parse ``NAME=VALUE`` overrides (CLI ``--set``), each to the field's type."""
        kw = {}
        types = {f.name: f.default for f in fields(self)}
        for name, text in overrides.items():
            if name not in types:
                raise UserError(f"unknown simulator setting; expected one of "
                                f"{', '.join(self.field_names())}", field=name)
            default = types[name]
            try:
                if isinstance(default, bool):
                    if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                        raise ValueError(text)
                    kw[name] = text.lower() in ("true", "1", "yes")
                elif isinstance(default, int):
                    kw[name] = int(text)
                elif isinstance(default, float):
                    kw[name] = float(text)
                elif isinstance(default, tuple):
                    kw[name] = tuple(float(x) for x in text.split(","))
                else:
                    kw[name] = text
            except ValueError:
                raise UserError(f"cannot read {text!r} as {type(default).__name__}",
                                field=name) from None
        return replace(self, **kw)

    def validate(self) -> None:
        if self.camera_model not in spectra.CAMERAS:
            raise UserError(f"unknown camera {self.camera_model!r}; expected one of "
                            f"{list(spectra.CAMERAS)}", field="camera_model")
        try:
            spectra.illuminant(self.illuminant)
        except (KeyError, ValueError):
            raise UserError(f"unknown illuminant {self.illuminant!r}; expected one of "
                            f"{list(spectra.ILLUMINANTS)} or any name in "
                            "colour.SDS_ILLUMINANTS", field="illuminant") from None
        if not (0 < self.exposure <= 1.5):
            raise UserError(f"expected 0 < exposure <= 1.5, got {self.exposure}", field="exposure")
        if not (0 <= self.black_level < self.white_level <= 65535):
            raise UserError("expected 0 <= black_level < white_level <= 65535",
                            field="black_level")
        if self.width < 16 or self.height < 16 or self.width % 2 or self.height % 2:
            raise UserError(f"image size {self.width}x{self.height}: expected even sizes >= 16",
                            field="width")
        if self.supersample < 1:
            raise UserError("expected supersample >= 1", field="supersample")


# ==================================================================================
# optics of the plane: ray casting into the box
# ==================================================================================
MAT_NONE, MAT_BLACK, MAT_PAPER, MAT_BORDER, MAT_CELL0 = 0, 1, 2, 3, 4


def _lamp_irradiance(points, normals, lamp, beam_deg):
    """Relative irradiance of the point lamp: beam(θ) cos(incidence) / d²."""
    d = lamp - points
    dist = np.linalg.norm(d, axis=-1)
    cos_inc = np.clip(np.einsum("...k,...k->...", normals, d) / dist, 0.0, None)
    cos_axis = np.clip(d[..., 2] / dist, -1.0, 1.0)  # lamp axis points down (-z)
    theta = np.degrees(np.arccos(cos_axis))
    beam = np.exp(-0.5 * (theta / beam_deg) ** 2)
    return beam * cos_inc / dist ** 2


def cast_rays(scene: PhotoScene, camera: Camera, supersample: int, *, textured: bool,
              lamp: np.ndarray, beam_deg: float):
    """Material id and lamp irradiance for every sub-pixel sample.

    Returns ``(material (H, W, s²) int32, irradiance (H, W, s²) float, uv (H, W, s², 2))``;
    ``material``: 0 nothing, 1 black, 2 paper, 3 border, 4 + r*cols + c cell (r, c).
    """
    H, W, s = camera.height, camera.width, supersample
    off = (np.arange(s) + 0.5) / s - 0.5
    ox, oy = np.meshgrid(off, off)
    u = np.arange(W)[None, :, None] + ox.ravel()[None, None, :]
    v = np.arange(H)[:, None, None] + oy.ravel()[None, None, :]
    u, v = np.broadcast_arrays(u, v)
    origin, d = camera.pixel_rays(u, v)
    X0, Y0, Z0 = scene.box_min
    X, Y, Z = np.asarray(scene.box_mm) + np.asarray(scene.box_min)
    best_t = np.full(u.shape, np.inf)
    normal = np.zeros(u.shape + (3,))
    planes = [("floor", 2, Z0, (0, 0, 1))]
    for w in scene.walls:
        planes.append({"left": ("left", 0, X0, (1, 0, 0)), "right": ("right", 0, X, (-1, 0, 0)),
                       "back": ("back", 1, Y, (0, -1, 0)), "front": ("front", 1, Y0, (0, 1, 0))}[w])
    is_floor = np.zeros(u.shape, bool)
    lo = np.array([X0, Y0, Z0])
    hi = np.array([X, Y, Z])
    for name, axis, pos, n in planes:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (pos - origin[axis]) / d[..., axis]
        P = origin + t[..., None] * d
        inside = np.ones(u.shape, bool)
        for k in range(3):
            if k != axis:
                inside &= (P[..., k] >= lo[k] - 1e-9) & (P[..., k] <= hi[k] + 1e-9)
        # one-sided: the ray must arrive on the wall's inner side
        facing = (d @ np.asarray(n, dtype=float)) < 0
        hit = inside & facing & (t > 0) & (t < best_t)
        best_t = np.where(hit, t, best_t)
        normal[hit] = n
        is_floor = np.where(hit, name == "floor", is_floor)
    any_hit = np.isfinite(best_t)
    P = origin + np.where(any_hit, best_t, 0.0)[..., None] * d
    irr = np.where(any_hit, _lamp_irradiance(P, normal, lamp, beam_deg), 0.0)
    mat = np.where(any_hit, MAT_BLACK, MAT_NONE).astype(np.int32)
    uv = scene.world_to_texture(P)
    L = scene.layout
    cu, cv = L.width_mm / 2, L.height_mm / 2
    on_sheet = (is_floor & (np.abs(uv[..., 0] - cu) <= scene.sheet_mm[0] / 2)
                & (np.abs(uv[..., 1] - cv) <= scene.sheet_mm[1] / 2))
    mat[on_sheet] = MAT_PAPER
    if textured:
        r, c, region = L.cell_index(uv[..., 0], uv[..., 1])
        mat = np.where(on_sheet & (region == 0), MAT_BORDER, mat)
        mat = np.where(on_sheet & (region == 1), MAT_CELL0 + r * L.cols + c, mat)
    return mat, irr, uv


# ==================================================================================
# the simulation
# ==================================================================================
def _perturbed_camera(nominal: Camera, st: PhotoSettings, rng) -> Camera:
    import cv2

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R = cv2.Rodrigues(axis * math.radians(st.pose_jitter_deg))[0] @ nominal.R
    shift = rng.normal(size=3)
    shift *= st.pose_jitter_mm / np.linalg.norm(shift)
    centre = nominal.centre + shift
    # a photo of another aspect ratio than the scene's camera is taken on the same sensor
    # (square pixels stay square), with the principal point at the same relative position
    base = nominal.resized(st.width, st.height, square_pixels=True)
    f = (1 + st.focal_jitter * rng.normal())
    K = intrinsic_matrix(base.fx * f, base.fy * f, base.cx + st.principal_jitter_px * rng.normal(),
                         base.cy + st.principal_jitter_px * rng.normal())
    return Camera(st.width, st.height, K, tuple(st.distortion), R, -R @ centre)


def system_sensitivity(st: PhotoSettings) -> np.ndarray:
    """Camera sensitivities times the lens transmittance (slightly yellow), (n_wl, 3)."""
    lam = spectra.WAVELENGTHS
    lens = 1.0 - st.lens_yellowing * (700.0 - np.clip(lam, 400, 700)) / 300.0
    return spectra.camera_sensitivities(st.camera_model) * lens[:, None]


def reflectances(scene: PhotoScene, st: PhotoSettings) -> dict:
    """Spectral reflectances (n_wl,) of paper, border, black and (rows, cols, n_wl) cells."""
    paper = spectra.paper_reflectance(st.paper_whiteness, st.paper_brightener)
    L = scene.layout
    kw = dict(paper=paper, gcr=st.ink_gcr, dot_gain=st.ink_dot_gain)
    return {
        "paper": paper,
        "border": spectra.print_reflectance(np.asarray(L.border_rgb), **kw),
        "cells": spectra.print_reflectance(L.colors, **kw),
        "black": np.full_like(paper, st.black_reflectance),
    }


def fitted_color_matrices(st: PhotoSettings) -> list[tuple[int, np.ndarray]]:
    """The DNG ColorMatrix1 (A) and ColorMatrix2 (D65) a camera maker would ship: fitted
    on the 24 ColorChecker patches (BabelColor average spectra) under each illuminant
    (:func:`crystalbox.calibrate.colorimetry.fit_color_matrix`)."""
    import colour

    sens = system_sensitivity(st)
    cmfs = spectra.cie_cmfs()
    cc = colour.SDS_COLOURCHECKERS["BabelColor Average"]
    refl = np.stack([spectra._align(sd)[:, 0] for sd in cc.values()])
    out = []
    for code, name in ((17, "A"), (21, "D65")):
        I = spectra.illuminant(name)
        k = 1.0 / spectra.integrate(I, cmfs)[1]
        xyz = spectra.integrate(refl * I, cmfs) * k
        cam = spectra.integrate(refl * I, sens) * k
        cm = colo.fit_color_matrix(cam, xyz, spectra.integrate(I, sens) * k,
                                   spectra.integrate(I, cmfs) * k)
        out.append((code, cm))
    return out


def _optics_and_sensor(signal: np.ndarray, st: PhotoSettings, camera: Camera, gain_dn: float,
                       rng, noise: bool) -> np.ndarray:
    """Blur, vignetting, Bayer sampling, noise, black level, quantisation -> uint16 mosaic."""
    from scipy.ndimage import gaussian_filter

    img = signal
    if st.defocus_px > 0:
        img = np.stack([gaussian_filter(img[..., k], st.defocus_px, mode="nearest")
                        for k in range(3)], axis=-1)
    H, W = img.shape[:2]
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    r2 = (xx - camera.cx) ** 2 + (yy - camera.cy) ** 2
    r2c = max((camera.cx) ** 2, (W - 1 - camera.cx) ** 2) + max(camera.cy ** 2,
                                                                 (H - 1 - camera.cy) ** 2)
    vig = np.clip(1.0 - st.vignetting * r2 / r2c, 0.02, None)
    img = img * vig[..., None]
    chan = np.empty((H, W), dtype=np.intp)
    chan[0::2, 0::2], chan[0::2, 1::2], chan[1::2, 0::2], chan[1::2, 1::2] = 0, 1, 1, 2
    dn = np.take_along_axis(img, chan[..., None], axis=-1)[..., 0] * gain_dn
    if noise:
        e_per_dn = st.full_well_e / (st.white_level - st.black_level)
        electrons = rng.poisson(np.clip(dn, 0, None) * e_per_dn)
        dn = electrons / e_per_dn + rng.normal(0.0, st.read_noise_dn, size=dn.shape)
    raw = np.clip(np.round(dn + st.black_level), 0, st.white_level)
    return raw.astype(np.uint16)


def simulate_shots(scene: PhotoScene | str | Path | None = None, *, seed: int = 0,
                   settings: PhotoSettings | None = None, camera: Camera | None = None,
                   crystal_radiance: Callable[[dict], np.ndarray] | None = None,
                   shots: tuple = ("white", "bare", "crystal")) -> dict:
    """Simulate the white-sheet, bare-texture and crystal shots (see the module doc)."""
    from .. import __version__

    st = settings or PhotoSettings()
    st.validate()
    if scene is None:
        scene = PhotoScene.default(st.width, st.height)
    elif not isinstance(scene, PhotoScene):
        scene = photo_scene_from(scene, width=st.width, height=st.height)
    rng = np.random.default_rng(seed)
    nominal = scene.camera or default_camera(st.width, st.height, scene.texture_center_world,
                                             scene.layout.width_mm)
    true_cam = camera if camera is not None else _perturbed_camera(nominal, st, rng)
    if (true_cam.width, true_cam.height) != (st.width, st.height):
        raise UserError(f"camera is {true_cam.width}x{true_cam.height} but settings ask "
                        f"{st.width}x{st.height}", field="width")

    lamp_spd = spectra.illuminant(st.illuminant)
    sens = system_sensitivity(st)
    refl = reflectances(scene, st)
    L = scene.layout
    lamp = scene.lamp_position(st.lamp_height_mm)
    centre = scene.texture_center_world
    e_centre = float(_lamp_irradiance(centre[None], np.array([[0, 0, 1.0]]), lamp,
                                      st.lamp_beam_deg)[0])

    def irradiance(points, normals):
        return _lamp_irradiance(np.asarray(points, float), np.asarray(normals, float), lamp,
                                st.lamp_beam_deg) / e_centre

    # camera response per material: ∫ lamp ρ S dλ (one row per material id)
    resp = np.concatenate([
        np.zeros((1, 3)),
        spectra.integrate(lamp_spd * refl["black"], sens)[None],
        spectra.integrate(lamp_spd * refl["paper"], sens)[None],
        spectra.integrate(lamp_spd * refl["border"], sens)[None],
        spectra.integrate(lamp_spd * refl["cells"].reshape(-1, refl["cells"].shape[-1]), sens),
    ])
    paper_resp = resp[MAT_PAPER]
    gain_dn = st.exposure * (st.white_level - st.black_level) / paper_resp.max()

    out: dict[str, Any] = {"camera": true_cam, "scene_camera": nominal, "scene": scene,
                           "settings": st}
    for shot in ("white", "bare"):
        if shot not in shots:
            out[shot] = None
            continue
        mat, irr, _ = cast_rays(scene, true_cam, st.supersample, textured=(shot == "bare"),
                                lamp=lamp, beam_deg=st.lamp_beam_deg)
        signal = (resp[mat] * (irr / e_centre)[..., None]).mean(axis=2)
        mosaic = _optics_and_sensor(signal, st, true_cam, gain_dn, rng, st.noise)
        out[shot] = {"mosaic": mosaic, "signal": signal.astype(np.float32)}
    crystal_note = "not requested"
    out["crystal"] = None
    if "crystal" in shots:
        if crystal_radiance is None:
            crystal_note = ("no crystal renderer given: the crystal shot needs the crystal "
                            "tracer's spectral radiance (crystal_radiance callable)")
        else:
            ctx = {
                "camera": true_cam, "wavelengths": spectra.WAVELENGTHS.copy(),
                "supersample": st.supersample, "scene": scene, "irradiance": irradiance,
                "cell_radiance": lamp_spd * refl["cells"],
                "border_radiance": lamp_spd * refl["border"],
                "paper_radiance": lamp_spd * refl["paper"],
                "black_radiance": lamp_spd * refl["black"],
            }
            rad = np.asarray(crystal_radiance(ctx), dtype=float)
            if rad.shape != (st.height, st.width, spectra.WAVELENGTHS.size):
                raise ValueError(f"crystal_radiance returned shape {rad.shape}, expected "
                                 f"({st.height}, {st.width}, {spectra.WAVELENGTHS.size})")
            signal = spectra.integrate(rad, sens)
            mosaic = _optics_and_sensor(signal, st, true_cam, gain_dn, rng, st.noise)
            out["crystal"] = {"mosaic": mosaic, "signal": signal.astype(np.float32)}
            crystal_note = "rendered"

    # -- truth ---------------------------------------------------------------------------
    cms = fitted_color_matrices(st)
    neutral = paper_resp / paper_resp[1]
    cm = colo.interpolate_color_matrix(cms, neutral)
    T = colo.camera_to_xyz_d65(cm, neutral)
    balanced = resp[MAT_CELL0:].reshape(L.rows, L.cols, 3) / paper_resp
    border_bal = resp[MAT_BORDER] / paper_resp
    xyz = balanced @ T.T
    cmfs = spectra.cie_cmfs()
    d65 = spectra.illuminant("D65")
    kd = 1.0 / spectra.integrate(d65, cmfs)[1]
    xyz_d65_colorimetric = spectra.integrate(refl["cells"] * d65, cmfs) * kd / (
        spectra.integrate(refl["paper"] * d65, cmfs)[1] * kd)
    feats = scene.texture_corners_world()
    truth = {
        "crystalbox_version": __version__,
        "seed": int(seed),
        "settings": st.to_dict(),
        "scene": scene.to_dict(),
        "camera_true": true_cam.to_dict(),
        "camera_scene": nominal.to_dict(),
        "lamp_mm": lamp.tolist(),
        "dng": {"cfa": "RGGB", "black_level": st.black_level, "white_level": st.white_level,
                "color_matrices": [{"calibration_illuminant": c, "matrix": m.tolist()}
                                   for c, m in cms],
                "as_shot_neutral": neutral.tolist()},
        "exposure_gain_dn": float(gain_dn),
        "white_balance": {
            "neutral_camera_rgb": neutral.tolist(),
            "multipliers": (1.0 / neutral).tolist(),
            "note": "camera RGB of the white sheet (G = 1); multipliers = 1 / neutral",
        },
        "camera_to_xyz_d65": T.tolist(),
        "color_matrix_used": cm.tolist(),
        "cells": {
            "space": "balanced camera RGB (white sheet = 1) of each printed cell under the "
                     "lamp; xyz_d65 / linear_srgb via camera_to_xyz_d65",
            "balanced_camera_rgb": balanced.tolist(),
            "xyz_d65": xyz.tolist(),
            "linear_srgb": colo.xyz_to_linear_srgb(xyz).tolist(),
            "xyz_d65_colorimetric": xyz_d65_colorimetric.tolist(),
            "virtual_linear_srgb": L.colors.tolist(),
        },
        "border": {"balanced_camera_rgb": border_bal.tolist(),
                   "linear_srgb": colo.xyz_to_linear_srgb(T @ border_bal).tolist()},
        "image_points": {
            "texture_outer_px": project_points(true_cam, feats["outer"]).tolist(),
            "texture_inner_px": project_points(true_cam, feats["inner"]).tolist(),
            "texture_grid_px": project_points(true_cam, feats["grid"]).tolist(),
            "box_corners_px": project_points(true_cam, scene.box_corners_world()).tolist(),
            "box_corners_mm": scene.box_corners_world().tolist(),
        },
        "crystal_shot": crystal_note,
        "files": {},
    }
    out["truth"] = truth
    out["color_matrices"] = cms
    return out


def project_points(camera: Camera, points_world) -> np.ndarray:
    """Pixel positions of world points through the simulated camera, with distortion; NaN
    for points behind the camera."""
    P = np.asarray(points_world, dtype=float)
    return np.where(camera.in_front(P)[..., None], camera.project(P), np.nan)


def write_shots(shots: dict, out_dir, *, scene_file: str | None = None) -> dict:
    """Write ``white.dng``, ``bare.dng`` (and ``crystal.dng``) and ``truth.json`` into
    ``out_dir`` atomically (a temporary directory renamed into place at the end)."""
    from ..paths import staged_output_dir
    from .rawio import sha256_file, write_dng

    with staged_output_dir(Path(out_dir), prefix=".simulate-", replace=False) as tmp:
        st: PhotoSettings = shots["settings"]
        truth = json.loads(json.dumps(shots["truth"]))
        for name in ("white", "bare", "crystal"):
            shot = shots.get(name)
            if shot is None:
                continue
            path = tmp / f"{name}.dng"
            write_dng(path, shot["mosaic"], cfa="RGGB", black_level=st.black_level,
                      white_level=st.white_level, color_matrices=shots["color_matrices"],
                      as_shot_neutral=truth["dng"]["as_shot_neutral"],
                      model=f"photo simulator ({st.camera_model})")
            truth["files"][name] = {"path": path.name, "sha256": sha256_file(path)}
        if scene_file:
            truth["scene_file"] = str(scene_file)
            truth["scene_sha256"] = sha256_file(scene_file)
        (tmp / "truth.json").write_text(json.dumps(truth, indent=1))
    return truth
