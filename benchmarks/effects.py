"""What each skipped effect saves: the crystal tracer's time per spp, full kernel vs reduced.

Usage:  python benchmarks/effects.py [--resolution 96x87] [--spp 64] [--repeats 7] [--zoom 1]

Each row is a pair of kernels on a scene that LACKS the effect, so both give the same image
(tests/study/test_effects_on_demand.py checks that, statistically) and the difference in
time is what effects-on-demand saves:

  anisotropic solver   the glass rhomb of calcite_box_glass declared uniaxial with
                       n_o = n_e (the local model's eigenwave branch, mode bookkeeping)
                       vs the same glass as isotropic (closed-form Fresnel branch)
  Stokes algebra       calcite_box_glass with Mueller matrices vs scalar powers
                       (polarization on/off; on glass the effect is present but weak)
  hero wavelength      calcite_box_glass with a constant-index glass (n of N-BK7 at 589.3
                       nm), dispersion forced on (one wavelength per path after the
                       first crystal interface) vs off (four wavelengths share a path)
  absorption           N-BK7 with an absorption table of zeros (Beer-Lambert per segment)
                       vs no table
  all of the above     everything on vs everything off, the same constant-index glass
  calcite: Stokes      calcite_box itself, polarization on vs off (present in the scene;
                       an approximation that leaves R, G, B and S0 unchanged here, only
                       S1-S3 are lost: inside calcite the state is a mode, see docs/study.md)
  calcite: dispersion  calcite_box, dispersion on vs off (present: an approximation)

Thin plates: the crystal tracer does not trace plates (coherent plates are rendered by the
thin-plate model, renderer/thinplate.py, which has no reduced kernel), so there is nothing to skip.

What is timed: ``render(..)`` of ``--spp`` samples (the renderer's own trace time, with
``dr.sync_thread()`` before its clock is read), after one warm-up render of each kernel
whose time (Python tracing + LLVM compilation or a kernel-cache load) is printed apart.
Full and reduced renders alternate ``--repeats`` times; the best (minimum) time of each is
used, the least disturbed by other work on the machine (it is shared: 2 cores, other
users), and the median is printed too. The load average is printed with the figures.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import crystalbox  # noqa: E402,F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)


def _scene(name, W, H, zoom):
    from crystalbox.study.core import prepare

    _, rs, st, _, _ = prepare(name, (W, H))
    if zoom and zoom != 1:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "study"))
        from study_scenes import zoomed

        rs = zoomed(rs, zoom)
    return rs, st


def pairs(W, H, zoom):
    from crystalbox.optics import load_material
    from crystalbox.study.variants import (as_degenerate_uniaxial, constant_index,
                                           with_material, zero_absorption)

    glass, st = _scene("calcite_box_glass", W, H, zoom)
    calcite, cst = _scene("calcite_box", W, H, zoom)
    bk7 = load_material("bk7")
    flat = constant_index(bk7)
    out = [
        ("anisotropic solver", (with_material(glass, as_degenerate_uniaxial(bk7)), st),
         (glass, st)),
        ("Stokes algebra", (glass, st), (glass, replace(st, polarization=False))),
        ("hero wavelength", (with_material(glass, flat), replace(st, dispersion=True)),
         (with_material(glass, flat), replace(st, dispersion=False))),
        ("absorption", (with_material(glass, zero_absorption(bk7)), st), (glass, st)),
        ("all of the above",
         (with_material(glass, zero_absorption(as_degenerate_uniaxial(flat))),
          replace(st, dispersion=True, polarization=True)),
         (with_material(glass, flat), replace(st, dispersion=False, polarization=False))),
        ("calcite: Stokes", (calcite, cst), (calcite, replace(cst, polarization=False))),
        ("calcite: dispersion", (calcite, cst), (calcite, replace(cst, dispersion=False))),
    ]
    return out


def timed(rs, st, spp, seed):
    from crystalbox.renderer.render import render

    _, meta = render(rs, st, spp=spp, seed=seed)
    return meta["timings_s"]["elapsed_total"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="96x87")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--zoom", type=float, default=1.0,
                    help="focal lengths times this, crystal centred (more paths hit it)")
    args = ap.parse_args(argv)
    W, H = (int(x) for x in args.resolution.lower().split("x"))
    print(f"crystalbox {crystalbox.__version__}  {datetime.datetime.now():%Y-%m-%d %H:%M}  "
          f"{platform.machine()}, {os.cpu_count()} logical CPUs  load {os.getloadavg()[0]:.2f}")
    print(f"{W}x{H}, {args.spp} spp, zoom {args.zoom:g}, best of {args.repeats} repeats, "
          "times per spp in ms (whole image)")
    print(f"{'skipped effect':22s} {'full ms/spp':>12s} {'reduced':>9s} {'ratio':>7s} "
          f"{'saves':>7s} {'median ratio':>10s} {'warm-up full/red. s':>20s}")
    for name, (rs_f, st_f), (rs_r, st_r) in pairs(W, H, args.zoom):
        t = time.perf_counter()
        timed(rs_f, st_f, 1, 7919)
        warm_f = time.perf_counter() - t
        t = time.perf_counter()
        timed(rs_r, st_r, 1, 7919)
        warm_r = time.perf_counter() - t
        tf, tr = [], []
        for i in range(args.repeats):
            tf.append(timed(rs_f, st_f, args.spp, i) / args.spp)
            tr.append(timed(rs_r, st_r, args.spp, i) / args.spp)
        f, r = float(np.min(tf)), float(np.min(tr))
        mf, mr = float(np.median(tf)), float(np.median(tr))
        print(f"{name:22s} {1e3 * f:12.3f} {1e3 * r:9.3f} {r / f:7.3f} {1 - r / f:7.1%} "
              f"{mr / mf:10.3f} {warm_f:9.2f} / {warm_r:.2f}")
    print("ratio = reduced / full best time per spp (< 1: the reduced kernel is faster); "
          f"load at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
