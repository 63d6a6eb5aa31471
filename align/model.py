"""The known geometry the aligner looks for: the box and the texture on its floor.

World frame (millimetres, right-handed, z up): the frame of the scene the model was built
from -- the box floor is the plane ``z = 0`` and the box is the axis-aligned cuboid
``box_min .. box_max`` (the scene format puts it at ``[-W/2, W/2] x [-D/2, D/2] x [0, H]``,
the photo simulator at ``[0, W] x [0, D] x [0, H]``).  Which walls physically exist in the
photo is given by name: ``"x0"`` (also ``"left"``, the wall at ``x = box_min[0]``),
``"x1"``/``"right"``, ``"y0"``/``"front"``, ``"y1"``/``"back"``; the camera looks in
through the missing ones (paper, section 4.3.2: the real scene has the floor and some
walls).

The texture (paper, Fig. 10; :mod:`crystalbox.scenes.texture`) is a grid of
``cells = (cols, rows)`` coloured square cells of side ``cell_mm`` surrounded by a grey
border ``border_cells`` (three) cells wide.  Its plane coordinates ``(u, v)`` (mm; ``u``
along the columns, ``v`` along the rows, origin at the outer corner of the border) map to
the world by ``texture_origin + u texture_u + v texture_v``.

Named features (the keys of :meth:`AlignModel.points`):

``grid.r.c``
    cell-grid corner of row line ``r in 0..rows`` and column line ``c in 0..cols``
    (the layout's ``cell_corners_mm()[r, c]``); ``grid.0.0`` is the inner corner of the
    border next to the texture origin.
``texture.k``
    outer corner ``k`` of the grey border in the layout's order (``outer_corners_mm``):
    ``(0, 0)``, ``(w, 0)``, ``(w, h)``, ``(0, h)`` in ``(u, v)``.
``box.XYZ``
    box corner, ``X, Y, Z`` each ``0`` or ``1`` for the low/high end of that axis.

Walls of a thickness (``wall_thickness``, mm by wall, from the scene's
``box.wall_thickness_mm``) grow outward from the inner box (``box_min .. box_max`` stays the
inner size), as :func:`crystalbox.calibrate.photo_scene.wall_solids` lays them out. Their
cut tops are strips at the box's height: a wall's ``top`` edge is then the strip's inner
edge (the inner face meets the top) and ``outer_top`` its outer edge.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from ..scenes.texture import DEFAULT_BORDER_RGB, TextureLayout

WALL_NAMES = ("x0", "x1", "y0", "y1")
WALL_ALIASES = {"left": "x0", "right": "x1", "front": "y0", "back": "y1"}


def wall_name(name: str) -> str:
    n = WALL_ALIASES.get(name, name)
    if n not in WALL_NAMES:
        raise ValueError(f"unknown wall {name!r}; expected some of "
                         f"{list(WALL_NAMES) + list(WALL_ALIASES)}")
    return n


@dataclass(frozen=True, eq=False)
class AlignModel:
    """Box and texture geometry in world millimetres (see the module docstring)."""

    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    cells: tuple[int, int]  # (cols, rows)
    cell_mm: float
    texture_origin: tuple[float, float, float]
    texture_u: tuple[float, float, float] = (1.0, 0.0, 0.0)
    texture_v: tuple[float, float, float] = (0.0, 1.0, 0.0)
    border_cells: int = 3
    walls: tuple[str, ...] = ("x0", "x1", "y1")
    #: linear RGB of each cell, shape (rows, cols, 3); and of the border
    cell_rgb: np.ndarray | None = field(default=None, repr=False)
    border_rgb: tuple[float, float, float] | None = None
    #: where it came from (scene file path), for the record
    source: str | None = None
    #: wall thickness in mm by wall name (x0, x1, y0, y1; missing: 0), outward
    wall_thickness: dict = field(default_factory=dict)

    def __post_init__(self):
        u = np.asarray(self.texture_u, float)
        v = np.asarray(self.texture_v, float)
        if abs(np.linalg.norm(u) - 1) > 1e-6 or abs(np.linalg.norm(v) - 1) > 1e-6 \
                or abs(u @ v) > 1e-6 or abs(u[2]) > 1e-9 or abs(v[2]) > 1e-9:
            raise ValueError("texture_u and texture_v must be orthonormal and in the floor")
        if abs(self.texture_origin[2]) > 1e-9:
            raise ValueError("the texture must lie on the floor z = 0")
        object.__setattr__(self, "walls", tuple(wall_name(w) for w in self.walls))
        t = {wall_name(w): float(v) for w, v in dict(self.wall_thickness).items()}
        if any(not (v >= 0) for v in t.values()):
            raise ValueError(f"wall thicknesses must be >= 0 mm, got {t}")
        object.__setattr__(self, "wall_thickness", {w: v for w, v in t.items() if v > 0})
        object.__setattr__(self, "box_min", tuple(float(x) for x in self.box_min))
        object.__setattr__(self, "box_max", tuple(float(x) for x in self.box_max))

    @property
    def box_size(self) -> tuple[float, float, float]:
        return tuple(b - a for a, b in zip(self.box_min, self.box_max))

    # -- constructors ---------------------------------------------------------------------
    @classmethod
    def from_layout(cls, layout, *, box_min, box_max, texture_origin, texture_u, texture_v,
                    walls=("x0", "x1", "y1"), source=None, wall_thickness=None
                    ) -> "AlignModel":
        """From a :class:`crystalbox.scenes.texture.TextureLayout` and its placement."""
        return cls(box_min=tuple(box_min), box_max=tuple(box_max),
                   wall_thickness=dict(wall_thickness or {}),
                   cells=(layout.cols, layout.rows), cell_mm=layout.cell_mm,
                   texture_origin=tuple(float(x) for x in texture_origin),
                   texture_u=tuple(float(x) for x in texture_u),
                   texture_v=tuple(float(x) for x in texture_v),
                   border_cells=layout.border_cells, walls=tuple(walls),
                   cell_rgb=np.asarray(layout.colors, float),
                   border_rgb=tuple(layout.border_rgb), source=source)

    @classmethod
    def from_photo_scene(cls, ps, walls=None) -> "AlignModel":
        """From a :class:`crystalbox.calibrate.photo_scene.PhotoScene` (its frame: the box from
        ``box_min``, the scene's world frame for one built from a scene, ``[0, W] x [0, D] x
        [0, H]`` for the simulator's default set-up).  ``walls``: the walls the photographed
        box has (default: the photo scene's)."""
        lo = np.asarray(getattr(ps, "box_min", (0.0, 0.0, 0.0)), float)
        walls = tuple(wall_name(w) for w in (walls if walls is not None else ps.walls))
        by_alias = {v: k for k, v in WALL_ALIASES.items()}
        return cls.from_layout(ps.layout, box_min=tuple(lo), box_max=tuple(lo + np.asarray(ps.box_mm)),
                               texture_origin=ps.texture_origin, texture_u=ps.texture_u,
                               texture_v=ps.texture_v, walls=walls,
                               source=getattr(ps, "source", None),
                               wall_thickness={w: ps.wall_thickness(by_alias[w]) for w in walls})

    @property
    def layout(self):
        """The texture's :class:`crystalbox.scenes.texture.TextureLayout` (what the texture
        finder looks for); without ``cell_rgb`` its colours are the default palette's, so a
        caller orienting by colour checks ``cell_rgb`` first."""
        return TextureLayout(self.cells[1], self.cells[0], self.cell_mm, self.border_cells,
                             self.border_rgb if self.border_rgb is not None else DEFAULT_BORDER_RGB,
                             self.cell_rgb)

    # -- texture plane <-> world ----------------------------------------------------------
    @property
    def texture_size_mm(self) -> tuple[float, float]:
        b = 2 * self.border_cells
        return ((self.cells[0] + b) * self.cell_mm, (self.cells[1] + b) * self.cell_mm)

    def texture_to_world(self, st: np.ndarray) -> np.ndarray:
        """World points (..., 3) of texture-plane points ``(u, v)`` (..., 2) in mm."""
        st = np.asarray(st, float)
        return (np.asarray(self.texture_origin) + st[..., :1] * np.asarray(self.texture_u)
                + st[..., 1:2] * np.asarray(self.texture_v))

    def world_to_texture(self, xyz: np.ndarray) -> np.ndarray:
        d = np.asarray(xyz, float) - np.asarray(self.texture_origin)
        return np.stack([d @ np.asarray(self.texture_u), d @ np.asarray(self.texture_v)], axis=-1)

    def texture_plane_homography(self) -> np.ndarray:
        """3x3 ``A`` with ``[x, y, 1]^T = A [u, v, 1]^T`` (texture mm -> floor world mm)."""
        A = np.eye(3)
        A[:2, 0] = self.texture_u[:2]
        A[:2, 1] = self.texture_v[:2]
        A[:2, 2] = self.texture_origin[:2]
        return A

    # -- features -------------------------------------------------------------------------
    def grid_st(self) -> np.ndarray:
        """Cell-corner texture coordinates, shape (rows+1, cols+1, 2), entry [r, c]."""
        b = self.border_cells * self.cell_mm
        i = np.arange(self.cells[0] + 1) * self.cell_mm + b
        j = np.arange(self.cells[1] + 1) * self.cell_mm + b
        S, T = np.meshgrid(i, j)
        return np.stack([S, T], axis=-1)

    def outer_st(self) -> np.ndarray:
        W, H = self.texture_size_mm
        return np.array([[0, 0], [W, 0], [W, H], [0, H]], float)

    def grid_names(self) -> list[str]:
        return [f"grid.{r}.{c}" for r in range(self.cells[1] + 1) for c in range(self.cells[0] + 1)]

    def points(self, include_box: bool = True) -> dict[str, np.ndarray]:
        """All named feature points in world mm (see the module docstring)."""
        out: dict[str, np.ndarray] = {}
        g = self.texture_to_world(self.grid_st())
        for r in range(g.shape[0]):
            for c in range(g.shape[1]):
                out[f"grid.{r}.{c}"] = g[r, c]
        for k, p in enumerate(self.texture_to_world(self.outer_st())):
            out[f"texture.{k}"] = p
        if include_box:
            for name, p in self.box_corners().items():
                out[name] = p
        return out

    def box_corners(self) -> dict[str, np.ndarray]:
        lo, hi = np.asarray(self.box_min), np.asarray(self.box_max)
        return {f"box.{a}{b}{c}": np.where([a, b, c], hi, lo).astype(float)
                for a in (0, 1) for b in (0, 1) for c in (0, 1)}

    def wall_quads(self) -> dict[str, np.ndarray]:
        """Each present wall as 4 world corners (floor edge first)."""
        (x0, y0, z0), (x1, y1, z1) = self.box_min, self.box_max
        quads = {
            "x0": [[x0, y0, z0], [x0, y1, z0], [x0, y1, z1], [x0, y0, z1]],
            "x1": [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
            "y0": [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
            "y1": [[x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]],
        }
        return {w: np.array(quads[w], float) for w in self.walls}

    def box_edges(self, kinds=("top", "free")) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """The box's physical edges that bound a present wall: (name, P0, P1) in world mm.

        Kinds: ``"top"`` (a wall's top edge, seen against what is beyond the box),
        ``"free"`` (a vertical edge of one wall only, likewise a silhouette), ``"floor"``
        (a wall meets the floor) and ``"crease"`` (two walls meet).  The last two are
        boundaries of shading only -- both sides are black, lit differently, with
        irradiance ramps on either side that shift an edge locator by a few tenths of a
        pixel (measured on the photo simulator) -- so by default only silhouettes are
        used.  Names: ``wall.<wall>.<kind>[.<k>]``.

        A wall with a thickness: ``"top"`` is the inner edge of its top strip and
        ``"outer_top"`` (asked for with ``"top"``) the outer one, over the wall solid's
        length; its free end is a cut face of unknown shading between two vertical edges
        (neither a reliable silhouette), so it has no ``"free"`` edge.
        """
        quads = self.wall_quads()
        count: dict[frozenset, int] = {}
        for q in quads.values():
            for k in range(4):
                key = frozenset((tuple(q[k]), tuple(q[(k + 1) % 4])))
                count[key] = count.get(key, 0) + 1
        z0, z1 = self.box_min[2], self.box_max[2]
        out, seen = [], set()
        for w, q in quads.items():
            for k in range(4):
                a, b = q[k], q[(k + 1) % 4]
                key = frozenset((tuple(a), tuple(b)))
                if key in seen:
                    continue
                seen.add(key)
                if a[2] == z0 and b[2] == z0:
                    kind = "floor"
                elif a[2] == z1 and b[2] == z1:
                    kind = "top"
                else:
                    kind = "crease" if count[key] > 1 else "free"
                if kind == "free" and w in self.wall_thickness:
                    continue
                if kind in kinds:
                    out.append((f"wall.{w}.{kind}.{k}", a, b))
                if kind == "top" and "top" in kinds and w in self.wall_thickness:
                    oa, ob = self.outer_top_edge(w, a, b)
                    out.append((f"wall.{w}.outer_top.{k}", oa, ob))
        return out

    def wall_solids(self) -> dict:
        """Each wall of positive thickness as an axis-aligned solid ``(lo, hi)`` (mm)."""
        from ..calibrate.photo_scene import wall_solids

        by_alias = {v: k for k, v in WALL_ALIASES.items()}
        solids = wall_solids(self.box_min, self.box_max,
                             {by_alias[w]: t for w, t in self.wall_thickness.items()
                              if w in self.walls})
        return {WALL_ALIASES[w]: v for w, v in solids.items()}

    def outer_top_edge(self, wall: str, a, b) -> tuple[np.ndarray, np.ndarray]:
        """The outer edge of ``wall``'s top strip, parallel to its inner top edge ``a -> b``
        (same direction), over the wall solid's length."""
        lo, hi = self.wall_solids()[wall]
        across = 0 if wall in ("x0", "x1") else 1
        along = 1 - across
        a, b = np.array(a, float), np.array(b, float)
        outer = lo[across] if wall in ("x0", "y0") else hi[across]
        a[across] = b[across] = outer
        forward = b[along] >= a[along]
        a[along], b[along] = (lo[along], hi[along]) if forward else (hi[along], lo[along])
        return a, b

    def texture_edges(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        o = self.texture_to_world(self.outer_st())
        return [(f"texture.edge.{k}", o[k], o[(k + 1) % 4]) for k in range(4)]

    def camera_side_ok(self, centre: np.ndarray) -> bool:
        """True when a camera at ``centre`` can see the floor: above the floor, and either
        on the open side of every present wall or above the walls' tops (looking over)."""
        (x0, y0, _), (x1, y1, z1) = self.box_min, self.box_max
        x, y, z = np.asarray(centre, float)
        if z <= 0:
            return False
        behind = {"x0": x < x0, "x1": x > x1, "y0": y < y0, "y1": y > y1}
        return z > z1 or not any(behind[w] for w in self.walls)

    # -- record ---------------------------------------------------------------------------
    def to_record(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name not in ("cell_rgb",)}
        d = json.loads(json.dumps(d, default=lambda o: list(o)))
        d["has_cell_rgb"] = self.cell_rgb is not None
        return d

    def digest(self) -> str:
        h = hashlib.sha256(json.dumps(self.to_record(), sort_keys=True).encode())
        if self.cell_rgb is not None:
            h.update(np.ascontiguousarray(self.cell_rgb, np.float64).tobytes())
        return h.hexdigest()
