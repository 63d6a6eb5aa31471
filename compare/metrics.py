"""Difference maps and per-region metrics between a photo and a render (linear sRGB, D65).

* ``delta_e_2000``: CIEDE2000 (Sharma, Wu & Dalal 2005) per pixel,
  :func:`crystalbox.colour.delta_e_2000` on CIELAB (:func:`crystalbox.colour.linear_srgb_to_lab`:
  D65 white, the white sheet = Y 1).
* ``ssim_map``: the structural-similarity map (Wang et al. 2004), scikit-image's
  ``structural_similarity(..., channel_axis=-1, full=True)`` on sRGB-encoded values,
  averaged over the channels.
* ``flip_map``: NVIDIA's FLIP (Andersson et al. 2020), LDR, from ``flip_evaluator`` on
  sRGB-encoded values clipped to [0, 1].
* ``signed_difference``: photo minus render per linear channel.
"""
from __future__ import annotations

import numpy as np

from ..colour import srgb_encode


def ssim_map(photo: np.ndarray, render: np.ndarray) -> np.ndarray:
    from skimage.metrics import structural_similarity

    _, S = structural_similarity(srgb_encode(render), srgb_encode(photo), data_range=1.0,
                                 channel_axis=-1, full=True, gaussian_weights=True, sigma=1.5,
                                 use_sample_covariance=False)
    return S.mean(axis=-1)


def flip_map(photo: np.ndarray, render: np.ndarray, ppd: float = 67.0) -> np.ndarray:
    import flip_evaluator

    err, _, _ = flip_evaluator.evaluate(srgb_encode(render).astype(np.float32),
                                        srgb_encode(photo).astype(np.float32), "LDR",
                                        inputsRGB=True, applyMagma=False,
                                        parameters={"ppd": float(ppd)})
    err = np.asarray(err, float)
    return err[..., 0] if err.ndim == 3 else err


def region_stats(maps: dict, labels: np.ndarray, regions: dict, valid: np.ndarray) -> dict:
    """Per region (and 'side faces' / 'all faces' aggregates): pixel count, ΔE2000
    median / mean / 95th percentile, mean SSIM, mean FLIP, mean signed difference."""
    out = {}
    groups = {lab: (labels == lab) for lab in regions}
    faces = [lab for lab, r in regions.items() if r["kind"] == "face"]
    side = [lab for lab in faces if regions[lab]["face"] not in ("top", "bottom")]
    if side:
        groups["side faces"] = np.isin(labels, side)
    if faces:
        groups["all faces"] = np.isin(labels, faces)
    for key, mask in groups.items():
        m = mask & valid
        n = int(m.sum())
        name = regions[key]["name"] if key in regions else key
        if n == 0:
            continue
        de = maps["delta_e_2000"][m]
        out[name] = {
            "kind": regions[key]["kind"] if key in regions else "group",
            "label": int(key) if key in regions else None,
            "pixels": n,
            "delta_e_2000": {"median": float(np.median(de)), "mean": float(de.mean()),
                             "p95": float(np.percentile(de, 95))},
            "ssim_mean": float(maps["ssim"][m].mean()),
            "flip_mean": float(maps["flip"][m].mean()),
            "signed_difference_mean": maps["signed_difference"][m].mean(0).tolist(),
        }
    return out
