"""The paper's scene (calcite_box at 480 x 435, depth 15, 21 fixed wavelengths, polarized):
what the tracer's variance reduction buys, in one run.

1. **Efficiency** of every estimator: the plain one (every variance reduction off), each
   technique alone, and the combination (the defaults), each rendered as two independent
   halves of ``--spp`` samples (seeds 1 and 2, passes of ``--pass-spp``). The noise is the
   relative RMSE of the mean of the halves over the linear sRGB channels,
   ``sqrt(mean (a - b)^2 / 4) / mean(image)`` (as the study's ``noise`` column: no
   reference is needed, and every estimator here is unbiased, tests/renderer/
   test_variance_reduction.py), the efficiency ``1 / (noise^2 x trace seconds)``, and the
   projected time to ``--target`` ``t (noise / target)^2``.
2. **Time to ``--target``** (2 %), the plain estimator and the combination: passes are added
   to the two halves in turn until the noise of their mean is below the target; the trace
   time (kernels warm) and the wall time with the tracer's setup and warm-up are printed.
   The plain estimator stops at ``--old-max-s`` seconds; beyond that its time is projected
   from the noise it reached (noise^2 x spp is constant), labelled as such.
3. **Peak memory** (maximum resident set, ``resource.getrusage``) of a child process that
   renders two passes at 480 x 435 with the defaults, and the live-path bound.
4. **CUDA**: the combination on ``cuda_ad_spectral_polarized`` when a CUDA device is there;
   skipped (not failed) otherwise.

    python benchmarks/render_paper_scene.py [--resolution 480x435] [--spp 40] [--skip-old]

The load average is printed at the start and the end: others' jobs share the machine, so
compare rows of one run.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

import crystalbox  # noqa: F401

PAPER_S = 14.5 * 3600
PAPER_CORES = 8


def _scene(resolution, variant=None):
    from crystalbox.renderer.settings import settings_from_scene
    from crystalbox.scenes.loader import load_scene

    class A:
        spectral = None
        observer = "cie1931"
        depth = None
        no_polarization = False
        spp = None
        seed = None

    A.resolution = resolution
    rs, st, _, _ = settings_from_scene(load_scene("calcite_box"), A)
    if variant:
        st = replace(st, variant=variant)
    return rs, st


def _noise(a, b):
    """Relative RMSE of (a + b) / 2 from its two independent halves (linear sRGB)."""
    from crystalbox.study.metrics import relative_noise

    return relative_noise((a - b) ** 2 / 4.0, (a + b) / 2.0)


class Halves:
    """Two independent renders (seeds 1 and 2) grown a pass at a time."""

    def __init__(self, tracer, pass_spp):
        self.tr, self.k = tracer, pass_spp
        H, W = tracer.rs.camera.height, tracer.rs.camera.width
        self.sum = [np.zeros((H, W, 7)), np.zeros((H, W, 7))]
        self.passes = [0, 0]
        self.trace_s = 0.0
        self.cpu_s = 0.0  # CPU seconds of this process (all its threads): less load-dependent

    def add(self, h):
        t, c = time.perf_counter(), time.process_time()
        self.sum[h] += self.tr.render_pass(self.passes[h], self.k, seed=1 + h)
        self.trace_s += time.perf_counter() - t
        self.cpu_s += time.process_time() - c
        self.passes[h] += 1

    @property
    def spp(self):
        return (self.passes[0] + self.passes[1]) * self.k

    def noise(self):
        a, b = (self.sum[h] / (self.passes[h] * self.k) for h in (0, 1))
        return _noise(a, b)


def configurations(defaults):
    from crystalbox.study.variants import variance_knobs

    return variance_knobs(defaults)


def efficiency_table(rs, st, spp, pass_spp, target):
    from crystalbox.renderer.tracer import Tracer

    rows = []
    for label, over in configurations(st):
        tr = Tracer(rs, replace(st, **over))
        t = time.perf_counter()
        tr.render_pass(0, 1, seed=0)  # warm-up: kernel compilation
        warm = time.perf_counter() - t
        h = Halves(tr, pass_spp)
        while h.spp < spp:
            h.add(0)
            h.add(1)
        e = h.noise()
        rows.append({"estimator": label, "settings": over, "spp": h.spp, "trace_s": h.trace_s,
                     "cpu_s": h.cpu_s, "warm_up_s": warm, "noise": e,
                     "efficiency": 1.0 / (e * e * h.trace_s),
                     "efficiency_cpu": 1.0 / (e * e * h.cpu_s),
                     "projected_s": h.trace_s * (e / target) ** 2})
        print(f"  {label:22s} {h.spp:4d} spp  {h.trace_s:7.2f} s (CPU {h.cpu_s:7.2f} s)  noise "
              f"{e:.4f}  efficiency {rows[-1]['efficiency']:9.3g} (per CPU s "
              f"{rows[-1]['efficiency_cpu']:9.3g})  to {target:.0%}: "
              f"{rows[-1]['projected_s']:7.1f} s (projected)", flush=True)
    for key in ("efficiency", "efficiency_cpu"):
        base = rows[0][key]
        for r in rows:
            r[key + "_ratio"] = r[key] / base
    print("  efficiency / plain (wall; CPU): " + ", ".join(
        f"{r['estimator']} {r['efficiency_ratio']:.1f}x; {r['efficiency_cpu_ratio']:.1f}x"
        for r in rows))
    return rows


def time_to_target(rs, st, over, pass_spp, target, max_s=None, label=""):
    from crystalbox.renderer.tracer import Tracer

    t_wall = time.perf_counter()
    tr = Tracer(rs, replace(st, **over))
    tr.render_pass(0, 1, seed=0)
    setup = time.perf_counter() - t_wall
    h = Halves(tr, pass_spp)
    e = math.inf
    while True:
        h.add(0)
        h.add(1)
        e = h.noise()
        if e <= target or (max_s is not None and h.trace_s >= max_s):
            break
    reached = e <= target
    out = {"estimator": label, "spp": h.spp, "trace_s": h.trace_s, "cpu_s": h.cpu_s,
           "setup_and_warm_up_s": setup,
           "noise": e, "reached": reached,
           "time_to_target_s": h.trace_s if reached else h.trace_s * (e / target) ** 2}
    word = "reached" if reached else f"stopped at {max_s:g} s, projected"
    print(f"  {label:10s} {target:.0%} {word}: {out['time_to_target_s']:.1f} s of tracing "
          f"({h.spp} spp, CPU {h.cpu_s:.1f} s, noise {e:.4f}; setup + warm-up {setup:.1f} s "
          "more)", flush=True)
    return out


def peak_memory(resolution, pass_spp):
    """Maximum resident set (MiB) of a child that renders two passes with the defaults."""
    code = (
        "import resource, sys\n"
        "sys.path.insert(0, %r)\n"
        "from render_paper_scene import _scene\n"
        "from crystalbox.renderer.tracer import Tracer\n"
        "rs, st = _scene(%r)\n"
        "tr = Tracer(rs, st)\n"
        "for p in range(2): tr.render_pass(p, %d, seed=1)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)\n"
    ) % (os.path.dirname(os.path.abspath(__file__)), tuple(resolution), pass_spp)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"the memory probe failed: {r.stderr.strip()[-400:]}")
    return float(r.stdout.strip().splitlines()[-1])


def cuda(resolution, pass_spp, target):
    """The combination on the CUDA variant, or the reason it is skipped."""
    try:
        import mitsuba as mi

        if "cuda_ad_spectral_polarized" not in mi.variants():
            return None, "this Mitsuba build has no cuda_ad_spectral_polarized variant"
        mi.set_variant("cuda_ad_spectral_polarized")
    except Exception as exc:  # noqa: BLE001 -- no driver / no device: a skip, not a failure
        return None, f"no CUDA device ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
    rs, st = _scene(resolution, variant="cuda_ad_spectral_polarized")
    return time_to_target(rs, st, {}, pass_spp, target, label="cuda"), None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolution", default="480x435")
    ap.add_argument("--spp", type=int, default=40, help="samples per estimator in the "
                    "efficiency table (two halves)")
    ap.add_argument("--pass-spp", type=int, default=None,
                    help="samples per pixel per pass (default: as render.py, 2^20 paths)")
    ap.add_argument("--target", type=float, default=0.02)
    ap.add_argument("--old-max-s", type=float, default=600.0,
                    help="trace seconds after which the plain estimator's time is projected")
    ap.add_argument("--skip-old", action="store_true", help="no time-to-target of the plain "
                    "estimator")
    ap.add_argument("--skip-table", action="store_true")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)
    W, H = (int(x) for x in a.resolution.lower().split("x"))

    from crystalbox.renderer.render import MAX_LANES_PER_PASS
    from crystalbox.renderer.tracer import LIVE_BUDGET
    from crystalbox.study.variants import VARIANCE_OFF

    pass_spp = a.pass_spp or max(1, MAX_LANES_PER_PASS // (W * H))
    rs, st = _scene((W, H))
    load0 = os.getloadavg()
    print(f"calcite_box at {W}x{H}, depth {st.max_depth}, {st.spectral.mode} "
          f"{st.spectral.count} wavelengths, polarization {st.polarization}, variant "
          f"{st.variant}; passes of {pass_spp} spp; load average {load0[0]:.2f} {load0[1]:.2f} "
          f"{load0[2]:.2f}; {os.cpu_count()} CPUs")
    print(f"defaults: {json.dumps(st.variance_reduction())}")
    doc = {"resolution": [W, H], "pass_spp": pass_spp, "load_start": load0,
           "defaults": st.variance_reduction()}
    if not a.skip_table:
        print(f"1. efficiency, {a.spp} spp per estimator (two halves):")
        doc["efficiency"] = efficiency_table(rs, st, a.spp, pass_spp, a.target)
    print(f"2. time to {a.target:.0%} relative RMSE of linear sRGB (noise of two halves):")
    new = time_to_target(rs, st, st.variance_reduction(), pass_spp, a.target, label="combined")
    doc["time_to_target"] = {"combined": new}
    if not a.skip_old:
        old = time_to_target(rs, st, VARIANCE_OFF, pass_spp, a.target, max_s=a.old_max_s,
                             label="plain")
        doc["time_to_target"]["plain"] = old
        print(f"  speed-up: {old['time_to_target_s'] / new['time_to_target_s']:.1f}x "
              f"(plain {'measured' if old['reached'] else 'projected'})")
    full = new["time_to_target_s"] * (480 * 435) / (W * H)
    print(f"  paper: 14.5 h x 8 cores = {PAPER_S * PAPER_CORES / 3600:.0f} core-hours; here "
          f"{new['time_to_target_s'] * 2 / 3600:.4f} core-hours of tracing on 2 cores"
          + ("" if (W, H) == (480, 435) else f" (at {W}x{H}; x pixels: {full:.0f} s)"))
    mem = peak_memory((W, H), pass_spp)
    doc["peak_rss_mib"] = mem
    print(f"3. peak memory (child process, two passes of {pass_spp} spp at {W}x{H}, defaults): "
          f"{mem:.0f} MiB resident; live paths per bounce <= {LIVE_BUDGET}")
    res, why = cuda((W, H), pass_spp, a.target)
    doc["cuda"] = res if res is not None else {"skipped": why}
    print("4. CUDA: " + (f"{res['time_to_target_s']:.2f} s to {a.target:.0%}" if res is not None
                        else f"skipped: {why}"))
    load1 = os.getloadavg()
    doc["load_end"] = load1
    print(f"load average at the end: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(doc, f, indent=1, default=str)


if __name__ == "__main__":
    main()
