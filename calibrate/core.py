"""Calibration: from the white-sheet and bare-texture photos to a recoloured virtual texture.

Steps (:func:`calibrate`)
-------------------------
1. Decode both photos to linear camera RGB (:func:`crystalbox.calibrate.photo.read_linear`).
2. Flat field: the white shot smoothed (Gaussian, σ = 5 px,
   :func:`crystalbox.calibrate.white.white_flat`), which removes vignetting *and* the lamp's
   fall-off together: ``N = bare / white`` is the balanced camera RGB (the sheet = 1).
3. Find the texture in ``N`` with the texture finder align uses too
   (:mod:`crystalbox.calibrate.texture_finder`: the grey border's outline, the cell region's,
   or the lattice of cell corners when the border or rows run out of the frame); the visible
   grid corners (sub-pixel) give the homography from the texture plane (mm) to the image.
   Then every cell edge of the grid (all ``rows + 1`` and ``cols + 1`` lines, in every
   row/column) that lies inside the photo and the sheet is searched along its normal (edge
   strength = colour gradient, sub-pixel parabola peak), and a cubic correction
   ``(du, dv)(u, v)`` of the plane coordinates is fitted to the found edges -- this absorbs
   lens distortion and the remaining error of the homography. A grid that does not match the
   scene (edges in the middle of cells, the border on coloured cells, most cells "hidden") is
   refused, naming the rows x columns visible.
4. The white sheet, found around the texture's outline
   (:func:`crystalbox.calibrate.white.find_sheet`: connected, of the sheet's chromaticity; a clipped sheet refused, AsShotNeutral compared);
   the white balance (camera neutral, G = 1) is the median of its channel ratios inside the
   outline, and only the sheet is measured.
5. Each visible cell's colour: a trimmed mean (20 % off each end, per channel) of ``N``
   sampled over the inner ``inner_fraction`` of the cell, with its spread (standard
   deviation and standard error); the same for the border. Every cell gets a status
   (:func:`measure_cells`: measured, out_of_frame, off_sheet, clipped, hidden); too few
   measured cells are refused.
6. Colour: ``T`` = balanced camera RGB -> XYZ (D65) from the camera's colour description
   (DNG tags, or LibRaw's matrix) and the measured neutral
   (:func:`crystalbox.calibrate.colorimetry.camera_to_xyz`), or, when there is none (TIFF),
   fitted to the measured cells' nominal colours with the white held fixed; cell colours in
   linear sRGB are ``M_sRGB T b``.
7. Write, all or nothing (a temporary directory renamed into place): ``texture.exr``
   (the virtual texture with the measured cells recoloured, linear sRGB), ``cells.json``
   (every cell's status and measured colour in balanced camera RGB, XYZ and linear sRGB,
   with spread), ``white_balance.json``,
   ``camera_to_xyz.json``, ``calibration.json`` (settings, inputs' hashes, detection
   diagnostics) and ``scene.toml`` (the scene, its ``[texture]`` pointing at
   ``texture.exr``).
"""
from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..colour import linear_srgb_to_xyz, xyz_to_linear_srgb
from ..errors import UserError
from ..paths import staged_output_dir
from ..scenes.texture import TextureLayout
from . import colorimetry as colo
from . import texture_finder as TF
from .photo import read_linear
from .white import find_sheet, texture_mask, white_flat


# ----------------------------------------------------------------------------------
# the plane -> image mapping
# ----------------------------------------------------------------------------------
def _poly_terms(u, v, deg):
    return np.stack([u ** i * v ** j for i in range(deg + 1) for j in range(deg + 1 - i)], -1)


@dataclass
class PlaneMapping:
    """Texture-plane mm -> image pixel: ``H (u + du, v + dv)`` with cubic ``du, dv``."""

    H: np.ndarray
    scale_mm: float
    coef_u: np.ndarray | None = None
    coef_v: np.ndarray | None = None
    deg: int = 3

    def corrected(self, u, v):
        if self.coef_u is None:
            return u, v
        t = _poly_terms(u / self.scale_mm, v / self.scale_mm, self.deg)
        return u + t @ self.coef_u, v + t @ self.coef_v

    def __call__(self, u, v):
        u, v = self.corrected(np.asarray(u, float), np.asarray(v, float))
        p = np.stack([u, v, np.ones_like(u)], -1) @ self.H.T
        return p[..., 0] / p[..., 2], p[..., 1] / p[..., 2]


def texture_outline_px(mapping: PlaneMapping, layout: TextureLayout, n: int = 64
                       ) -> np.ndarray:
    """(4 n, 2) image points along the texture's outer edge, through ``mapping``."""
    t = np.arange(n) / n
    w, h = layout.width_mm, layout.height_mm
    u = np.concatenate([t * w, np.full(n, w), (1 - t) * w, np.zeros(n)])
    v = np.concatenate([np.zeros(n), t * h, np.full(n, h), (1 - t) * h])
    return np.stack(mapping(u, v), -1)


