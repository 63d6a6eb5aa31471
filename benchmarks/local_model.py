"""Throughput of the local model (crystalbox.renderer.localmodel.solve), float32 and float64, vs pyElli.

Usage:  python benchmarks/local_model.py [--lanes-log2 20] [--repeats 3] [--pyelli-cases 200]

Cases (random lanes: random crystal orientation, random incident wave normal over
the incoming hemisphere, normal (0, 0, 1)):

  iso-iso         air (n = 1) -> glass (n = 1.5)
  air-calcite     air -> calcite (n_o 1.65834, n_e 1.48613, 589.3 nm)
  air-biaxial     air -> biaxial (1.3, 1.4, 1.5)
  calcite-air     calcite -> air, anisotropic incidence, mode fast/slow at random per lane
  biaxial-air     biaxial (1.3, 1.4, 1.5) -> air, likewise

(For anisotropic incidence some random lanes are not incident waves: their ray
leaves the interface, ``Solution.valid`` is False. They are solved all the same,
as a renderer's kernel would.)

What is timed: one ``solve`` over all lanes plus the power of each of the four
outgoing waves (``power``; unpolarized incidence for an isotropic incident
medium), ``dr.eval`` of those four powers and ``dr.sync_thread()`` before the
clock is read. Only what the powers need is computed (Dr.Jit drops dead code:
ray directions, for instance, are not). The first call (Python tracing + LLVM code
generation and compilation, or a load from Dr.Jit's on-disk kernel cache) is
reported separately and excluded; the steady state is the best of ``--repeats``
further calls (and the median), split into Python tracing (building the graph)
and evaluation (kernel-cache lookup + execution).

pyElli (Berreman 4x4, NumPy complex128) takes one orientation and one angle per
``Structure.evaluate`` call, so its per-solve time is measured on
``--pyelli-cases`` cases and that per-solve time is used for the ratio
("extrapolated"). Also shown: pyElli's own building blocks
(``Solver4x4.build_delta_matrix``, ``transition_matrix_halfspace``,
``transition_matrix_iso_halfspace``) batched over 2^16 lanes with NumPy, which
is the fairest vectorised comparison. pyElli needs an isotropic front medium, so
it has no anisotropic-incidence case. pyElli computes only the reflection and
transmission Jones matrices (no wave directions, no per-wave powers).
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import sys
import time

import numpy as np

import crystalbox  # noqa: F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)

CALCITE = (1.48613, 1.65834, 1.65834)   # ascending: n_e (extraordinary axis first), n_o, n_o
BIAXIAL = (1.3, 1.4, 1.5)
CASES = {
    "iso-iso": dict(incident=(1.0,) * 3, transmitted=(1.5,) * 3),
    "air-calcite": dict(incident=(1.0,) * 3, transmitted=CALCITE),
    "air-biaxial": dict(incident=(1.0,) * 3, transmitted=BIAXIAL),
    "calcite-air": dict(incident=CALCITE, transmitted=(1.0,) * 3),
    "biaxial-air": dict(incident=BIAXIAL, transmitted=(1.0,) * 3),
}


def random_rotations(rng, n):
    """Uniform random rotation matrices (from unit quaternions); columns are the crystal axes."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], -1),
        np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)], -1),
        np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -1)  # R[:, :, i] = axis i


