"""Image error against a converged reference: relative RMSE, mean CIEDE2000, mean FLIP.

All three compare a test image with the reference on the renderer's linear output colour
(linear sRGB, D65, for the CIE 1931 observer; channels 0-2 of the (H, W, 7) image, the
luminance Y is channel 3).

``relative_rmse``
    ``sqrt(mean_{pixels, channels} (x - r)^2) / mean(r)``: the noise-and-bias measure of
    Monte Carlo rendering (it falls as ``1/sqrt(spp)`` for an unbiased estimator).
``mean_delta_e_2000``
    CIEDE2000 (Sharma, Wu & Dalal 2005; :func:`crystalbox.colour.delta_e_2000` on
    :func:`crystalbox.colour.linear_srgb_to_lab`) per pixel on CIELAB, both images
    scaled by the same exposure ``k`` (the reference's 99th-percentile luminance maps to
    Y = 1, the Lab white), averaged over pixels.
``mean_flip``
    NVIDIA FLIP (Andersson et al. 2020, the ``flip-evaluator`` package, LDR, through
    :func:`crystalbox.compare.metrics.flip_map`) on the same exposure, sRGB-encoded and
    clipped to [0, 1], at 67 pixels per degree; averaged over pixels.
"""
from __future__ import annotations

import numpy as np

from ..colour import delta_e_2000, linear_srgb_to_lab

#: the reference's luminance at this percentile maps to Y = 1 for CIEDE2000 and FLIP
EXPOSURE_PERCENTILE = 99.0


def exposure(reference: np.ndarray) -> float:
    """The factor ``k`` that maps the reference's 99th-percentile luminance to 1."""
    y = np.percentile(reference[..., 3], EXPOSURE_PERCENTILE)
    return 1.0 / y if y > 0 else 1.0


def relative_rmse(image: np.ndarray, reference: np.ndarray) -> float:
    """``sqrt(mean (x - r)^2) / mean(r)`` over pixels and the three colour channels."""
    d = np.asarray(image[..., :3], float) - np.asarray(reference[..., :3], float)
    m = float(np.mean(reference[..., :3]))
    return float(np.sqrt(np.mean(d * d)) / m) if m > 0 else float("inf")


def relative_noise(var: np.ndarray | None, reference: np.ndarray) -> float | None:
    """``sqrt(mean var) / mean(r)``: the relative RMS noise of an image whose per-pixel,
    per-channel variance estimate is ``var`` (colour channels), on the scale of
    :func:`relative_rmse`."""
    if var is None:
        return None
    m = float(np.mean(reference[..., :3]))
    return float(np.sqrt(np.mean(var[..., :3])) / m) if m > 0 else float("inf")


def relative_bias(rel_rmse: float, noise: float | None, reference_noise: float | None) -> float:
    """The part of ``rel_rmse`` that noise does not explain (signed square root):
    ``E rmse^2 = bias^2 + noise^2 + noise_ref^2`` for independent image and reference, so
    ``bias = sign(b2) sqrt(|b2|)`` with ``b2 = rmse^2 - noise^2 - noise_ref^2``; a value
    within the noise of zero (either sign) means no detectable bias."""
    b2 = rel_rmse**2 - (noise or 0.0) ** 2 - (reference_noise or 0.0) ** 2
    return float(np.sign(b2) * np.sqrt(abs(b2)))


def bias_z(image: np.ndarray, var: np.ndarray | None, reference: np.ndarray,
           reference_var: np.ndarray | None) -> float | None:
    """z score of the squared bias: per pixel ``b2 = mean_c [(x - r)^2 - var - var_ref]``
    (unbiased for the pixel's squared bias), ``z = mean(b2) / (sd(b2) / sqrt(n))`` over the
    n pixels (independent). |z| > 3: the bias is significant; smaller: not detectable."""
    if var is None or reference_var is None:
        return None
    b2 = (np.asarray(image[..., :3], float) - reference[..., :3]) ** 2 - var[..., :3] \
        - reference_var[..., :3]
    b2 = b2.mean(axis=-1).ravel()
    sd = b2.std(ddof=1)
    return float(b2.mean() / (sd / np.sqrt(b2.size))) if sd > 0 else 0.0


def mean_delta_e_2000(image: np.ndarray, reference: np.ndarray, k: float | None = None) -> float:
    k = exposure(reference) if k is None else k
    return float(np.mean(delta_e_2000(linear_srgb_to_lab(reference[..., :3] * k),
                                      linear_srgb_to_lab(image[..., :3] * k))))


def mean_flip(image: np.ndarray, reference: np.ndarray, k: float | None = None) -> float:
    from ..compare.metrics import flip_map

    k = exposure(reference) if k is None else k
    return float(np.mean(flip_map(reference[..., :3] * k, image[..., :3] * k)))


def all_errors(image: np.ndarray, reference: np.ndarray) -> dict:
    """``{"rel_rmse", "delta_e_2000", "flip"}`` of ``image`` against ``reference``."""
    k = exposure(reference)
    return {"rel_rmse": relative_rmse(image, reference),
            "delta_e_2000": mean_delta_e_2000(image, reference, k),
            "flip": mean_flip(image, reference, k)}


def block_t_statistics(a: np.ndarray, b: np.ndarray, block: int = 4) -> np.ndarray:
    """Two-sample t statistics of ``a - b`` over ``block x block`` pixel blocks.

    ``a`` and ``b`` are two independent renders (different seeds) of per-pixel means;
    in each block, the pixel differences ``d`` are treated as a sample of the difference of
    the two estimators and ``t = mean(d) / (sd(d) / sqrt(n))`` (Student, n - 1 degrees of
    freedom). Under the hypothesis that both kernels estimate the same image, ``t`` has a
    zero-mean distribution in every block; blocks with no variation are skipped.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    H, W = a.shape[:2]
    Hb, Wb = H // block, W // block
    d = (a - b)[:Hb * block, :Wb * block].reshape(Hb, block, Wb, block)
    d = d.transpose(0, 2, 1, 3).reshape(Hb * Wb, block * block)
    sd = d.std(axis=1, ddof=1)
    keep = sd > 0
    return d[keep].mean(axis=1) / (sd[keep] / np.sqrt(block * block))