def _list(x):
    return None if x is None else np.asarray(x).tolist()


def sample_image(img: np.ndarray, x, y) -> np.ndarray:
    """Bilinear samples of an (H, W, C) image at float pixel positions (NaN outside).

    Pixel centres at integer positions (OpenCV convention).
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    H, W = img.shape[:2]
    inside = (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
    xc = np.clip(np.nan_to_num(x, nan=0.0), 0, W - 1.000001)
    yc = np.clip(np.nan_to_num(y, nan=0.0), 0, H - 1.000001)
    x0 = np.floor(xc).astype(np.intp)
    y0 = np.floor(yc).astype(np.intp)
    fx = (xc - x0)[..., None]
    fy = (yc - y0)[..., None]
    out = ((img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx) * (1 - fy)
           + (img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx) * fy)
    return np.where(inside[..., None], out, np.nan)


def _edge_peaks(N, mapping: PlaneMapping, layout: TextureLayout, along: str,
                positions, search_frac=0.35, n_profile=41):
    """Find grid edges along one direction. Returns (u, v, offset_mm, strength) samples.

    ``along="u"``: vertical lines at ``u = positions[j]``, searched in ``u`` within each
    row's middle half; ``"v"``: horizontal lines, searched in ``v`` within each column.
    The strength is NaN where the profile leaves the photo or the sheet (``N`` NaN there).
    """
    s, b = layout.cell_mm, layout.border_cells
    n_other = layout.rows if along == "u" else layout.cols
    other_mid = (b + np.arange(n_other) + 0.5) * s
    off = np.linspace(-search_frac * s, search_frac * s, n_profile)
    band = np.linspace(-0.25 * s, 0.25 * s, 7)
    P, O, B = np.meshgrid(np.asarray(positions, float), other_mid, off, indexing="ij")
    P = P[..., None] + 0 * band
    O = O[..., None] + band
    B = B[..., None] + 0 * band
    if along == "u":
        uu, vv = P + B, O
    else:
        uu, vv = O, P + B
    x, y = mapping(uu, vv)
    vals = sample_image(N, x, y)                     # (nl, no, noff, nband, 3)
    with warnings.catch_warnings():  # profiles outside the photo or the sheet are all NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        prof = np.nanmean(vals, axis=3)              # (nl, no, noff, 3)
    grad = np.linalg.norm(np.gradient(prof, axis=2), axis=-1)  # per mm-step
    # a profile that leaves the photo or the sheet (NaN there) gives no edge: NaN strength
    complete = np.isfinite(vals).all(axis=(2, 3, 4))
    grad = np.nan_to_num(grad, nan=0.0)
    k = np.argmax(grad[..., 1:-1], axis=-1) + 1
    g0 = np.take_along_axis(grad, (k - 1)[..., None], -1)[..., 0]
    g1 = np.take_along_axis(grad, k[..., None], -1)[..., 0]
    g2 = np.take_along_axis(grad, (k + 1)[..., None], -1)[..., 0]
    den = g0 - 2 * g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(np.abs(den) > 1e-12, 0.5 * (g0 - g2) / den, 0.0)
    step = off[1] - off[0]
    offset = off[k] + np.clip(frac, -0.5, 0.5) * step
    pos = np.broadcast_to(np.asarray(positions, float)[:, None], offset.shape)
    oth = np.broadcast_to(other_mid[None, :], offset.shape)
    u = pos if along == "u" else oth
    v = oth if along == "u" else pos
    return u.ravel(), v.ravel(), offset.ravel(), np.where(complete, g1, np.nan).ravel()


def _border_samples(N, mapping: PlaneMapping, layout: TextureLayout):
    """Samples of ``N`` on a band in the middle of each of the border's four strips: (n, 3)
    values (NaN outside the photo or the sheet) and their pixel positions."""
    bw = layout.border_mm
    w, h = layout.width_mm, layout.height_mm
    tt = np.linspace(0.1, 0.9, 40)
    bands = [np.stack([tt * w, np.full_like(tt, bw / 2)], -1),
             np.stack([tt * w, np.full_like(tt, h - bw / 2)], -1),
             np.stack([np.full_like(tt, bw / 2), tt * h], -1),
             np.stack([np.full_like(tt, w - bw / 2), tt * h], -1)]
    pts = np.concatenate(bands)
    off = np.linspace(-0.25 * bw, 0.25 * bw, 5)
    BU = pts[:, 0][:, None] + 0 * off
    BV = pts[:, 1][:, None] + 0 * off
    horiz = np.arange(len(pts)) < 80
    BV = np.where(horiz[:, None], BV + off, BV)
    BU = np.where(horiz[:, None], BU, BU + off)
    bx, by = mapping(BU, BV)
    return sample_image(N, bx, by).reshape(-1, 3), bx, by


def _lattice_rows_cols(grad: np.ndarray) -> tuple[int, int] | None:
    """(rows, columns) of cells the photo's corner lattice spans, or None without one.

    The lattice's own axes are arbitrary and a grid unlike the scene's has no trusted
    mapping, so the step closer to the image's x axis counts columns."""
    nodes = TF.find_lattice(grad)
    if not nodes:
        return None
    a, b = TF.lattice_extent(nodes)  # steps along j, along i
    steps = [np.subtract(nodes[(i + 1, j)], nodes[(i, j)]) for (i, j) in nodes
             if (i + 1, j) in nodes]
    if not steps:
        return a, b
    d = np.median(np.array(steps), axis=0)
    return (a, b) if abs(d[0]) >= abs(d[1]) else (b, a)


