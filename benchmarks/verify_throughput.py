"""Requests per second through the interface protocol: the batched server against one at a time.

Usage:  python benchmarks/verify_throughput.py [--mix 3000] [--batched 50000] [--verify-cases 20000]

The request mix is the suite's own: every case set's requests (``crystalbox verify``'s
numerical suite) and random energy cases, shuffled with a fixed seed so that any prefix has
the same composition. Both servers are ``python -m crystalbox interface`` (``--no-batch``:
the one-at-a-time path, each line answered before the next is read) driven by the suite's
client (:class:`crystalbox.verify.protocol.ModelProcess`: all requests written by one thread
while the answers are read), each after a warm-up of ``--warm`` requests (Dr.Jit's kernels
for the batch's media shapes are compiled, or loaded from its cache, then).

Rows:
  * one at a time and batched on the same ``--mix`` requests; batched on ``--batched``
    requests (the steady state of long runs);
  * where the client's time goes on the energy set (the bulk of ``--full``), per case:
    building the requests, JSON encoding, decoding the answers, the Batch of arrays; and the
    server's decoding and checking of each request (its batch path, without the solve);
  * ``crystalbox verify --cases N`` (``--verify-cases``) as a subprocess, its wall time, and
    ``--full`` (10^6 energy cases) extrapolated from it: the fixed sets' time plus the energy
    set's time per case times 10^6 (the energy set is built and answered in chunks of 50000
    cases, so its time grows linearly). ``--verify-cases 1000000`` runs ``--full`` itself.

``--baseline REV`` runs the same rows first on git revision REV of this repository (its package
tree exported to a temporary folder and put first on PYTHONPATH, for this script, its servers and
its ``crystalbox verify``), then on the working tree: old and new in one run.

Figures vary with the machine's load (printed with them); compare rows of one run.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import crystalbox  # noqa: F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)


def request_mix(count: int, energy_cases: int, seed: int = 1) -> list[dict]:
    """``count`` requests of the suite (every case set, ``energy_cases`` energy cases), shuffled."""
    from crystalbox.verify.numerical import CASE_SETS, Config, case_set_requests

    reqs = []
    for n_set in range(len(CASE_SETS)):
        for chunk, _ in case_set_requests(n_set, Config(cases=energy_cases)):
            reqs += chunk
    order = np.random.default_rng(seed).permutation(len(reqs))
    reqs = [reqs[i] for i in order]
    while len(reqs) < count:  # more than the suite holds: the mix again, with fresh ids
        reqs += [dict(r, id=f"{r['id']}/{len(reqs)}") for r in reqs[:count - len(reqs)]]
    return reqs[:count]


def rate(args_server: list[str], warm: list[dict], timed: list[dict]) -> tuple[float, float]:
    """(requests/s, seconds) of ``timed`` through a fresh server, after answering ``warm``."""
    from crystalbox.verify.protocol import ModelProcess

    p = ModelProcess([sys.executable, "-m", "crystalbox", "interface", *args_server], timeout=120,
                     startup_timeout=300)
    try:
        if warm:
            p.solve(warm)
        t0 = time.perf_counter()
        out = p.solve(timed)
        sec = time.perf_counter() - t0
    finally:
        p.close()
    assert len(out) == len(timed)
    return len(timed) / sec, sec


def client_costs(cases: int) -> dict:
    """Seconds per energy case of each step the client takes (no model involved)."""
    from crystalbox.verify import server
    from crystalbox.verify.batch import Batch
    from crystalbox.verify.numerical import CASE_SETS, Config, case_set_requests
    from crystalbox.verify.protocol import Responses, _finite_json

    n_set = next(i for i, cs in enumerate(CASE_SETS) if cs.name == "energy-random")
    t0 = time.perf_counter()
    reqs, _ = next(case_set_requests(n_set, Config(cases=cases)))
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    lines = [(_finite_json(r) + "\n").encode() for r in reqs]
    t_encode = time.perf_counter() - t0
    answers = [json.dumps(a).encode() for a in server.answer_lines([x.decode() for x in lines])]
    t0 = time.perf_counter()
    resp = Responses([json.loads(a) for a in answers], [True] * len(answers))
    t_decode = time.perf_counter() - t0
    t0 = time.perf_counter()  # the server's checks of the requests, as its batch path makes them
    decoded = [json.loads(x) for x in lines]
    eig = server.tensor_eigen(decoded) if hasattr(server, "tensor_eigen") else None
    for r in decoded:
        server.parse_request(r, eig) if eig is not None else server.parse_request(r)
    t_parse = time.perf_counter() - t0
    t0 = time.perf_counter()
    Batch(reqs, resp)
    t_batch = time.perf_counter() - t0
    return {k: v / cases for k, v in
            dict(build=t_build, encode=t_encode, decode=t_decode, batch=t_batch).items()}, t_parse / cases


def run_verify(cases: int) -> dict:
    """Wall time of ``crystalbox verify --cases N`` and the per-set times it reports."""
    argv = [sys.executable, "-m", "crystalbox", "verify"]
    argv += ["--full"] if cases == 1_000_000 else ["--cases", str(cases)]
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, check=False)  # per-set times on stderr
    wall = time.perf_counter() - t0
    sets = {m.group(1): (int(m.group(2)), float(m.group(3)))
            for m in re.finditer(r"^\s+(\S+): (\d+) requests in ([0-9.]+) s", proc.stderr, re.M)}
    summary = [x for x in proc.stdout.splitlines() if " tests pass;" in x]
    return dict(wall=wall, sets=sets, rc=proc.returncode, summary=summary[0] if summary else proc.stderr[-300:])


ROOT = Path(__file__).resolve().parents[1]


def git_head() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()


def package_tree(rev: str, into: Path) -> Path:
    """The ``crystalbox`` package of git revision ``rev`` as pyproject.toml's package-dir lays it out
    (crystalbox/ with each room folder inside it), under ``into``; returns the folder for PYTHONPATH."""
    src = into / "src"
    src.mkdir()
    archive = subprocess.run(["git", "archive", rev], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    pkg = into / "pkg"
    shutil.copytree(src / "crystalbox", pkg / "crystalbox")
    for room in ("scenes", "renderer", "calibrate", "verify", "align", "compare", "study", "site", "data"):
        if (src / room).is_dir():
            shutil.copytree(src / room, pkg / "crystalbox" / room)
    return pkg


def run_baseline(rev: str, argv: list[str]) -> None:
    """This benchmark's rows on revision ``rev``, printed as they come."""
    with tempfile.TemporaryDirectory(prefix="verify-baseline-") as tmp:
        pkg = package_tree(rev, Path(tmp))
        print(f"code: git {rev} (baseline, from {pkg})", flush=True)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(pkg)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
        subprocess.run([sys.executable, __file__, *argv], env=env, cwd=tmp, check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mix", type=int, default=3000, help="requests timed on both servers (default 3000)")
    ap.add_argument("--batched", type=int, default=50000,
                    help="requests timed on the batched server alone (default 50000; 0: skip)")
    ap.add_argument("--warm", type=int, default=2000, help="warm-up requests per server (default 2000)")
    ap.add_argument("--client-cases", type=int, default=5000,
                    help="energy cases for the client's cost per step (default 5000)")
    ap.add_argument("--verify-cases", type=int, default=20000,
                    help="crystalbox verify --cases N, then --full extrapolated (default 20000; 0: skip; "
                         "1000000: run --full)")
    ap.add_argument("--baseline", metavar="REV", help="run the rows on git revision REV first (old vs new)")
    args = ap.parse_args(argv)
    if args.baseline:
        rest = [a for a in (argv if argv is not None else sys.argv[1:]) if a not in ("--baseline", args.baseline)]
        run_baseline(args.baseline, rest)
        print(f"\ncode: the working tree (git {git_head()})")

    print(f"verify throughput: {platform.machine()}, {os.cpu_count()} logical CPUs, python "
          f"{platform.python_version()}, load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    big = max(args.mix, args.batched) + args.warm
    mix = request_mix(big, energy_cases=max(5000, big))
    warm, timed_mix, timed_big = mix[:args.warm], mix[args.warm:args.warm + args.mix], mix[args.warm:big]
    print(f"request mix: {len(mix)} requests of the suite's case sets, shuffled; warm-up {len(warm)}")

    r_old, s_old = rate(["--no-batch"], warm[:50], timed_mix)
    print(f"  one at a time (--no-batch) {len(timed_mix):7d} requests {s_old:8.1f} s {r_old:10,.0f} requests/s")
    r_new, s_new = rate([], warm, timed_mix)
    print(f"  batched                    {len(timed_mix):7d} requests {s_new:8.1f} s {r_new:10,.0f} requests/s"
          f"   {r_new / r_old:6.1f}x")
    if args.batched:
        r_big, s_big = rate([], warm, timed_big)
        print(f"  batched                    {len(timed_big):7d} requests {s_big:8.1f} s {r_big:10,.0f} requests/s"
              f"   {r_big / r_old:6.1f}x")
    print(f"load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")

    if args.client_cases:
        c, parse = client_costs(args.client_cases)
        total = sum(c.values())
        print(f"client, per energy case ({args.client_cases} cases): "
              + ", ".join(f"{k} {v * 1e6:.0f} us" for k, v in c.items())
              + f"; total {total * 1e6:.0f} us = {total * 1e6:.0f} s per 10^6 cases")
        print(f"server, per energy case: decoding and checking the request {parse * 1e6:.0f} us")

    if args.verify_cases:
        v = run_verify(args.verify_cases)
        print(f"crystalbox verify --cases {args.verify_cases}: {v['wall']:.1f} s wall (exit {v['rc']}); "
              f"{v['summary']}")
        if "energy-random" in v["sets"] and args.verify_cases < 1_000_000:
            n_e, t_e = v["sets"]["energy-random"]
            fixed = sum(t for name, (_, t) in v["sets"].items() if name != "energy-random")
            start = v["wall"] - fixed - t_e  # process starts, kernels, the table
            full = start + fixed + t_e / n_e * 1_000_000
            print(f"  energy set {n_e} cases in {t_e:.1f} s ({t_e / n_e * 1e6:.0f} us per case), other sets "
                  f"{fixed:.1f} s, the rest {start:.1f} s: --full extrapolated {full:.0f} s = {full / 60:.1f} min")
    print(f"load at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
