"""Camera colour: the DNG colour model, white balance, camera RGB -> XYZ (D65).

The camera's colour description (:class:`DngColor`) follows the Adobe DNG Specification
(1.4 and 1.6), chapter 6 "Mapping Camera Color Space to CIE XYZ Space":

* ``ColorMatrix1/2`` (``CM``) map CIE XYZ under ``CalibrationIlluminant1/2`` to reference
  camera space; ``CameraCalibration1/2`` (``CC``, identity when absent) map reference
  camera space to this individual camera's; ``AnalogBalance`` (``AB``, identity when absent)
  is the gain applied before digitising. So ``XYZtoCamera = AB @ CC @ CM``.
* With two calibration illuminants, ``CM``, ``CC`` and ``FM`` are each interpolated
  linearly in inverse correlated colour temperature: weight ``g = (1/T - 1/T2) /
  (1/T1 - 1/T2)`` on the first (clamped to [0, 1]), at the CCT ``T`` of the scene white.
  That white depends on the matrix, so it is found iteratively from the camera neutral:
  ``XYZ_white = inv(XYZtoCamera(g)) @ neutral``, its CCT (Robertson's method,
  :func:`crystalbox.colour.cct`, within 1 K of the Planckian locus from A to D65), a new
  ``g``, until ``g`` settles.
* Without ``ForwardMatrix``: ``CameraToXYZ = inv(XYZtoCamera)``; the scene white is adapted
  to the output white (Bradford).
* With ``ForwardMatrix1/2`` (``FM``, camera -> XYZ D50 for white-balanced data)::

      ReferenceNeutral = inv(AB @ CC) @ CameraNeutral
      D                = inv(diag(ReferenceNeutral))
      CameraToXYZ_D50  = FM @ D @ inv(AB @ CC)

  ``FM @ (1, 1, 1)`` is the D50 white; it is adapted to D65 (Bradford) from that white.

What calibrate produces is the *balanced* camera RGB ``b = camera / n`` (``n`` the camera
neutral: the white sheet is (1, 1, 1)) and the 3x3 ``T`` with ``XYZ_D65 = T @ b``, scaled so
that ``T @ (1, 1, 1)`` is the D65 white with Y = 1 (:data:`crystalbox.colour.D65_XYZ`, the
white of the renderer's XYZ -> sRGB matrix) -- the sheet becomes the renderer's white, as
the paper's white balance on a white sheet intends (§4.3.3). For the ColorMatrix path::

    W   = inv(M) @ n,  normalised to Y = 1       (the scene white in XYZ; M = AB CC CM)
    T   = CAT_Bradford(W -> D65) @ inv(M) @ diag(n) / Y(inv(M) @ n)

(:func:`camera_to_xyz_d65`), and for the ForwardMatrix path
``T = CAT_Bradford(W50 -> D65) @ CameraToXYZ_D50 @ diag(n) / Y(W50)`` with
``W50 = FM @ (1, 1, 1)``.

Sources, first of (:func:`camera_to_xyz`, recorded in ``camera_to_xyz.source``):

1. the DNG's own tags;
2. LibRaw's matrix for the camera model (``rawpy``'s ``rgb_xyz_matrix``: LibRaw's
   ``adobe_coeff`` table, the Adobe DNG Converter's ColorMatrix for D65), for RAW files
   without DNG colour tags (CR2, NEF, ...). For a DNG, rawpy returns that table's entry
   for the make and model, not the file's tags, or zeros for a camera it does not know;
3. a fit of balanced camera RGB -> XYZ to known colours (the texture's nominal colours),
   the white held (:func:`fit_color_matrix`).

The colorimetry itself (Bradford, the CCT, CIELAB, ΔE, the sRGB matrices) is
:mod:`crystalbox.colour`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..colour import D65_XYZ, cct, chromatic_adaptation_matrix
from ..errors import UserError

#: CCT (K) of the EXIF / DNG LightSource codes (EXIF 2.3 table "LightSource"; DNG spec,
#: CalibrationIlluminant). CIE illuminants at their own CCT (A 2856 K, B 4874 K, C 6774 K,
#: D50..D75); fluorescents at the middle of the EXIF range of their class; the generic
#: names at the nominal temperature of the class (daylight, fine weather and flash 5500 K,
#: cloudy 6500 K, shade 7500 K, tungsten as A, ISO 7589 studio tungsten 3200 K).
LIGHT_SOURCE_CCT = {
    1: 5500.0, 2: 4150.0, 3: 2856.0, 4: 5500.0, 9: 5500.0, 10: 6500.0, 11: 7500.0,
    12: 6400.0, 13: 5050.0, 14: 4150.0, 15: 3450.0, 16: 2925.0,
    17: 2856.0, 18: 4874.0, 19: 6774.0, 20: 5503.0, 21: 6504.0, 22: 7504.0, 23: 5003.0,
    24: 3200.0,
}
LIGHT_SOURCE_NAME = {
    1: "daylight", 2: "fluorescent", 3: "tungsten", 4: "flash", 9: "fine weather",
    10: "cloudy", 11: "shade", 12: "daylight fluorescent", 13: "day white fluorescent",
    14: "cool white fluorescent", 15: "white fluorescent", 16: "warm white fluorescent",
    17: "A", 18: "B", 19: "C", 20: "D55", 21: "D65", 22: "D75", 23: "D50",
    24: "ISO studio tungsten",
}
LIGHT_SOURCE_CODE = {v: k for k, v in LIGHT_SOURCE_NAME.items()}
#: the scene white's CCT: Robertson's method, within 1 K of the Planckian locus from A to D65
#: (McCamy's cubic is up to 10 K off between them, a weight error of 0.004 at 3500 K)
CCT_METHOD = "Robertson 1968"


@dataclass
class DngColor:
    """A camera's colour description (module doc), one entry per calibration illuminant.

    ``color_matrices`` (XYZ -> camera) is never empty; ``forward_matrices`` and
    ``camera_calibrations`` are empty or one per illuminant. ``source`` is ``"DNG"`` (the
    file's tags) or ``"LibRaw"`` (rawpy's ``rgb_xyz_matrix``, D65).
    """

    calibration_illuminants: list            # EXIF LightSource codes
    color_matrices: list                     # 3x3 XYZ -> reference camera
    forward_matrices: list = field(default_factory=list)     # 3x3 balanced camera -> XYZ D50
    camera_calibrations: list = field(default_factory=list)  # 3x3 reference -> this camera
    analog_balance: np.ndarray | None = None                 # (3,)
    as_shot_neutral: np.ndarray | None = None                # (3,) camera RGB of the white
    as_shot_white_xy: np.ndarray | None = None               # (2,) chromaticity of the white
    source: str = "DNG"

    def to_dict(self) -> dict:
        def mats(ms):
            return [np.asarray(m, float).tolist() for m in ms]

        return {"source": self.source,
                "calibration_illuminants": [int(i) for i in self.calibration_illuminants],
                "color_matrices": mats(self.color_matrices),
                "forward_matrices": mats(self.forward_matrices),
                "camera_calibrations": mats(self.camera_calibrations),
                "analog_balance": None if self.analog_balance is None
                else np.asarray(self.analog_balance, float).tolist(),
                "as_shot_neutral": None if self.as_shot_neutral is None
                else np.asarray(self.as_shot_neutral, float).tolist(),
                "as_shot_white_xy": None if self.as_shot_white_xy is None
                else np.asarray(self.as_shot_white_xy, float).tolist()}

    # -- the spec's interpolation ---------------------------------------------------------
    def _known(self) -> list[int]:
        """Indices of the illuminants used: both when both CCTs are known and differ."""
        idx = [k for k, c in enumerate(self.calibration_illuminants)
               if c in LIGHT_SOURCE_CCT][:2]
        if len(idx) == 2 and LIGHT_SOURCE_CCT[self.calibration_illuminants[idx[0]]] == \
                LIGHT_SOURCE_CCT[self.calibration_illuminants[idx[1]]]:
            idx = idx[:1]
        return idx or [0]

    def _at(self, mats: list, weights: dict) -> np.ndarray | None:
        if not mats:
            return None
        return sum(w * np.asarray(mats[k], float) for k, w in weights.items())

    def analog_calibration(self, weights: dict) -> np.ndarray:
        """``AB @ CC`` at illuminant weights ``{index: weight}`` (identity for absent tags)."""
        cc = self._at(self.camera_calibrations, weights)
        ab = np.eye(3) if self.analog_balance is None else np.diag(self.analog_balance)
        return ab @ (np.eye(3) if cc is None else cc)

    def xyz_to_camera(self, weights: dict) -> np.ndarray:
        """``AB @ CC @ CM`` at illuminant weights ``{index: weight}``."""
        return self.analog_calibration(weights) @ self._at(self.color_matrices, weights)

    def weights_at(self, temperature_K: float) -> dict:
        """The spec's weights of the calibration illuminants at a white of ``temperature_K``."""
        idx = self._known()
        if len(idx) == 1:
            return {idx[0]: 1.0}
        t1, t2 = (LIGHT_SOURCE_CCT[self.calibration_illuminants[k]] for k in idx)
        g = (1.0 / temperature_K - 1.0 / t2) / (1.0 / t1 - 1.0 / t2)
        g = float(np.clip(g, 0.0, 1.0))
        return {idx[0]: g, idx[1]: 1.0 - g}

    def white_for_neutral(self, neutral) -> tuple[dict, float | None]:
        """Weights and CCT of the scene white seen as camera ``neutral`` (module doc)."""
        n = _positive3(neutral, "camera neutral")
        idx = self._known()
        if len(idx) == 1:
            return {idx[0]: 1.0}, None
        w = {idx[0]: 0.5, idx[1]: 0.5}
        t = None
        for _ in range(50):
            xyz = np.linalg.solve(self.xyz_to_camera(w), n)
            t = float(cct(xyz, method=CCT_METHOD))
            w_new = self.weights_at(t)
            done = abs(w_new[idx[0]] - w[idx[0]]) < 1e-12
            w = w_new
            if done:
                break
        return w, t

    def neutral_for_white_xy(self, xy) -> np.ndarray:
        """The camera neutral of a white of chromaticity ``xy`` (``AsShotWhiteXY``), max 1."""
        x, y = (float(v) for v in xy)
        xyz = np.array([x / y, 1.0, (1.0 - x - y) / y])
        n = self.xyz_to_camera(self.weights_at(float(cct(np.array([x, y]), method=CCT_METHOD)))) @ xyz
        return n / n.max()

    def as_shot_camera_neutral(self) -> np.ndarray | None:
        """``AsShotNeutral``, else the neutral of ``AsShotWhiteXY``, else None."""
        if self.as_shot_neutral is not None:
            return np.asarray(self.as_shot_neutral, float)
        if self.as_shot_white_xy is not None:
            return self.neutral_for_white_xy(self.as_shot_white_xy)
        return None


