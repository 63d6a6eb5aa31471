"""``crystalbox render``: the crystal tracer from the command line."""
from __future__ import annotations

from pathlib import Path

from ..errors import UserError
from ..paths import check_writable_dir
from .settings import (effects_record, parse_resolution, positive_float, positive_int,
                       settings_from_scene)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "render", help="render a scene with the polarized spectral crystal tracer",
        description="Render SCENE (a scene file or a bundled scene name) to a linear OpenEXR "
                    "with colour channels R, G, B and the Stokes channels S0-S3, a PNG preview "
                    "and a JSON record of the settings. Renders in passes, checkpointing after "
                    "each; an interrupted render (Ctrl-C, SIGTERM) resumes when run again.")
    p.add_argument("scene")
    p.add_argument("-o", "--output", required=True, help="output OpenEXR file")
    p.add_argument("--spp", type=positive_int, help="samples per pixel (default: the scene's)")
    p.add_argument("--seed", type=int, help="random seed (default: the scene's)")
    p.add_argument("--resolution", type=parse_resolution, help="WxH (the camera's view is kept)")
    p.add_argument("--depth", type=positive_int,
                   help="maximum crystal interface events per path (default: the scene's)")
    p.add_argument("--spectral", choices=("fixed", "continuous"),
                   help="wavelength sampling (default: the scene's)")
    p.add_argument("--observer", default="cie1931",
                   help="'cie1931' (linear sRGB) or 'camera:<name>' (colour-science camera RGB)")
    p.add_argument("--no-polarization", action="store_true",
                   help="carry scalar intensities only (same as --force polarization=off)")
    p.add_argument("--force", action="append", metavar="EFFECT=on|off",
                   help="override the scene's effect analysis (crystalbox scene info); "
                        "the tracer honours polarization, dispersion and absorption; an effect "
                        "forced off is recorded as an approximation")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32",
                   help="precision of the local model at every interface (the kernels stay "
                        "float32; float64 costs about 2x per interface)")
    p.add_argument("--pass-spp", type=positive_int,
                   help="samples per pixel per pass (memory bound; default: chosen from the "
                        "image size)")
    p.add_argument("--target-error", type=positive_float,
                   help="stop when the estimated relative RMSE of the luminance falls below this")
    p.add_argument("--time-budget", type=positive_float, help="stop after this many seconds")
    p.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..scenes.loader import load_scene
    from .render import render

    scene = load_scene(args.scene)
    out = Path(args.output)
    if out.suffix.lower() != ".exr":
        raise UserError("the output must be an OpenEXR file (.exr)", field="--output")
    if not out.parent.exists():
        raise UserError("the output folder does not exist", file=str(out.parent))
    check_writable_dir(out.parent)
    if getattr(scene.camera, "kind", "") == "screen":
        return _run_bench(scene, args, out)
    rs, settings, spp, seed = settings_from_scene(scene, args)
    effects = effects_record(scene, args)
    try:
        image, meta = render(rs, settings, spp=spp, seed=seed, out=out, pass_spp=args.pass_spp,
                             resume=not args.no_resume, progress=not args.quiet,
                             time_budget_s=args.time_budget, target_error=args.target_error,
                             effects=effects)
    except KeyboardInterrupt as exc:
        print(f"crystalbox render: {exc}")
        return 130
    t = meta["timings_s"]
    print(f"wrote {out} ({meta['resolution'][0]}x{meta['resolution'][1]}, {meta['spp']} spp, "
          f"stopped by {meta['stop_reason']}, {t['elapsed_total']:.1f} s; "
          f"est. rel. RMSE {meta['estimated_relative_rmse']})")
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
