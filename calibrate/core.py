"""Calibration: from the white-sheet and bare-texture photos to a recoloured virtual texture.

Steps (:func:`calibrate`)
-------------------------
1. Decode both photos to linear camera RGB (:func:`crystalbox.calibrate.photo.read_linear`).
2. White sheet: refuse a clipped or badly exposed sheet; smooth it (Gaussian, σ = 5 px)
   and use it as the flat field, which removes vignetting *and* the lamp's fall-off
   together: ``N = bare / white`` is the balanced camera RGB (the sheet = 1) of every
   pixel the sheet covered. The white balance (camera neutral, G = 1) is the median of
   the sheet's channel ratios.
3. Find the texture in ``N``: the grey border is the largest connected region of neutral
   mid-grey pixels; its outer outline gives four corners (Huber line fits to the four
   sides) and an initial homography from the texture plane (mm) to the image. Then every
   cell edge of the grid (all ``rows + 1`` and ``cols + 1`` lines, in every row/column) is
   searched along its normal (edge strength = colour gradient, sub-pixel parabola peak),
   and a cubic correction ``(du, dv)(u, v)`` of the plane coordinates is fitted to the
   found edges -- this absorbs lens distortion and the remaining error of the homography.
   A grid that does not match the scene shows as edges in the middle of cells and is
   refused.
4. Each cell's colour: a trimmed mean (20 % off each end, per channel) of ``N`` sampled
   over the inner ``inner_fraction`` of the cell, with its spread (standard deviation and
   standard error); the same for the border.
5. Colour: ``T`` = balanced camera RGB -> XYZ (D65) from the RAW's ColorMatrix and the
   measured neutral (:func:`crystalbox.calibrate.colorimetry.camera_to_xyz_d65`), or,
   when the file has none (TIFF), fitted to the texture's nominal colours with the white
   held fixed; cell colours in linear sRGB are ``M_sRGB T b``.
6. Write, all or nothing (a temporary directory renamed into place): ``texture.exr``
   (the recoloured virtual texture, linear sRGB), ``cells.json`` (every cell's colour in
   balanced camera RGB, XYZ and linear sRGB, with spread), ``white_balance.json``,
   ``camera_to_xyz.json``, ``calibration.json`` (settings, inputs' hashes, detection
   diagnostics) and ``scene.toml`` (the scene, its ``[texture]`` pointing at
   ``texture.exr``).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..colour import linear_srgb_to_xyz, xyz_to_linear_srgb
from ..errors import UserError
from ..paths import staged_output_dir
from ..scenes.texture import TextureLayout
from . import colorimetry as colo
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


def _outer_quad(N: np.ndarray, valid: np.ndarray, border_guess: float | None, where: str):
    """Four outer corners (image px, TL TR BR BL in texture order) of the grey border."""
    import cv2

    Ns = cv2.GaussianBlur(N, (0, 0), 1.5)  # detection only: tame the noise of dark greys
    mean = Ns.mean(axis=-1)
    chroma = (Ns.max(axis=-1) - Ns.min(axis=-1)) / np.maximum(mean, 1e-6)
    lo, hi = (0.05, 0.75) if border_guess is None else (0.4 * border_guess, 2.2 * border_guess)
    mask = (valid & (chroma < 0.15) & (mean > lo) & (mean < hi)).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        raise UserError("the texture's grey border was not found in the bare shot (no "
                        "neutral mid-grey region)", file=where)
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    comp = (labels == k).astype(np.uint8)
    if stats[k, cv2.CC_STAT_AREA] < 0.01 * mask.size:
        raise UserError("the texture's grey border was not found in the bare shot (the "
                        f"largest grey region covers only {stats[k, cv2.CC_STAT_AREA]} pixels)",
                        file=where)
    # fill holes so the outline is the outer edge only
    contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cnt = max(contours, key=cv2.contourArea)
    hull = cv2.convexHull(cnt)
    peri = cv2.arcLength(hull, True)
    quad = None
    for eps in np.linspace(0.01, 0.08, 15):
        approx = cv2.approxPolyDP(hull, eps * peri, True)
        if len(approx) == 4:
            quad = approx[:, 0, :].astype(float)
            break
    if quad is None:
        raise UserError("the texture's grey border does not form a quadrilateral in the bare "
                        "shot (is the whole texture in the frame?)", file=where)
    # refine each side by a robust line fit to the contour points near it
    pts = cnt[:, 0, :].astype(float)
    lines = []
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        ab = b - a
        L = np.linalg.norm(ab)
        nrm = np.array([-ab[1], ab[0]]) / L
        s = (pts - a) @ ab / L ** 2
        dist = np.abs((pts - a) @ nrm)
        sel = pts[(s > 0.1) & (s < 0.9) & (dist < 4.0)]
        if len(sel) < 5:
            sel = np.stack([a, b])
        vx, vy, x0, y0 = cv2.fitLine(sel.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0]), np.array([vx, vy])))
    corners = []
    for i in range(4):
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        A = np.stack([d1, -d2], 1)
        s = np.linalg.solve(A, p2 - p1)
        corners.append(p1 + s[0] * d1)
    corners = np.array(corners)
    # order: texture TL, TR, BR, BL; the image's top-left-most is taken as texture TL
    # (the texture plane is seen from above, u to the right, v downwards)
    c = corners.mean(axis=0)
    ang = np.arctan2(corners[:, 1] - c[1], corners[:, 0] - c[0])
    corners = corners[np.argsort(ang)]  # clockwise in image (y down): from -pi
    start = int(np.argmin(corners.sum(axis=1)))
    return np.roll(corners, -start, axis=0)


def _edge_peaks(N, mapping: PlaneMapping, layout: TextureLayout, along: str,
                positions, search_frac=0.35, n_profile=41):
    """Find grid edges along one direction. Returns (u, v, offset_mm, strength) samples.

    ``along="u"``: vertical lines at ``u = positions[j]``, searched in ``u`` within each
    row's middle half; ``"v"``: horizontal lines, searched in ``v`` within each column.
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
    prof = np.nanmean(vals, axis=3)                  # (nl, no, noff, 3)
    grad = np.linalg.norm(np.gradient(prof, axis=2), axis=-1)  # per mm-step
    grad = np.nan_to_num(grad, nan=0.0)
    k = np.argmax(grad[..., 1:-1], axis=-1) + 1
    g0 = np.take_along_axis(grad, (k - 1)[..., None], -1)[..., 0]
    g1 = np.take_along_axis(grad, k[..., None], -1)[..., 0]
    g2 = np.take_along_axis(grad, (k + 1)[..., None], -1)[..., 0]
    den = g0 - 2 * g1 + g2
    frac = np.where(np.abs(den) > 1e-12, 0.5 * (g0 - g2) / den, 0.0)
    step = off[1] - off[0]
    offset = off[k] + np.clip(frac, -0.5, 0.5) * step
    pos = np.broadcast_to(np.asarray(positions, float)[:, None], offset.shape)
    oth = np.broadcast_to(other_mid[None, :], offset.shape)
    u = pos if along == "u" else oth
    v = oth if along == "u" else pos
    return u.ravel(), v.ravel(), offset.ravel(), g1.ravel()


