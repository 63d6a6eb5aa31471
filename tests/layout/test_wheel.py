"""A plain (non-editable) install works from anywhere: build the wheel, install it into a fresh
virtual environment, and run two commands from a folder outside the checkout."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(cmd, **kw):
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert p.returncode == 0, f"{cmd}: rc {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p


@pytest.mark.slow
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
         timeout=600)
    (wheel,) = wheels.glob("crystalbox-*.whl")

    # A fresh environment. Its dependencies (Mitsuba, Dr.Jit, OpenCV, ...) are this
    # environment's, reached by a plain path line in a .pth file: that adds the folder to
    # sys.path without running the .pth files inside it, so the checkout's editable install
    # stays invisible and the wheel alone provides crystalbox.
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], timeout=300)
    py = venv / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"])
                .stdout.strip())
    (site / "zz_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
          str(wheel)], timeout=600)

    away = tmp_path / "elsewhere"
    away.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "CRYSTALBOX_DATA")}
    where = _run([str(py), "-c", "import crystalbox.renderer, crystalbox.paths as p; "
                  "print(crystalbox.renderer.__file__); print(p.data_dir())"],
                 cwd=away, env=env, timeout=120).stdout.split()
    assert all(Path(w).is_relative_to(site) for w in where), where

    exe = venv / "bin" / "crystalbox"
    info = json.loads(_run([str(exe), "scene", "info", "calcite_box", "--json"], cwd=away, env=env,
                           timeout=300).stdout)
    assert info["scene"]["name"] == "calcite_box"
    assert Path(info["scene"]["path"]).is_relative_to(site)
    v = _run([str(exe), "verify", "--only", "snell*"], cwd=away, env=env, timeout=600)  # rc 0: all pass
    m = re.search(r"(\d+) of (\d+) tests pass", v.stdout + v.stderr)
    assert m and m[1] == m[2] and int(m[1]) >= 5, v.stdout[-2000:]
