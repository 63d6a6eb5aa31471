"""The white sheet: the flat field, where the sheet is, and the white balance it gives.

A white-sheet shot shows more than the sheet: the black box, and in a real room a lamp-lit
table, a wall, the lamp itself. Only the sheet may set the white balance, so it is found, not
assumed (:func:`find_sheet`):

1. :func:`white_flat`: the shot smoothed (Gaussian, σ = 5 px) is the flat field; pixels above
   12 % of its 99th percentile are the region where a bare-shot pixel can be balanced at all
   (the sheet, but also any lit surroundings). The texture is searched for in that region.
2. Once the texture is found in the bare shot, its outline, mapped into the white shot, is
   sheet by construction (the white shot is the same paper in the same place). The sheet is
   the connected region around it of the same chromaticity (within ``chroma_tol``) and of a
   brightness not far below the texture area's (the sheet's edge against the black floor is
   a step of ten times or more; a lamp-lit table differs in colour).
3. The neutral (camera RGB of the sheet, G = 1) is the median channel ratio over the texture's
   outline alone; the sheet's margin around it gives a second value, which must agree.

Refusals and warnings: the sheet clipped (only the sheet's pixels count; a lamp in the frame
may clip), too little of the frame sheet, the texture not all on the sheet, the margin's
neutral disagreeing with the texture area's, and a neutral more than :data:`AS_SHOT_BOUND`
from the DNG's ``AsShotNeutral`` (a warning: the camera's white balance is its own estimate
or a preset, and may be off by design; both values are reported).
"""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from .photo import Photo

#: largest relative difference of the R/G or B/G ratio between the sheet's neutral and the
#: DNG's AsShotNeutral before calibrate warns (a camera's auto white balance under one lamp
#: is typically within a few per cent; a preset for another light is off by 10-40 %)
AS_SHOT_BOUND = 0.05
#: largest relative difference between the neutral of the texture area and of the sheet's
#: margin (the same paper, so only stray light or a wrong sheet makes them differ)
MARGIN_BOUND = 0.01
#: the sheet must be at least this fraction of the frame
MIN_SHEET_FRACTION = 0.02


def white_flat(white: Photo, *, flat_sigma_px: float = 5.0) -> dict:
    """The smoothed white shot (the flat field) and where it is bright enough to divide by."""
    from scipy.ndimage import gaussian_filter

    rgb = white.rgb.astype(np.float64)
    hi = np.percentile(rgb.mean(axis=-1), 99.0)
    if hi <= 0.02:
        raise UserError(f"the white sheet is far too dark (99th percentile {hi:.4f} of the "
                        "range); expose so the sheet reaches 30-80 % of the range",
                        file=white.path)
    smooth = np.stack([gaussian_filter(rgb[..., k], flat_sigma_px, mode="nearest")
                       for k in range(3)], -1)
    lum_s = smooth.mean(axis=-1)
    valid = lum_s > 0.12 * np.percentile(lum_s, 99.0)
    return {"flat": smooth, "valid": valid, "flat_sigma_px": flat_sigma_px}


