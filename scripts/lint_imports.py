"""Check the layer contracts of pyproject.toml (``[tool.importlinter]``) with import-linter.

import-linter finds a package's modules by walking the package's folder. crystalbox's rooms are
folders at the repository root that setuptools maps into the one package (``package-dir``), so
this script first lays the package out as an install does (each mapped folder's Python files
copied under ``crystalbox/`` in a temporary folder) and runs ``lint-imports`` on that copy.

Usage: ``python scripts/lint_imports.py`` (exit status 0 when every contract holds).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def stage_package(dest: Path) -> Path:
    """Copy the package's sources into ``dest`` laid out by their import names; returns ``dest``."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    mapping = config["tool"]["setuptools"]["package-dir"]
    for package, folder in sorted(mapping.items(), key=lambda kv: kv[0].count(".")):
        target = dest.joinpath(*package.split("."))
        shutil.copytree(ROOT / folder, target, dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return dest


def main() -> int:
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        print(f"lint_imports: {exe} not found; install import-linter (pip install -e '.[test]')",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="crystalbox-lint-") as tmp:
        stage_package(Path(tmp))
        env = dict(os.environ, PYTHONPATH=tmp)
        return subprocess.run([str(exe), str(ROOT / "pyproject.toml")], cwd=tmp, env=env).returncode


if __name__ == "__main__":
    sys.exit(main())
