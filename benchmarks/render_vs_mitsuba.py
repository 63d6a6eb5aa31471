"""Paths per second: crystalbox's crystal tracer against Mitsuba's own ``path`` integrator.

Same scene (the isotropic twin ``calcite_box_glass`` at n(589.3 nm)), same variant
(llvm_ad_spectral_polarized), same run, same resolution and spp, both after a warm-up
render (kernels compiled). Prints both rates and the ratio (the figure to quote).

    python benchmarks/render_vs_mitsuba.py [--resolution 320x290] [--spp 32]
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace


import crystalbox  # noqa: E402,F401


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--resolution", default="320x290")
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--depth", type=int, default=15)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args(argv)
    W, H = (int(x) for x in a.resolution.split("x"))

    import drjit as dr

    from crystalbox.jit import mitsuba
    from crystalbox.renderer import spectral as sp
    from crystalbox.renderer.settings import settings_from_scene
    from crystalbox.renderer.tracer import Tracer
    from crystalbox.renderer.world import build_mitsuba
    from crystalbox.scenes.loader import load_scene

    mi = mitsuba("llvm_ad_spectral_polarized")

    class A:
        resolution = (W, H)
        spectral = "continuous"
        observer = "cie1931"
        depth = a.depth
        no_polarization = False
        spp = None
        seed = None

    rs, st, _, _ = settings_from_scene(load_scene("calcite_box_glass"), A)
    st = replace(st, dispersion=False, spectral=sp.SpectralSettings(mode="continuous"))
    tracer = Tracer(rs, st)
    scene, info = build_mitsuba(mi, rs, twin_path=True)
    sensor = mi.load_dict(rs.camera.mitsuba_sensor(mi, spp=a.spp))
    integ = mi.load_dict({"type": "path", "max_depth": a.depth + 1, "rr_depth": 1000})
    n = W * H * a.spp

    def ours(k):
        tracer.render_pass(k, a.spp, seed=1)

    def theirs(k):
        img = mi.render(scene, sensor=sensor, integrator=integ, seed=k, spp=a.spp)
        dr.eval(img)
        dr.sync_thread()

    ours(100)
    theirs(100)  # warm-up: compile kernels
    t_ours, t_mi = [], []
    for k in range(a.repeats):
        t = time.perf_counter()
        ours(k)
        t_ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        theirs(k)
        t_mi.append(time.perf_counter() - t)
    r_ours = n / min(t_ours) / 1e6
    r_mi = n / min(t_mi) / 1e6
    print(f"scene calcite_box_glass {W}x{H}, {a.spp} spp, depth {a.depth}, variant "
          f"llvm_ad_spectral_polarized, {n / 1e6:.2f} M paths per render (best of {a.repeats})")
    print(f"crystalbox tracer : {r_ours:6.2f} M paths/s  ({min(t_ours):.2f} s)")
    print(f"mitsuba 'path'    : {r_mi:6.2f} M paths/s  ({min(t_mi):.2f} s)")
    print(f"ratio crystalbox / mitsuba = {r_ours / r_mi:.2f}x (best times)")
    pair = sorted(tm / to for to, tm in zip(t_ours, t_mi))  # adjacent runs: same load
    print(f"ratio per adjacent pair: median {pair[len(pair) // 2]:.2f}x, "
          f"range {pair[0]:.2f}-{pair[-1]:.2f}x")
    del info


if __name__ == "__main__":
    main()