def _ratios(rgb: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([rgb[..., 0] / rgb[..., 1], rgb[..., 2] / rgb[..., 1]], -1)


def find_sheet(white: Photo, flat: dict, texture_mask: np.ndarray, *,
               max_clipped_fraction: float = 1e-4, chroma_tol: float = 0.04) -> dict:
    """The sheet in the white shot, its neutral and its checks (module doc).

    ``flat``: :func:`white_flat`'s result; ``texture_mask``: (H, W) bool, the image pixels
    inside the texture's outline as found in the bare shot. Returns ``valid`` (the sheet:
    where the bare shot can be balanced), ``neutral`` (G = 1), the diagnostics reported in
    ``white_balance.json`` and a list of ``warnings``.
    """
    import cv2

    from scipy.ndimage import gaussian_filter

    smooth = flat["flat"]
    H, W = texture_mask.shape
    # the sheet's outline from the lightly smoothed shot: the flat field's blur would mix the
    # floor or a table into the sheet's edge; the texture's edge band, where the flat mixes,
    # does not judge the sheet's colour or coverage either
    seg = np.stack([gaussian_filter(white.rgb[..., k].astype(np.float64), 1.5, mode="nearest")
                    for k in range(3)], -1)
    lum = seg.mean(axis=-1)
    band = int(np.ceil(2 * flat["flat_sigma_px"])) * 2 + 1
    core_mask = cv2.erode(texture_mask.astype(np.uint8), np.ones((band, band), np.uint8)
                          ).astype(bool)
    if core_mask.sum() >= 50:
        texture_mask = core_mask
    T = texture_mask & flat["valid"]
    if T.sum() < 50:
        raise UserError("the texture's outline, mapped into the white shot, covers almost "
                        f"no lit pixels ({int(T.sum())}); is the sheet where the texture was?",
                        file=white.path)
    ratio = _ratios(seg)
    c0 = np.median(ratio[T], axis=0)
    level = np.percentile(lum[T], 5)
    cand = ((lum > 0.35 * level)
            & (np.abs(ratio[..., 0] / c0[0] - 1) < chroma_tol)
            & (np.abs(ratio[..., 1] / c0[1] - 1) < chroma_tol))
    n, labels = cv2.connectedComponents(cand.astype(np.uint8), connectivity=8)
    overlap = np.bincount(labels[T], minlength=n)
    overlap[0] = 0
    k = int(np.argmax(overlap))
    sheet = labels == k
    # the sheet is one piece of paper: fill its holes (print-through, dust, a shadow)
    contours, _ = cv2.findContours(sheet.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    filled = np.zeros((H, W), np.uint8)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    sheet = filled.astype(bool) & flat["valid"]
    warnings: list[str] = []
    frac = float(sheet.mean())
    if frac < MIN_SHEET_FRACTION:
        raise UserError(f"only {100 * frac:.1f} % of the white shot is sheet (at least "
                        f"{100 * MIN_SHEET_FRACTION:.0f} % is needed); fill more of the frame "
                        "with the sheet", file=white.path)
    covered = float((sheet & texture_mask).sum() / max(texture_mask.sum(), 1))
    if covered < 0.98:
        warnings.append(f"the sheet covers only {100 * covered:.1f} % of the texture's outline "
                        "in the white shot; cells outside it are not measured")
    clipped = white.clipped & sheet
    cfrac = float(clipped.sum() / max(sheet.sum(), 1))
    if cfrac > max_clipped_fraction:
        x, y = white.to_full(*np.nonzero(clipped)[::-1])
        raise UserError(f"the white sheet is clipped: {int(clipped.sum())} pixels "
                        f"({100 * cfrac:.2f} % of the sheet) reach the white level, e.g. at "
                        f"x={int(x[0])}, y={int(y[0])} "
                        "(full-resolution pixels); shoot it with less exposure",
                        file=white.path)
    inner = T & sheet
    ratio = _ratios(smooth)
    neutral = np.array([np.median(ratio[..., 0][inner]), 1.0, np.median(ratio[..., 1][inner])])
    margin = cv2.erode(sheet.astype(np.uint8), np.ones((band, band), np.uint8)).astype(bool) \
        & ~cv2.dilate(texture_mask.astype(np.uint8), np.ones((2 * band, 2 * band), np.uint8)
                      ).astype(bool)
    neutral_margin = None
    if margin.sum() >= 200:
        neutral_margin = np.array([np.median(ratio[..., 0][margin]), 1.0,
                                   np.median(ratio[..., 1][margin])])
        d = float(np.max(np.abs(neutral_margin / neutral - 1)))
        if d > MARGIN_BOUND:
            warnings.append(f"the sheet's margin and the texture area give neutrals "
                            f"{100 * d:.1f} % apart (R/G, B/G {neutral_margin[0]:.4f}, "
                            f"{neutral_margin[2]:.4f} against {neutral[0]:.4f}, "
                            f"{neutral[2]:.4f}); stray coloured light on the sheet?")
    as_shot = None
    as_shot_diff = None
    if white.as_shot_neutral is not None:
        a = np.asarray(white.as_shot_neutral, float)
        if a.shape == (3,) and np.all(a > 0):
            as_shot = a / a[1]
            as_shot_diff = float(np.max(np.abs(neutral / as_shot - 1)))
            if as_shot_diff > AS_SHOT_BOUND:
                warnings.append(
                    f"the sheet's neutral (R/G {neutral[0]:.4f}, B/G {neutral[2]:.4f}) and the "
                    f"DNG's AsShotNeutral (R/G {as_shot[0]:.4f}, B/G {as_shot[2]:.4f}) differ "
                    f"by {100 * as_shot_diff:.1f} % (bound {100 * AS_SHOT_BOUND:.0f} %): the "
                    "camera's white balance was a preset or its own estimate, or the sheet "
                    "is not what was found; check white_balance.json's sheet figures")
    bright = lum > 0.12 * np.percentile(lum, 99.0)
    return {
        "valid": sheet, "neutral": neutral,
        "neutral_margin": neutral_margin,
        "as_shot_neutral": as_shot, "as_shot_relative_difference": as_shot_diff,
        "sheet_fraction_of_frame": frac,
        "lit_not_sheet_fraction_of_frame": float((bright & ~sheet).mean()),
        "texture_on_sheet_fraction": covered,
        "clipped_fraction": cfrac,
        "sheet_level": float(np.median(smooth[..., 1][inner])),
        "warnings": warnings,
    }


def texture_mask(shape, outline_px: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels inside a closed outline (N, 2) of image points."""
    import cv2

    m = np.zeros(shape, np.uint8)
    pts = np.round(np.asarray(outline_px, float) * 16).astype(np.int32)  # 4 fractional bits
    ok = np.isfinite(outline_px).all(axis=1)
    cv2.fillPoly(m, [pts[ok]], 1, lineType=cv2.LINE_8, shift=4)
    return m.astype(bool)
