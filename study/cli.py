"""``crystalbox study SCENE -o DIR``: error against a converged reference, and wall time,
while spp, spectral samples, trace depth, precision and effects vary."""
from __future__ import annotations

import sys
from pathlib import Path

from ..distributed import add_argument as add_dask_argument, optional as dask_client
from ..errors import UserError


def _resolution(text: str):
    import argparse

    from ..renderer.settings import parse_resolution as parse

    w, h = parse(text)
    if w < 4 or h < 4:
        raise argparse.ArgumentTypeError("width and height must be >= 4 (4x4 FLIP/CIEDE blocks)")
    return w, h


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "study", help="what accuracy costs in time: error vs a converged reference",
        description="Render SCENE at a reduced resolution while varying, one at a time and "
                    "on small grids, samples per pixel, spectral samples (3-41 and "
                    "continuous), trace depth (1-15), the local model's precision and each "
                    "effect switched off; measure trace time and the error against a "
                    "converged reference (relative RMSE, mean CIEDE2000, mean FLIP). Writes "
                    "DIR/study.csv, study.json, error_vs_time.png, pareto.png, index.html; "
                    "the reference is cached in DIR/reference.npz and reused by reruns.",
        epilog="example: crystalbox study calcite_box -o study --quick")
    p.add_argument("scene", help="scene file, or the name of a bundled scene")
    p.add_argument("-o", "--output", required=True, help="output folder (created if missing)")
    p.add_argument("--resolution", type=_resolution,
                   help="WxH (default 96x87, or 24x22 with --quick); the camera's view is kept")
    p.add_argument("--quick", action="store_true",
                   help="a small plan (tiny resolution, few points) for tests and a first look")
    p.add_argument("--seed", type=int, help="random seed (default: the scene's)")
    p.add_argument("--reference-spp", type=int,
                   help="spp of the converged reference (default: the plan's)")
    p.add_argument("--baseline-spp", type=int,
                   help="spp of every point that does not vary spp")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    add_dask_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from dataclasses import replace

    from .core import Plan, run_study

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError("expected a folder for the study's outputs", file=str(out),
                        field="--output")
    if not out.parent.exists():
        raise UserError("the output's parent folder does not exist", file=str(out.parent),
                        field="--output")
    plan = Plan.quick() if args.quick else Plan.full()
    if args.resolution:
        plan = replace(plan, resolution=tuple(args.resolution))
    for name in ("reference_spp", "baseline_spp"):
        v = getattr(args, name)
        if v is not None:
            if v < 1:
                raise UserError(f"expected a whole number >= 1, got {v}",
                                field="--" + name.replace("_", "-"))
            plan = replace(plan, **{name: v})
    if plan.reference_spp < 4 * max(plan.spp_values + (plan.baseline_spp,)):
        print("crystalbox study: warning: the reference has fewer than 4x the largest "
              "point's spp; its own noise will dominate the errors", file=sys.stderr)
    progress = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    with dask_client(args.dask) as client:
        doc = run_study(args.scene, out, plan=plan, seed=args.seed, progress=progress,
                        client=client)
    n = sum(1 for p in doc["points"] if p["status"] == "measured")
    front = [f"{p['knob']} {p['value']}" for p in doc["points"] if p["pareto"]]
    print(doc["verdict"])
    print(f"wrote {out}/index.html, study.csv, study.json ({n} measured points, "
          f"{doc['study_seconds']:.0f} s); Pareto front: {', '.join(front)}")
    return 0
