"""The ``crystalbox`` command line.

Each room of the package contributes its verbs: a module listed in
:data:`COMMAND_MODULES` defines ``register(subparsers)``, which adds its
sub-parsers and sets ``func`` (``func(args) -> int`` exit status) on each.
Command modules import heavy dependencies (Dr.Jit, Mitsuba, OpenCV) inside
their functions, so ``crystalbox --help`` stays fast.

Errors meant for people (:class:`crystalbox.errors.UserError`) are printed as
one message and exit with status 2; they never show a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .errors import UserError

#: Modules that register verbs, in the order ``--help`` lists them.
COMMAND_MODULES = (
    "crystalbox.compare.cli",  # demo, compare
    "crystalbox.renderer.cli",  # render
    "crystalbox.study.cli",  # study
    "crystalbox.scenes.cli",  # scene, export-mitsuba
    "crystalbox.verify.cli",  # verify, interface
    "crystalbox.calibrate.cli",  # simulate-photo, calibrate
    "crystalbox.align.cli",  # align
    "crystalbox.site.cli",  # site build, site add, site add-test
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="crystalbox",
        description=(
            "Verify photorealistic rendering of crystals against physics and photographs: "
            "the numerical and visual tests of Debelov & Kozlov, a polarized spectral "
            "crystal renderer, and RAW-photo calibration, alignment and comparison."
        ),
    )
    parser.add_argument("--version", action="version", version=f"crystalbox {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"crystalbox {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"crystalbox {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
