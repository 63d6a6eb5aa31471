"""The white sheet: the flat field and the white balance from the white-sheet photo."""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from .photo import Photo


def analyse_white(white: Photo, *, max_clipped_fraction: float = 1e-4,
                  flat_sigma_px: float = 5.0) -> dict:
    """Flat field and white balance from the white-sheet photo."""
    from scipy.ndimage import gaussian_filter

    rgb = white.rgb.astype(np.float64)
    lum = rgb.mean(axis=-1)
    hi = np.percentile(lum, 99.0)
    if hi <= 0.02:
        raise UserError(f"the white sheet is far too dark (99th percentile {hi:.4f} of the "
                        "range); expose so the sheet reaches 30-80 % of the range",
                        file=white.path)
    sheet = lum > 0.12 * hi
    clipped = white.clipped & sheet
    frac = clipped.sum() / max(sheet.sum(), 1)
    if frac > max_clipped_fraction:
        x, y = white.to_full(*np.nonzero(clipped)[::-1])
        raise UserError(f"the white sheet is clipped: {clipped.sum()} pixels "
                        f"({100 * frac:.2f} % of the sheet) reach the white level, e.g. at "
                        f"x={int(x[0])}, y={int(y[0])} "
                        "(full-resolution pixels); shoot it with less exposure",
                        file=white.path)
    smooth = np.stack([gaussian_filter(rgb[..., k], flat_sigma_px, mode="nearest") for k in range(3)], -1)
    lum_s = smooth.mean(axis=-1)
    valid = lum_s > 0.12 * np.percentile(lum_s, 99.0)
    g = smooth[..., 1][valid]
    neutral = np.array([np.median(smooth[..., 0][valid] / g), 1.0,
                        np.median(smooth[..., 2][valid] / g)])
    return {"flat": smooth, "valid": valid, "neutral": neutral, "clipped_fraction": float(frac),
            "sheet_level": float(np.median(smooth[..., 1][valid]))}
