"""``crystalbox verify`` (the numerical suite) and ``crystalbox interface`` (the bundled model).

``crystalbox verify [--model CMD] [--json FILE] [--timeout S] [--max-seconds S] [--cases N]`` runs the
suite of :mod:`crystalbox.verify.numerical` against a local model that speaks the
interface protocol (default: the bundled one, ``python -m crystalbox interface``),
prints a table and exits 1 when a test fails. ``crystalbox verify --visual [-o DIR] [--full]``
runs the visual tests of the paper's section 4 (:mod:`crystalbox.verify.visual`) and writes
their images, measurements and verdicts to DIR (report.json, report.html, PNGs).
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from ..distributed import add_argument as add_dask_argument, optional as dask_client
from ..errors import UserError


#: default bounds of a whole run (s): the default suite takes about 30 s on a loaded 2-core
#: machine, so these only stop a run that has gone wrong
MAX_SECONDS = 1800.0
MAX_SECONDS_FULL = 6 * 3600.0


EPILOG = """\
examples:
  crystalbox verify                                    # the bundled model, about 30 s
  crystalbox verify --model './my_model --stdio' --json results.json
  crystalbox verify --visual --quick -o visual-report  # the visual tests, about 2 min

A model that hangs or dies fails the test it was answering at once; it is restarted once per
run, and a model that never answers stops the run after --startup-timeout + --timeout seconds.

A model may answer a request it cannot handle with {"id": ..., "error": {"code": "unsupported"}}:
those cases are left out of every test, a test with no case left is reported "unsupported"
(neither passed nor failed), and the exit status is 0 when every other test passes.
Adapters for other implementations: --model 'python -m crystalbox.verify.adapters.mitsuba_fresnel'
or 'python -m crystalbox.verify.adapters.pyelli' (docs/verify.md).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "verify", help="run the paper's numerical tests against a local model",
        description="Run the numerical test suite (Debelov & Kozlov, section 3, plus energy conservation "
                    "and the hard cases) against a local model speaking the interface protocol "
                    "(docs/interface-protocol.md). Exit status 1 when a test fails; tests the model answers "
                    "only with 'unsupported' are reported as unsupported and do not fail the run.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", metavar="CMD", default=None,
                   help="command that starts the model (shell-split); default: the bundled "
                        "'python -m crystalbox interface'")
    p.add_argument("--json", metavar="FILE", default=None, help="also write the results as JSON to FILE")
    p.add_argument("--timeout", metavar="S", type=float, default=10.0,
                   help="seconds to wait for each answer (default 10)")
    p.add_argument("--startup-timeout", metavar="S", type=float, default=60.0,
                   help="extra seconds for the first answer of a fresh model process (default 60)")
    p.add_argument("--max-seconds", metavar="S", type=float, default=None,
                   help=f"bound on the whole run: tests not finished by then fail as 'not run' "
                        f"(default {MAX_SECONDS:g}; with --full {MAX_SECONDS_FULL:g}; 0: no bound)")
    p.add_argument("--cases", metavar="N", type=int, default=5000,
                   help="random cases for energy conservation (default 5000; --full: 1000000)")
    p.add_argument("--full", action="store_true",
                   help="the full-size run: --cases 1000000; with --visual, the scenes' own resolutions")
    p.add_argument("--quick", action="store_true",
                   help="with --visual: the quick size (smaller images, fewer rays and wavelengths): about "
                        "2 minutes on a shared 2-core machine, against 3 to 8 for the default CI size")
    p.add_argument("--precision", choices=("float64", "float32"), default="float64",
                   help="the arithmetic the model works in: float32 raises the tolerances below 1e-4 "
                        "(dimensionless and angles) to 1e-4 and scales the condition-based ones by "
                        "float32's epsilon (docs/verify.md, 'Precision tiers'; default: %(default)s)")
    p.add_argument("--seed", type=int, default=20260114, help="random seed (default 20260114)")
    p.add_argument("--only", metavar="PATTERN", action="append", default=None,
                   help="run only the tests whose id matches this glob (repeatable), e.g. 'brewster.*'")
    p.add_argument("--list", action="store_true", help="list the tests and exit")
    p.add_argument("--quiet", action="store_true", help="print only failing tests and the summary")
    p.add_argument("--visual", action="store_true",
                   help="the visual tests of section 4 (conoscopy, interference colours, conical refraction)")
    p.add_argument("-o", "--output", metavar="DIR", default=None,
                   help="with --visual: directory for the report (default: visual-report)")
    add_dask_argument(p)
    p.set_defaults(func=run_verify)
    register_interface(subparsers)


