"""``crystalbox render``: the crystal tracer from the command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..distributed import add_argument as add_dask_argument, optional as dask_client
from ..errors import UserError
from ..paths import check_writable_dir
from .settings import (effects_record, nonnegative_int, parse_resolution, positive_float,
                       positive_int, settings_from_scene, unit_fraction)

#: with a target (--target-error, --time-budget) and no --spp, the spp limit is this many times
#: the scene's spp unless --max-spp says otherwise: far enough for a target to be what stops the
#: render, bounded so that an unreachable target still ends
TARGET_SPP_FACTOR = 64

EPILOG = """\
examples:
  crystalbox render calcite_box -o out.exr --spp 256 --resolution 240x218
  crystalbox render calcite_box -o out.exr --target-error 0.02 --max-spp 8192
  crystalbox render conoscopy_calcite -o fig16.exr --resolution 200x200

stopping: --spp is a limit; --target-error and --time-budget stop sooner when reached. With a
target and no --spp the limit is --max-spp (default: %d x the scene's spp), so the target is
what stops it; when a limit stops the render first, a warning says so.

conoscope scenes (a coherent plate between polarizers, a conoscope camera; e.g.
conoscopy_calcite) are rendered by the thin-plate coherent model, the one `crystalbox verify
--visual` measures: R, G, B the light through the analyzer, S0-S3 the light before it (on the
tracer's basis), all relative to the light behind the polarizer (Y = 1). It is deterministic:
--resolution, --precision (default float64 there) and --quiet apply; the sampling, pass,
checkpoint and effect options are refused. Screen-camera scenes (conical_refraction) go to the
forward light tracer, --spp read as rays per screen pixel. See docs/renderer.md.""" % TARGET_SPP_FACTOR

STOPPED_BY = {"spp": "the spp limit", "target_error": "the target error",
              "time_budget": "the time budget"}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="render a scene with the polarized spectral crystal tracer (conoscope "
                       "scenes: the thin-plate coherent model)",
        description="Render SCENE (a scene file or a bundled scene name) to a linear OpenEXR "
                    "with colour channels R, G, B and the Stokes channels S0-S3, a PNG preview "
                    "and a JSON record of the settings. Renders in passes, checkpointing after "
                    "each; an interrupted render (Ctrl-C, SIGTERM) resumes when run again. A "
                    "checkpoint that cannot be read or was left by other settings is renamed "
                    "aside (OUT.exr.ckpt.TAG.npz), never deleted. Conoscope scenes go to the "
                    "thin-plate coherent model and screen-camera scenes to the forward light "
                    "tracer (see below).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene")
    p.add_argument("-o", "--output", required=True, help="output OpenEXR file")
    p.add_argument("--spp", type=positive_int,
                   help="samples per pixel, the limit (default: the scene's [render] spp; with "
                        "a target, --max-spp)")
    p.add_argument("--max-spp", type=positive_int,
                   help="the spp limit of a render to --target-error or --time-budget without "
                        f"--spp (default: {TARGET_SPP_FACTOR} x the scene's spp)")
    p.add_argument("--seed", type=int, help="random seed (default: the scene's)")
    p.add_argument("--resolution", type=parse_resolution,
                   help="WxH (default: the scene camera's; the camera's view is kept)")
    p.add_argument("--depth", type=positive_int,
                   help="maximum crystal interface events per path (default: the scene's "
                        "[render] depth; 15, the paper's, in the bundled scenes)")
    p.add_argument("--spectral", choices=("fixed", "continuous"),
                   help="wavelength sampling (default: the scene's)")
    p.add_argument("--observer", default="cie1931",
                   help="'cie1931' (linear sRGB) or 'camera:<name>' (colour-science camera RGB; "
                        "default: %(default)s)")
    p.add_argument("--no-polarization", action="store_true",
                   help="carry scalar intensities only (same as --force polarization=off)")
    p.add_argument("--force", action="append", metavar="EFFECT=on|off",
                   help="override the scene's effect analysis (crystalbox scene info); "
                        "the tracer honours polarization, dispersion and absorption; an effect "
                        "forced off is recorded as an approximation")
    p.add_argument("--precision", choices=("float32", "float64"),
                   help="precision of the local model at every interface (the kernels stay "
                        "float32; float64 costs about 2x per interface; default: float32, and "
                        "float64 for the thin-plate model of conoscope scenes)")
    from .tracer import TraceSettings as D

    vr = p.add_argument_group(
        "variance reduction", "each unbiased; default: the scene's [render] fields, else the "
        "defaults shown (docs/renderer.md, Variance reduction)")
    vr.add_argument("--all-wavelengths", action=argparse.BooleanOptionalAction, default=None,
                    dest="all_wavelengths",
                    help="fixed set: carry every wavelength on a path until it first disperses "
                         f"(default: {'on' if D.all_wavelengths else 'off'})")
    vr.add_argument("--spectral-split", type=positive_int, dest="spectral_split", metavar="S",
                    help="children per path at its first dispersive interface, each on its own "
                         "wavelength, as many as fit 2^20 live paths (1: one wavelength per path; "
                         f"default: {D.spectral_split})")
    vr.add_argument("--split-depth", type=nonnegative_int, dest="split_depth", metavar="K",
                    help="follow every outgoing wave at the first K interface events (the ray "
                         f"tree; 0: choose one by its power; default: {D.split_depth})")
    vr.add_argument("--split-threshold", type=unit_fraction, dest="split_threshold",
                    metavar="P",
                    help="a split child whose wave carries less than this fraction of the power "
                         f"goes on by Russian roulette (default: {D.split_threshold:g})")
    vr.add_argument("--sampler", choices=("independent", "stratified"),
                    help="pixel positions and wavelengths: independent (PCG32) or stratified "
                         f"(Owen-scrambled Sobol' within each pass; default: {D.sampler})")
    p.add_argument("--pass-spp", type=positive_int,
                   help="samples per pixel per pass (memory bound; default: as many as fit "
                        "2^20 paths, e.g. 5 at 480x435)")
    p.add_argument("--target-error", type=positive_float,
                   help="stop when the estimated relative RMSE of the luminance falls below "
                        "this (e.g. 0.02)")
    p.add_argument("--time-budget", type=positive_float, help="stop after this many seconds")
    p.add_argument("--no-resume", action="store_true",
                   help="start afresh (an existing checkpoint is renamed aside)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (one per pass; rewritten in place on a terminal)")
    add_dask_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..scenes.loader import load_scene
    from .render import format_duration, format_error, render

    targeted = args.target_error is not None or args.time_budget is not None
    if args.max_spp is not None and (args.spp is not None or not targeted):
        raise UserError("--max-spp is the limit of a render to --target-error or --time-budget "
                        "without --spp (--spp is itself the limit)", field="--max-spp")
    out = Path(args.output)
    if out.suffix.lower() != ".exr":
        raise UserError("the output must be an OpenEXR file (.exr)", field="--output")
    if not out.parent.exists():
        raise UserError("the output folder does not exist", file=str(out.parent))
    for f in (out, out.with_suffix(".png"), out.with_suffix(".json")):
        if f.is_dir():
            raise UserError("is a folder: the render writes a file by this name", file=str(f))
    check_writable_dir(out.parent)
    scene = load_scene(args.scene)
    if getattr(scene.camera, "kind", "") == "screen":
        return _run_bench(scene, args, out)
    from . import conoscope_render
    if conoscope_render.is_conoscope_scene(scene):
        return conoscope_render.run(scene, args, out)
    rs, settings, spp, seed = settings_from_scene(scene, args)
    if args.spp is None and targeted:
        spp = args.max_spp or TARGET_SPP_FACTOR * scene.render.spp
    effects = effects_record(scene, args)
    try:
        with dask_client(args.dask) as client:
            image, meta = render(rs, settings, spp=spp, seed=seed, out=out, pass_spp=args.pass_spp,
                                 resume=not args.no_resume, progress=not args.quiet,
                                 time_budget_s=args.time_budget, target_error=args.target_error,
                                 effects=effects, client=client)
    except KeyboardInterrupt as exc:
        print(f"crystalbox render: {exc}")
        return 130
    t = meta["timings_s"]
    err = format_error(meta["estimated_relative_rmse"])
    print(f"wrote {out} ({meta['resolution'][0]}x{meta['resolution'][1]}, {meta['spp']} spp, "
          f"stopped by {STOPPED_BY.get(meta['stop_reason'], meta['stop_reason'])}, "
          f"{format_duration(t['elapsed_total'])}; est. rel. RMSE {err})")
    if args.target_error is not None and meta["stop_reason"] != "target_error":
        limit = ("--spp" if args.spp is not None else "--max-spp") if meta["stop_reason"] == "spp" \
            else "--time-budget"
        print(f"warning: {STOPPED_BY[meta['stop_reason']]} ({limit}) stopped the render at "
              f"{meta['spp']} spp before --target-error {args.target_error:g} was reached "
              f"(est. rel. RMSE {err}); raise {limit} to go on", file=sys.stderr)
    return 0


def _run_bench(scene, args, out: Path) -> int:
    """Screen-camera scenes (the optical bench of section 4.1): the forward light tracer.

    A backward path from the screen would almost never find the pinhole, so the light is traced
    from the lamp through the hole and the plate onto the screen (crystalbox.renderer.lighttrace);
    ``--spp`` is read as rays per screen pixel."""
    import numpy as np

    from . import lighttrace, output

    res = tuple(args.resolution) if args.resolution else None
    bench = lighttrace.bench_from_scene(scene, resolution=res)
    H, W = bench.resolution[1], bench.resolution[0]
    per_px = args.spp or scene.render.spp
    result = lighttrace.trace(bench, int(per_px) * W * H, seed=args.seed if args.seed is not None
                              else scene.render.seed)
    E = result.image / max(float(result.image.max()), 1e-300)
    img = np.zeros(E.shape + (7,), np.float32)
    img[..., 0] = img[..., 1] = img[..., 2] = img[..., 3] = E
    meta = result.metadata()
    meta.update({"scene": scene.name, "scene_sha256": scene.sha256, "resolution": [W, H],
                 "pixel_mm": list(result.pixel_mm), "normalised_to_peak": True})
    output.write_exr(out, img, ("R", "G", "B", "S0", "S1", "S2", "S3"), meta)
    output.write_png(out.with_suffix(".png"), img[..., :3])
    output.write_json(out.with_suffix(".json"), meta)
    print(f"wrote {out} ({W}x{H} screen irradiance, {result.settings.get('rays', per_px * W * H)} rays, "
          f"{result.seconds:.1f} s; forward light tracer)")
    return 0
