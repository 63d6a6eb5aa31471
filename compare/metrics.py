"""Difference maps and per-region metrics between a photo and a render (linear sRGB, D65).

* ``delta_e_2000``: CIEDE2000 (Sharma, Wu & Dalal 2005) per pixel, colour-science's
  ``delta_E(..., method="CIE 2000")`` on CIELAB (D65 white, the white sheet = Y 1).
* ``ssim_map``: the structural-similarity map (Wang et al. 2004), scikit-image's
  ``structural_similarity(..., channel_axis=-1, full=True)`` on sRGB-encoded values,
  averaged over the channels.
* ``flip_map``: NVIDIA's FLIP (Andersson et al. 2020), LDR, from ``flip_evaluator`` on
  sRGB-encoded values clipped to [0, 1].
* ``signed_difference``: photo minus render per linear channel.
"""
from __future__ import annotations

import numpy as np

#: CIE D65 white point (xy), 2-degree observer
D65_XY = np.array([0.3127, 0.3290])
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])
SRGB_TO_XYZ = np.linalg.inv(XYZ_TO_SRGB)


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 transfer function, clipped to [0, 1]."""
    x = np.clip(np.asarray(linear, float), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def lab_from_linear_srgb(rgb: np.ndarray) -> np.ndarray:
    import colour

    xyz = np.asarray(rgb, float) @ SRGB_TO_XYZ.T
    return colour.XYZ_to_Lab(np.clip(xyz, 0.0, None), D65_XY)


def delta_e_2000(photo: np.ndarray, render: np.ndarray) -> np.ndarray:
    import colour

    return colour.delta_E(lab_from_linear_srgb(photo), lab_from_linear_srgb(render),
                          method="CIE 2000")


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
