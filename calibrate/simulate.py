"""The photo simulator: the three RAW shots a user takes of the paper's real scene.

Python API (for :mod:`crystalbox.calibrate` tests and for :mod:`crystalbox.align`)
----------------------------------------------------------------------------------
::

    from crystalbox.calibrate.photo_scene import PhotoScene, photo_scene_from
    from crystalbox.calibrate.simulate import (PhotoSettings, simulate_shots, write_shots,
                                               project_points)

    scene = PhotoScene.default()                       # or photo_scene_from(path or Scene)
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
  1 at the texture centre has radiance 1 -- the lamp's spectrum ``lamp_radiance``, plus
  ``irradiance(points_world, normals)`` (the lamp's relative irradiance, with the room's
  light when ``surroundings`` is ``"room"``) and the ``scene``. The simulator integrates the
  result against the camera's sensitivities and applies the same optics and sensor as
  for the other shots.

What is simulated (every parameter is a field of :class:`PhotoSettings`, recorded)
-----------------------------------------------------------------------------------
Geometry: a box (floor z = 0, walls present as named) seen by an OpenCV camera; per
pixel, ``supersample``² sub-pixel rays (a multi-jittered pattern drawn from the seed, one
for all the shots of a set: :func:`subpixel_offsets`) are undistorted and back-projected,
intersected with the floor and walls; the floor carries a paper sheet with the printed texture (bare
shot) or a blank sheet of the same paper (white shot); walls and the rest of the floor
are black (reflectance ``black_reflectance``).

The world around the box (all off by default; :mod:`crystalbox.calibrate.surroundings`):
``surroundings="room"`` puts the box on a wooden table (z = 0 beyond the box's footprint)
before an off-white room wall (``room_wall_mm`` behind the back wall, facing -y), both
Lambertian, lit by the lamp (with the box walls' shadows) and by ``room_light`` (a uniform
irradiance on every surface, relative to the lamp's at the texture centre); the walls'
outer faces are the same black card. ``lamp_radius_mm`` > 0 shows the lamp as a bulb of
radiance ``lamp_radiance`` (it clips); ``lamp_offset_mm`` moves it; ``paper_tint`` tints
the paper (and the prints on it); ``focal_scale`` widens the lens so the room is in frame
(:data:`PRESETS`: what ``--set surroundings=room`` brings along). Each shot also returns
``material``, the ray cast's material id (``MAT_*``) per sub-pixel sample, and the truth
records the share of the frame on each (``truth["frame"]``) and the sheet's corners in
the image.

Walls of a thickness
(``PhotoScene.wall_thickness_mm``, from the scene's ``box.wall_thickness_mm``) are opaque
solids grown outward from the inner size: their cut card edges (the top strip at the box's
height, and the free ends) are a light grey-brown (``wall_top_reflectance``), their outer
faces black.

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

from ..camera import Camera, intrinsic_matrix
from ..colour import cmfs, xyz_to_linear_srgb
from ..errors import UserError
from . import colorimetry as colo
from . import spectra
from .photo_scene import PhotoScene, default_camera, photo_scene_from
from .surroundings import crystal_shot_with_world, world_hits, world_light, world_shown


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
    # the world around the box (module doc, "The world around the box")
    surroundings: str = "none"        # "none": a dark void; "room": a table and a room wall
    room_light: float = 0.8           # ambient irradiance of the room's other lights ("room")
    room_wall_mm: float = 350.0       # the room wall's distance behind the box's back wall
    lamp_offset_mm: tuple = (0.0, 0.0, 0.0)  # moves the lamp from its scene/default place
    lamp_radius_mm: float = 0.0       # > 0: the lamp is a visible bulb of this radius
    lamp_radiance: float = 300.0      # the bulb's radiance / the white sheet's at the centre
    paper_tint: float = 0.0           # paper reflectance falls by this much from 700 to 400 nm
    focal_scale: float = 1.0          # the photo's lens: this times the scene camera's focal
    #: reflectance (at 560 nm) of the walls' cut card edges (their tops and free ends, where
    #: ``wall_thickness_mm`` > 0): a light grey-brown, rising slightly towards the red
    wall_top_reflectance: float = 0.35

    def to_dict(self) -> dict:
        d = asdict(self)
        d["distortion"] = list(self.distortion)
        d["lamp_offset_mm"] = list(self.lamp_offset_mm)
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
        preset = PRESETS.get(("surroundings", kw.get("surroundings")), {})
        kw = {**{k: v for k, v in preset.items() if k not in overrides}, **kw}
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
        if self.surroundings not in SURROUNDINGS:
            raise UserError(f"unknown surroundings {self.surroundings!r}; expected one of "
                            f"{list(SURROUNDINGS)}", field="surroundings")
        for name in ("room_light", "paper_tint"):
            v = getattr(self, name)
            if not (0 <= v <= (10.0 if name == "room_light" else 0.5)):
                raise UserError(f"expected 0 <= {name} <= "
                                f"{10 if name == 'room_light' else 0.5}, got {v}", field=name)
        for name in ("room_wall_mm", "lamp_radiance", "focal_scale"):
            if not getattr(self, name) > 0:
                raise UserError(f"expected {name} > 0, got {getattr(self, name)}", field=name)
        if not self.lamp_radius_mm >= 0:
            raise UserError(f"expected lamp_radius_mm >= 0 (0: no visible bulb), got "
                            f"{self.lamp_radius_mm}", field="lamp_radius_mm")
        if len(self.lamp_offset_mm) != 3:
            raise UserError(f"expected three numbers dx,dy,dz (mm), got {self.lamp_offset_mm}",
                            field="lamp_offset_mm")
        if not (0 <= self.wall_top_reflectance <= 1):
            raise UserError(f"expected 0 <= wall_top_reflectance <= 1, got "
                            f"{self.wall_top_reflectance}", field="wall_top_reflectance")


#: the values of ``surroundings``
SURROUNDINGS = ("none", "room")
#: settings that come with a value of another when that value is asked for by name
#: (:meth:`PhotoSettings.with_overrides`, the CLI's ``--set``) and they are not given too:
#: the scene cameras frame the texture, so the room needs a wider lens to be seen at all
PRESETS = {("surroundings", "room"): {"focal_scale": 0.4, "lamp_radius_mm": 15.0}}


# ==================================================================================
# optics of the plane: ray casting into the box
# ==================================================================================
MAT_NONE, MAT_BLACK, MAT_PAPER, MAT_BORDER = 0, 1, 2, 3
#: the world around the box and the walls' cut tops (materials of their own, so that their
#: colour never mixes into the texture's truth)
MAT_TABLE, MAT_ROOM, MAT_LAMP, MAT_WALL_TOP = 4, 5, 6, 7
MAT_CELL0 = 8


def _lamp_irradiance(points, normals, lamp, beam_deg):
    """Relative irradiance of the point lamp: beam(θ) cos(incidence) / d²."""
    d = lamp - points
    dist = np.linalg.norm(d, axis=-1)
    cos_inc = np.clip(np.einsum("...k,...k->...", normals, d) / dist, 0.0, None)
    cos_axis = np.clip(d[..., 2] / dist, -1.0, 1.0)  # lamp axis points down (-z)
    theta = np.degrees(np.arccos(cos_axis))
    beam = np.exp(-0.5 * (theta / beam_deg) ** 2)
    return beam * cos_inc / dist ** 2


def _centre_irradiance(scene: PhotoScene, lamp, beam_deg) -> float:
    """The lamp's irradiance on the floor at the texture centre (the unit of the signal)."""
    return float(_lamp_irradiance(scene.texture_center_world[None], np.array([[0, 0, 1.0]]),
                                  lamp, beam_deg)[0])
