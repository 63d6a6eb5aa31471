"""Where crystalbox finds its bundled data (``data/`` at the project root).

``CRYSTALBOX_DATA`` overrides the location.
"""
from __future__ import annotations

import os
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    env = os.environ.get("CRYSTALBOX_DATA")
    return Path(env) if env else PROJECT_ROOT / "data"


def data_path(*parts: str) -> Path:
    return data_dir().joinpath(*parts)
