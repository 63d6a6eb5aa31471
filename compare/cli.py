"""``crystalbox compare`` and ``crystalbox demo``."""
from __future__ import annotations

import argparse
import sys


_EPILOG = """\
quality gates (metrics.json "gates"; the report's first line is the verdict): the
registration converged, correlates >= {cc}, shifts <= {sh:g} % of the width and scales
by <= {sc:g} %; the exposure gains are {lo:.2f}-{hi:.2f} per channel and within a factor
{sp} of each other; with --pose, the pose's RMS reprojection error is <= {rp:g} px.

example:
  crystalbox compare --photo photos/crystal.dng --scene calibration/scene.toml \\
      --pose pose.json -o compare

exit status: 0 compared and every gate holds; 1 a gate failed (the outputs are still
written; --allow-poor makes it 0); 2 bad input."""


def register(subparsers) -> None:
    from . import verdict as V

    p = subparsers.add_parser(
        "compare", help="compare a photo with the render of its calibrated scene",
        description="Decode PHOTO (flat field and camera->XYZ from the calibration), undistort "
                    "it with the pose, render the calibrated scene through the solved camera "
                    "(unless --render is given), register (ECC), match the exposure on the "
                    "uncovered texture, and write difference maps (CIEDE2000, SSIM, FLIP, "
                    "signed), per-region metrics (metrics.json) and report.html into DIR.",
        epilog=_EPILOG.format(cc=V.MIN_CORRELATION, sh=100 * V.MAX_SHIFT_FRACTION,
                              sc=100 * V.MAX_SCALE_CHANGE, lo=V.GAIN_RANGE[0],
                              hi=V.GAIN_RANGE[1], sp=V.MAX_GAIN_SPREAD,
                              rp=V.MAX_REPROJECTION_PX),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--photo", required=True, help="the crystal shot (RAW/DNG or linear TIFF)")
    p.add_argument("--scene", required=True, help="the calibrated scene.toml (crystalbox calibrate)")
    p.add_argument("--render", help="a render (EXR, R G B) at the photo's decoded size")
    p.add_argument("--pose", help="pose.json from crystalbox align (default: the scene's camera)")
    p.add_argument("--calibration", help="the calibration directory (default: the scene's)")
    p.add_argument("--spp", type=int, default=64,
                   help="samples per pixel of the render (default 64)")
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the render (default 0)")
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.add_argument("--force", action="store_true",
                   help="replace an existing output directory (otherwise it is refused before "
                        "any work)")
    p.add_argument("--allow-poor", action="store_true",
                   help="exit 0 even when a quality gate fails (the report still says FAIL)")
    from ..distributed import add_argument as add_dask_argument

    add_dask_argument(p)
    p.set_defaults(func=run_compare)

    d = subparsers.add_parser(
        "demo", help="the whole pipeline on bundled data: simulate, calibrate, align, render, "
                     "compare",
        description="Simulate RAW photos of the calcite scene (the crystal shot by the crystal "
                    "tracer, the real crystal with a twin plane), calibrate, align, render and "
                    "compare; prints the comparison's verdict and where the report is. Exit "
                    "status 1 when a quality gate fails (see compare --help).",
        epilog="example: crystalbox demo --quick -o /tmp/demo   (about 1 minute on 2 cores; "
               "the full size about 2)")
    d.add_argument("-o", "--output", default="crystalbox-demo", metavar="DIR",
                   help="output folder (default crystalbox-demo)")
    d.add_argument("--quick", action="store_true", help="reduced size (tests, CI)")
    d.add_argument("--no-defect", action="store_true",
                   help="simulate the crystal exactly as the virtual one")
    d.add_argument("--seed", type=int, default=3, help="seed of the simulated photos (default 3)")
    d.add_argument("--force", action="store_true",
                   help="replace DIR if it exists (otherwise an existing, non-empty DIR is "
                        "refused and left as it is)")
    d.set_defaults(func=run_demo)


def run_compare(args) -> int:
    from ..errors import UserError
    from .core import compare

    from ..paths import prepare_output

    if args.spp < 1:
        raise UserError("expected spp >= 1", field="--spp")
    from ..distributed import optional as dask_client

    prepare_output(args.output, force=args.force)
    with dask_client(args.dask) as client:  # the render's passes are its tasks
        rec = compare(args.photo, args.scene, args.output, render_path=args.render,
                      pose_path=args.pose, calibration=args.calibration, spp=args.spp,
                      seed=args.seed, client=client)
    print(rec["verdict"])
    print(rec["summary"])
    print(f"wrote {args.output}/metrics.json and {args.output}/report.html")
    if not rec["verdict"].startswith("PASS") and not args.allow_poor:
        print(f"crystalbox compare: error: the comparison is not to be trusted: "
              f"{rec['verdict'][len('FAIL: '):]} (see the report's gates; --allow-poor to "
              "accept it)", file=sys.stderr)
        return 1
    return 0


def run_demo(args) -> int:
    from ..calibrate.crystal_shot import DEFAULT_DEFECT
    from .demo import run_demo as demo

    from pathlib import Path

    from ..errors import UserError
    from ..paths import prepare_output

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError("exists and is not a folder", file=str(out), field="--output")
    prepare_output(out, force=args.force)
    if out.is_dir() and any(out.iterdir()):
        import shutil

        shutil.rmtree(out)
    rec = demo(args.output, quick=args.quick, defect=None if args.no_defect else DEFAULT_DEFECT,
               seed=args.seed)
    print(rec["verdict"])
    if not rec["verdict"].startswith("PASS"):
        print(f"crystalbox demo: error: the comparison failed its quality gates: "
              f"{rec['verdict'][len('FAIL: '):]}", file=sys.stderr)
        return 1
    return 0
