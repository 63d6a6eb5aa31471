"""The top strip of a thick wall: both of its edges located together, to sub-pixel precision.

A card wall of thickness ``t`` seen from above shows its cut top as a strip a few pixels
wide, lighter than the wall's (black) inner face on one side and than whatever lies beyond
the box on the other.  Two close edges of opposite sign defeat a one-edge locator: its
search catches either, and its plateaus overlap the other edge.  Here the profile across
the strip is fitted as the blurred image of a bar,

    I_c(d) = a_c (1 - P1) + s_c (P1 - P2) + b_c P2 + g_c (d - d1)(1 - P1) + h_c (d - d2) P2,
    P_k = Phi((d - d_k) / sigma),

per channel ``c``: levels ``a`` (inner face), ``s`` (strip), ``b`` (beyond), shading ramps
``g``, ``h`` on the outer sides (a wall lit at a grazing angle), one Gaussian blur
``sigma``.  The linear coefficients are solved for at every step (variable projection), the
edge positions ``d1``, ``d2`` and ``sigma`` by Levenberg-Marquardt; ``d1`` starts where the
sum of the squared derivative at ``d1`` and ``d1 + w`` is largest (``w``: the strip's width
predicted by the model), so the two edges are told apart by the model's geometry (which
side of the inner edge the outer one lies), not by which is stronger.
"""
from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from ..calibrate.texture_finder import sample_stack


def _basis(d, d1, d2, sig):
    """(N, D, 5) bar-profile basis for per-profile d1, d2, sigma (N,)."""
    P1 = ndtr((d[None, :] - d1[:, None]) / sig[:, None])
    P2 = ndtr((d[None, :] - d2[:, None]) / sig[:, None])
    return np.stack([1 - P1, P1 - P2, P2, (d[None, :] - d1[:, None]) * (1 - P1),
                     (d[None, :] - d2[:, None]) * P2], axis=-1)


def _fit_linear(B, v, m):
    """Per profile least squares of v (N, D, C) on basis B (N, D, K) over mask m (N, D)."""
    Bm = B * m[..., None]
    A = np.einsum("ndk,ndl->nkl", Bm, B) + 1e-9 * np.eye(B.shape[-1])[None]
    rhs = np.einsum("ndk,ndc->nkc", Bm, v)
    coef = np.linalg.solve(A, rhs)
    r = (v - np.einsum("ndk,nkc->ndc", B, coef)) * m[..., None]
    return coef, r


def _resolved_channels(img: np.ndarray) -> np.ndarray:
    """The channels that resolve a strip a few pixels wide: green alone of an RGB image.

    A Bayer sensor samples red and blue every other row and column, so a demosaicked
    strip 2-4 px wide is undersampled there and its red and blue edges move with the
    strip's phase against the mosaic (measured on the photo simulator's demosaicked
    DNGs: a strip along the rows 0.4 px too wide, the outer edges of the side walls'
    strips 0.07 px out); green, sampled on a quincunx, halves both.  The strip is a
    cut card edge, grey against a dark inside and beyond, so green sees its contrast.
    """
    img = np.asarray(img)
    return img[..., 1:2] if img.ndim == 3 and img.shape[2] == 3 else img


