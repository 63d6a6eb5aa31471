"""CLI verbs of the calibrate room: ``simulate-photo`` and ``calibrate``."""
from __future__ import annotations

import argparse
import sys


def _simulate(args) -> int:
    from ..errors import UserError
    from .photo_scene import photo_scene_from
    from ..paths import prepare_output
    from .simulate import PhotoSettings, simulate_shots, write_shots

    prepare_output(args.output, force=args.force)
    overrides = {}
    for item in args.set or []:
        if "=" not in item:
            raise UserError(f"--set expects NAME=VALUE, got {item!r}", field="--set")
        k, v = item.split("=", 1)
        overrides[k.strip()] = v.strip()
    if args.size:
        try:
            w, h = (int(x) for x in args.size.lower().split("x"))
        except ValueError:
            raise UserError(f"--size expects WxH, got {args.size!r}", field="--size") from None
        overrides.setdefault("width", str(w))
        overrides.setdefault("height", str(h))
    if args.camera_model:
        overrides["camera_model"] = args.camera_model
    if args.illuminant:
        overrides["illuminant"] = args.illuminant
    if args.no_noise:
        overrides["noise"] = "false"
    st = PhotoSettings().with_overrides(overrides)
    st.validate()
    from ..scenes.loader import resolve_scene_path

    args.scene = str(resolve_scene_path(args.scene))
    scene = photo_scene_from(args.scene, width=st.width, height=st.height)
    hook = None
    if not args.no_crystal and scene.scene.crystals:
        # the crystal shot: the scene's crystals rendered by the crystal tracer at the
        # simulated camera
        from .crystal_shot import DEFAULT_DEFECT, make_crystal_radiance

        defect = dict(DEFAULT_DEFECT) if args.twin_defect else None
        hook = make_crystal_radiance(scene.scene, st, spp=args.crystal_spp, defect=defect,
                                     progress=True)
    shots = simulate_shots(scene, seed=args.seed, settings=st, crystal_radiance=hook)
    truth = write_shots(shots, args.output, scene_file=args.scene)
    print(f"wrote {', '.join(sorted(v['path'] for v in truth['files'].values()))} and "
          f"truth.json to {args.output}")
    if shots["crystal"] is None:
        print(f"crystal shot: {truth['crystal_shot']}")
    return 0