def register_interface(subparsers) -> None:
    p = subparsers.add_parser(
        "interface", help="serve the bundled local model over the interface protocol (JSON Lines)",
        description=(
            "Serve crystalbox's local model (the plane-wave interface solver the renderer runs) over "
            "the interface protocol, version 1 (docs/interface-protocol.md): one JSON request per line "
            "on standard input, one JSON response per line on standard output, in order, flushed, "
            "until the input ends. The lines that have arrived are answered together, as one "
            "vectorized solve (a client that waits for each answer gets it at once); --no-batch "
            "answers each line on its own before reading the next: the answers are the same, "
            "bit for bit. Example:\n  echo '{\"id\":\"a\",\"normal\":[0,0,1],\"media\":"
            "{\"incident\":{\"type\":\"isotropic\",\"n\":1},\"transmitted\":{\"type\":\"isotropic\","
            "\"n\":1.5}},\"incident\":{\"wave_normal\":[0,0,-1],\"stokes\":[1,0,0,0],\"e1\":[1,0,0]}}' "
            "| crystalbox interface"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version-info", action="store_true", help="print the model and protocol versions and exit")
    p.add_argument("--no-batch", action="store_true",
                   help="answer one request at a time, each before reading the next (slower; the same answers)")
    p.set_defaults(func=_run_interface)


def _run_interface(args) -> int:
    from .. import __version__
    from .server import PROTOCOL_VERSION, serve

    if args.version_info:
        print(json.dumps({"model": "crystalbox", "version": __version__, "protocol": PROTOCOL_VERSION}))
        return 0
    return serve(batch=not args.no_batch)


def _fmt_err(x: float) -> str:
    if not math.isfinite(x):
        return "inf"
    return f"{x:.2e}" if x else "0"


def format_table(results, *, quiet=False) -> str:
    rows = [("test", "section", "statement", "tolerance", "worst error", "verdict")]
    for r in results:
        if quiet and r.ok:
            continue
        o = r.outcome
        stmt = r.check.statement
        if len(stmt) > 72:
            stmt = stmt[:69] + "..."
        tol = f"{r.tolerance:g}" + (f" {r.check.unit}" if r.check.unit else "")
        status = r.status
        rows.append((r.check.id, r.check.section, stmt, tol, "-" if status == "unsupported" else _fmt_err(o.worst),
                     {"pass": "pass", "fail": "FAIL", "not_run": "FAIL (not run)"}.get(status, status)))
    widths = [max(len(row[i]) for row in rows) for i in range(6)]
    lines = []
    for j, row in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    details = []
    for r in results:
        o = r.outcome
        if r.status == "unsupported":
            if not quiet:
                details.append(f"  {r.check.id}: unsupported by the model ({o.unsupported} requests)")
        elif not r.passed:
            where = f" (worst case {o.worst_case})" if o.worst_case else ""
            details.append(f"  {r.check.id}: {o.failures} of {o.cases} cases over tolerance{where}"
                           + (f"; {o.message}" if o.message else ""))
        elif o.message and not quiet:
            details.append(f"  {r.check.id}: {o.message[6:] if o.message.startswith('note: ') else o.message}")
        if r.passed and o.unsupported and not quiet:
            details.append(f"  {r.check.id}: judged on {o.cases} answered cases; {o.unsupported} requests "
                           f"answered unsupported")
    if details:
        lines += ["", "details:"] + details
    return "\n".join(lines)


def _suite_hash() -> str:
    """Hash of the suite's own source: the 'input' that fixes every request and expected value."""
    from .hashes import numerical_suite_sha256

    return numerical_suite_sha256()


#: the protocol's optional version request (docs/interface-protocol.md, "Version request")
VERSION_REQUEST = {"id": "version_info", "version_info": True}


def model_info(session, bundled: bool) -> dict:
    """Name and version of the model: the bundled one's own, else its answer to the version
    request (sent after the suite, so it cannot disturb the run), else the command as its name."""
    from .. import __version__
    from .protocol import ModelFailure

    info = {"name": session.command, "version": None, "protocol": None, "command": session.command}
    if bundled:
        return dict(info, name="crystalbox", version=__version__, protocol=1)
    if session.given_up is not None or session.valid_answers == 0 or session._proc is None:
        return info  # the probe must not start (or restart) the model
    # the probe is not part of the suite: its failures and its request are not the run's
    n_failures, given_up, n_requests = len(session.failures), session.given_up, session.timing.requests
    try:
        answer = session.solve([VERSION_REQUEST])[0]
    except ModelFailure:
        answer = {}
    finally:
        del session.failures[n_failures:]
        session.given_up, session.timing.requests = given_up, n_requests
    if isinstance(answer, dict) and isinstance(answer.get("model"), str) and "error" not in answer:
        info.update(name=answer["model"], version=None if answer.get("version") is None else str(answer["version"]),
                    protocol=answer.get("protocol"))
    return info


def run_verify(args) -> int:
    from . import numerical
    from .protocol import ModelFailure, ModelSession, split_command

    if args.visual:
        from .visual_report import run_visual

        return run_visual(args)
    if args.list:
        for cs, ch in numerical.catalogue():
            print(f"{ch.id:28s} {ch.section:12s} tol {ch.tolerance:<8g} {ch.statement}")
        return 0
    cases = 1_000_000 if args.full else args.cases
    if cases < 1:
        raise UserError("expected a positive number of cases", field="--cases")
    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise UserError(f"expected a positive number of seconds, got {args.timeout:g}", field="--timeout")
    if not (args.startup_timeout >= 0 and math.isfinite(args.startup_timeout)):
        raise UserError(f"expected zero or a positive number of seconds, got {args.startup_timeout:g}",
                        field="--startup-timeout")
    max_seconds = args.max_seconds
    if max_seconds is None:
        max_seconds = MAX_SECONDS_FULL if args.full else MAX_SECONDS
    if not (max_seconds >= 0 and math.isfinite(max_seconds)):
        raise UserError(f"expected zero (no bound) or a positive number of seconds, got {max_seconds:g}",
                        field="--max-seconds")
    argv = split_command(args.model)
    patterns = args.only

    def select(check_id):
        return patterns is None or any(fnmatch.fnmatchcase(check_id, p) for p in patterns)

    if patterns and not any(select(ch.id) for _, ch in numerical.catalogue()):
        raise UserError(f"no test matches {', '.join(patterns)} (see 'crystalbox verify --list')", field="--only")
    cfg = numerical.Config(cases=cases, seed=args.seed, precision=args.precision)
    if args.dask is not None:
        from .numerical.distributed import run_suite_dask

        t0 = time.perf_counter()
        with dask_client(args.dask) as client:
            results, session = run_suite_dask(
                client, argv, cfg, select=select, timeout=args.timeout,
                startup_timeout=args.startup_timeout, max_seconds=max_seconds,
                progress=not args.quiet)
        session.command = shlex.join(argv)
        elapsed = time.perf_counter() - t0
        # on Dask the models ran on the workers: the bundled one names itself, another its command
        info = model_info(session, bundled=True) if args.model is None else \
            {"name": session.command, "version": None, "protocol": None, "command": session.command}
        return _report(args, results, session, cases, max_seconds, patterns, elapsed, info)

    def waiting(seconds):
        print(f"  waiting for the model ({seconds:.0f} s)", file=sys.stderr, flush=True)

    session = ModelSession(argv, timeout=args.timeout, startup_timeout=args.startup_timeout,
                           max_seconds=max_seconds, on_wait=None if args.quiet else waiting)
    print(f"crystalbox verify: model {session.command}", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        # fail early and clearly when the command cannot even be started
        try:
            session._process()
        except ModelFailure as exc:
            if exc.kind == "start":
                raise UserError(str(exc.message), field="--model") from None
            raise
        results = numerical.run_suite(session, cfg, select=select,
                                      progress=None if args.quiet else (lambda m: print("  " + m, file=sys.stderr,
                                                                                        flush=True)))
        elapsed = time.perf_counter() - t0
        info = model_info(session, bundled=args.model is None) if args.json else None
    finally:
        session.close()
    return _report(args, results, session, cases, max_seconds, patterns, elapsed, info)


def _report(args, results, session, cases, max_seconds, patterns, elapsed, info) -> int:
    """The table, the summary line and the JSON of a numerical run (in-process or on Dask)."""
    from .. import __version__

    if session.never_answered:
        # not one valid answer: the command does not speak the protocol, a table of failures would hide that
        raise UserError(f"the model {session.command!r} never answered: {session.failures[0]} (it must "
                        "answer each JSON line on its stdin with one JSON line on its stdout, flushed: "
                        "docs/interface-protocol.md)", field="--model")
    failed = [r for r in results if not r.ok]
    counts = {k: sum(r.status == k for r in results) for k in ("pass", "fail", "unsupported", "not_run")}
    print(format_table(results, quiet=args.quiet))
    rate = session.timing.requests / session.timing.seconds if session.timing.seconds else 0.0
    unsupported = f" ({counts['unsupported']} unsupported by the model)" if counts["unsupported"] else ""
    print(f"\n{counts['pass']} of {len(results) - counts['unsupported']} tests pass{unsupported}; "
          f"{session.timing.requests} requests "
          f"in {elapsed:.1f} s ({rate:,.0f} answers/s through the protocol), model started {session.starts} "
          f"time(s)" + (f"; {len(session.failures)} model failure(s)" if session.failures else ""))
    stopped = None
    if session.given_up is not None:
        if session.given_up.kind == "deadline":
            stopped = f"stopped: the run's bound of {max_seconds:g} s (--max-seconds) was reached"
        else:
            stopped = f"stopped: the model {session.command!r} was not tried again after: {session.given_up}"
        print(stopped)
    if args.json:
        suite_sha = _suite_hash()
        tests = []
        for r in results:
            t = r.as_dict()
            t.update(model_name=info["name"], model_version=info["version"], precision=args.precision,
                     suite_sha256=suite_sha,
                     crystalbox_version=__version__)
            tests.append(t)
        doc = {
            "format": "crystalbox-verify-results/1",
            "crystalbox_version": __version__,
            "suite_sha256": suite_sha,
            "model": session.command,
            "model_info": info,
            "settings": {"cases": cases, "seed": args.seed, "precision": args.precision, "timeout_s": args.timeout,
                         "startup_timeout_s": args.startup_timeout, "max_seconds": max_seconds,
                         "only": patterns},
            "python": platform.python_version(),
            "elapsed_s": round(elapsed, 3),
            "requests": session.timing.requests,
            "model_starts": session.starts,
            "model_failures": session.failures,
            "stopped": stopped,
            "passed": not failed,
            "counts": counts,
            "tests": tests,
        }
        path = Path(args.json)
        tmp = path.with_name(path.name + f".tmp{os.getpid()}")
        try:
            tmp.write_text(json.dumps(doc, indent=2) + "\n")
            os.replace(tmp, path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise UserError(f"cannot write the results: {exc.strerror}", file=str(path), field="--json") from None
    return 1 if failed else 0

