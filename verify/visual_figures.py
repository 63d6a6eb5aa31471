"""Pictures of what the visual tests measured: overlays on the rendered images and profile plots.

One PNG per test (:func:`overlay_png`), drawn with matplotlib from the test's report entry
(``Result.as_dict()``) and the suite's images: measured rings, melatopes and ring diameters
drawn over the image (solid) with the expected ones (dashed), radial profiles against the
closed form, the Michel-Lévy strip on a retardation axis. The drawings only read what the
tests recorded; they measure nothing themselves, except the radial profiles, which repeat the
tests' own binning of the image so that the plot shows what the measurement saw.

Image coordinates are the measurement's (:mod:`crystalbox.verify.visual_measure`): x right,
y up, pixels from the image centre (conical screens: mm from the pinhole axis).
"""
from __future__ import annotations

import io
import math

import numpy as np

from ..colour import srgb_encode_8bit
from . import visual_measure as vm

MEASURED = dict(color="#00e5ff", lw=1.2)                # solid: what the test measured
EXPECTED = dict(color="#ff3b30", lw=1.2, ls="--")       # dashed: the independent value


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _display(img: np.ndarray) -> np.ndarray:
    a = np.asarray(img, float)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    return srgb_encode_8bit(a)


def _show(ax, img, scale=1.0, unit="px"):
    H, W = np.asarray(img).shape[:2]
    ax.imshow(_display(img), extent=(-W / 2 * scale, W / 2 * scale, -H / 2 * scale, H / 2 * scale),
              interpolation="nearest")
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")


def _circle(ax, centre, r, style):
    t = np.linspace(0, 2 * math.pi, 361)
    ax.plot(centre[0] + r * np.cos(t), centre[1] + r * np.sin(t), **style)


def _legend(ax, **kw):
    ax.plot([], [], label="measured", **MEASURED)
    ax.plot([], [], label="expected", **EXPECTED)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.7, **kw)


def _png(fig) -> bytes:
    plt = _plt()
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


# ----------------------------------------------------------------------------- conoscopy

def _rings(t, images, plt):
    T = images["calcite_589nm"]
    meas, exp, det = t["measured"], t["expected"], t["details"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.4))
    _show(a, T)
    for r in meas["radii_px"]:
        _circle(a, (0, 0), r, MEASURED)
    for r in exp["radii_px"]:
        _circle(a, (0, 0), r, EXPECTED)
    _legend(a)
    a.set_title("dark rings at 589.3 nm")
    # the profile the ring measurement bins: off the isogyres, divided by sin^2 2phi
    r, phi = vm.pixel_polar(T.shape)
    r_max = det["resolution"] / 2
    sel = (np.abs(np.sin(2 * phi)) >= 0.7) & (r < r_max - 1)
    I = T[sel] / np.sin(2 * phi[sel]) ** 2
    edges = np.arange(0, r_max + 0.5, 0.5)
    k = np.digitize(r[sel], edges) - 1
    cnt = np.bincount(k, minlength=len(edges))[:len(edges) - 1]
    prof = np.bincount(k, weights=I, minlength=len(edges))[:len(edges) - 1] / np.maximum(cnt, 1)
    rc = edges[:-1] + 0.25
    ok = cnt > 0
    b.plot(rc[ok], prof[ok], ".", ms=3, color="k", label="image (off the cross) / sin²2φ")
    s = np.linspace(0, det["na"], 600)
    g = vm.retardation(s, det["d_um"] * 1e3, det["n_o"], det["n_e"])
    b.plot(s / det["na"] * r_max, np.sin(np.pi * g / 589.3) ** 2 * np.max(prof[ok]), color="#ff3b30",
           lw=1, label="theory sin²(πΓ(s)/λ), scaled")
    for x in meas["radii_px"]:
        b.axvline(x, **{**MEASURED, "lw": 0.8})
    b.set_xlabel("radius (px)")
    b.set_ylabel("transmittance (relative)")
    b.set_title("radial profile against the closed form Γ(s) = mλ", fontsize=10)
    b.legend(fontsize=7, loc="upper right")
    return fig