def random_incidence(rng, n):
    """Unit wave normals uniform over the hemisphere s_z < 0 (towards the interface, normal +z)."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v[:, 2] = -np.abs(v[:, 2])
    return v


def make_inputs(rng, n):
    return dict(R=random_rotations(rng, n), s=random_incidence(rng, n), mode=rng.integers(0, 2, n) * 2 - 1)


def local_call(P, case, inp, checked=False, report=None):
    """One timed unit of work: build media, solve, powers of all four waves, eval + sync.

    ``checked``: through ``localmodel.solve_checked`` (float32 with the lanes that fail the energy
    check re-solved in float64; ``report`` receives how many).

    Returns (trace seconds, eval seconds, kernel-history records).
    """
    import drjit as dr

    from crystalbox.renderer import localmodel as lm

    F = P.Float
    R = inp["R_dr"]
    t0 = time.perf_counter()

    def med(n):
        if n[0] == n[2]:
            return lm.medium(P, n, isotropic=True)
        return lm.medium(P, n, tuple(tuple(R[i][c] for c in range(3)) for i in range(3)), isotropic=False)

    A, B = med(case["incident"]), med(case["transmitted"])
    normal = (F(0.0), F(0.0), F(1.0))
    iso = A.isotropic is True
    stokes = (F(1.0), F(0.0), F(0.0), F(0.0)) if iso else None
    kw = {} if iso else dict(mode=inp["mode_dr"])
    if checked:
        powers = lm.solve_checked(P, A, B, normal, inp["s_dr"], report=report, **kw,
                                  outputs=lambda sol: [lm.power(sol, w, stokes) for w in sol.waves])
    else:
        sol = lm.solve(P, A, B, normal, inp["s_dr"], **kw)
        powers = [lm.power(sol, w, stokes) for w in sol.waves]
    t1 = time.perf_counter()
    dr.kernel_history_clear()
    dr.eval(*powers)
    dr.sync_thread()
    t2 = time.perf_counter()
    hist = dr.kernel_history()
    return t1 - t0, t2 - t1, hist, powers


def to_dr(P, inp):
    import drjit as dr

    F = P.Float
    R = inp["R"]
    out = dict(R_dr=[[F(R[:, c, i]) for c in range(3)] for i in range(3)],
               s_dr=tuple(F(inp["s"][:, c]) for c in range(3)),
               mode_dr=P.Int(inp["mode"].astype(np.int32)))
    dr.eval(out["R_dr"], out["s_dr"], out["mode_dr"])
    dr.sync_thread()
    return out


def bench_local(P, case, inp, repeats, checked=False):
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    inp = {**inp, **to_dr(P, inp)}
    report = {}
    tr, ev, hist, powers = local_call(P, case, inp, checked, report)
    first = dict(trace=tr, eval=ev,
                 codegen_ms=sum(h.get("codegen_time", 0) for h in hist),
                 backend_ms=sum(h.get("backend_time", 0) for h in hist),
                 kernels=len(hist), disk_cache=any(h.get("cache_disk", 0) for h in hist),
                 mem_cache=all(h.get("cache_hit", 0) for h in hist) if hist else False)
    p = np.array([np.asarray(x) for x in powers])
    finite = float(np.mean(np.all(np.isfinite(p), axis=0)))
    best = None
    totals = []
    for _ in range(repeats):
        tr, ev, hist, _ = local_call(P, case, inp, checked)
        totals.append(tr + ev)
        if best is None or tr + ev < best[0] + best[1]:
            best = (tr, ev, hist)
    tr, ev, hist = best
    steady = dict(trace=tr, eval=ev, kernels=len(hist), median=float(np.median(totals)),
                  all_cached=all(h.get("cache_hit", 0) for h in hist) if hist else True,
                  resolved=report.get("resolved_in_float64", 0))
    return first, steady, finite


# ----------------------------------------------------------------------------- pyElli


def _elli_material(elli, n, R):
    from elli.dispersions import ConstantRefractiveIndex as CRI

    if n[0] == n[2]:
        return elli.IsotropicMaterial(CRI(n=n[0]))
    m = elli.BiaxialMaterial(CRI(n=n[0]), CRI(n=n[1]), CRI(n=n[2]))
    m.set_rotation(R)
    return m


def bench_pyelli_public(case, inp, n_cases):
    """Seconds per solve of pyElli's public API, one Structure.evaluate per case."""
    import elli

    if case["incident"][0] != case["incident"][2]:
        return None
    nf = case["incident"][0]
    front = elli.IsotropicMaterial(__import__("elli").dispersions.ConstantRefractiveIndex(n=nf))
    theta = np.degrees(np.arccos(-inp["s"][:n_cases, 2]))
    structs = [elli.Structure(front, [], _elli_material(elli, case["transmitted"], inp["R"][i]))
               for i in range(n_cases)]
    structs[0].evaluate(589.3, float(theta[0]))  # warm-up
    t0 = time.perf_counter()
    for i in range(n_cases):
        res = structs[i].evaluate(589.3, float(theta[i]))
        _ = res.R_matrix
    return (time.perf_counter() - t0) / n_cases