def sample_strips(img: np.ndarray, inner_px: np.ndarray, outer_px: np.ndarray, reach: float,
                  *, noise: float | None = None, half_width: float = 4.0, step: float = 0.25,
                  strip: int = 3):
    """Both edges of a strip along profiles across it.

    ``inner_px``, ``outer_px`` (N, 2): the predicted image points of the strip's inner and
    outer edge at the same place along the wall; the inner edge is searched within
    ``reach`` px of its prediction.  Every profile is the mean of ``2 strip + 1`` parallel
    ones a pixel apart.  Returns ``(inner (N, 2), outer (N, 2), ok (N,))``; ``ok`` needs the
    strip's contrast against both sides above 6 x the fit's residual and 3 x ``noise``,
    a blur between 0.3 and 4 px, and a width within half (or 1 px) of the predicted one.
    """
    inner_px = np.asarray(inner_px, float)
    outer_px = np.asarray(outer_px, float)
    N = len(inner_px)
    if N == 0:
        return inner_px, outer_px, np.zeros(0, bool)
    # the profile direction: across the inner edge, towards the outer one
    ax = outer_px - inner_px
    tang = np.gradient(inner_px, axis=0) if N > 1 else np.array([[1.0, 0.0]])
    tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-12)
    n = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
    w = (ax * n).sum(1)
    n = np.where(w[:, None] < 0, -n, n)
    w = np.abs(w)
    h = float(half_width)
    d = np.arange(-reach - h, w.max() + reach + h + 1e-9, step)
    along = np.arange(-strip, strip + 1, dtype=float)
    P = (inner_px[:, None, None, :] + d[None, :, None, None] * n[:, None, None, :]
         + along[None, None, :, None] * tang[:, None, None, :])
    v = sample_stack(_resolved_channels(img), P, linear=True).mean(axis=2)  # (N, D, C)
    # search: the pair of edges (d1, d1 + w) with the most squared derivative
    e = (np.gradient(v, step, axis=1) ** 2).sum(-1)
    cand = np.arange(-reach, reach + 1e-9, step)
    i1 = np.clip(np.round((cand[None, :] - d[0]) / step).astype(int), 0, len(d) - 1)
    i2 = np.clip(np.round((cand[None, :] + w[:, None] - d[0]) / step).astype(int), 0, len(d) - 1)
    score = np.take_along_axis(e, i1, 1) + np.take_along_axis(e, i2, 1)
    d1 = cand[np.argmax(score, axis=1)]
    d2 = d1 + w
    sig = np.full(N, 1.0)
    m = ((d[None, :] >= d1[:, None] - h) & (d[None, :] <= d2[:, None] + h)).astype(float)

    def cost(d1, d2, sig):
        _, r = _fit_linear(_basis(d, d1, d2, sig), v, m)
        return r.reshape(N, -1)

    lam = np.full(N, 1e-2)
    r = cost(d1, d2, sig)
    c0 = (r ** 2).sum(1)
    for _ in range(15):
        p = np.stack([d1, d2, sig], 1)
        J = np.empty(r.shape + (3,))
        for k, eps in enumerate((1e-3, 1e-3, 1e-3)):
            q = p.copy()
            q[:, k] += eps
            J[..., k] = (cost(q[:, 0], q[:, 1], q[:, 2]) - r) / eps
        JtJ = np.einsum("nik,nil->nkl", J, J)
        g = np.einsum("nik,ni->nk", J, r)
        A = JtJ + lam[:, None, None] * (np.einsum("nkk->nk", JtJ)[:, :, None] * np.eye(3)[None]
                                        + 1e-9 * np.eye(3)[None])
        dp = -np.linalg.solve(A, g[..., None])[..., 0]
        q = p + dp
        q[:, 2] = np.clip(q[:, 2], 0.3, 4.0)
        q[:, 1] = np.maximum(q[:, 1], q[:, 0] + 0.5)
        rn = cost(q[:, 0], q[:, 1], q[:, 2])
        cn = (rn ** 2).sum(1)
        better = cn < c0
        d1 = np.where(better, q[:, 0], d1)
        d2 = np.where(better, q[:, 1], d2)
        sig = np.where(better, q[:, 2], sig)
        r = np.where(better[:, None], rn, r)
        c0 = np.where(better, cn, c0)
        lam = np.where(better, lam * 0.3, lam * 10)
        if np.abs(np.where(better[:, None], dp, 0)).max(initial=0) < 1e-4:
            break
    coef, r3 = _fit_linear(_basis(d, d1, d2, sig), v, m)
    a, s, b = coef[:, 0], coef[:, 1], coef[:, 2]
    rms = np.sqrt((r3 ** 2).sum((1, 2)) / np.maximum(m.sum(1), 1))
    c1 = np.linalg.norm(s - a, axis=1)
    c2 = np.linalg.norm(s - b, axis=1)
    ok = (np.abs(d1) < reach) & (sig > 0.3) & (sig < 4.0)
    ok &= np.abs((d2 - d1) - w) < np.maximum(0.5 * w, 1.0)
    ok &= (np.minimum(c1, c2) > 6 * rms)
    if noise is not None:
        ok &= np.minimum(c1, c2) > 3 * noise
    ok &= np.isfinite(d1) & np.isfinite(d2)
    return inner_px + d1[:, None] * n, inner_px + d2[:, None] * n, ok