def grid_mismatch(layout: TextureLayout, N: np.ndarray, where: str, why: str) -> UserError:
    """The UserError for a photographed grid unlike the scene's, saying what was seen in the
    normalised bare shot ``N``."""
    found = _lattice_rows_cols(TF.gradients(TF.linear(np.nan_to_num(N, nan=0.0))))
    seen = ("no cell grid was found" if found is None else
            f"{found[0]} rows x {found[1]} columns of cells are visible")
    return UserError(f"the photographed grid does not match the scene's texture: {seen}, the "
                     f"scene expects {layout.rows} rows x {layout.cols} columns ({why}); "
                     "check the scene's [texture] rows, cols and cell_mm", file=where,
                     field="texture")


def locate_texture(N: np.ndarray, valid: np.ndarray, layout: TextureLayout, *,
                   where: str = "") -> tuple[PlaneMapping, dict]:
    """The texture-plane -> image mapping in the normalised bare shot (see module doc).

    ``N``: balanced camera RGB, NaN where the sheet's flat field is not valid; the texture
    may run out of the frame (the edges outside the photo or the sheet are not used)."""
    import cv2

    Nf = np.nan_to_num(N, nan=0.0).astype(np.float32)
    grad = TF.gradients(TF.linear(Nf))
    quad, score, _ = TF.find_texture_quad(TF.perceptual(Nf), layout, grad)
    if quad is None or score <= 1.5:
        raise UserError(f"the scene's texture ({layout.rows} rows x {layout.cols} columns) was "
                        "not found in the bare shot: neither its border's outline, nor the cell "
                        "region's, nor the lattice of cell corners "
                        + ("gave an outline" if quad is None else
                           f"scores as its grid (best {score:.2f} <= 1.5)")
                        + "; is the texture in the frame, and the scene's [texture] right?",
                        file=where, field="texture")
    Hh, Ww = N.shape[:2]
    corners = layout.cell_corners_mm().reshape(-1, 2)
    H = cv2.getPerspectiveTransform(layout.outer_corners_mm().astype(np.float32),
                                    quad.astype(np.float32)).astype(np.float64)
    # the finder's outline is good to a pixel or two: the visible grid corners (the finder's
    # sub-pixel cornerSubPix) fix the homography first
    for _ in range(2):
        pred = cv2.perspectiveTransform(corners[None], H)[0]
        step = cv2.perspectiveTransform((corners + [layout.cell_mm, 0])[None], H)[0] - pred
        size = np.linalg.norm(step, axis=1)
        half = np.clip(0.3 * size, 2.0, 20.0)
        ref, strength = TF.refine_corners(grad, pred, half)
        inside = ((pred[:, 0] > half) & (pred[:, 1] > half) & (pred[:, 0] < Ww - 1 - half)
                  & (pred[:, 1] < Hh - 1 - half))
        good = inside & (np.linalg.norm(ref - pred, axis=1) < 0.35 * size)
        if good.sum() >= 8:
            good &= strength > 0.1 * np.median(strength[good])
        if good.sum() < 8:
            break
        Hr, _ = cv2.findHomography(corners[good], ref[good], cv2.RANSAC, 1.0)
        if Hr is None:
            break
        H = Hr
    mapping = PlaneMapping(H=H, scale_mm=max(layout.width_mm, layout.height_mm))
    s, b = layout.cell_mm, layout.border_cells
    us = (b + np.arange(layout.cols + 1)) * s
    vs = (b + np.arange(layout.rows + 1)) * s
    # the border's outer edges (against the paper) join the search
    us_all = np.concatenate([[0.0], us, [layout.width_mm]]) if b > 0 else us
    vs_all = np.concatenate([[0.0], vs, [layout.height_mm]]) if b > 0 else vs
    outer = layout.outer_corners_mm()
    diag = {"finder_score": float(score),
            "outer_corners_px": np.stack(mapping(outer[:, 0], outer[:, 1]), -1).tolist()}
    for it in range(3):
        u1, v1, du, gu = _edge_peaks(N, mapping, layout, "u", us_all)
        u2, v2, dv, gv = _edge_peaks(N, mapping, layout, "v", vs_all)
        seen = np.concatenate([gu, gv])
        thr = max(0.25 * np.median(seen[np.isfinite(seen)]) if np.isfinite(seen).any() else 0,
                  1e-4)
        # NaN strength (a profile leaving the photo or the sheet) fails the test
        wu, wv = gu > thr, gv > thr
        if wu.sum() < 12 or wv.sum() < 12:
            raise UserError("the cell grid was not found inside the texture's border "
                            f"({int(wu.sum())} vertical and {int(wv.sum())} horizontal edges)",
                            file=where)
        # current correction + found offsets -> new correction targets
        cu1, _ = mapping.corrected(u1, v1)
        _, cv2_ = mapping.corrected(u2, v2)
        tu = (cu1 - u1) + du
        tv = (cv2_ - v2) + dv
        deg = 3
        Tu = _poly_terms(u1[wu] / mapping.scale_mm, v1[wu] / mapping.scale_mm, deg)
        Tv = _poly_terms(u2[wv] / mapping.scale_mm, v2[wv] / mapping.scale_mm, deg)
        coef_u = np.linalg.lstsq(Tu * np.sqrt(gu[wu])[:, None], tu[wu] * np.sqrt(gu[wu]),
                                 rcond=None)[0]
        coef_v = np.linalg.lstsq(Tv * np.sqrt(gv[wv])[:, None], tv[wv] * np.sqrt(gv[wv]),
                                 rcond=None)[0]
        mapping = PlaneMapping(H=H, scale_mm=mapping.scale_mm, coef_u=coef_u, coef_v=coef_v,
                               deg=deg)
        resid_u = tu[wu] - Tu @ coef_u
        resid_v = tv[wv] - Tv @ coef_v
        diag[f"iteration_{it}"] = {
            "edges_used": [int(wu.sum()), int(wv.sum())],
            "rms_residual_mm": float(np.sqrt(np.mean(np.concatenate([resid_u, resid_v]) ** 2))),
            "max_offset_found_mm": float(np.max(np.abs(np.concatenate([du[wu], dv[wv]])))),
        }
    # does the grid match? edges at the cell mid-lines mean a finer grid than the scene's;
    # only the lines' samples inside the photo and the sheet count
    mid_u = (b + np.arange(layout.cols) + 0.5) * s
    mid_v = (b + np.arange(layout.rows) + 0.5) * s
    g_mid = np.concatenate([_edge_peaks(N, mapping, layout, "u", mid_u, 0.12, 9)[3],
                            _edge_peaks(N, mapping, layout, "v", mid_v, 0.12, 9)[3]])
    g_line = np.concatenate([_edge_peaks(N, mapping, layout, "u", us, 0.12, 9)[3],
                             _edge_peaks(N, mapping, layout, "v", vs, 0.12, 9)[3]])
    # (too few visible samples, e.g. every cell's middle clipped, leave it to the border and
    # hidden-cell tests below)
    enough = np.isfinite(g_mid).sum() >= 12 and np.isfinite(g_line).sum() >= 12
    ratio = (float(np.nanmedian(g_mid) / max(np.nanmedian(g_line), 1e-9)) if enough
             else None)
    diag["midline_to_gridline_edge_ratio"] = ratio
    if ratio is not None and ratio > 0.35:
        raise grid_mismatch(layout, N, where, "there are edges inside the cells: mid-line/"
                             f"grid-line edge strength {ratio:.2f}")
    # and is the visible part of the border where the scene puts it? A grid of the same cell
    # size but other rows or columns passes the line test; its border then lies on cells
    bvals = _border_samples(N, mapping, layout)[0]
    bvals = bvals[np.isfinite(bvals).all(axis=1)]
    if len(bvals) >= 20:
        med = np.median(bvals, axis=0)
        spread = float(np.max(1.4826 * np.median(np.abs(bvals - med), axis=0)
                              / np.maximum(np.abs(med), 1e-6)))
        diag["border_relative_spread"] = spread
        if spread > MAX_BORDER_SPREAD:
            raise grid_mismatch(layout, N, where, "the scene's border falls on the cells: "
                                 f"its samples' relative spread is {spread:.2f} > "
                                 f"{MAX_BORDER_SPREAD}")
    gx, gy = mapping(corners[:, 0], corners[:, 1])
    diag["grid_corners_px"] = np.stack([gx, gy], -1).reshape(
        layout.rows + 1, layout.cols + 1, 2).tolist()
    return mapping, diag