def bench_pyelli_batched(case, inp, n_lanes):
    """Seconds per solve with pyElli's Solver4x4 building blocks batched over lanes (NumPy)."""
    from elli.solver4x4 import Solver4x4 as S4

    if case["incident"][0] != case["incident"][2]:
        return None
    nf = case["incident"][0]
    R = inp["R"][:n_lanes]
    kx = nf * np.sqrt(1 - inp["s"][:n_lanes, 2] ** 2) + 0j
    eps_f = np.zeros((n_lanes, 3, 3), complex)
    eps_f[:, [0, 1, 2], [0, 1, 2]] = nf ** 2
    eps_b = (R @ np.diag(np.square(case["transmitted"])) @ np.swapaxes(R, 1, 2)).astype(complex)
    iso_b = case["transmitted"][0] == case["transmitted"][2]
    t0 = time.perf_counter()
    if iso_b:
        L = S4.transition_matrix_iso_halfspace(kx, eps_b)
    else:
        L = S4.transition_matrix_halfspace(S4.build_delta_matrix(kx, eps_b))
    m = S4.transition_matrix_iso_halfspace(kx, eps_f, inv=True) @ L
    t_ti = np.linalg.inv(m[:, 2::-2, 2::-2])
    r = m[:, 3::-2, 2::-2] @ t_ti
    _ = np.abs(r) ** 2, np.abs(t_ti) ** 2
    return (time.perf_counter() - t0) / n_lanes


# ----------------------------------------------------------------------------- main