def _calibrate(args) -> int:
    from ..scenes.loader import resolve_scene_path
    from ..paths import prepare_output
    from .core import calibrate, write_calibration

    prepare_output(args.output, force=args.force)
    if not 0 < args.px_per_mm <= 50:
        from ..errors import UserError

        raise UserError(f"expected 0 < px per mm <= 50, got {args.px_per_mm}",
                        field="--px-per-mm")
    args.scene = str(resolve_scene_path(args.scene))
    res = calibrate(args.white, args.bare, args.scene, decode=args.decode,
                    inner_fraction=args.inner_fraction)
    out = write_calibration(res, args.output, px_per_mm=args.px_per_mm, force=args.force)
    import numpy as np

    from .core import status_summary

    wb = res["white_balance"]["neutral_camera_rgb"]
    spread = np.nanmax(res["cells"]["stderr"])
    det = res["detection"]
    wbr = res["white_balance"]
    shot = wbr["as_shot_neutral"]
    print(f"white balance (camera neutral, G = 1): R {wb[0]:.4f} B {wb[2]:.4f} from the sheet "
          f"({100 * wbr['sheet_fraction_of_frame']:.0f} % of the frame)"
          + ("" if shot is None else f"; the DNG's AsShotNeutral: R {shot[0]:.4f} B {shot[2]:.4f}"))
    for w in res["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    print(f"cells: {status_summary(res['cells']['summary'])} of the {res['layout'].rows} x "
          f"{res['layout'].cols} grid, {det['visible_rows']} rows x {det['visible_cols']} "
          "columns visible; the cells not measured keep their virtual colour")
    print(f"{det['px_per_cell']:.1f} px per cell, largest standard error {spread:.4f}; "
          f"colour matrix: {res['camera_to_xyz']['source']}")
    print(f"wrote texture.exr, cells.json, white_balance.json, camera_to_xyz.json, "
          f"calibration.json, scene.toml to {out}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate-photo",
        help="simulate the white-sheet, bare-texture and crystal RAW shots of a scene",
        description="Write white.dng, bare.dng, crystal.dng (the crystals rendered by the "
                    "crystal tracer) and truth.json: a simulated camera (real spectral "
                    "sensitivities, lamp, printed inks, Bayer mosaic, noise, vignetting, "
                    "distortion, defocus, a pose near the scene's). See docs/calibrate.md.")
    p.add_argument("scene", help="scene file (TOML) with a [texture] table")
    p.add_argument("-o", "--output", required=True, help="output directory")
    p.add_argument("--force", action="store_true",
                   help="write into an existing, non-empty output directory (its shots and "
                        "truth.json are replaced)")
    p.add_argument("--seed", type=int, default=0, help="random seed (noise, pose jitter; "
                   "default 0)")
    p.add_argument("--size", help="image size WxH in pixels (default 1200x800)")
    p.add_argument("--camera-model", help="camera sensitivities: 'Nikon 5100 (NPL)', "
                   "'Sigma SDMerill (NPL)' or 'synthetic-rggb'")
    p.add_argument("--illuminant", help="lamp spectrum: A (tungsten, default), D65, FL11, "
                   "LED-B3, blackbody:T, ...")
    p.add_argument("--no-noise", action="store_true", help="no shot or read noise")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="any simulator setting (repeatable), e.g. --set vignetting=0.2 "
                        "--set distortion=-0.05,0.01,0,0,0; --set surroundings=room puts the "
                        "box on a lamp-lit table before a room wall (with a wider lens and the "
                        "lamp as a bulb); names in docs/calibrate.md")
    p.add_argument("--crystal-spp", type=int, default=None,
                   help="samples per pixel of the crystal shot's tracer renders (default: the "
                        "supersampling squared)")
    p.add_argument("--no-crystal", action="store_true",
                   help="write only the white-sheet and bare-texture shots")
    p.add_argument("--twin-defect", action="store_true",
                   help="give the photographed crystal a defect the scene lacks (a twinned slab), "
                        "as the paper suspects of its own crystal")
    p.epilog = ("example:\n  crystalbox simulate-photo calcite_box -o photos --no-crystal "
                "--set surroundings=room")
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.set_defaults(func=_simulate)

    c = subparsers.add_parser(
        "calibrate",
        help="recolour the scene's virtual texture from RAW photos of the printed texture",
        description="White balance and flat field from the white-sheet photo, find and "
                    "rectify the texture in the bare photo (it may run out of the frame), measure "
                    "the cells it can see (the others are named: out of frame, off the sheet, "
                    "clipped, hidden, and keep their virtual colour), and write the "
                    "recoloured texture, the cell colours, the white balance, the camera-to-XYZ "
                    "matrix and a scene file pointing at the new texture.")
    c.add_argument("--white", required=True, help="RAW (or a TIFF, EXR, PNG, JPEG) of the white sheet")
    c.add_argument("--bare", required=True, help="RAW (or a TIFF, EXR, ...) of the bare texture")
    c.add_argument("--scene", required=True, help="the scene file (its [texture] layout)")
    c.add_argument("-o", "--output", required=True, help="output directory (created)")
    c.add_argument("--decode", choices=("superpixel", "full"), default="superpixel",
                   help="RAW decode: 2x2 superpixels (exact, default) or LibRaw's full-resolution "
                        "demosaic")
    c.add_argument("--inner-fraction", type=float, default=0.6,
                   help="side of the measured inner part of a cell, as a fraction (0.6)")
    c.add_argument("--px-per-mm", type=float, default=4.0,
                   help="resolution of the written texture.exr (default 4 px/mm)")
    c.add_argument("--force", action="store_true",
                   help="replace an existing output directory (otherwise it is refused before "
                        "any work and left as it is)")
    c.epilog = ("example:\n  crystalbox calibrate --white photos/white.dng --bare photos/bare.dng "
                "--scene calcite_box -o calibration\n\n"
                "exit status: 0 calibrated; 2 bad input (a missing or unreadable photo, a "
                "clipped sheet, a texture\nnot found, too few cells measured, an existing output "
                "without --force, ...)")
    c.formatter_class = argparse.RawDescriptionHelpFormatter
    c.set_defaults(func=_calibrate)
