"""Camera colour: DNG colour matrices, white balance, camera RGB -> XYZ (D65).

DNG conventions (Adobe DNG Specification 1.4, chapter 6 "Mapping Camera Color Space to
CIE XYZ Space"):

* ``ColorMatrix`` maps CIE XYZ (under its ``CalibrationIlluminant``) to the camera's raw
  RGB: ``camera = CM @ XYZ``; for two matrices, the one used is interpolated linearly in
  inverse correlated colour temperature between the two illuminants' CCTs, at the CCT of
  the scene's white (found iteratively from the camera neutral);
* the camera neutral ``n`` is the raw RGB of a white surface (``AsShotNeutral``).

What calibrate produces is the *balanced* camera RGB ``b = camera / n`` (the white sheet
is (1, 1, 1)) and the 3x3 ``T`` with ``XYZ_D65 = T @ b``::

    W   = inv(CM) @ n,  normalised to Y = 1       (the scene white in XYZ)
    T   = CAT_Bradford(W -> D65) @ inv(CM) @ diag(n) / Y(inv(CM) @ n)

so that ``T @ (1, 1, 1)`` is the D65 white with Y = 1 (:data:`crystalbox.colour.D65_XYZ`,
the white of the renderer's XYZ -> sRGB matrix) -- the sheet becomes the renderer's white,
as the paper's white balance on a white sheet intends (§4.3.3). The colorimetry itself
(Bradford, McCamy's CCT, CIELAB, ΔE, the sRGB matrices) is :mod:`crystalbox.colour`.
"""
from __future__ import annotations

import numpy as np

from ..colour import D65_XYZ, cct, chromatic_adaptation_matrix

#: CCT (K) of the DNG calibration illuminants used here (EXIF LightSource codes).
LIGHT_SOURCE_CCT = {17: 2856.0, 21: 6504.0, 23: 5003.0, 20: 5503.0, 22: 7504.0}
LIGHT_SOURCE_NAME = {17: "A", 21: "D65", 23: "D50", 20: "D55", 22: "D75"}
LIGHT_SOURCE_CODE = {v: k for k, v in LIGHT_SOURCE_NAME.items()}


def interpolate_color_matrix(matrices: list[tuple[int, np.ndarray]], neutral) -> np.ndarray:
    """The ColorMatrix for a scene white ``neutral`` (DNG spec: linear in 1/CCT)."""
    if len(matrices) == 1:
        return np.asarray(matrices[0][1], dtype=float)
    (i1, m1), (i2, m2) = sorted(matrices[:2], key=lambda im: LIGHT_SOURCE_CCT.get(im[0], 5000))
    t1, t2 = LIGHT_SOURCE_CCT.get(i1, 5000.0), LIGHT_SOURCE_CCT.get(i2, 5000.0)
    if t1 == t2:
        return np.asarray(m1, dtype=float)
    n = np.asarray(neutral, dtype=float)
    cm = 0.5 * (np.asarray(m1) + np.asarray(m2))
    for _ in range(8):
        white = np.linalg.solve(cm, n)
        t = np.clip(cct(white), t1, t2)
        w = (1 / t - 1 / t2) / (1 / t1 - 1 / t2)
        cm = w * np.asarray(m1) + (1 - w) * np.asarray(m2)
    return cm


def camera_to_xyz_d65(color_matrix, neutral) -> np.ndarray:
    """``T`` with ``XYZ_D65 = T @ balanced_camera_rgb`` (see module doc)."""
    cm = np.asarray(color_matrix, dtype=float)
    n = np.asarray(neutral, dtype=float)
    inv = np.linalg.inv(cm)
    w = inv @ n
    return chromatic_adaptation_matrix(w / w[1], D65_XYZ) @ inv @ np.diag(n) / w[1]


def fit_color_matrix(camera_rgb, xyz, white_camera, white_xyz) -> np.ndarray:
    """Least-squares DNG ``ColorMatrix`` (XYZ -> camera) from training colours.

    Fits ``B`` (camera -> XYZ) minimising ``Σ |B c_i - X_i|²`` with the white held exactly
    (``B c_w = X_w``, a Lagrange-constrained least squares), and returns ``inv(B)`` scaled
    so that the white maps to a camera neutral with maximum 1 (the DNG normalisation).
    """
    C = np.asarray(camera_rgb, dtype=float).reshape(-1, 3)
    X = np.asarray(xyz, dtype=float).reshape(-1, 3)
    cw = np.asarray(white_camera, dtype=float)
    xw = np.asarray(white_xyz, dtype=float)
    # per output row k: minimise |C b_k - X_k|² s.t. cw . b_k = xw_k
    A = C.T @ C
    top = np.block([[2 * A, cw[:, None]], [cw[None, :], np.zeros((1, 1))]])
    B = np.empty((3, 3))
    for k in range(3):
        rhs = np.concatenate([2 * C.T @ X[:, k], [xw[k]]])
        B[k] = np.linalg.solve(top, rhs)[:3]
    cm = np.linalg.inv(B)
    cm /= (cm @ (xw / xw[1])).max()
    return cm
