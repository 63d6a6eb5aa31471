"""The photo scene: the real set-up the photos are taken of, built from a loaded scene.

:func:`photo_scene_from` turns a :class:`crystalbox.scenes.model.Scene` (or a scene file,
loaded by :func:`crystalbox.scenes.load_scene`) into a :class:`PhotoScene`: the box and the
walls a photographed box has (the scene's, without the open front), the printed texture's
layout and placement on the floor, the paper sheet, the lamp and the camera the photos were
taken with (the scene's camera in OpenCV form at the photo's size). Calibration reads the
texture layout from it, alignment the box and the texture placement, and the photo simulator
(:mod:`crystalbox.calibrate.simulate`) images it; :meth:`PhotoScene.default` is the simulator's
own set-up when there is no scene.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import UserError
from ..scenes.texture import TextureLayout, default_layout
from ..camera import Camera, intrinsic_matrix, look_at


@dataclass(frozen=True, eq=False)
class PhotoScene:
    """The real scene, geometrically: box, paper sheet, texture placement, lamp, camera.

    World frame (mm): the box spans ``box_min + [0, box_mm]`` (from the origin for
    :meth:`default`; a scene's box is centred, ``[-W/2, W/2] x [-D/2, D/2] x [0, H]``), its
    floor at ``z = 0``; the walls ``left`` (least x), ``right`` (greatest x), ``back``
    (greatest y), ``front`` (least y) rise to the box's height. The texture's ``(u, v)`` plane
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
    scene: Any = None                         # the loaded Scene it was built from, if any
    #: thickness (mm) of the side walls, outward from the inner size ``box_mm``: one number
    #: for all, or a dict by wall name (missing: 0); see :func:`wall_solids`
    wall_thickness_mm: Any = 0.0

    def wall_thickness(self, wall: str) -> float:
        t = self.wall_thickness_mm
        return float(t.get(wall, 0.0)) if isinstance(t, dict) else float(t)

    def wall_solids(self) -> dict:
        """The present walls' solids (:func:`wall_solids`) in the world frame."""
        lo = np.asarray(self.box_min, float)
        return wall_solids(lo, lo + np.asarray(self.box_mm, float),
                           {w: self.wall_thickness(w) for w in self.walls})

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
            "wall_thickness_mm": {w: self.wall_thickness(w) for w in self.walls},
            "texture_origin_mm": list(self.texture_origin),
            "texture_u": list(self.texture_u), "texture_v": list(self.texture_v),
            "sheet_mm": list(self.sheet_mm),
            "lamp_mm": None if self.lamp_mm is None else list(self.lamp_mm),
            "texture": self.layout.to_dict(),
            "scene_camera": None if self.camera is None else self.camera.to_dict(),
        }


#: the axis across each side wall and the side of the box it grows to (-1: towards less)
WALL_AXES = {"left": (0, -1), "right": (0, 1), "front": (1, -1), "back": (1, 1)}


def wall_solids(box_min, box_max, thickness: dict) -> dict:
    """Each wall of positive thickness as an axis-aligned solid ``(lo (3,), hi (3,))``.

    ``box_min``, ``box_max``: the inner box; ``thickness``: wall name (``left``, ``right``,
    ``front``, ``back``) -> mm. A wall grows outward from its inner face and rises from the
    floor to the box's height; the left and right walls also span the front and back walls'
    thickness, so the corners are filled (the top is one strip around the box)."""
    lo_box, hi_box = np.asarray(box_min, float), np.asarray(box_max, float)
    out = {}
    for w, t in thickness.items():
        if t <= 0:
            continue
        axis, side = WALL_AXES[w]
        lo, hi = lo_box.copy(), hi_box.copy()
        if side < 0:
            lo[axis], hi[axis] = lo_box[axis] - t, lo_box[axis]
        else:
            lo[axis], hi[axis] = hi_box[axis], hi_box[axis] + t
        if axis == 0:  # side walls cover the corners of the walls across the ends
            lo[1] -= float(thickness.get("front", 0.0))
            hi[1] += float(thickness.get("back", 0.0))
        out[w] = (lo, hi)
    return out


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


def photo_scene_from(scene, width: int | None = None, height: int | None = None
                     ) -> PhotoScene:
    """The :class:`PhotoScene` of a loaded scene, a scene file or bundled scene name (loaded
    with :func:`crystalbox.scenes.load_scene`); a PhotoScene is returned as it is.

    ``width`` x ``height``: the photo's size (default: the scene camera's); the scene's
    camera is scaled to it with one factor for both axes (a crop of the same sensor keeps
    square pixels) and its principal point kept at the same relative position. A scene
    camera without intrinsics and pose gives :func:`default_camera`.
    """
    if isinstance(scene, PhotoScene):
        return scene
    if isinstance(scene, (str, Path)):
        from ..scenes import load_scene

        scene = load_scene(scene)
    where = str(scene.path) if scene.path else None
    tp = scene.texture
    if tp is None:
        raise UserError("the scene has no [texture]: the photos are taken of the printed "
                        "texture", file=where, field="texture")
    if scene.box is None:
        raise UserError("the scene has no [box]: the texture lies on the box floor", file=where,
                        field="box")
    if tp.wall != "bottom":
        raise UserError(f"the photographed texture lies on the bottom wall; this one lies on "
                        f"the {tp.wall!r} wall", file=where, field="texture.placement.wall")
    layout = tp.layout
    W, D, Hh = (float(x) for x in scene.box.size_mm)
    origin = tp.to_world(np.array(0.0), np.array(0.0))
    cam = scene.camera
    width = width or int(getattr(cam, "width_px", 1200) or 1200)
    height = height or int(getattr(cam, "height_px", 800) or 800)
    sim_cam = None
    if cam is not None and hasattr(cam, "to_camera") and getattr(cam, "pose", None) is not None:
        # one scale for both axes (a crop of the same sensor: square pixels stay square); the
        # principal point keeps its relative position
        sim_cam = cam.to_camera().resized(width, height, square_pixels=True)
    centre = tp.to_world(np.array(layout.width_mm / 2), np.array(layout.height_mm / 2))
    if sim_cam is None:
        sim_cam = default_camera(width, height, centre, layout.width_mm)
    walls = tuple(w for w in ("left", "right", "back", "front")
                  if w in scene.box.walls and w != "front")
    return PhotoScene(layout=layout, box_mm=(W, D, Hh), walls=walls or ("left", "right", "back"),
                      texture_origin=tuple(origin), texture_u=tuple(tp.e_u),
                      texture_v=tuple(tp.e_v), camera=sim_cam, source=where or "scene",
                      box_min=(-W / 2, -D / 2, 0.0), scene=scene,
                      wall_thickness_mm={w: float(scene.box.wall_thickness_mm.get(w, 0.0))
                                         for w in walls})