def _positive3(v, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if a.size != 3 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise UserError(f"the {what} must be three positive numbers, got {a.tolist()}",
                        field=what)
    return a


def camera_to_xyz(color: DngColor | None, neutral, *,
                  fallback_fit=None) -> tuple[np.ndarray, np.ndarray, str]:
    """``T`` (balanced camera RGB -> XYZ D65, module doc) for the camera ``neutral``.

    ``color``: the photo's :class:`DngColor`, or None. ``fallback_fit``: ``(balanced_rgb,
    xyz_d65)`` training colours (N x 3 each, the white being (1, 1, 1) -> D65) to fit a
    matrix from when ``color`` is None. Returns ``(T, xyz_to_camera, source)``: the XYZ ->
    camera matrix used (``AB CC CM`` at the scene white; for a fit, the fitted one, in
    balanced camera RGB), and a sentence saying where ``T`` came from.
    """
    if color is None:
        if fallback_fit is None:
            raise UserError("the photo has no colour matrix (no DNG colour tags, and LibRaw "
                            "knows none for this camera), and no colours to fit one to",
                            field="camera_to_xyz")
        rgb, xyz = fallback_fit
        cm = fit_color_matrix(rgb, xyz, np.ones(3), D65_XYZ)
        source = ("fitted: the photo has no colour matrix, so balanced camera RGB -> XYZ was "
                  "fitted to the texture's nominal colours (white held)")
        return camera_to_xyz_d65(cm, np.ones(3)), cm, source
    n = _positive3(neutral, "camera neutral")
    w, t = color.white_for_neutral(n)
    M = color.xyz_to_camera(w)
    names = ", ".join(f"{LIGHT_SOURCE_NAME.get(int(color.calibration_illuminants[k]), '?')} "
                      f"({int(color.calibration_illuminants[k])}) x {g:.4f}"
                      for k, g in w.items())
    parts = [p for p, present in (("CameraCalibration", color.camera_calibrations),
                                  ("AnalogBalance", color.analog_balance is not None))
             if present]
    where = ("LibRaw's colour matrix for this camera model (rawpy rgb_xyz_matrix, D65)"
             if color.source == "LibRaw" else "DNG")
    at = f" at the scene white's CCT {t:.0f} K" if t is not None else ""
    fm = color._at(color.forward_matrices, w)
    if fm is None:
        T = camera_to_xyz_d65(M, n)
        how = f"{where} ColorMatrix (illuminants {names}{at})"
    else:
        inv_abcc = np.linalg.inv(color.analog_calibration(w))
        reference_neutral = inv_abcc @ n
        cam_to_d50 = fm @ np.diag(1.0 / reference_neutral) @ inv_abcc
        w50 = fm @ np.ones(3)
        T = chromatic_adaptation_matrix(w50 / w50[1], D65_XYZ) @ cam_to_d50 @ np.diag(n) / w50[1]
        how = (f"{where} ForwardMatrix (illuminants {names}{at}; Bradford D50 -> D65)")
    if parts:
        how += " with " + " and ".join(parts)
    return T, M, how


def interpolate_color_matrix(matrices: list[tuple[int, np.ndarray]], neutral) -> np.ndarray:
    """The ColorMatrix for a scene white ``neutral`` (DNG spec: linear in 1/CCT; module doc)."""
    color = DngColor([i for i, _ in matrices], [np.asarray(m, float) for _, m in matrices])
    return color.xyz_to_camera(color.white_for_neutral(neutral)[0])


def camera_to_xyz_d65(color_matrix, neutral) -> np.ndarray:
    """``T`` with ``XYZ_D65 = T @ balanced_camera_rgb`` for an XYZ -> camera ``color_matrix``
    (see module doc)."""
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
