"""``crystalbox site build | add | add-test``: the test collection as a static site, and its results store."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import UserError
from .store import DEFAULT_STORE

EPILOG = """\
examples:
  crystalbox site build -o site --quick          # computes the bundled model's results once, then reuses them
  crystalbox verify --model './my_model' --json mine.json
  crystalbox site add mine.json --algorithm my-renderer --version 2.1
  crystalbox site add-test my_scene.toml --expected my_scene.expected.json
  crystalbox site build -o site                  # now with my-renderer's column and the new test

The store is an SQLite file (default ./%s); its schema and the site's layout: docs/site.md.
""" % DEFAULT_STORE


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "site", help="the test collection as a static site; record results and tests in its store",
        description="Build the test collection (paper section 6) as a static site that opens from disk, and "
                    "record other algorithms' results and contributed tests in its results store (SQLite).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="site_command", metavar="ACTION")
    sub.required = True

    def store_arg(q):
        q.add_argument("--store", metavar="DB", default=DEFAULT_STORE,
                       help=f"the results store, an SQLite file (default: {DEFAULT_STORE})")

    b = sub.add_parser("build", help="write the static site",
                       description="Write the site to DIR: an index of every test with the results matrix, one "
                                   "page per test, reference images (cached in DIR: a rebuild does not re-render) "
                                   "and the results of every algorithm in the store. The bundled model's results "
                                   "are read from the store, or computed and recorded there.")
    b.add_argument("-o", "--output", metavar="DIR", required=True, help="the site's folder (created)")
    store_arg(b)
    b.add_argument("--quick", action="store_true",
                   help="reduced sizes: small reference images, verify --visual --quick, and 200 random "
                        "energy cases (when the bundled model's results are computed)")
    b.add_argument("--photos", metavar="DIR", default=None,
                   help="a 'crystalbox demo' folder (or simulate-photo output) whose shots the box scene's page "
                        "shows (simulated shots are labelled so)")
    b.add_argument("--only", metavar="PATTERN", action="append", default=None,
                   help="render reference images only for the visual tests matching this glob (repeatable); "
                        "every test still gets its page")
    b.add_argument("--adapters", metavar="LIST", default="mitsuba-fresnel,pyelli",
                   help="the adapters of other implementations whose numerical results the build computes when "
                        "the store lacks them (comma-separated; 'none': none; default: %(default)s)")
    b.add_argument("--no-run", action="store_true",
                   help="do not compute the bundled model's results: show only what the store holds")
    b.set_defaults(func=run_build)

    a = sub.add_parser("add", help="record a verify --json or verify --visual record in the store",
                       description="Record RESULTS.json (the output of 'crystalbox verify --json' or the "
                                   "report.json of 'crystalbox verify --visual') as ALGORITHM VERSION's results. "
                                   "A truncated file, an unknown test, a duplicate (same algorithm, version and "
                                   "test) or a record of another suite (hash) is refused and the store left as "
                                   "it was.")
    a.add_argument("results", metavar="RESULTS.json")
    a.add_argument("--algorithm", required=True, metavar="NAME", help="the algorithm's name (e.g. my-renderer)")
    a.add_argument("--version", required=True, metavar="V", help="the algorithm's version")
    store_arg(a)
    a.set_defaults(func=run_add)

    t = sub.add_parser("add-test", help="record a contributed test (a scene or a numerical case set)",
                       description="Check and record a contributed test: a scene file (TOML, checked by the scene "
                                   "format's schema) or a numerical case set (JSON lines of protocol requests, "
                                   "each checked by the protocol's request parser), with its expected figures "
                                   "or invariants (docs/site.md). It appears in the site when it is next built.")
    t.add_argument("source", metavar="SCENE.toml|CASES.jsonl")
    t.add_argument("--expected", required=True, metavar="EXPECTED.json",
                   help="the test's id, section, statement and expected figures (scene) or invariants (case set)")
    store_arg(t)
    t.set_defaults(func=run_add_test)


def _progress(msg: str) -> None:
    print(f"  {msg}", file=sys.stderr, flush=True)


def run_build(args) -> int:
    from .build import build_site
    from .store import Store

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError("exists and is not a folder", file=str(out), field="--output")
    photos = Path(args.photos) if args.photos else None
    from .build import ADAPTERS

    adapters = [a.strip() for a in args.adapters.split(",") if a.strip() and a.strip() != "none"]
    unknown = [a for a in adapters if a not in ADAPTERS]
    if unknown:
        raise UserError(f"unknown adapter {unknown[0]!r} (known: {', '.join(ADAPTERS)}, or 'none')", field="--adapters")
    info = build_site(out, Store(args.store), quick=args.quick, run=not args.no_run, photos=photos,
                      only=args.only, adapters=adapters, progress=_progress)
    print(f"wrote {out / 'index.html'}: {info['tests']} tests, algorithms: {', '.join(info['algorithms']) or 'none'} "
          f"({info['seconds']:.1f} s)")
    return 0


def run_add(args) -> int:
    from .contribute import add_results
    from .store import Store

    rec = add_results(Store(args.store), Path(args.results), args.algorithm, args.version)
    counts: dict = {}
    for r in rec["rows"]:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    print(f"recorded {len(rec['rows'])} {rec['kind']} results of {args.algorithm} {args.version} in {args.store} ("
          + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) + ")")
    return 0


def run_add_test(args) -> int:
    from .contribute import add_test
    from .store import Store

    rec = add_test(Store(args.store), Path(args.source), Path(args.expected))
    print(f"recorded the {rec['kind']} test {rec['id']} (sha256 {rec['sha256'][:16]}) in {args.store}")
    return 0