def _wall_solid_hits(scene: PhotoScene, origin, d, best_t, normal):
    """Rays against the walls' solids (:meth:`PhotoScene.wall_solids`, opaque from every
    side): the first face each ray enters, where nearer than ``best_t``.

    Returns ``(best_t, normal, hit, cut)``, ``hit`` where a solid is the nearest surface,
    ``cut`` where that face is a cut edge of the card (the top, or an end face across the
    wall's length) rather than one of its two broad faces."""
    hit = np.zeros(best_t.shape, bool)
    cut = np.zeros(best_t.shape, bool)
    for w, (lo, hi) in scene.wall_solids().items():
        across = {"left": 0, "right": 0, "front": 1, "back": 1}[w]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - origin) / d
            t2 = (hi - origin) / d
        t_in = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2))
        t_out = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2))
        entry = t_in.max(axis=-1)
        face = t_in.argmax(axis=-1)
        h = (entry <= t_out.min(axis=-1)) & (entry > 0) & (entry < best_t)
        best_t = np.where(h, entry, best_t)
        n = np.zeros(normal.shape)
        np.put_along_axis(n, face[..., None], -np.sign(np.take_along_axis(d, face[..., None],
                                                                          -1)), -1)
        normal = np.where(h[..., None], n, normal)
        hit |= h
        cut = np.where(h, face != across, cut)
    return best_t, normal, hit, cut