def _layers(t, images, plt):
    det, meas, exp = t["details"], t["measured"], t["expected"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.4))
    _show(a, images["calcite_589nm_parallel_layers_on"])
    for r in det["radii_on_px"]:
        _circle(a, (0, 0), r, MEASURED)
    for r in det["radii_off_px"]:
        _circle(a, (0, 0), r, {**EXPECTED, "color": "#ffcc00"})
    a.plot([], [], label="rings, layers on", **MEASURED)
    a.plot([], [], label="rings, layers off", **{**EXPECTED, "color": "#ffcc00"})
    a.legend(loc="upper right", fontsize=7, framealpha=0.7)
    a.set_title("parallel analyzer, 589.3 nm, layers on")
    x = np.arange(2)
    b.bar(x - 0.18, [meas["T_centre_on"], meas["T_centre_off"]], 0.36, label="measured (centre pixels)",
          color="#00a5b8")
    b.bar(x + 0.18, [exp["T_centre_on"], exp["T_centre_off"]], 0.36, label="Fresnel product Π 4n₁n₂/(n₁+n₂)²",
          color="#ff3b30")
    b.set_xticks(x, ["layers on", "layers off"])
    lo = min(meas["T_centre_on"], meas["T_centre_off"])
    b.set_ylim(lo * 0.97, 1.0)
    b.set_ylabel("centre transmittance")
    b.legend(fontsize=7, loc="upper right")
    return fig


def _melatopes(t, images, plt):
    meas, exp = t["measured"], t["expected"]
    p = np.asarray(meas["melatopes_px"], float)
    fig, a = plt.subplots(figsize=(5.6, 5.2))
    _show(a, images["biaxial_isogyre_free"])
    mid = p.mean(axis=0)
    u = (p[1] - p[0]) / max(np.linalg.norm(p[1] - p[0]), 1e-12)
    e = np.array([mid - u * exp["separation_px"] / 2, mid + u * exp["separation_px"] / 2])
    a.plot(p[:, 0], p[:, 1], "+", ms=14, mew=1.5, color=MEASURED["color"])
    a.plot(p[:, 0], p[:, 1], **MEASURED)
    a.plot(e[:, 0], e[:, 1], "o", ms=10, mfc="none", color=EXPECTED["color"])
    _legend(a)
    a.set_title(f"melatopes: D = {meas['separation_px']:.2f} px (expected {exp['separation_px']:.2f})",
                fontsize=9)
    return fig


def _rotation(t, images, plt):
    base = t["id"].split("conoscopy.rotation.", 1)[1]
    names = [f"{base}_isogyre_free"] + [n for n in t["images"] if n != f"{base}_isogyre_free"]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4.8))
    measured = float(t["measured"]["image_turn_deg"])
    expected = float(t["expected"]["image_turn_deg"])
    for ax, name, turn in zip(axs, names, (None, measured)):
        img = images[name]
        _show(ax, img)
        R = min(img.shape[:2]) / 2
        ax.plot([0, R], [0, 0], color="w", lw=1, ls=":")
        if turn is not None:
            for ang, style in ((measured, MEASURED), (expected, EXPECTED)):
                ax.plot([0, R * math.cos(math.radians(ang))], [0, R * math.sin(math.radians(ang))], **style)
            _legend(ax)
        ax.set_title(f"{name.replace('_isogyre_free', '')} (isogyre-free)" +
                     (f": turn {measured:.2f}° (expected {expected:.2f}°)" if turn is not None else ""),
                     fontsize=9)
    return fig