def locate_texture(N: np.ndarray, valid: np.ndarray, layout: TextureLayout, *,
                   where: str = "", border_guess: float | None = None) -> tuple[PlaneMapping, dict]:
    """The texture-plane -> image mapping in the normalised bare shot (see module doc)."""
    import cv2

    outer_px = _outer_quad(N, valid, border_guess, where)
    H, _ = cv2.findHomography(layout.outer_corners_mm().astype(np.float32),
                              outer_px.astype(np.float32), 0)
    if H is None:
        raise UserError("could not relate the found border to the texture layout", file=where)
    mapping = PlaneMapping(H=H, scale_mm=max(layout.width_mm, layout.height_mm))
    s, b = layout.cell_mm, layout.border_cells
    us = (b + np.arange(layout.cols + 1)) * s
    vs = (b + np.arange(layout.rows + 1)) * s
    # the border's outer edges (against the paper) join the search
    us_all = np.concatenate([[0.0], us, [layout.width_mm]]) if b > 0 else us
    vs_all = np.concatenate([[0.0], vs, [layout.height_mm]]) if b > 0 else vs
    diag = {"outer_corners_px": outer_px.tolist()}
    for it in range(3):
        u1, v1, du, gu = _edge_peaks(N, mapping, layout, "u", us_all)
        u2, v2, dv, gv = _edge_peaks(N, mapping, layout, "v", vs_all)
        g_all = np.concatenate([gu, gv])
        thr = max(0.25 * np.median(g_all), 1e-4)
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
    # does the grid match? edges at the cell mid-lines mean a finer grid than the scene's
    mid_u = (b + np.arange(layout.cols) + 0.5) * s
    mid_v = (b + np.arange(layout.rows) + 0.5) * s
    _, _, _, gmu = _edge_peaks(N, mapping, layout, "u", mid_u, search_frac=0.12, n_profile=9)
    _, _, _, gmv = _edge_peaks(N, mapping, layout, "v", mid_v, search_frac=0.12, n_profile=9)
    _, _, _, gl_u = _edge_peaks(N, mapping, layout, "u", us, search_frac=0.12, n_profile=9)
    _, _, _, gl_v = _edge_peaks(N, mapping, layout, "v", vs, search_frac=0.12, n_profile=9)
    ratio = float(np.median(np.concatenate([gmu, gmv])) / max(np.median(np.concatenate([gl_u, gl_v])), 1e-9))
    diag["midline_to_gridline_edge_ratio"] = ratio
    if ratio > 0.35:
        raise UserError(f"the photographed grid does not match the scene's texture "
                        f"({layout.rows} rows x {layout.cols} columns): there are edges inside "
                        f"the cells (mid-line/grid-line edge strength {ratio:.2f})", file=where,
                        field="texture")
    corners = layout.cell_corners_mm()
    gx, gy = mapping(corners[..., 0], corners[..., 1])
    diag["grid_corners_px"] = np.stack([gx, gy], -1).tolist()
    return mapping, diag