#: the largest relative spread (1.4826 x MAD / median, worst channel) of the border's samples
#: for a border printed in one grey: noise and the flat field's residue stay well below it,
#: a band across coloured cells far above it
MAX_BORDER_SPREAD = 0.12

#: the largest share of the cells seen whole (measured or hidden) that may be "hidden" before
#: the grid is taken for one unlike the scene's
MAX_HIDDEN_SHARE = 0.25

#: what :func:`measure_cells` calls each cell (``status``), in the order the tests apply
CELL_STATUSES = ("measured", "out_of_frame", "off_sheet", "clipped", "hidden")


def measure_cells(N: np.ndarray, mapping: PlaneMapping, layout: TextureLayout, *,
                  inner_fraction: float = 0.5, trim: float = 0.2, px_per_cell: float = 10.0,
                  clipped: np.ndarray | None = None, hidden_fraction: float = 0.05):
    """Trimmed-mean colour, spread and count of every visible cell's inner part, the border's,
    and every cell's status (:data:`CELL_STATUSES`), the first that applies:

    - ``out_of_frame``: part of the inner sample area lies outside the photo;
    - ``off_sheet``: a sample touches a pixel where the white sheet gave no flat field
      (``N`` is NaN there);
    - ``clipped``: a sample touches a pixel of ``clipped`` (the bare shot at its white level);
    - ``hidden``: something covers part of the cell: more than ``hidden_fraction`` of its
      samples (less the ring nearest its edges, where a neighbour's blur reaches) lie far from the cell's median in some channel -- farther than 6 robust sigmas
      (1.4826 x the median absolute deviation, which stays at the noise's scale while less
      than half the cell is covered) and than 3 % of the cell's brightest channel and 2 % of
      the white sheet (so a noise-free image's faint shading or a neighbour's blur in a dark
      channel is not "far", and what is nearer harms the mean by less than that).  The 20 %-trimmed mean already
      shrugs off a few stray samples (dust, a hot pixel); a covered part beyond 5 % of the
      cell would bias it, so such a cell is not measured.  A cell covered entirely shows no
      spread and cannot be told from its print by this test.

    Cells not measured get NaN colours."""
    n = int(max(5, np.ceil(px_per_cell * inner_fraction * 1.5)))
    s = layout.cell_mm
    t = (np.arange(n) + 0.5) / n - 0.5
    du, dv = np.meshgrid(t * inner_fraction * s, t * inner_fraction * s)
    centres = layout.cell_centers_mm()
    U = centres[..., 0][..., None, None] + du
    V = centres[..., 1][..., None, None] + dv
    x, y = mapping(U, V)
    Hh, Ww = N.shape[:2]
    shape = (layout.rows, layout.cols, n * n)
    inside = ((x >= 0) & (x <= Ww - 1) & (y >= 0) & (y <= Hh - 1)).reshape(shape).all(axis=2)
    vals = sample_image(N, x, y).reshape(shape + (3,))
    on_sheet = np.isfinite(vals).all(axis=(2, 3))
    if clipped is not None and clipped.any():
        import cv2
        near = cv2.dilate(clipped.astype(np.uint8), np.ones((3, 3), np.uint8))
        xi = np.clip(np.rint(np.nan_to_num(x)), 0, Ww - 1).astype(np.intp)
        yi = np.clip(np.rint(np.nan_to_num(y)), 0, Hh - 1).astype(np.intp)
        clip = near[yi, xi].reshape(shape).any(axis=2)
    else:
        clip = np.zeros(inside.shape, bool)
    # the hidden test leaves out the sample ring nearest the cell's edges, where a bright
    # neighbour's blur reaches into a dark cell
    core_vals = vals.reshape(layout.rows, layout.cols, n, n, 3)[:, :, 1:-1, 1:-1].reshape(
        layout.rows, layout.cols, -1, 3)
    with np.errstate(invalid="ignore"):  # NaN for cells outside the photo or the sheet
        med = np.median(core_vals, axis=2, keepdims=True)
        sig = 1.4826 * np.median(np.abs(core_vals - med), axis=2, keepdims=True)
        far_thr = np.maximum(6 * sig, np.maximum(0.03 * np.abs(med).max(axis=-1, keepdims=True),
                                                 0.02))
        far = (np.abs(core_vals - med) > far_thr).any(axis=-1).mean(axis=2)
    hidden = far > hidden_fraction
    status = np.full(inside.shape, "measured", dtype=object)
    for name, m in (("hidden", hidden), ("clipped", clip), ("off_sheet", ~on_sheet),
                    ("out_of_frame", ~inside)):
        status[m] = name  # the later, the stronger reason
    measured = status == "measured"
    srt = np.sort(vals, axis=2)
    k = int(np.floor(trim * n * n))
    core = srt[:, :, k: n * n - k]
    with warnings.catch_warnings():  # the cells not measured are all NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(core, axis=2)
        std = np.nanstd(vals, axis=2)
    mean[~measured] = np.nan
    std[~measured] = np.nan
    count = np.where(measured, np.isfinite(vals[..., 0]).sum(axis=2), 0)
    bvals, bx, by = _border_samples(N, mapping, layout)
    keep = np.isfinite(bvals).all(axis=1)
    if clipped is not None and clipped.any():
        bxi = np.clip(np.rint(np.nan_to_num(bx)), 0, Ww - 1).astype(np.intp).ravel()
        byi = np.clip(np.rint(np.nan_to_num(by)), 0, Hh - 1).astype(np.intp).ravel()
        keep &= ~near[byi, bxi].astype(bool)
    bvals = bvals[keep]
    border = np.median(bvals, axis=0) if len(bvals) else np.full(3, np.nan)
    return {"mean": mean, "std": std, "count": count, "border": border,
            "stderr": std / np.sqrt(np.maximum(count, 1))[..., None], "status": status,
            "far_fraction": far}


