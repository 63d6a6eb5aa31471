"""The chequered texture on the bottom wall of the box (Debelov & Kozlov, §4.3.1, Fig. 10).

The paper's texture is a grid of differently coloured square cells (to test absorption
and dispersion) surrounded by a grey border whose width is three cells (§4.3.2, Fig. 11).
A :class:`TextureLayout` describes one such texture: its grid, its cell size in
millimetres, its border and the *linear sRGB* colour of every cell.

Texture-plane coordinates
-------------------------
All lengths are millimetres in the texture's own plane, ``(u, v)``:

* the origin is the outer top-left corner of the grey border;
* ``u`` runs along the columns (``c`` grows with ``u``), ``v`` along the rows
  (``r`` grows with ``v``);
* cell ``(r, c)`` covers ``u in [(b + c) s, (b + c + 1) s]`` and
  ``v in [(b + r) s, (b + r + 1) s]`` with ``s = cell_mm`` and ``b = border_cells``.

:meth:`TextureLayout.rasterize` samples this plane at pixel centres, so image row ``i``
is at ``v = (i + 0.5) / px_per_mm`` and column ``j`` at ``u = (j + 0.5) / px_per_mm``.
How the plane sits in the box (which world axes ``u`` and ``v`` follow) is the scene's
business (:mod:`crystalbox.scenes`).

Scene ``[texture]`` table (parsed by :func:`layout_from_dict`)
---------------------------------------------------------------
``rows``, ``cols`` (int > 0), ``cell_mm`` (> 0), ``border_cells`` (int >= 0, default 3),
``border_rgb`` (linear RGB triple in [0, 1], default linear grey 0.2), and the cell
colours given by exactly one of

* ``colors``: ``rows*cols`` RGB triples (row-major) or ``rows`` lists of ``cols``
  triples; ``color_encoding = "linear"`` (default) or ``"srgb"`` (gamma-encoded, the
  IEC 61966-2-1 transfer function is removed);
* ``palette``: a named palette (:data:`PALETTES`), with ``seed`` for ``"random"``;
* ``image``: a path (relative to the scene file) to an image holding either one pixel
  per cell (``rows x cols``) or the whole texture with its border (any resolution, the
  aspect ratio of the layout); PNG/TIFF/JPEG are read as sRGB-encoded, EXR as linear.
  ``colors = "name.png"`` and ``colors = "paper"`` are accepted as shorthands.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..colour import srgb_decode
from ..errors import UserError

#: Default border colour: a linear mid grey (sRGB-encoded about 124/255).
DEFAULT_BORDER_RGB = (0.2, 0.2, 0.2)

#: Named palettes understood by ``palette = "..."``.
PALETTES = ("paper", "random", "grey", "rainbow")

_IMAGE_SUFFIXES = (".png", ".exr", ".tif", ".tiff", ".jpg", ".jpeg")


@dataclass(frozen=True, eq=False)
class TextureLayout:
    """A grid of coloured cells with a grey border, in millimetres (see module doc).

    Parameters
    ----------
    rows, cols : number of coloured cells down and across.
    cell_mm : side of one square cell (mm).
    border_cells : width of the grey border in cells (the paper: 3).
    border_rgb : linear sRGB colour of the border.
    colors : (rows, cols, 3) linear sRGB in [0, 1]; stored as a read-only float64 copy.
    """

    rows: int
    cols: int
    cell_mm: float
    border_cells: int = 3
    border_rgb: tuple[float, float, float] = DEFAULT_BORDER_RGB
    colors: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        if int(self.rows) != self.rows or self.rows < 1:
            raise ValueError(f"rows must be a positive integer, got {self.rows!r}")
        if int(self.cols) != self.cols or self.cols < 1:
            raise ValueError(f"cols must be a positive integer, got {self.cols!r}")
        if not (float(self.cell_mm) > 0):
            raise ValueError(f"cell_mm must be > 0, got {self.cell_mm!r}")
        if int(self.border_cells) != self.border_cells or self.border_cells < 0:
            raise ValueError(f"border_cells must be an integer >= 0, got {self.border_cells!r}")
        object.__setattr__(self, "rows", int(self.rows))
        object.__setattr__(self, "cols", int(self.cols))
        object.__setattr__(self, "cell_mm", float(self.cell_mm))
        object.__setattr__(self, "border_cells", int(self.border_cells))
        border = tuple(float(x) for x in self.border_rgb)
        if len(border) != 3:
            raise ValueError(f"border_rgb must be an RGB triple, got {self.border_rgb!r}")
        object.__setattr__(self, "border_rgb", border)
        colors = self.colors
        if colors is None:
            colors = palette_colors("paper", self.rows, self.cols)
        colors = np.array(colors, dtype=float)
        if colors.shape != (self.rows, self.cols, 3):
            raise ValueError(f"colors must have shape ({self.rows}, {self.cols}, 3), "
                             f"got {colors.shape}")
        if not np.all(np.isfinite(colors)):
            raise ValueError("colors must be finite")
        colors.setflags(write=False)
        object.__setattr__(self, "colors", colors)

    # -- equality (arrays need np.array_equal) ---------------------------------------
    def __eq__(self, other):
        if not isinstance(other, TextureLayout):
            return NotImplemented
        return (self.rows, self.cols, self.cell_mm, self.border_cells, self.border_rgb) == (
            other.rows, other.cols, other.cell_mm, other.border_cells, other.border_rgb
        ) and np.array_equal(self.colors, other.colors)

    def __hash__(self):
        return hash((self.rows, self.cols, self.cell_mm, self.border_cells, self.border_rgb,
                     self.colors.tobytes()))

    # -- geometry ---------------------------------------------------------------------
    @property
    def width_mm(self) -> float:
        """Total width along ``u`` including both border strips."""
        return (self.cols + 2 * self.border_cells) * self.cell_mm

    @property
    def height_mm(self) -> float:
        """Total height along ``v`` including both border strips."""
        return (self.rows + 2 * self.border_cells) * self.cell_mm

    @property
    def border_mm(self) -> float:
        return self.border_cells * self.cell_mm

    def cell_rect_mm(self, r: int, c: int) -> tuple[float, float, float, float]:
        """``(u0, v0, u1, v1)`` of cell ``(r, c)`` (row ``r`` down, column ``c`` across)."""
        if not (0 <= r < self.rows and 0 <= c < self.cols):
            raise IndexError(f"cell ({r}, {c}) outside a {self.rows} x {self.cols} grid")
        s, b = self.cell_mm, self.border_cells
        return ((b + c) * s, (b + r) * s, (b + c + 1) * s, (b + r + 1) * s)

    def cell_centers_mm(self) -> np.ndarray:
        """(rows, cols, 2) array of cell centres ``(u, v)``."""
        s, b = self.cell_mm, self.border_cells
        u = (b + np.arange(self.cols) + 0.5) * s
        v = (b + np.arange(self.rows) + 0.5) * s
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)

    def cell_corners_mm(self) -> np.ndarray:
        """(rows+1, cols+1, 2) array of all grid corners ``(u, v)``.

        Entry ``[i, j]`` is the corner shared by cells ``(i-1..i, j-1..j)``; the outer
        ones (``i in {0, rows}`` or ``j in {0, cols}``) lie on the inner edge of the border.
        """
        s, b = self.cell_mm, self.border_cells
        u = (b + np.arange(self.cols + 1)) * s
        v = (b + np.arange(self.rows + 1)) * s
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)

    def outer_corners_mm(self) -> np.ndarray:
        """(4, 2) outer corners of the border: top-left, top-right, bottom-right, bottom-left."""
        w, h = self.width_mm, self.height_mm
        return np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])

    def inner_corners_mm(self) -> np.ndarray:
        """(4, 2) corners of the cell grid (inner edge of the border), same order."""
        b = self.border_mm
        w, h = self.width_mm - b, self.height_mm - b
        return np.array([[b, b], [w, b], [w, h], [b, h]])

    def border_corners_mm(self) -> np.ndarray:
        """(2, 4, 2): ``[outer_corners_mm(), inner_corners_mm()]``."""
        return np.stack([self.outer_corners_mm(), self.inner_corners_mm()])

    # -- lookup -------------------------------------------------------------------------
    def cell_index(self, u, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which cell each point ``(u, v)`` (mm, arrays) falls in.

        Returns ``(r, c, region)`` with ``region`` 1 inside a cell, 0 on the border and
        -1 outside the texture; ``r`` and ``c`` are clipped into the grid (only
        meaningful where ``region == 1``).
        """
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        s, b = self.cell_mm, self.border_cells
        cf = np.floor(u / s) - b
        rf = np.floor(v / s) - b
        inside_tex = (u >= 0) & (u < self.width_mm) & (v >= 0) & (v < self.height_mm)
        in_grid = (cf >= 0) & (cf < self.cols) & (rf >= 0) & (rf < self.rows)
        region = np.where(in_grid, 1, np.where(inside_tex, 0, -1)).astype(np.int8)
        r = np.clip(rf, 0, self.rows - 1).astype(np.intp)
        c = np.clip(cf, 0, self.cols - 1).astype(np.intp)
        return r, c, region

    def sample(self, u, v, outside_rgb=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Linear RGB of the texture at points ``(u, v)`` (mm); ``outside_rgb`` beyond it.

        Point sampling (no filtering), vectorised over any array shape; returns
        ``shape + (3,)``.
        """
        r, c, region = self.cell_index(u, v)
        out = self.colors[r, c]
        out = np.where((region == 0)[..., None], np.asarray(self.border_rgb), out)
        out = np.where((region < 0)[..., None], np.asarray(outside_rgb, dtype=float), out)
        return out

    def rasterize(self, px_per_mm: float) -> np.ndarray:
        """The texture as an ``H x W x 3`` float32 linear-sRGB image, border included.

        ``H = round(height_mm * px_per_mm)``, ``W = round(width_mm * px_per_mm)``; each
        pixel is the colour at its centre (choose ``px_per_mm`` so that ``cell_mm *
        px_per_mm`` is an integer for cell edges on pixel edges).
        """
        if not (px_per_mm > 0):
            raise ValueError(f"px_per_mm must be > 0, got {px_per_mm!r}")
        H = max(1, int(round(self.height_mm * px_per_mm)))
        W = max(1, int(round(self.width_mm * px_per_mm)))
        u = (np.arange(W) + 0.5) * (self.width_mm / W)
        v = (np.arange(H) + 0.5) * (self.height_mm / H)
        uu, vv = np.meshgrid(u, v)
        return self.sample(uu, vv).astype(np.float32)

    def with_colors(self, colors, border_rgb=None) -> "TextureLayout":
        """The same layout with new cell colours (and optionally a new border colour)."""
        return TextureLayout(self.rows, self.cols, self.cell_mm, self.border_cells,
                             self.border_rgb if border_rgb is None else border_rgb, colors)

    def to_dict(self) -> dict[str, Any]:
        """A ``[texture]`` table (inline linear colours) that :func:`layout_from_dict` reads."""
        return {
            "rows": self.rows,
            "cols": self.cols,
            "cell_mm": self.cell_mm,
            "border_cells": self.border_cells,
            "border_rgb": [float(x) for x in self.border_rgb],
            "colors": [[float(x) for x in rgb] for rgb in self.colors.reshape(-1, 3)],
        }


# -- palettes ------------------------------------------------------------------------------
def _hsv_to_rgb(h, s, v):
    h = np.asarray(h, dtype=float) % 1.0
    i = np.floor(h * 6).astype(int) % 6
    f = h * 6 - np.floor(h * 6)
    p, q, t = v * (1 - s), v * (1 - s * f), v * (1 - s * (1 - f))
    choices = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)]
    rgb = np.zeros(h.shape + (3,))
    for k, (a, b, c) in enumerate(choices):
        m = i == k
        rgb[m] = np.stack([np.broadcast_to(a, h.shape)[m], np.broadcast_to(b, h.shape)[m],
                           np.broadcast_to(c, h.shape)[m]], axis=-1)
    return rgb


def palette_colors(name: str, rows: int, cols: int, seed: int = 0) -> np.ndarray:
    """Cell colours (rows, cols, 3), linear sRGB, of a named palette.

    * ``"paper"``: distinct saturated colours like the paper's Fig. 10 -- hues spread
      over the circle (golden-angle steps), saturation 0.55-0.95 and value 0.55-0.95
      in sRGB-encoded HSV, shuffled with a fixed seed so that neighbours differ;
    * ``"random"``: the same construction shuffled with ``seed``;
    * ``"grey"``: a ramp of neutral greys from dark to light (row-major);
    * ``"rainbow"``: hue sweeping along the columns, value falling along the rows.
    """
    n = rows * cols
    k = np.arange(n)
    if name in ("paper", "random"):
        rng = np.random.default_rng(20120 if name == "paper" else seed)
        hue = (k * 0.6180339887498949) % 1.0
        sat = 0.55 + 0.40 * ((k * 0.7548776662466927) % 1.0)
        val = 0.55 + 0.40 * ((k * 0.5698402909980532 + 0.5) % 1.0)
        enc = _hsv_to_rgb(hue, sat, val)
        enc = enc[rng.permutation(n)]
    elif name == "grey":
        g = np.linspace(0.1, 0.9, n)
        enc = np.repeat(g[:, None], 3, axis=1)
    elif name == "rainbow":
        cc, rr = np.meshgrid(np.arange(cols), np.arange(rows))
        hue = (cc + 0.5) / cols
        val = 0.95 - 0.45 * rr / max(rows - 1, 1)
        enc = _hsv_to_rgb(hue.ravel(), 0.85, val.ravel())
    else:
        raise KeyError(name)
    return srgb_decode(enc).reshape(rows, cols, 3)


def default_layout() -> TextureLayout:
    """The paper-like texture: 10 x 14 cells of 10 mm, grey border 3 cells wide.

    Printed size 200 mm x 160 mm (fits an A4 sheet), colours of the ``"paper"`` palette.
    """
    return TextureLayout(rows=10, cols=14, cell_mm=10.0, border_cells=3,
                         border_rgb=DEFAULT_BORDER_RGB, colors=palette_colors("paper", 10, 14))


# -- parsing a scene's [texture] table -----------------------------------------------------
def _err(msg, where, fld):
    return UserError(msg, file=where or None, field=f"texture.{fld}")


def _get_int(d, key, where, default=None, minimum=1):
    if key not in d:
        if default is None:
            raise _err("is required (an integer)", where, key)
        return default
    val = d[key]
    if isinstance(val, bool) or not isinstance(val, int) or val < minimum:
        raise _err(f"expected an integer >= {minimum}, got {val!r}", where, key)
    return val


def _get_rgb(val, where, fld):
    try:
        arr = np.asarray(val, dtype=float)
    except (TypeError, ValueError):
        raise _err(f"expected an RGB triple of numbers, got {val!r}", where, fld) from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise _err(f"expected an RGB triple of numbers, got {val!r}", where, fld)
    if np.any(arr < 0) or np.any(arr > 1):
        raise _err(f"RGB values must be in [0, 1], got {val!r}", where, fld)
    return arr


def read_image_linear(path: Path) -> np.ndarray:
    """Read an image as float linear RGB (H, W, 3): EXR is linear, others sRGB-encoded."""
    suffix = path.suffix.lower()
    if suffix == ".exr":
        import OpenEXR

        with OpenEXR.File(str(path)) as f:
            ch = f.channels()
            if "RGB" in ch:
                img = np.asarray(ch["RGB"].pixels, dtype=float)
            else:
                img = np.stack([np.asarray(ch[k].pixels, dtype=float) for k in "RGB"], -1)
        return img[..., :3]
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError("not an image OpenCV can read")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    img = img[..., :3][..., ::-1]  # BGR -> RGB
    scale = 65535.0 if img.dtype == np.uint16 else 255.0 if img.dtype == np.uint8 else 1.0
    return srgb_decode(img.astype(float) / scale)


def _colors_from_image(img, rows, cols, border_cells, where, fld):
    """Cell colours (and a border colour) from a per-cell or a full-texture image."""
    H, W = img.shape[:2]
    if (H, W) == (rows, cols):
        return img, None
    gw, gh = cols + 2 * border_cells, rows + 2 * border_cells
    if abs((W / H) / (gw / gh) - 1) > 0.02 or W < gw or H < gh:
        raise _err(f"image is {W}x{H} pixels; expected {cols}x{rows} (one pixel per cell) or "
                   f"the whole texture with its border at aspect {gw}:{gh}", where, fld)
    # the inner half of every cell, median (robust to edges and noise)
    ys = (np.arange(gh + 1) * H / gh)
    xs = (np.arange(gw + 1) * W / gw)
    out = np.empty((rows, cols, 3))
    for r in range(rows):
        y0, y1 = ys[r + border_cells], ys[r + border_cells + 1]
        ya, yb = int(np.floor(y0 + 0.25 * (y1 - y0))), int(np.ceil(y1 - 0.25 * (y1 - y0)))
        for c in range(cols):
            x0, x1 = xs[c + border_cells], xs[c + border_cells + 1]
            xa, xb = int(np.floor(x0 + 0.25 * (x1 - x0))), int(np.ceil(x1 - 0.25 * (x1 - x0)))
            out[r, c] = np.median(img[ya:max(yb, ya + 1), xa:max(xb, xa + 1)].reshape(-1, 3),
                                  axis=0)
    border = None
    if border_cells > 0:
        bh = max(1, int(ys[border_cells] * 0.5))
        border = np.median(img[:bh].reshape(-1, 3), axis=0)
    return out, border


def layout_from_dict(d: dict, where: str = "", base_dir: str | Path | None = None
                     ) -> TextureLayout:
    """Parse a scene's ``[texture]`` table into a :class:`TextureLayout`.

    ``where`` names the scene file in error messages; image paths are relative to
    ``base_dir`` (default: the directory of ``where``). Raises
    :class:`crystalbox.errors.UserError` naming the field on bad input.
    """
    if not isinstance(d, dict):
        raise UserError(f"expected a table, got {type(d).__name__}", file=where or None,
                        field="texture")
    known = {"rows", "cols", "cell_mm", "border_cells", "border_rgb", "colors", "palette",
             "seed", "image", "color_encoding"}
    extra = sorted(set(d) - known)
    if extra:
        raise _err(f"unknown key; expected one of {sorted(known)}", where, extra[0])
    rows = _get_int(d, "rows", where)
    cols = _get_int(d, "cols", where)
    if "cell_mm" not in d:
        raise _err("is required (cell side in millimetres, > 0)", where, "cell_mm")
    cell_mm = d["cell_mm"]
    if isinstance(cell_mm, bool) or not isinstance(cell_mm, (int, float)) or not cell_mm > 0:
        raise _err(f"expected a number > 0 (mm), got {cell_mm!r}", where, "cell_mm")
    border_cells = _get_int(d, "border_cells", where, default=3, minimum=0)
    border_rgb = (_get_rgb(d["border_rgb"], where, "border_rgb") if "border_rgb" in d
                  else np.asarray(DEFAULT_BORDER_RGB))
    encoding = d.get("color_encoding", "linear")
    if encoding not in ("linear", "srgb"):
        raise _err(f"expected 'linear' or 'srgb', got {encoding!r}", where, "color_encoding")

    palette, image, colors = d.get("palette"), d.get("image"), d.get("colors")
    if isinstance(colors, str):  # shorthands
        if colors.lower().endswith(_IMAGE_SUFFIXES):
            image, colors = colors, None
        else:
            palette, colors = colors, None
    given = [k for k in ("colors", "palette", "image") if d.get(k) is not None]
    if len(given) > 1:
        raise _err(f"give only one of colors, palette, image (got {', '.join(given)})",
                   where, given[1])
    if "seed" in d and (isinstance(d["seed"], bool) or not isinstance(d["seed"], int)):
        raise _err(f"expected an integer, got {d['seed']!r}", where, "seed")

    if colors is not None:
        try:
            arr = np.asarray(colors, dtype=float)
        except (TypeError, ValueError):
            raise _err("expected a list of RGB triples of numbers", where, "colors") from None
        if arr.shape == (rows * cols, 3):
            arr = arr.reshape(rows, cols, 3)
        if arr.shape != (rows, cols, 3):
            raise _err(f"expected {rows * cols} RGB triples (rows*cols, row-major) or {rows} "
                       f"rows of {cols} triples, got an array of shape {arr.shape}",
                       where, "colors")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > 1):
            bad = np.argwhere(~np.isfinite(arr) | (arr < 0) | (arr > 1))[0]
            raise _err(f"cell (row {bad[0]}, col {bad[1]}) has a value outside [0, 1]: "
                       f"{arr[bad[0], bad[1]].tolist()}", where, "colors")
        if encoding == "srgb":
            arr = srgb_decode(arr)
        cell_colors = arr
    elif image is not None:
        fld = "image" if d.get("image") is not None else "colors"
        if not isinstance(image, str):
            raise _err(f"expected a path (string), got {image!r}", where, fld)
        base = Path(base_dir) if base_dir is not None else (
            Path(where).parent if where else Path("."))
        path = base / image
        if not path.is_file():
            raise _err(f"image file not found: {path}", where, fld)
        try:
            img = read_image_linear(path)
        except Exception as exc:  # noqa: BLE001 -- any decoder failure is the user's file
            raise _err(f"cannot read image {path}: {exc}", where, fld) from None
        cell_colors, img_border = _colors_from_image(img, rows, cols, border_cells, where, fld)
        if img_border is not None and "border_rgb" not in d:
            border_rgb = img_border
        cell_colors = np.clip(cell_colors, 0.0, 1.0)
    else:
        name = palette if palette is not None else "paper"
        fld = "palette" if d.get("palette") is not None else "colors"
        if not isinstance(name, str) or name not in PALETTES:
            raise _err(f"unknown palette {name!r}; expected one of {list(PALETTES)}",
                       where, fld)
        cell_colors = palette_colors(name, rows, cols, seed=int(d.get("seed", 0)))
    return TextureLayout(rows, cols, float(cell_mm), border_cells,
                         tuple(float(x) for x in border_rgb), cell_colors)