def measure_cells(N: np.ndarray, mapping: PlaneMapping, layout: TextureLayout, *,
                  inner_fraction: float = 0.5, trim: float = 0.2, px_per_cell: float = 10.0):
    """Trimmed-mean colour, spread and count of every cell's inner part, and the border's."""
    n = int(max(5, np.ceil(px_per_cell * inner_fraction * 1.5)))
    s = layout.cell_mm
    t = (np.arange(n) + 0.5) / n - 0.5
    du, dv = np.meshgrid(t * inner_fraction * s, t * inner_fraction * s)
    centres = layout.cell_centers_mm()
    U = centres[..., 0][..., None, None] + du
    V = centres[..., 1][..., None, None] + dv
    x, y = mapping(U, V)
    vals = sample_image(N, x, y).reshape(layout.rows, layout.cols, n * n, 3)
    srt = np.sort(vals, axis=2)
    k = int(np.floor(trim * n * n))
    core = srt[:, :, k: n * n - k]
    mean = np.nanmean(core, axis=2)
    std = np.nanstd(vals, axis=2)
    count = np.isfinite(vals[..., 0]).sum(axis=2)
    # border: a band in the middle of each of the four strips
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
    bvals = sample_image(N, bx, by).reshape(-1, 3)
    bvals = bvals[np.isfinite(bvals).all(axis=1)]
    border = np.median(bvals, axis=0) if len(bvals) else np.full(3, np.nan)
    if not np.all(np.isfinite(mean)):
        bad = np.argwhere(~np.isfinite(mean).all(axis=-1))[0]
        raise UserError(f"cell (row {bad[0]}, col {bad[1]}) lies outside the white sheet or "
                        "the photo; the white sheet must cover the whole texture")
    return {"mean": mean, "std": std, "count": count, "border": border,
            "stderr": std / np.sqrt(np.maximum(count, 1))[..., None]}


