"""The paper's scene (calcite_box, depth 15, 21 fixed wavelengths): time to 2 % relative RMSE
(``--target``).

Renders a high-sample reference, then renders progressively (passes of --pass-spp) and
reports, after each pass, the wall time and the relative RMSE against the reference,
``sqrt(mean((img - ref)^2)) / mean(ref)`` over the linear sRGB channels. The reference's
own noise inflates that figure; it is removed assuming independent noise of variance
falling as 1/spp (``e^2 = s^2 (1/spp + 1/spp_ref)``, so ``e_true^2 = e^2 spp_ref /
(spp_ref + spp)``), and both are printed; keep spp_ref several times the spp reached. The paper: 480 x 435, depth 15, 21 samples, 14.5 h on 8 cores of a Xeon X7350.

    python benchmarks/render_paper_scene.py [--resolution 160x145] [--ref-spp 4096]

At a reduced resolution the spp needed for a given per-pixel error is the same as at
full resolution, and the time scales with the pixel count: the script prints the time
extrapolated to 480 x 435 as well (labelled as such).
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np


import crystalbox  # noqa: E402,F401

PAPER_S = 14.5 * 3600
PAPER_CORES = 8


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--resolution", default="160x145")
    ap.add_argument("--ref-spp", type=int, default=4096)
    ap.add_argument("--pass-spp", type=int, default=32)
    ap.add_argument("--max-spp", type=int, default=1024)
    ap.add_argument("--target", type=float, default=0.02)
    a = ap.parse_args(argv)
    W, H = (int(x) for x in a.resolution.split("x"))

    from crystalbox.renderer.settings import settings_from_scene
    from crystalbox.renderer.tracer import Tracer
    from crystalbox.scenes.loader import load_scene

    class A:
        resolution = (W, H)
        spectral = None
        observer = "cie1931"
        depth = None
        no_polarization = False
        spp = None
        seed = None

    rs, st, _, _ = settings_from_scene(load_scene("calcite_box"), A)
    print(f"calcite_box at {W}x{H}, depth {st.max_depth}, {st.spectral.mode} "
          f"{st.spectral.count} wavelengths, polarization {st.polarization}, variant {st.variant}")
    tracer = Tracer(rs, st)
    t = time.perf_counter()
    ref = np.zeros((H, W, 7))
    done = 0
    k = 0
    chunk = max(1, min(a.ref_spp, (1 << 20) // (W * H)))
    while done < a.ref_spp:
        s = min(chunk, a.ref_spp - done)
        ref += tracer.render_pass(10_000 + k, s, seed=99)
        done += s
        k += 1
    ref /= done
    t_ref = time.perf_counter() - t
    print(f"reference: {a.ref_spp} spp in {t_ref:.1f} s "
          f"({W * H * a.ref_spp / t_ref / 1e6:.2f} M paths/s)")
    m = float(ref[..., :3].mean())
    acc = np.zeros_like(ref)
    spp = 0
    t0 = time.perf_counter()
    reached = None
    p = 0
    while spp < a.max_spp:
        acc += tracer.render_pass(p, a.pass_spp, seed=1)
        spp += a.pass_spp
        p += 1
        el = time.perf_counter() - t0
        img = acc / spp
        e2 = float(np.mean((img[..., :3] - ref[..., :3]) ** 2)) / m**2
        e_raw = math.sqrt(e2)
        e_true = math.sqrt(e2 * a.ref_spp / (a.ref_spp + spp))
        if p % 4 == 0 or e_true <= a.target:
            print(f"  {spp:5d} spp  {el:7.2f} s  rel. RMSE {e_raw:.4f} (reference noise removed: "
                  f"{e_true:.4f})")
        if e_true <= a.target:
            reached = (spp, el)
            break
    if reached is None:
        print(f"did not reach {a.target:.0%} within {a.max_spp} spp")
        return
    spp, el = reached
    full = el * (480 * 435) / (W * H)
    print(f"{a.target:.0%} relative RMSE: {spp} spp, {el:.1f} s at {W}x{H} on this machine "
          f"(2 shared cores); extrapolated to 480x435: {full:.0f} s")
    print(f"paper: 14.5 h x 8 cores = {PAPER_S * PAPER_CORES / 3600:.0f} core-hours; "
          f"here (extrapolated): {full * 2 / 3600:.3f} core-hours "
          f"-> {PAPER_S * PAPER_CORES / (full * 2):.0f}x fewer core-seconds")


if __name__ == "__main__":
    main()