def _code_version() -> str:
    """git HEAD and a hash of the local model's source, every module of the package in sorted order
    (the run may be of uncommitted work)."""
    import hashlib
    import subprocess
    from pathlib import Path

    from crystalbox.renderer import localmodel

    digest = hashlib.sha256()
    for path in sorted(Path(localmodel.__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        head = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", root, "diff", "--quiet", "HEAD", "--",
                                "renderer/localmodel"],
                               timeout=10).returncode != 0
    except (OSError, subprocess.SubprocessError):
        head, dirty = "?", False
    return (f"git {head}{' + uncommitted changes to renderer/localmodel' if dirty else ''}, "
            f"renderer/localmodel sha256 {digest.hexdigest()[:12]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lanes-log2", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--pyelli-cases", type=int, default=200)
    ap.add_argument("--pyelli-batch-log2", type=int, default=16)
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    args = ap.parse_args(argv)

    import drjit as dr

    from crystalbox.jit import precision

    n = 1 << args.lanes_log2
    rng = np.random.default_rng(12345)
    inp = make_inputs(rng, n)
    print(f"crystalbox {crystalbox.__version__}, drjit {dr.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()}, {os.cpu_count()} CPUs (Dr.Jit threads: "
          f"{dr.thread_count() if hasattr(dr, 'thread_count') else '?'}), "
          f"{datetime.datetime.now().isoformat(timespec='seconds')}")
    try:
        load = os.getloadavg()
        print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    except OSError:
        pass
    print(f"lanes: 2^{args.lanes_log2} = {n}; steady state = best and median of {args.repeats} calls after the first")
    print(f"code: {_code_version()}\n")

    rows = []
    for name in args.cases:
        case = CASES[name]
        row = dict(case=name)
        for prec in ("float32", "float64", "float32 checked"):
            P = precision(prec.split()[0])
            first, steady, finite = bench_local(P, case, inp, args.repeats, checked=prec.endswith("checked"))
            row[prec] = (first, steady, finite)
            extra = (f"; {steady['resolved']} lanes ({steady['resolved'] / n:.2%}) re-solved in float64"
                     if prec.endswith("checked") else "")
            print(f"  {name:12s} {prec}: first call {first['trace'] + first['eval']:.2f} s (trace "
                  f"{first['trace']:.2f} s, eval {first['eval']:.2f} s; {first['kernels']} kernel(s), codegen "
                  f"{first['codegen_ms']:.0f} ms, LLVM compile {first['backend_ms']:.0f} ms"
                  f"{', from disk cache' if first['disk_cache'] else ''}); best call: trace {steady['trace']*1e3:.0f} ms"
                  f" + eval {steady['eval']*1e3:.0f} ms, median {steady['median']*1e3:.0f} ms (kernel cache hit: {steady['all_cached']}); "
                  f"finite powers in {100*finite:.2f}% of lanes{extra}", flush=True)
        row["pyelli_public"] = bench_pyelli_public(case, inp, args.pyelli_cases)
        row["pyelli_batched"] = bench_pyelli_batched(case, inp, 1 << args.pyelli_batch_log2)
        rows.append(row)

    def rate(sec_per_solve):
        return 1.0 / sec_per_solve

    print("\nInterface solves per second (higher is better); local model: "
          "solve + 4 wave powers, evaluated, per lane")
    hdr = (f"{'case':12s} | {'f32 best':>11s} {'f32 median':>11s} | {'f64 best':>11s} {'f64 median':>11s} | "
           f"{'pyElli API*':>11s} {'pyElli batch':>12s} | {'f32/API':>8s} {'f64/API':>8s} | "
           f"{'f32/batch':>9s} {'f64/batch':>9s} | {'f32 checked':>11s} {'chk/f32':>7s}")
    print(hdr)
    print("-" * len(hdr))
    for row in rows:
        s32, s64 = row["float32"][1], row["float64"][1]
        r32 = n / (s32["trace"] + s32["eval"])
        r64 = n / (s64["trace"] + s64["eval"])
        e32, e64 = n / s32["median"], n / s64["median"]
        pa = rate(row["pyelli_public"]) if row["pyelli_public"] else None
        pb = rate(row["pyelli_batched"]) if row["pyelli_batched"] else None

        def f(x, w=11):
            return f"{x:{w}.3g}" if x is not None else f"{'n/a':>{w}s}"

        def ratio(a, b, w=8):
            return f"{a / b:{w}.0f}x" if b else f"{'n/a':>{w + 1}s}"

        ec = n / row["float32 checked"][1]["median"]
        print(f"{row['case']:12s} | {f(r32)} {f(e32)} | {f(r64)} {f(e64)} | {f(pa)} {f(pb, 12)} | "
              f"{ratio(e32, pa, 7)} {ratio(e64, pa, 7)} | {ratio(e32, pb)} {ratio(e64, pb)} | {f(ec)} {ec / e32:7.2f}")
    print(f"\nColumns: 'best' / 'median' = lanes / (Python trace + eval + sync) of one call, best and median of the "
          f"{args.repeats} calls after the first (the machine is shared: the spread is load, not the code).")
    print(f"* pyElli API: Structure.evaluate, one case per call, per-solve time measured on {args.pyelli_cases} cases "
          f"and extrapolated to a rate; pyElli batch: its Solver4x4 building blocks over "
          f"2^{args.pyelli_batch_log2} lanes with NumPy. pyElli needs an isotropic front medium: no anisotropic "
          "incidence (n/a). Ratios: the local model's median rate over pyElli's rate.")
    print("f32 checked: localmodel.solve_checked (float32; lanes whose powers miss 1 by > 2e-6 re-solved in float64), "
          "median rate; chk/f32: its ratio to plain float32 (medians of this run).")
    print("First-call (trace + JIT compile) times are listed above the table and are not in the rates.")
    try:
        load = os.getloadavg()
        print(f"load average at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
