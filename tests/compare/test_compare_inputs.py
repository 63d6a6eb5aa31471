"""compare's inputs: a calibration it cannot use is a message naming the file and the field."""
import json

import pytest

from crystalbox.compare.core import load_calibration
from crystalbox.errors import UserError


def test_calibration_with_an_unknown_decode_names_the_field(tmp_path):
    white = tmp_path / "white.dng"
    white.write_bytes(b"not read here")
    (tmp_path / "calibration.json").write_text(json.dumps(
        {"inputs": {"white": {"path": str(white)}}, "settings": {"decode": "libraw"}}))
    (tmp_path / "camera_to_xyz.json").write_text(json.dumps(
        {"matrix_balanced_camera_rgb_to_xyz_d65": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}))
    with pytest.raises(UserError, match="settings.decode.*'libraw'") as err:
        load_calibration(tmp_path)
    assert "calibration.json" in str(err.value)
