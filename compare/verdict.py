"""Quality gates of a comparison: whether its figures can be trusted at all.

A difference map is only worth reading when the photo and the render were brought into one
space: the registration converged and correlates, the exposure needed only a small gain (the
calibration makes the white sheet 1 in both), the residual shift is small, and the pose the
render was made through fitted its photo. Each gate is a figure, a threshold with its unit,
and pass or fail; the verdict is the first line of the report and of ``metrics.json``, and
``crystalbox compare`` exits 1 when a gate fails (unless ``--allow-poor``).

The thresholds hold with room to spare on the simulated demo (correlation 0.98, gains within
1 %, shift 2 px, reprojection 0.1 px) and fail on the usual wrong inputs: a photo of another
scene or of the white sheet (the registration fails or correlates poorly, the exposure is off
by several times), noise.
"""
from __future__ import annotations

import math

#: smallest ECC correlation of the registered photo with the render
MIN_CORRELATION = 0.8
#: exposure gains allowed per channel, photo -> render (same camera settings for all shots)
GAIN_RANGE = (2 / 3, 1.5)
#: largest ratio between the channels' gains (a colour cast the calibration should have removed)
MAX_GAIN_SPREAD = 1.15
#: largest residual shift the registration may find, as a fraction of the image width
MAX_SHIFT_FRACTION = 0.03
#: largest change of scale in the registration's affine warp
MAX_SCALE_CHANGE = 0.05
#: largest RMS reprojection error of the pose the render was made through (px)
MAX_REPROJECTION_PX = 1.0


def gate(name: str, value, threshold: str, unit: str, passed: bool) -> dict:
    """One quality gate: a figure, what it needs (with its unit) and whether it holds."""
    return {"gate": name, "value": value, "threshold": threshold, "unit": unit,
            "passed": bool(passed)}


def gates(record: dict, width: int, pose_rms_px: float | None) -> list[dict]:
    """The gates of a compare record (its ``registration`` and ``exposure``)."""
    reg = record["registration"]
    out = [gate("registration converged", bool(reg["converged"]), "yes", "", reg["converged"])]
    cc = reg["correlation"]
    out.append(gate("registration correlation", None if math.isnan(cc) else round(cc, 4),
                     f">= {MIN_CORRELATION}", "", cc >= MIN_CORRELATION))
    warp = reg["warp"]
    shift = math.hypot(*reg["shift_px"])
    out.append(gate("registration shift", round(shift, 2),
                     f"<= {MAX_SHIFT_FRACTION * width:.1f}", "px",
                     shift <= MAX_SHIFT_FRACTION * width))
    det = warp[0][0] * warp[1][1] - warp[0][1] * warp[1][0]
    scale = math.sqrt(abs(det)) - 1
    out.append(gate("registration scale change", round(100 * scale, 2),
                     f"within +-{100 * MAX_SCALE_CHANGE:g}", "%", abs(scale) <= MAX_SCALE_CHANGE))
    g = record["exposure"]["gains_rgb"]
    lo, hi = GAIN_RANGE
    out.append(gate("exposure gain", [round(x, 3) for x in g], f"{lo:.2f} to {hi:.2f}", "",
                     all(lo <= x <= hi for x in g)))
    spread = max(g) / min(g) if min(g) > 0 else math.inf
    out.append(gate("exposure gain spread (max/min)", round(spread, 3),
                     f"<= {MAX_GAIN_SPREAD}", "", spread <= MAX_GAIN_SPREAD))
    if pose_rms_px is not None:
        out.append(gate("pose reprojection RMS", round(pose_rms_px, 3),
                         f"<= {MAX_REPROJECTION_PX}", "px", pose_rms_px <= MAX_REPROJECTION_PX))
    return out


def verdict(gate_list: list[dict]) -> str:
    """One line: ``PASS: all 7 gates`` or ``FAIL: registration correlation 0.41 (>= 0.8); ...``."""
    failed = [g for g in gate_list if not g["passed"]]
    if not failed:
        return f"PASS: all {len(gate_list)} quality gates hold"
    return "FAIL: " + "; ".join(
        f"{g['gate']} {g['value']}{(' ' + g['unit']) if g['unit'] else ''} "
        f"(needs {g['threshold']})" for g in failed)