def _michel_levy(t, images, plt):
    strip = images["michel_levy_model_top_reference_bottom"]
    gam = np.asarray(t["details"]["retardations_nm"], float)
    dE = np.asarray(t["details"]["dE2000"], float)
    fig, (a, b) = plt.subplots(2, 1, figsize=(10, 4.6), sharex=True, gridspec_kw={"height_ratios": [1.2, 1]})
    half = strip.shape[0] // 2
    rows = np.concatenate([strip[:half:max(1, half // 4)][:1].repeat(10, 0),
                           strip[half::max(1, half // 4)][:1].repeat(10, 0)])
    step = (gam[-1] - gam[0]) / max(len(gam) - 1, 1)
    a.imshow(_display(rows[:, ::4] if rows.shape[1] >= 4 * len(gam) else rows), aspect="auto",
             extent=(gam[0] - step / 2, gam[-1] + step / 2, 2, 0), interpolation="nearest")
    a.set_yticks([0.5, 1.5], ["model", "reference"])
    a.set_title("Michel-Lévy colours between crossed polarizers (D65)")
    b.plot(gam, dE, ".-", color="k", lw=0.8, ms=3, label="ΔE2000 model vs reference")
    b.axhline(1.0, **{**EXPECTED, "label": "bound on the mean (1)"})
    b.set_xlabel("retardation Γ at 550 nm (nm)")
    b.set_ylabel("ΔE2000")
    b.legend(fontsize=7, loc="upper right")
    return fig


# ----------------------------------------------------------------------------- conical refraction

def _conical_details(results):
    return next((r for r in results if r["id"] == "conical.ring_diameter"), None)


def _screens(images):
    return images.get("screen"), images.get("screen_30")


def _ring_diameter(t, images, plt, results):
    d = t["details"]
    px = d["pixel_mm"]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4.8))
    for ax, img, sfx in zip(axs, _screens(images), ("", "_30")):
        _show(ax, img, px, "mm")
        c = d[f"profile_centre{sfx}_mm"]
        _circle(ax, c, d[f"dark_radius{sfx}_mm"], MEASURED)
        for rb in d[f"bright_radii{sfx}_mm"]:
            _circle(ax, c, rb, {**MEASURED, "ls": ":", "lw": 0.8})
        exp_d = t["expected"]["diameter_mm"]
        _circle(ax, d[f"expected_offset{sfx}_mm"], exp_d / 2, EXPECTED)
        _legend(ax)
        key = "diameter_mm" if not sfx else "diameter_30_mm"
        ax.set_title(f"screen{sfx}: dark ring ⌀ {t['measured'][key]:.4f} mm (expected {exp_d:.4f})", fontsize=9)
    return fig


def _offset(t, images, plt, results):
    d = _conical_details(results)["details"]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4.8))
    for ax, img, sfx in zip(axs, _screens(images), ("", "_30")):
        _show(ax, img, d["pixel_mm"], "mm")
        m = d[f"centroid{sfx}_mm"]
        e = d[f"expected_offset{sfx}_mm"]
        ax.plot([0], [0], "+", ms=14, color="w")
        ax.plot([0, m[0]], [0, m[1]], **MEASURED)
        ax.plot([m[0]], [m[1]], "x", ms=10, color=MEASURED["color"])
        ax.plot([0, e[0]], [0, e[1]], **EXPECTED)
        ax.plot([e[0]], [e[1]], "o", ms=10, mfc="none", color=EXPECTED["color"])
        _legend(ax)
        az = math.degrees(math.atan2(m[1], m[0]))
        ax.set_title(f"screen{sfx}: centre {math.hypot(*m):.4f} mm at {az:.2f}° from the pinhole axis (+)",
                     fontsize=9)
    return fig


def _double_ring(t, images, plt, results):
    d = _conical_details(results)["details"]
    px = d["pixel_mm"]
    fig, a = plt.subplots(figsize=(8, 4.2))
    for img, sfx, col in zip(_screens(images), ("", "_30"), ("k", "#777777")):
        c = np.asarray(d[f"profile_centre{sfx}_mm"]) / px
        r, prof = vm.ring_profile(img, c, pixel_mm=px, bin_px=0.5)
        a.plot(r, prof, color=col, lw=1, label=f"azimuthal profile, screen{sfx}")
    for rb in t["measured"]["bright_radii_mm"]:
        a.axvline(rb, **{**MEASURED, "ls": ":"})
    a.axvline(t["measured"]["dark_radius_mm"], **{**MEASURED, "label": "measured dark ring"})
    a.axvline(t["expected"]["dark_radius_mm"], **{**EXPECTED, "label": "d tan χ / 2 (closed form)"})
    a.set_xlim(0, 2.5 * t["expected"]["dark_radius_mm"])
    a.set_xlabel("radius about the ring centre (mm)")
    a.set_ylabel("irradiance (relative)")
    a.set_title("two bright rings and the dark ring between them")
    a.legend(fontsize=7, loc="upper right")
    return fig


def _rotation_30(t, images, plt, results):
    d = _conical_details(results)["details"]
    fig, a = plt.subplots(figsize=(5.6, 5.2))
    s0, s30 = _screens(images)
    _show(a, np.maximum(s0, s30), d["pixel_mm"], "mm")
    m0, m30 = d["centroid_mm"], d["centroid_30_mm"]
    for m in (m0, m30):
        a.plot([0, m[0]], [0, m[1]], **MEASURED)
    az0 = math.atan2(m0[1], m0[0])
    R = math.hypot(*m30)
    exp_turn = math.radians(float(t["expected"]))
    a.plot([0, R * math.cos(az0 + exp_turn)], [0, R * math.sin(az0 + exp_turn)], **EXPECTED)
    _legend(a)
    a.set_title(f"both screens: turn {t['measured']['offset_azimuth_turn_deg']:.2f}° "
                f"(expected {float(t['expected']):.1f}°)", fontsize=9)
    return fig


def _energy(t, images, plt, results):
    d = t["details"]
    parts = [("screen plane", d["screen_over_hole"]), ("reflected at entry", d["reflected_entry_fraction"]),
             ("escaped through the top", d["escaped_top_fraction"])]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    a.barh([p[0] for p in parts], [p[1] for p in parts], color="#00a5b8")
    a.set_xlabel("fraction of the power through the pinhole")
    a.set_xscale("log")
    a.set_title("where the light went")
    m, e, tol = d["screen_over_hole"], d["expected"], d["tolerance"]
    b.axvspan(e - tol, e + tol, color="#ff3b30", alpha=0.2, label="expected ± tolerance")
    b.axvline(e, **{**EXPECTED, "label": "(1 − R)² / (1 − R²)"})
    b.axvline(m, **{**MEASURED, "label": "measured"})
    b.set_xlim(e - 3 * tol, e + 3 * tol)
    b.set_yticks([])
    b.set_xlabel("screen power / pinhole power")
    b.legend(fontsize=7, loc="upper right")
    return fig


_CONOSCOPY = {"conoscopy.calcite.rings": _rings, "conoscopy.calcite.layers": _layers,
              "conoscopy.biaxial.melatopes": _melatopes, "colours.michel_levy": _michel_levy}
_CONICAL = {"conical.ring_diameter": _ring_diameter, "conical.offset": _offset,
            "conical.double_ring": _double_ring, "conical.rotation_30": _rotation_30,
            "conical.energy": _energy}


def overlay_png(test: dict, images: dict, results: list[dict]) -> bytes | None:
    """The overlay or plot of one test (``Result.as_dict()``) as PNG bytes; None for a test this
    module has no drawing for (a blocked test, or one it does not know)."""
    if test["verdict"] == "blocked":
        return None
    tid = test["id"]
    plt = _plt()
    if tid in _CONOSCOPY:
        fig = _CONOSCOPY[tid](test, images, plt)
    elif tid.startswith("conoscopy.rotation."):
        fig = _rotation(test, images, plt)
    elif tid in _CONICAL:
        fig = _CONICAL[tid](test, images, plt, results)
    else:
        return None
    return _png(fig)
