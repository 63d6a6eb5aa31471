"""The known geometry the aligner looks for: the box and the texture on its floor.

World frame (millimetres, right-handed): the box floor is the plane ``z = 0`` with the
box interior at ``z > 0``; the box spans ``x in [0, box_size[0]]``, ``y in [0, box_size[1]]``,
``z in [0, box_size[2]]``.  Which walls exist is given by name (``"x0"``: the wall at
``x = 0``, ``"x1"``: at ``x = box_size[0]``, ``"y0"``, ``"y1"``); the camera looks in
through the missing ones (paper, section 4.3.2: three faces of the box -- the floor and
two walls -- are present).

The texture (paper, Fig. 10) is a grid of ``cells[0] x cells[1]`` coloured square cells of
side ``cell_mm`` surrounded by a grey border ``border_cells`` (three) cells wide.  Its
outer rectangle has its first corner at ``texture_origin`` (on the floor) and runs along
``texture_u`` (unit vector, the direction of the grid's columns, i.e. cell index ``i``)
and ``texture_v = z x texture_u`` (rows, index ``j``).

Named features (the keys of :meth:`AlignModel.points`):

``grid.i.j``
    cell-grid corner ``i in 0..cells[0]``, ``j in 0..cells[1]``; ``grid.0.0`` is the inner
    corner of the border next to the texture origin.
``texture.k``
    outer corner ``k`` of the grey border, counter-clockwise from the origin
    (``texture.0`` = origin, ``texture.1`` = origin + width u, ...).
``box.XYZ``
    box corner, ``X, Y, Z`` each ``0`` or ``1`` for the low/high end of that axis.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

WALL_NAMES = ("x0", "x1", "y0", "y1")


@dataclass(frozen=True)
class AlignModel:
    """Box and texture geometry in world millimetres (see the module docstring)."""

    box_size: tuple[float, float, float]
    cells: tuple[int, int]
    cell_mm: float
    texture_origin: tuple[float, float] = (0.0, 0.0)
    texture_u: tuple[float, float] = (1.0, 0.0)
    border_cells: int = 3
    walls: tuple[str, ...] = ("x0", "y1")
    #: linear RGB of each cell, shape (cells[1], cells[0], 3), row j, column i; and the border
    cell_rgb: np.ndarray | None = field(default=None, compare=False, repr=False)
    border_rgb: tuple[float, float, float] | None = None
    #: where it came from (scene file path), for the record
    source: str | None = None

    def __post_init__(self):
        u = np.asarray(self.texture_u, float)
        n = np.linalg.norm(u)
        if not np.isfinite(n) or n == 0:
            raise ValueError("texture_u must be a non-zero 2-vector")
        object.__setattr__(self, "texture_u", tuple(float(c) for c in u / n))
        for w in self.walls:
            if w not in WALL_NAMES:
                raise ValueError(f"unknown wall {w!r}; expected some of {WALL_NAMES}")

    # -- texture plane <-> world ----------------------------------------------------------
    @property
    def texture_size_mm(self) -> tuple[float, float]:
        b = 2 * self.border_cells
        return ((self.cells[0] + b) * self.cell_mm, (self.cells[1] + b) * self.cell_mm)

    def texture_to_world(self, st: np.ndarray) -> np.ndarray:
        """Map texture-plane coordinates ``(s, t)`` in mm (from the outer origin corner along
        u and v) to world points ``(x, y, 0)``."""
        st = np.asarray(st, float)
        u = np.array(self.texture_u)
        v = np.array([-u[1], u[0]])
        xy = np.asarray(self.texture_origin) + st[..., :1] * u + st[..., 1:2] * v
        return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)

    def world_to_texture(self, xyz: np.ndarray) -> np.ndarray:
        xyz = np.asarray(xyz, float)
        u = np.array(self.texture_u)
        v = np.array([-u[1], u[0]])
        d = xyz[..., :2] - np.asarray(self.texture_origin)
        return np.stack([d @ u, d @ v], axis=-1)

    def texture_plane_homography(self) -> np.ndarray:
        """3x3 ``A`` with ``[x, y, 1]^T ~ A [s, t, 1]^T`` (texture mm -> floor world mm)."""
        u = np.array(self.texture_u)
        v = np.array([-u[1], u[0]])
        A = np.eye(3)
        A[:2, 0] = u
        A[:2, 1] = v
        A[:2, 2] = self.texture_origin
        return A

    # -- features -------------------------------------------------------------------------
    def grid_st(self) -> np.ndarray:
        """Cell-corner texture coordinates, shape ((cells[1]+1), (cells[0]+1), 2), [j, i]."""
        b = self.border_cells * self.cell_mm
        i = np.arange(self.cells[0] + 1) * self.cell_mm + b
        j = np.arange(self.cells[1] + 1) * self.cell_mm + b
        S, T = np.meshgrid(i, j)
        return np.stack([S, T], axis=-1)

    def outer_st(self) -> np.ndarray:
        W, H = self.texture_size_mm
        return np.array([[0, 0], [W, 0], [W, H], [0, H]], float)

    def points(self, include_box: bool = True) -> dict[str, np.ndarray]:
        """All named feature points in world mm (see the module docstring)."""
        out: dict[str, np.ndarray] = {}
        g = self.texture_to_world(self.grid_st())
        for j in range(g.shape[0]):
            for i in range(g.shape[1]):
                out[f"grid.{i}.{j}"] = g[j, i]
        for k, p in enumerate(self.texture_to_world(self.outer_st())):
            out[f"texture.{k}"] = p
        if include_box:
            for name, p in self.box_corners().items():
                out[name] = p
        return out

    def box_corners(self) -> dict[str, np.ndarray]:
        X, Y, Z = self.box_size
        return {f"box.{a}{b}{c}": np.array([a * X, b * Y, c * Z], float)
                for a in (0, 1) for b in (0, 1) for c in (0, 1)}

    def wall_quads(self) -> dict[str, np.ndarray]:
        """Each present wall as 4 world corners (counter-clockwise seen from inside)."""
        X, Y, Z = self.box_size
        quads = {
            "x0": [[0, 0, 0], [0, Y, 0], [0, Y, Z], [0, 0, Z]],
            "x1": [[X, 0, 0], [X, 0, Z], [X, Y, Z], [X, Y, 0]],
            "y0": [[0, 0, 0], [0, 0, Z], [X, 0, Z], [X, 0, 0]],
            "y1": [[0, Y, 0], [X, Y, 0], [X, Y, Z], [0, Y, Z]],
        }
        return {w: np.array(quads[w], float) for w in self.walls}

    def box_edges(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """The box's physical edges that bound a present wall: (name, P0, P1) in world mm.

        Floor-wall junctions, wall-wall vertical corners and the walls' top and side edges.
        """
        edges: dict[frozenset, tuple[str, np.ndarray, np.ndarray]] = {}
        for w, q in self.wall_quads().items():
            for k in range(4):
                a, b = q[k], q[(k + 1) % 4]
                key = frozenset((tuple(a), tuple(b)))
                if key not in edges:
                    edges[key] = (f"wall.{w}.{k}", a, b)
        return list(edges.values())

    def texture_edges(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        o = self.texture_to_world(self.outer_st())
        return [(f"texture.edge.{k}", o[k], o[(k + 1) % 4]) for k in range(4)]

    def is_inside_box(self, xyz: np.ndarray) -> bool:
        X, Y, Z = self.box_size
        x, y, z = np.asarray(xyz, float)
        return 0 < x < X and 0 < y < Y and 0 < z < Z

    def camera_side_ok(self, centre: np.ndarray) -> bool:
        """True when a camera at ``centre`` sees the floor through the box's open sides:
        above the floor and not behind any present wall."""
        X, Y, _ = self.box_size
        x, y, z = np.asarray(centre, float)
        if z <= 0:
            return False
        behind = {"x0": x < 0, "x1": x > X, "y0": y < 0, "y1": y > Y}
        return not any(behind[w] for w in self.walls)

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
