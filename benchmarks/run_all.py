"""Run every benchmark in this folder, one after the other, and say which ran.

Usage:  python benchmarks/run_all.py [--quick] [NAME ...]

Each benchmark script runs as its own process with this interpreter (Mitsuba's variant and
Dr.Jit's state are per process), its output passed through as it comes. At the end, one line
per benchmark: ok or failed (its exit status), and its wall time. The exit status is 1 when
any failed. ``--quick`` passes each benchmark its reduced-size options (:data:`QUICK`): a
smoke run in minutes, whose figures are not the ones to quote. ``NAME`` (``local_model``,
``effects``, ...) runs only those. Benchmarks print figures and ratios; nothing here asserts
a speed.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: reduced-size options per benchmark for ``--quick`` (see each script's --help)
QUICK = {
    "local_model": ["--lanes-log2", "14", "--repeats", "2", "--pyelli-cases", "5",
                    "--pyelli-batch-log2", "10"],
    "render_vs_mitsuba": ["--resolution", "96x87", "--spp", "8", "--repeats", "2"],
    "render_paper_scene": ["--resolution", "32x29", "--spp", "8", "--pass-spp", "4",
                           "--target", "0.1", "--old-max-s", "5"],
    "effects": ["--resolution", "24x22", "--spp", "4", "--repeats", "2"],
    "dask_distributed": ["--resolution", "32x29", "--spp", "8", "--tasks", "50", "--no-study"],
    "verify_throughput": ["--mix", "300", "--batched", "2000", "--warm", "300", "--client-cases", "500",
                          "--verify-cases", "0"],
}


def benchmarks() -> list[str]:
    """The benchmark scripts here (every ``*.py`` but this one and private modules)."""
    return sorted(p.stem for p in HERE.glob("*.py")
                  if p.name != Path(__file__).name and not p.name.startswith("_"))


def main(argv=None) -> int:
    names = benchmarks()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="reduced sizes: a smoke run, not figures to quote")
    ap.add_argument("names", nargs="*", metavar="NAME", help=f"only these ({', '.join(names)})")
    args = ap.parse_args(argv)
    unknown = [n for n in args.names if n not in names]
    if unknown:
        ap.error(f"no benchmark {', '.join(unknown)} (there are: {', '.join(names)})")
    results = []
    for name in args.names or names:
        cmd = [sys.executable, str(HERE / f"{name}.py")]
        if args.quick:
            cmd += QUICK.get(name, [])
        full = " (no quick options: full size)" if args.quick and name not in QUICK else ""
        print(f"=== {name}: {' '.join(cmd[1:])}{full}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, check=False).returncode
        results.append((name, rc, time.perf_counter() - t0))
        print(flush=True)
    print("=== summary" + (" (--quick)" if args.quick else ""))
    for name, rc, sec in results:
        state = "ok" if rc == 0 else f"failed (exit {rc})"
        print(f"{name:20s} {state:18s} {sec:8.1f} s")
    return 1 if any(rc != 0 for _, rc, _ in results) else 0


if __name__ == "__main__":
    sys.exit(main())