# ----------------------------------------------------------------------------------
# the whole calibration
# ----------------------------------------------------------------------------------
#: the fewest measured cells calibrate accepts: a 3 x 3 camera -> XYZ matrix with the white
#: held has 6 free parameters, which 8 distinct colours overdetermine
MIN_MEASURED_CELLS = 8


def _distinct_colours(rgb: np.ndarray) -> bool:
    """Whether measured colours (n, 3) span all three dimensions about their mean enough to
    fit a colour matrix: the smallest singular value at least 2 % of the largest."""
    if len(rgb) < 3:
        return False
    sv = np.linalg.svd(rgb - rgb.mean(axis=0), compute_uv=False)
    return bool(sv[-1] >= 0.02 * sv[0] > 0)


def status_summary(counts: dict) -> str:
    """'113 of 140 measured (27 out_of_frame)': the counts of :func:`measure_cells`."""
    total = sum(counts.values())
    rest = ", ".join(f"{n} {k}" for k, n in counts.items() if k != "measured" and n)
    return f"{counts['measured']} of {total} measured" + (f" ({rest})" if rest else "")


def calibrate(white_path, bare_path, scene, *, decode: str = "superpixel",
              inner_fraction: float = 0.6) -> dict:
    """Run the calibration (module doc) and return everything it found, in memory.

    ``scene``: a scene file, a loaded scene or a :class:`crystalbox.calibrate.photo_scene.PhotoScene`
    (its texture layout is what the photos are searched for; a scene loaded from a file is also
    written back with the recoloured texture)."""
    from .. import __version__
    import cv2

    from .photo_scene import photo_scene_from

    if not 0.1 <= inner_fraction <= 0.9:
        raise UserError(f"expected 0.1 <= inner fraction <= 0.9, got {inner_fraction}",
                        field="inner_fraction")
    ps = photo_scene_from(scene)
    layout = ps.layout
    loaded = ps.scene if ps.scene is not None and ps.scene.path is not None else None
    white = read_linear(white_path, decode=decode, what="white sheet")
    bare = read_linear(bare_path, decode=decode, what="bare texture")
    if white.rgb.shape != bare.rgb.shape:
        raise UserError(f"the white sheet ({white.rgb.shape[1]}x{white.rgb.shape[0]}) and the "
                        f"bare texture ({bare.rgb.shape[1]}x{bare.rgb.shape[0]}) differ in size; "
                        "take both with the same camera and settings", file=str(bare_path))
    wf = white_flat(white)
    flat = wf["flat"]
    with np.errstate(divide="ignore", invalid="ignore"):
        N = np.where(wf["valid"][..., None], bare.rgb / flat, np.nan)
    N = N.astype(np.float32)
    # clipped pixels hold no measure of the print, nor edges to locate it by
    near_clip = cv2.dilate((bare.clipped & wf["valid"]).astype(np.uint8),
                           np.ones((3, 3), np.uint8)).astype(bool)
    mapping, diag = locate_texture(np.where(near_clip[..., None], np.nan, N), wf["valid"],
                                   layout, where=str(bare_path))
    # the sheet, found around the texture's outline; only it is balanced and measured
    wa = find_sheet(white, wf, texture_mask(flat.shape[:2], texture_outline_px(mapping, layout)))
    valid = wa["valid"]
    N = np.where(valid[..., None], N, np.nan)
    bare_clip = bare.clipped & valid
    # pixels per cell, for the sampling density: the median over the cells in the frame
    ctr = layout.cell_centers_mm().reshape(-1, 2)
    cx, cy = mapping(ctr[:, 0], ctr[:, 1])
    ex, ey = mapping(ctr[:, 0] + layout.cell_mm, ctr[:, 1])
    Hh, Ww = N.shape[:2]
    in_frame = (cx >= 0) & (cx <= Ww - 1) & (cy >= 0) & (cy <= Hh - 1)
    size = np.hypot(ex - cx, ey - cy)
    px_per_cell = float(np.median(size[in_frame] if in_frame.any() else size))
    if px_per_cell < 6:
        raise UserError(f"the cells are only {px_per_cell:.1f} pixels wide in the decoded "
                        "photo; move closer or use a longer lens (at least 6)",
                        file=str(bare_path))
    cells = measure_cells(N, mapping, layout, inner_fraction=inner_fraction,
                          px_per_cell=px_per_cell, clipped=bare_clip)
    status = cells["status"]
    measured = status == "measured"
    counts = {k: int((status == k).sum()) for k in CELL_STATUSES}
    if counts["hidden"] > MAX_HIDDEN_SHARE * (counts["hidden"] + counts["measured"]):
        # an object covers the edges of a few cells; a grid of other rows or columns, fitted
        # to the photo's edges, puts edges inside most of them
        raise grid_mismatch(layout, N, str(bare_path),
                            f"{counts['hidden']} of the {counts['hidden'] + counts['measured']} "
                            "cells seen whole show edges or objects inside them")
    visible = status != "out_of_frame"
    diag |= {"visible_rows": int(visible.any(axis=1).sum()),
             "visible_cols": int(visible.any(axis=0).sum()), "cells": counts}
    fitted = white.dng_color is None
    if measured.sum() < MIN_MEASURED_CELLS or (fitted and not _distinct_colours(
            cells["mean"][measured])):
        raise UserError(
            f"too few cells measured: {status_summary(counts)}; calibrate needs at least "
            f"{MIN_MEASURED_CELLS} cells" + (" of distinct colours (the colour matrix is fitted "
            "to them: the photo has none)" if fitted else "") + "; frame more of the "
            "texture, uncover it, or expose less if cells are clipped", file=str(bare_path))
    neutral = wa["neutral"]
    b = cells["mean"]
    # the colour matrix, if fitted, is fitted to the measured cells only
    T, cm, matrix_source = colo.camera_to_xyz(
        white.dng_color, neutral,
        fallback_fit=(b[measured], linear_srgb_to_xyz(layout.colors)[measured]))
    xyz = b @ T.T
    srgb = xyz_to_linear_srgb(xyz)
    border_srgb = xyz_to_linear_srgb(T @ cells["border"])
    result = {
        "crystalbox_version": __version__,
        "inputs": {"white": white.metadata(), "bare": bare.metadata(),
                   "scene": None if loaded is None else
                   {"path": str(loaded.path), "sha256": loaded.sha256}},
        "settings": {"decode": decode, "inner_fraction": inner_fraction, "trim": 0.2,
                     "flat_field_sigma_px": 5.0},
        "white_balance": {"neutral_camera_rgb": neutral.tolist(),
                          "multipliers": (1.0 / neutral).tolist(),
                          "source": "the white sheet inside the texture's outline",
                          "neutral_sheet_margin": _list(wa["neutral_margin"]),
                          "as_shot_neutral": _list(wa["as_shot_neutral"]),
                          "as_shot_relative_difference": wa["as_shot_relative_difference"],
                          "sheet_fraction_of_frame": wa["sheet_fraction_of_frame"],
                          "lit_not_sheet_fraction_of_frame":
                              wa["lit_not_sheet_fraction_of_frame"],
                          "texture_on_sheet_fraction": wa["texture_on_sheet_fraction"],
                          "sheet_level": wa["sheet_level"],
                          "clipped_fraction": wa["clipped_fraction"]},
        "warnings": list(wa["warnings"]),
        "camera_to_xyz": {"matrix_balanced_camera_rgb_to_xyz_d65": T.tolist(),
                          "color_matrix_xyz_to_camera": np.asarray(cm).tolist(),
                          "source": matrix_source},
        "detection": diag | {"px_per_cell": px_per_cell},
        "layout": layout,
        "cells": {"balanced_camera_rgb": b, "std": cells["std"], "stderr": cells["stderr"],
                  "count": cells["count"], "xyz_d65": xyz, "linear_srgb": srgb,
                  "status": status, "summary": counts},
        "border": {"balanced_camera_rgb": cells["border"], "linear_srgb": border_srgb},
        "raw_scene": None if loaded is None else loaded.document,
        "scene_path": None if loaded is None else loaded.path,
    }
    return result