def subpixel_offsets(height: int, width: int, supersample: int,
                     jitter: int | tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel sample positions ``(ox, oy)``, each ``(H, W, s²)``, relative to the pixel
    centre (the pixel spans ±0.5).

    ``jitter`` None: the centres of the ``s x s`` strata, the same in every pixel.  A
    seed (what ``numpy.random.default_rng`` takes): a multi-jittered pattern (Chiu, Shirley & Wang 1994) drawn afresh in every
    pixel from ``numpy.random.default_rng(jitter)``: one sample in each ``s x s`` stratum
    *and* one in each of the ``s²`` columns and rows of width ``1/s²``.  A real sensor
    integrates the pixel's area exactly; a regular grid instead quantises the share of a
    pixel an edge covers to steps of ``1/s`` with an error that depends on the edge's
    phase against the pixel, the same in every pixel along an edge that runs nearly
    along the pixel rows or columns, so it does not average out along the edge (±0.2 px
    at ``s = 2``).  Jittered samples make the coverage unbiased and their errors
    independent from pixel to pixel; the ``1/s²`` columns and rows bound the error on
    such nearly axis-aligned edges to one sub-column (``1/s²`` of a pixel).  An exact
    area coverage is not at hand here: the surfaces are found by casting rays through
    a distorting lens into walls of a thickness, a table and a room, not as polygons
    in the image."""
    s = supersample
    i, j = np.meshgrid(np.arange(s), np.arange(s))      # column (x) and row (y) strata
    i, j = i.ravel(), j.ravel()
    if jitter is None:
        ox = np.broadcast_to((i + 0.5) / s - 0.5, (height, width, s * s))
        oy = np.broadcast_to((j + 0.5) / s - 0.5, (height, width, s * s))
        return ox, oy
    rng = np.random.default_rng(jitter)
    # in each stratum column i the samples take the s sub-columns i*s + k in a random
    # order over the rows j (and the same for the rows), so all s² sub-columns are used
    sub_x = np.argsort(rng.random((height, width, s, s), dtype=np.float32), axis=-1)
    sub_y = np.argsort(rng.random((height, width, s, s), dtype=np.float32), axis=-1)
    rx = rng.random((height, width, s * s), dtype=np.float32)
    ry = rng.random((height, width, s * s), dtype=np.float32)
    ox = (i + (sub_x[..., i, j] + rx) / s) / s - 0.5
    oy = (j + (sub_y[..., j, i] + ry) / s) / s - 0.5
    return ox, oy


def cast_rays(scene: PhotoScene, camera: Camera, supersample: int, *, textured: bool,
              lamp: np.ndarray, beam_deg: float, world: PhotoSettings | None = None,
              jitter: int | tuple | None = None):
    """Material id and irradiance for every sub-pixel sample.

    Returns ``(material (H, W, s²) int32, irradiance (H, W, s²) float, uv (H, W, s², 2))``;
    ``material``: 0 nothing, 1 black, 2 paper, 3 border, 4 table, 5 room wall, 6 lamp,
    7 wall top, 8 + r*cols + c cell (r, c). ``irradiance``: the lamp's (plus the room's
    ambient light; for the lamp's bulb its radiance, in units of the lamp's irradiance
    at the texture centre). ``world``: the settings of the world around the box
    (``surroundings``, ``room_light``, ``room_wall_mm``, ``lamp_radius_mm``,
    ``lamp_radiance``); None: the box alone, in the dark. ``jitter``: where in the pixel
    the samples lie (:func:`subpixel_offsets`: None the strata's centres, else the seed
    of a multi-jittered pattern).
    """
    H, W, s = camera.height, camera.width, supersample
    ox, oy = subpixel_offsets(H, W, s, jitter)
    u = np.arange(W)[None, :, None] + ox
    v = np.arange(H)[:, None, None] + oy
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
    if world_shown(world):
        wmat = world_hits(scene, origin, d, best_t, normal, lamp, world)
        is_floor &= wmat == 0
    best_t, normal, solid, cut = _wall_solid_hits(scene, origin, d, best_t, normal)
    is_floor &= ~solid
    if world_shown(world):
        wmat = np.where(solid, 0, wmat)   # a wall's solid stands in front of what lies beyond
    any_hit = np.isfinite(best_t)
    P = origin + np.where(any_hit, best_t, 0.0)[..., None] * d
    irr = np.where(any_hit, _lamp_irradiance(P, normal, lamp, beam_deg), 0.0)
    mat = np.where(any_hit, MAT_BLACK, MAT_NONE).astype(np.int32)
    if world_shown(world):
        mat, irr = world_light(scene, P, irr, mat, wmat, lamp,
                               _centre_irradiance(scene, lamp, beam_deg), world)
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
    mat[solid & cut] = MAT_WALL_TOP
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
    lens = spectra.blue_falloff(st.lens_yellowing)
    return spectra.camera_sensitivities(st.camera_model) * lens[:, None]


def reflectances(scene: PhotoScene, st: PhotoSettings) -> dict:
    """Spectral reflectances (n_wl,) of paper, border, black, the table and the room wall,
    and (rows, cols, n_wl) cells."""
    paper = spectra.paper_reflectance(st.paper_whiteness, st.paper_brightener, st.paper_tint)
    L = scene.layout
    kw = dict(paper=paper, gcr=st.ink_gcr, dot_gain=st.ink_dot_gain)
    return {
        "paper": paper,
        "border": spectra.print_reflectance(np.asarray(L.border_rgb), **kw),
        "cells": spectra.print_reflectance(L.colors, **kw),
        "black": np.full_like(paper, st.black_reflectance),
        "table": spectra.wood_reflectance(),
        "room": spectra.wall_paint_reflectance(),
        "wall_top": wall_top_reflectance(st.wall_top_reflectance),
    }


def wall_top_reflectance(level: float) -> np.ndarray:
    """The walls' cut card edge: grey-brown, ``level`` at 560 nm, 25 % lower at 400 nm and
    20 % higher at 700 nm (a warm, slightly brown grey)."""
    lam = np.clip(spectra.WAVELENGTHS, 400.0, 700.0)
    return np.clip(level * np.interp(lam, [400.0, 560.0, 700.0], [0.75, 1.0, 1.2]), 0.0, 1.0)


def fitted_color_matrices(st: PhotoSettings) -> list[tuple[int, np.ndarray]]:
    """The DNG ColorMatrix1 (A) and ColorMatrix2 (D65) a camera maker would ship: fitted
    on the 24 ColorChecker patches (BabelColor average spectra) under each illuminant
    (:func:`crystalbox.calibrate.colorimetry.fit_color_matrix`)."""
    import colour

    sens = system_sensitivity(st)
    xyz_bar = cmfs(spectra.WAVELENGTHS)
    cc = colour.SDS_COLOURCHECKERS["BabelColor Average"]
    refl = np.stack([spectra._align(sd)[:, 0] for sd in cc.values()])
    out = []
    for code, name in ((17, "A"), (21, "D65")):
        I = spectra.illuminant(name)
        k = 1.0 / spectra.integrate(I, xyz_bar)[1]
        xyz = spectra.integrate(refl * I, xyz_bar) * k
        cam = spectra.integrate(refl * I, sens) * k
        cm = colo.fit_color_matrix(cam, xyz, spectra.integrate(I, sens) * k,
                                   spectra.integrate(I, xyz_bar) * k)
        out.append((code, cm))
    return out


def material_responses(radiance: dict, sens: np.ndarray) -> np.ndarray:
    """Camera signal ``∫ radiance S_k dλ`` of every material id, one row each (MAT_*).

    ``radiance``: spectra (n_wl,) of ``black``, ``paper``, ``border`` and (rows, cols, n_wl)
    ``cells``; a material the dict lacks (table, room, lamp, wall tops) responds zero."""
    n_wl = sens.shape[0]
    rows = [np.zeros(3)]
    for mat, name in ((MAT_BLACK, "black"), (MAT_PAPER, "paper"), (MAT_BORDER, "border"),
                      (MAT_TABLE, "table"), (MAT_ROOM, "room"), (MAT_LAMP, "lamp"),
                      (MAT_WALL_TOP, "wall_top")):
        assert len(rows) == mat
        r = radiance.get(name)
        rows.append(np.zeros(3) if r is None else spectra.integrate(np.asarray(r), sens))
    cells = np.asarray(radiance["cells"]).reshape(-1, n_wl)
    return np.concatenate([np.stack(rows), spectra.integrate(cells, sens)])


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
    """Simulate the white-sheet, bare-texture and crystal shots (see the module doc).

    ``scene``: a :class:`PhotoScene`, a loaded scene or a scene file (:func:`photo_scene_from`);
    None: :meth:`PhotoScene.default`."""
    from .. import __version__

    st = settings or PhotoSettings()
    st.validate()
    if scene is None:
        scene = PhotoScene.default(st.width, st.height)
    elif not isinstance(scene, PhotoScene):
        scene = photo_scene_from(scene, width=st.width, height=st.height)
    rng = np.random.default_rng(seed)
    # the sub-pixel pattern: a stream of its own, so that the camera and the noise drawn
    # from ``rng`` stay those of the seed; one pattern for every shot of the set, as one
    # sensor's pixels integrate the same area in each
    jitter = (int(seed), 1)
    nominal = scene.camera or default_camera(st.width, st.height, scene.texture_center_world,
                                             scene.layout.width_mm)
    if st.focal_scale != 1.0:
        # a wider (or longer) lens on the same camera at the same place
        nominal = replace(nominal, K=intrinsic_matrix(nominal.fx * st.focal_scale,
                                                      nominal.fy * st.focal_scale,
                                                      nominal.cx, nominal.cy))
    true_cam = camera if camera is not None else _perturbed_camera(nominal, st, rng)
    if (true_cam.width, true_cam.height) != (st.width, st.height):
        raise UserError(f"camera is {true_cam.width}x{true_cam.height} but settings ask "
                        f"{st.width}x{st.height}", field="width")

    lamp_spd = spectra.illuminant(st.illuminant)
    sens = system_sensitivity(st)
    refl = reflectances(scene, st)
    L = scene.layout
    lamp = scene.lamp_position(st.lamp_height_mm)
    if any(st.lamp_offset_mm):
        lamp = lamp + np.asarray(st.lamp_offset_mm, float)
    e_centre = _centre_irradiance(scene, lamp, st.lamp_beam_deg)
    # the room's other lights add a uniform irradiance (relative to the lamp's at the centre)
    ambient = st.room_light if st.surroundings == "room" else 0.0

    def irradiance(points, normals):
        e = _lamp_irradiance(np.asarray(points, float), np.asarray(normals, float), lamp,
                             st.lamp_beam_deg) / e_centre
        return e + ambient if ambient else e

    # camera response per material: ∫ lamp ρ S dλ (one row per material id); the bulb
    # emits the lamp's spectrum
    resp = material_responses({k: lamp_spd * v for k, v in refl.items()} | {"lamp": lamp_spd},
                              sens)
    paper_resp = resp[MAT_PAPER]
    # exposure: the white sheet at the texture centre, lit by the lamp and the room
    gain_dn = st.exposure * (st.white_level - st.black_level) / paper_resp.max()
    if ambient:
        gain_dn /= 1.0 + ambient

    out: dict[str, Any] = {"camera": true_cam, "scene_camera": nominal, "scene": scene,
                           "settings": st}
    for shot in ("white", "bare"):
        if shot not in shots:
            out[shot] = None
            continue
        mat, irr, _ = cast_rays(scene, true_cam, st.supersample, textured=(shot == "bare"),
                                lamp=lamp, beam_deg=st.lamp_beam_deg, world=st, jitter=jitter)
        signal = (resp[mat] * (irr / e_centre)[..., None]).mean(axis=2)
        mosaic = _optics_and_sensor(signal, st, true_cam, gain_dn, rng, st.noise)
        out[shot] = {"mosaic": mosaic, "signal": signal.astype(np.float32),
                     "material": mat.astype(np.uint16)}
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
                "lamp_radiance": np.array(lamp_spd),
            }
            rad = np.asarray(crystal_radiance(ctx), dtype=float)
            if rad.shape != (st.height, st.width, spectra.WAVELENGTHS.size):
                raise ValueError(f"crystal_radiance returned shape {rad.shape}, expected "
                                 f"({st.height}, {st.width}, {spectra.WAVELENGTHS.size})")
            signal = spectra.integrate(rad, sens)
            if world_shown(st):
                signal = crystal_shot_with_world(signal, scene, true_cam, st, resp, lamp,
                                                 e_centre, jitter=jitter)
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
    xyz_bar = cmfs(spectra.WAVELENGTHS)
    d65 = spectra.illuminant("D65")
    kd = 1.0 / spectra.integrate(d65, xyz_bar)[1]
    xyz_d65_colorimetric = spectra.integrate(refl["cells"] * d65, xyz_bar) * kd / (
        spectra.integrate(refl["paper"] * d65, xyz_bar)[1] * kd)
    feats = scene.texture_corners_world()
    cu, cv = L.width_mm / 2, L.height_mm / 2
    hw, hh = scene.sheet_mm[0] / 2, scene.sheet_mm[1] / 2
    # the sheet's corners in the texture's order (u, v): (-,-), (+,-), (+,+), (-,+)
    sheet_corners = scene.texture_to_world(np.array(
        [[cu - hw, cv - hh], [cu + hw, cv - hh], [cu + hw, cv + hh], [cu - hw, cv + hh]]))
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
            "linear_srgb": xyz_to_linear_srgb(xyz).tolist(),
            "xyz_d65_colorimetric": xyz_d65_colorimetric.tolist(),
            "virtual_linear_srgb": L.colors.tolist(),
        },
        "border": {"balanced_camera_rgb": border_bal.tolist(),
                   "linear_srgb": xyz_to_linear_srgb(T @ border_bal).tolist()},
        "image_points": {
            "texture_outer_px": project_points(true_cam, feats["outer"]).tolist(),
            "texture_inner_px": project_points(true_cam, feats["inner"]).tolist(),
            "texture_grid_px": project_points(true_cam, feats["grid"]).tolist(),
            "box_corners_px": project_points(true_cam, scene.box_corners_world()).tolist(),
            "box_corners_mm": scene.box_corners_world().tolist(),
            "sheet_corners_px": project_points(true_cam, sheet_corners).tolist(),
            "sheet_corners_mm": sheet_corners.tolist(),
            "lamp_px": project_points(true_cam, lamp).tolist(),
        },
        "frame": {
            "note": "share of the frame's sub-pixel samples on each material, from the ray "
                    "cast (sheet = paper, border and cells)",
            **{shot: dict(_material_fractions(out[shot]["material"]),
                          sheet=float(np.mean(_on_sheet(out[shot]["material"]))))
               for shot in ("white", "bare") if out.get(shot) is not None},
        },
        "surroundings": {
            "kind": st.surroundings,
            "room_light": ambient,
            "room_wall_y_mm": float(scene.box_min[1] + scene.box_mm[1] + st.room_wall_mm),
            "lamp_radius_mm": st.lamp_radius_mm,
            "table_balanced_camera_rgb": (resp[MAT_TABLE] / paper_resp).tolist(),
            "room_balanced_camera_rgb": (resp[MAT_ROOM] / paper_resp).tolist(),
            "note": "balanced camera RGB (white sheet = 1) of the table's and the room wall's "
                    "reflectances under the lamp; spectra: wood_reflectance, "
                    "wall_paint_reflectance (crystalbox.calibrate.spectra)",
        },
        "crystal_shot": crystal_note,
        "files": {},
    }
    out["truth"] = truth
    out["color_matrices"] = cms
    return out


def _on_sheet(mat: np.ndarray) -> np.ndarray:
    """Where the samples lie on the paper sheet (blank, border or printed cell)."""
    return (mat == MAT_PAPER) | (mat == MAT_BORDER) | (mat >= MAT_CELL0)


def _material_fractions(mat: np.ndarray) -> dict:
    """Share of the frame's sub-pixel samples on each kind of material."""
    names = {MAT_NONE: "nothing", MAT_BLACK: "black", MAT_PAPER: "paper",
             MAT_BORDER: "border", MAT_TABLE: "table", MAT_ROOM: "room", MAT_LAMP: "lamp",
             MAT_WALL_TOP: "wall_top"}
    out = {name: float(np.mean(mat == m)) for m, name in names.items()}
    out["cells"] = float(np.mean(mat >= MAT_CELL0))
    return out


def project_points(camera: Camera, points_world) -> np.ndarray:
    """Pixel positions of world points through the simulated camera, with distortion; NaN
    for points behind the camera."""
    P = np.asarray(points_world, dtype=float)
    return np.where(camera.in_front(P)[..., None], camera.project(P), np.nan)


def write_shots(shots: dict, out_dir, *, scene_file: str | None = None) -> dict:
    """Write ``white.dng``, ``bare.dng`` (and ``crystal.dng``) and ``truth.json`` into
    ``out_dir`` atomically (a temporary directory renamed into place at the end)."""
    from ..paths import sha256_file, staged_output_dir
    from .photo import write_dng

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