# ----------------------------------------------------------------------------------
# the whole calibration
# ----------------------------------------------------------------------------------
def calibrate(white_path, bare_path, scene, *, decode: str = "superpixel",
              inner_fraction: float = 0.6) -> dict:
    """Run the calibration (module doc) and return everything it found, in memory.

    ``scene``: a scene file, a loaded scene or a :class:`crystalbox.calibrate.photo_scene.PhotoScene`
    (its texture layout is what the photos are searched for; a scene loaded from a file is also
    written back with the recoloured texture)."""
    from .. import __version__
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
    Nf = np.nan_to_num(N, nan=0.0).astype(np.float32)
    mapping, diag = locate_texture(Nf, wf["valid"], layout, where=str(bare_path))
    # the sheet, found around the texture's outline; only it is balanced and measured
    wa = find_sheet(white, wf, texture_mask(flat.shape[:2], texture_outline_px(mapping, layout)))
    valid = wa["valid"]
    N = np.where(valid[..., None], N, np.nan)
    bare_clip = bare.clipped & valid
    # pixels per cell, for the sampling density
    cx, cy = mapping(*layout.cell_centers_mm()[layout.rows // 2, layout.cols // 2])
    ex, ey = mapping(*(layout.cell_centers_mm()[layout.rows // 2, layout.cols // 2]
                       + [layout.cell_mm, 0]))
    px_per_cell = float(np.hypot(ex - cx, ey - cy))
    if px_per_cell < 6:
        raise UserError(f"the cells are only {px_per_cell:.1f} pixels wide in the decoded "
                        "photo; move closer or use a longer lens (at least 6)",
                        file=str(bare_path))
    cells = measure_cells(N.astype(np.float32), mapping, layout, inner_fraction=inner_fraction,
                          px_per_cell=px_per_cell)
    # cells touching clipped pixels
    if bare_clip.any():
        x, y = bare.to_full(*np.nonzero(bare_clip)[::-1])
        raise UserError(f"the bare texture shot is clipped ({bare_clip.sum()} pixels at the "
                        f"white level, e.g. x={int(x[0])}, y={int(y[0])})", file=str(bare_path))
    neutral = wa["neutral"]
    b = cells["mean"]
    T, cm, matrix_source = colo.camera_to_xyz(
        white.dng_color, neutral,
        fallback_fit=(b.reshape(-1, 3), linear_srgb_to_xyz(layout.colors).reshape(-1, 3)))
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
                  "count": cells["count"], "xyz_d65": xyz, "linear_srgb": srgb},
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
        srgb = np.clip(c["linear_srgb"], 0.0, 1.0)
        border = tuple(float(x) for x in np.clip(result["border"]["linear_srgb"], 0, 1))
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
            "cells": [
                {"row": r, "col": k,
                 "balanced_camera_rgb": c["balanced_camera_rgb"][r, k].tolist(),
                 "std": c["std"][r, k].tolist(), "stderr": c["stderr"][r, k].tolist(),
                 "samples": int(c["count"][r, k]),
                 "xyz_d65": c["xyz_d65"][r, k].tolist(),
                 "linear_srgb": c["linear_srgb"][r, k].tolist(),
                 "virtual_linear_srgb_before": layout.colors[r, k].tolist()}
                for r in range(layout.rows) for k in range(layout.cols)],
            "border": {"balanced_camera_rgb": result["border"]["balanced_camera_rgb"].tolist(),
                       "linear_srgb": result["border"]["linear_srgb"].tolist()},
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