def _relocate_paths(obj, src_dir: Path, dst_dir: Path):
    """Rewrite relative file paths in a scene table so they still resolve from dst_dir."""
    if isinstance(obj, dict):
        return {k: _relocate_paths(v, src_dir, dst_dir) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_relocate_paths(v, src_dir, dst_dir) for v in obj]
    if isinstance(obj, str) and obj and not os.path.isabs(obj) and (src_dir / obj).is_file():
        return os.path.relpath((src_dir / obj).resolve(), dst_dir.resolve())
    return obj


def _finite(x) -> list | None:
    """A JSON-ready list, or None for a value not measured (NaN)."""
    x = np.asarray(x, float)
    return x.tolist() if np.isfinite(x).all() else None


def write_calibration(result: dict, out_dir, *, px_per_mm: float = 4.0, force: bool = False
                      ) -> Path:
    """Write the calibration's files into ``out_dir``, all or nothing (module doc)."""
    import OpenEXR
    import tomli_w

    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        raise UserError("output directory exists (use --force to replace it)", file=str(out_dir))
    with staged_output_dir(out_dir, prefix=".calibrate-", replace=True) as tmp:
        layout: TextureLayout = result["layout"]
        c = result["cells"]
        measured = c["status"] == "measured"
        # only what was measured is recoloured; the rest keeps its virtual colour (flagged
        # in cells.json)
        srgb = np.where(measured[..., None], np.clip(np.nan_to_num(c["linear_srgb"]), 0.0, 1.0),
                        layout.colors)
        b_srgb = np.asarray(result["border"]["linear_srgb"], float)
        border = tuple(float(x) for x in (np.clip(b_srgb, 0, 1) if np.isfinite(b_srgb).all()
                                          else layout.border_rgb))
        new_layout = layout.with_colors(srgb, border_rgb=border)
        img = new_layout.rasterize(px_per_mm)
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
                  "crystalbox_version": result["crystalbox_version"],
                  "colorspace": "linear sRGB (D65), calibrated texture"}
        with OpenEXR.File(header, {"RGB": img}) as f:
            f.write(str(tmp / "texture.exr"))
        meta = {"crystalbox_version": result["crystalbox_version"], "inputs": result["inputs"],
                "settings": result["settings"]}
        cells_json = meta | {
            "rows": layout.rows, "cols": layout.cols,
            "space": "balanced camera RGB: the white sheet = (1, 1, 1); xyz_d65 and "
                     "linear_srgb through camera_to_xyz.json",
            "summary": c["summary"],
            "cells": [
                {"row": r, "col": k, "status": c["status"][r, k],
                 "balanced_camera_rgb": _finite(c["balanced_camera_rgb"][r, k]),
                 "std": _finite(c["std"][r, k]), "stderr": _finite(c["stderr"][r, k]),
                 "samples": int(c["count"][r, k]),
                 "xyz_d65": _finite(c["xyz_d65"][r, k]),
                 "linear_srgb": _finite(c["linear_srgb"][r, k]),
                 "virtual_linear_srgb_before": layout.colors[r, k].tolist()}
                for r in range(layout.rows) for k in range(layout.cols)],
            "border": {"balanced_camera_rgb": _finite(result["border"]["balanced_camera_rgb"]),
                       "linear_srgb": _finite(result["border"]["linear_srgb"])},
        }
        (tmp / "cells.json").write_text(json.dumps(cells_json, indent=1))
        (tmp / "white_balance.json").write_text(json.dumps(meta | result["white_balance"], indent=1))
        (tmp / "camera_to_xyz.json").write_text(json.dumps(meta | result["camera_to_xyz"], indent=1))
        (tmp / "calibration.json").write_text(json.dumps(meta | {
            "white_balance": result["white_balance"], "camera_to_xyz": result["camera_to_xyz"],
            "detection": result["detection"], "warnings": result.get("warnings", []),
            "outputs": ["texture.exr", "cells.json", "white_balance.json", "camera_to_xyz.json",
                        "scene.toml"]}, indent=1))
        raw = result.get("raw_scene")
        tex = {"rows": layout.rows, "cols": layout.cols, "cell_mm": layout.cell_mm,
               "border_cells": layout.border_cells, "border_rgb": list(border),
               "image": "texture.exr"}
        if raw is not None and result.get("scene_path") is not None:
            src = Path(result["scene_path"]).parent
            scene_out = _relocate_paths(raw, src, out_dir)
            old = dict(scene_out.get("texture", {}))
            for k in ("colors", "palette", "seed", "image", "color_encoding", "border_rgb"):
                old.pop(k, None)
            scene_out["texture"] = old | tex
        else:
            scene_out = {"texture": tex}
        text = ("# written by crystalbox calibrate " + result["crystalbox_version"] +
                ": the scene with its texture recoloured from the photos\n" +
                tomli_w.dumps(scene_out))
        (tmp / "scene.toml").write_text(text)
    return out_dir
