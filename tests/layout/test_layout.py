"""The house rules of docs/architecture.md, checked: layers (import-linter), one import name per
module, every package listed and its data shipped, no module too big to hold in one's head."""
from __future__ import annotations

import ast
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIR = CONFIG["tool"]["setuptools"]["package-dir"]
PACKAGES = CONFIG["tool"]["setuptools"]["packages"]
MAX_MODULE_LINES = 800

sys.path.insert(0, str(ROOT / "scripts"))
import lint_imports  # noqa: E402


def _package_folders() -> dict[str, Path]:
    """Import name -> folder, for every folder of the package that holds an ``__init__.py``."""
    found = {}
    for package, folder in PACKAGE_DIR.items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            found[".".join([package, *rel.parts])] = init.parent
    return found


def _package_sources() -> list[Path]:
    return sorted(p for folder in {ROOT / f for f in PACKAGE_DIR.values()} for p in folder.rglob("*.py"))


def test_layer_contracts_hold():
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "lint_imports.py")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-4000:] + p.stderr[-2000:]
    assert "broken" not in p.stdout.lower().replace("0 broken", "")


def test_layer_contracts_catch_backward_imports():
    """A negative control: the same check on a copy with two wrong imports must fail on both."""
    with tempfile.TemporaryDirectory() as tmp:
        staged = lint_imports.stage_package(Path(tmp))
        with open(staged / "crystalbox" / "scenes" / "__init__.py", "a") as f:
            f.write("\nfrom ..renderer import world  # noqa\n")
        with open(staged / "crystalbox" / "compare" / "core.py", "a") as f:
            f.write("\nfrom ..renderer import cli  # noqa\n")
        exe = Path(sys.executable).with_name("lint-imports")
        p = subprocess.run([str(exe), str(ROOT / "pyproject.toml")], cwd=tmp, capture_output=True,
                           text=True, timeout=300, env={"PYTHONPATH": tmp, "PATH": "/usr/bin:/bin"})
    assert p.returncode != 0
    assert "crystalbox.scenes is not allowed to import crystalbox.renderer" in p.stdout
    assert "crystalbox.compare.core -> crystalbox.renderer.cli" in p.stdout


def test_every_package_is_listed():
    assert sorted(_package_folders()) == sorted(PACKAGES)


def test_data_ships_as_package_data():
    """Every data file matches a package-data pattern, and the package finds data/ through the
    import system (so a wheel installed anywhere finds it too)."""
    from crystalbox import paths

    patterns = CONFIG["tool"]["setuptools"]["package-data"]["crystalbox.data"]
    data = ROOT / PACKAGE_DIR["crystalbox.data"]
    files = [p for p in data.rglob("*") if p.is_file() and p.suffix not in (".py", ".pyc")]
    assert files
    unshipped = [str(p.relative_to(data)) for p in files
                 if not any(p.relative_to(data).match(pat) for pat in patterns)]
    assert not unshipped, f"not shipped in a wheel: {unshipped}"
    assert paths.data_dir().resolve() == data.resolve()
    assert (paths.data_path("materials", "calcite.toml")).is_file()


def _imported_top_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("where", ["package", "tests", "benchmarks", "scripts"])
def test_one_import_name_per_module(where):
    """No file imports a room by its folder name (``import renderer``): that would load the same
    file a second time under a second name, with its own globals and caches."""
    rooms = {f for f in PACKAGE_DIR.values() if f != "crystalbox"}
    core = {p.stem for p in (ROOT / "crystalbox").glob("*.py")} - {"__init__", "__main__"}
    files = _package_sources() if where == "package" else sorted((ROOT / where).rglob("*.py"))
    bad = {str(p.relative_to(ROOT)): sorted(_imported_top_names(p) & (rooms | core))
           for p in files}
    assert not {k: v for k, v in bad.items() if v}


def test_no_module_too_big():
    big = {str(p.relative_to(ROOT)): n for p in _package_sources()
           if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not big, f"modules over {MAX_MODULE_LINES} lines: {big}"
