"""crystalbox on Dask distributed: what a task costs, and 1 vs 2 local workers.

Usage:  python benchmarks/dask_distributed.py [--resolution 64x58] [--spp 32] [--pass-spp 2]
                                         [--study-resolution 12x11] [--no-study] [--tasks 200]

Prints, in one run (with the load average before and after, since the machine is shared):

  render      the same render in this process, on local:1 and on local:2 (wall time of
              ``render()``, the cluster already up; the images are checked equal bit for bit)
  per pass    the serial trace time of one pass; bytes of one pass's result (W*H*7 float64)
  start-up    per worker: building the Tracer and its first pass (Dr.Jit tracing + LLVM
              compilation or a kernel-cache load) against its later passes
  overhead    per-task scheduler overhead: ``--tasks`` no-op tasks through
              crystalbox.distributed.run_in_order (the path render passes take), per task
  study       ``crystalbox study --quick`` at --study-resolution, local:1 against local:2
              (the reference's and the points' wall time together)

Figures feed the predictions in docs/distributed.md. (Not named distributed.py: run as a
script, this folder comes first on sys.path and the file would hide Dask's own package.)
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import crystalbox  # noqa: F401  (libLLVM before Dr.Jit)


def _noop(i):
    return i


def _scene(w, h):
    """calcite_box at w x h with its own settings (the study's scene set-up)."""
    from crystalbox.study.core import prepare

    _, rs, st, seed, _ = prepare("calcite_box", (w, h))
    return rs, st, seed


def bench_render(args, rs, st, seed):
    from crystalbox.distributed import connect, run_in_order
    from crystalbox.renderer.render import render

    W, H = rs.camera.width, rs.camera.height
    n_pass = -(-args.spp // args.pass_spp)
    render(rs, st, spp=args.pass_spp, seed=seed, pass_spp=args.pass_spp)  # this process's kernels
    t = time.perf_counter()
    ref, meta = render(rs, st, spp=args.spp, seed=seed, pass_spp=args.pass_spp)
    serial = time.perf_counter() - t
    per_pass = meta["timings_s"]["trace_this_run"] / n_pass
    rows = [("in this process", serial, None)]
    overhead = None
    for n in (1, 2):
        t = time.perf_counter()
        with connect(f"local:{n}", stream=open(os.devnull, "w")) as client:
            up = time.perf_counter() - t
            t = time.perf_counter()
            img, m = render(rs, st, spp=args.spp, seed=seed, pass_spp=args.pass_spp, client=client)
            wall = time.perf_counter() - t
            assert np.array_equal(img, ref), "distributed image differs from the serial one"
            rows.append((f"local:{n}", wall, up))
            workers = m["distributed"]["workers"]
            if n == 2:
                t = time.perf_counter()
                for _ in run_in_order(client, ((_noop, (i,)) for i in range(args.tasks))):
                    pass
                overhead = (time.perf_counter() - t) / args.tasks
                print("\nstart-up per worker (local:2): Tracer built, its first pass (kernels "
                      "compiled or loaded), its later passes")
                for addr, w in sorted(workers.items()):
                    later = ((w["trace_s"] - (w["first_pass_s"] or 0)) / max(1, w["passes"] - 1)
                             if w["passes"] > 1 else float("nan"))
                    print(f"  {addr}: Tracer {w['setup_s']:.2f} s, first pass "
                          f"{(w['first_pass_s'] or float('nan')):.2f} s, later passes "
                          f"{later:.3f} s each ({w['passes']} passes)")
    print(f"\nrender calcite_box {W}x{H}, {args.spp} spp in {n_pass} passes of {args.pass_spp} spp")
    print(f"  {'where':16s} {'wall s':>8s} {'vs here':>8s} {'cluster up s':>13s}")
    for name, wall, up in rows:
        print(f"  {name:16s} {wall:8.2f} {serial / wall:7.2f}x "
              f"{'' if up is None else f'{up:13.1f}'}")
    print(f"  one pass traced here: {per_pass:.3f} s; its result {W * H * 7 * 8} bytes "
          f"({W}x{H}x7 float64)")
    print(f"  scheduler overhead per task (no-op tasks, local:2): {overhead * 1e3:.2f} ms")


def bench_study(args):
    from crystalbox.cli import main

    res = args.study_resolution
    print(f"\nstudy calcite_box --quick --resolution {res}")
    times = {}
    for n in (1, 2):
        out = Path(tempfile.mkdtemp(prefix="cb-study-"))
        t = time.perf_counter()
        rc = main(["study", "calcite_box", "-o", str(out), "--quick", "--resolution", res,
                   "--quiet", "--dask", f"local:{n}"])
        times[n] = time.perf_counter() - t
        shutil.rmtree(out, ignore_errors=True)
        assert rc == 0
        print(f"  local:{n}: {times[n]:.1f} s (cluster start included)")
    print(f"  local:2 vs local:1: {times[1] / times[2]:.2f}x")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--resolution", default="64x58")
    p.add_argument("--spp", type=int, default=32)
    p.add_argument("--pass-spp", type=int, default=2)
    p.add_argument("--tasks", type=int, default=200)
    p.add_argument("--study-resolution", default="12x11")
    p.add_argument("--no-study", action="store_true")
    args = p.parse_args()
    w, h = (int(x) for x in args.resolution.lower().split("x"))
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{os.cpu_count()} CPUs; python {sys.version.split()[0]}")
    rs, st, seed = _scene(w, h)
    bench_render(args, rs, st, seed)
    if not args.no_study:
        bench_study(args)
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
