"""``crystalbox render`` of a conoscope scene: the thin-plate coherent model to EXR, PNG and JSON.

A conoscope scene (a coherent plate between a polarizer and an analyzer, seen by a conoscope
camera) is an interference figure: the plate's two eigenwaves recombine coherently, which a path
tracer that adds intensities cannot give. So its render is the thin-plate coherent model
(:func:`crystalbox.renderer.thinplate.conoscope_image`, the function ``crystalbox verify --visual``
measures), written in the tracer's file layout: channels ``R G B S0 S1 S2 S3``.

* **Colour** (R, G, B): the light through the analyzer, linear sRGB (BT.709, D65) as the
  tracer's CIE 1931 output; the transmittance spectrum integrated against the lamp's
  illuminant and the CIE 1931 observer, normalised so that the light behind the polarizer has
  Y = 1 (a plate that passes everything between parallel polarizers is white at Y = 1).
* **Stokes** (S0-S3): the light *before the analyzer* (behind the plate), on the tracer's basis,
  each component's spectrum weighted by the CIE 1931 ȳ as Y is, on the same scale as the colour.
  For an ideal analyzer whose axis makes ψ with e1 the colour's Y is (S0 + cos 2ψ S1 +
  sin 2ψ S2) / 2 pixel by pixel; S3 (the circular part) does not enter a linear analyzer's reading.

The model is deterministic (one plane wave per pixel direction and wavelength), so the options
of sampling, passes and checkpoints have nothing to act on and are refused (:data:`REFUSED`).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import UserError

MODEL = "thin-plate coherent model"

#: options of ``crystalbox render`` that the thin-plate model cannot honour:
#: (attribute, option, whether the user gave it, why it does not apply)
_DETERMINISTIC = ("the thin-plate model is deterministic: one plane wave per pixel direction "
                  "and wavelength, no samples")
REFUSED = (
    ("spp", "--spp", lambda v: v is not None, _DETERMINISTIC),
    ("max_spp", "--max-spp", lambda v: v is not None, _DETERMINISTIC),
    ("pass_spp", "--pass-spp", lambda v: v is not None, _DETERMINISTIC + " and no passes"),
    ("target_error", "--target-error", lambda v: v is not None,
     _DETERMINISTIC + ", so no sampling error to reach"),
    ("time_budget", "--time-budget", lambda v: v is not None,
     "the thin-plate model has no passes to stop between"),
    ("seed", "--seed", lambda v: v is not None, _DETERMINISTIC + ", no random numbers"),
    ("no_resume", "--no-resume", bool, "the thin-plate model writes no checkpoint to resume"),
    ("depth", "--depth", lambda v: v is not None,
     "the thin-plate model is single-pass transmission through the layer stack (no "
     "interface-event depth)"),
    ("spectral", "--spectral", lambda v: v == "continuous",
     "the thin-plate model evaluates the scene's fixed wavelength set (trapezoid rule); "
     "continuous sampling needs samples"),
    ("observer", "--observer", lambda v: v not in (None, "cie1931"),
     "the thin-plate model gives CIE 1931 colour (linear sRGB) only"),
    ("no_polarization", "--no-polarization", bool,
     "a conoscopic figure is the interference of polarized waves between polarizers: "
     "without polarization there is no figure"),
    ("force", "--force", bool,
     "the thin-plate model has no effect switches: polarization, birefringence and "
     "interference make the figure, dispersion follows from the materials"),
    ("all_wavelengths", "--all-wavelengths", lambda v: v is not None,
     _DETERMINISTIC + ": every pixel evaluates the whole wavelength set"),
    ("spectral_split", "--spectral-split", lambda v: v is not None, _DETERMINISTIC + ", no paths to split"),
    ("split_depth", "--split-depth", lambda v: v is not None, _DETERMINISTIC + ", no paths to split"),
    ("split_threshold", "--split-threshold", lambda v: v is not None,
     _DETERMINISTIC + ", no paths to split"),
    ("sampler", "--sampler", lambda v: v is not None, _DETERMINISTIC + ", no samples to place"),
    ("dask", "--dask", lambda v: v is not None,
     "the thin-plate model has no passes to spread over workers (one vectorized evaluation)"),
)

STOKES_BASIS = ("e1 = image right (made transverse to the ray), e2 = k x e1 with k the direction "
                "of the light into the camera (image up at the centre); S3 > 0 turning from e1 "
                "towards e2 (docs/interface-protocol.md's convention)")


def is_conoscope_scene(scene) -> bool:
    """A scene the thin-plate model renders: a conoscope camera and a plate."""
    return getattr(scene.camera, "kind", "") == "conoscope" and bool(scene.plates)


def check_options(args) -> None:
    """A :class:`UserError` naming the first option the thin-plate model cannot honour."""
    for attr, option, given, why in REFUSED:
        if given(getattr(args, attr, None)):
            raise UserError(f"{option} does not apply to a conoscope scene: {why}; leave it out",
                            field=option)


def render_conoscope(scene, *, resolution=None, precision: str = "float64", wavelengths_nm=None,
                     progress: bool = False):
    """``(image (H, W, 7) float32 in the tracer's channel order, metadata)`` of a conoscope scene."""
    from . import thinplate
    from .tracer import CHANNELS

    cam = scene.camera
    W, H = tuple(resolution) if resolution else (cam.width_px, cam.height_px)
    wl = wavelengths_nm
    if wl is None:
        if scene.render.spectral.mode != "fixed":
            raise UserError("the thin-plate model evaluates a fixed set of wavelengths (its "
                            f"quadrature), got mode = {scene.render.spectral.mode!r}; give "
                            "spectral = { mode = \"fixed\", count = 21, range_nm = [380.0, 780.0] }",
                            file=str(scene.path) if scene.path else None,
                            field="render.spectral.mode")
        wl = scene.render.spectral.wavelengths_nm
    wl = np.atleast_1d(np.asarray(wl, float))
    if progress:
        print(f"thin-plate model: {W}x{H} directions x {len(wl)} wavelengths ({precision})",
              file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    im = thinplate.conoscope_image(scene, resolution=(W, H), wavelengths_nm=wl,
                                   precision=precision, stokes=True)
    t_model = time.perf_counter() - t0
    img = np.concatenate([im.rgb, im.stokes], -1).astype(np.float32)
    img[~im.valid] = 0.0
    meta = {
        "crystalbox_version": __version__,
        "model": MODEL, "renderer": "thinplate", "model_function": "crystalbox.renderer.thinplate.conoscope_image",
        "scene": scene.name, "scene_hash": scene.sha256,
        "scene_hash_of": "the scene file's text (SHA-256)",
        "settings": im.settings, "resolution": [W, H], "wavelengths_nm": wl.tolist(),
        "illuminant": im.illuminant, "precision": precision,
        "camera": {"kind": "conoscope", "numerical_aperture": float(cam.na),
                   "focus_mm": np.asarray(cam.focus_mm, float).tolist(),
                   "axis": np.asarray(cam.axis, float).tolist(),
                   "up": np.asarray(cam.up, float).tolist()},
        "channels": list(CHANNELS), "colour_space": "linear sRGB (BT.709, D65)",
        "colour": "the light through the analyzer: transmittance integrated against the "
                  "illuminant and the CIE 1931 2-degree observer (trapezoid rule over "
                  "wavelengths_nm), normalised so that the light behind the polarizer has Y = 1",
        "stokes": "the light before the analyzer (behind the plate), each component weighted by "
                  "the CIE 1931 ybar and the illuminant as Y is, on the colour's scale; an ideal "
                  "analyzer at angle psi from e1 passes Y = (S0 + cos 2psi S1 + sin 2psi S2) / 2",
        "stokes_basis": STOKES_BASIS,
        "outside_field": "pixels beyond r_max (half the smaller image side) are 0 in every channel",
        "timings_s": {"model": t_model, "elapsed_total": time.perf_counter() - t0},
    }
    return img, meta


def run(scene, args, out: Path) -> int:
    """``crystalbox render`` of a conoscope scene: refuse the options that do not apply, render,
    write ``out`` (EXR) with ``.png`` and ``.json`` beside it."""
    from . import output
    from .render import _Interrupt, format_duration

    check_options(args)
    t0 = time.perf_counter()
    try:
        with _Interrupt():
            img, meta = render_conoscope(scene, resolution=getattr(args, "resolution", None),
                                         precision=getattr(args, "precision", None) or "float64",
                                         progress=not getattr(args, "quiet", False))
    except KeyboardInterrupt:
        print("crystalbox render: interrupted; the thin-plate model keeps no checkpoint, "
              "nothing was written")
        return 130
    meta["timings_s"]["elapsed_total"] = time.perf_counter() - t0
    output.write_exr(out, img, meta["channels"], meta)
    output.write_png(out.with_suffix(".png"), img[..., :3])
    output.write_json(out.with_suffix(".json"), meta)
    W, H = meta["resolution"]
    print(f"wrote {out} ({W}x{H} conoscopic figure, {len(meta['wavelengths_nm'])} wavelengths, "
          f"{format_duration(meta['timings_s']['elapsed_total'])}; {MODEL})")
    return 0
