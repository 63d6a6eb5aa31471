"""Shared fixtures: a scene file whose OpenCV camera sees the whole texture."""
import re
from pathlib import Path

import pytest

import crystalbox  # noqa: F401  (sets up libLLVM before anything imports drjit)
from crystalbox.paths import data_path

CAMERA_BLOCK = """[camera]
kind = "opencv"
resolution = [600, 400]
fx = 930.0
fy = 930.0
cx = 299.5
cy = 199.5
pose = { look_at = { origin_mm = [0.0, -200.0, 330.0], target_mm = [0.0, 0.0, 0.0], up = [0.0, 0.0, 1.0] } }

"""


@pytest.fixture(scope="session")
def photo_scene_file(tmp_path_factory) -> Path:
    """calcite_box.toml with its camera replaced by one that frames the whole texture."""
    text = data_path("scenes", "calcite_box.toml").read_text()
    text = re.sub(r"\[camera\].*?(?=\[render\])", CAMERA_BLOCK, text, flags=re.S)
    path = tmp_path_factory.mktemp("scene") / "calcite_box_photo.toml"
    path.write_text(text)
    return path
