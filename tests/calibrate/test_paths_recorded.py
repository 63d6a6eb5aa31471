"""Calibration records the photos it used by absolute path, so a later `compare` finds the white sheet
whatever folder it runs from (the demo failed with its default relative output folder)."""
import os
from pathlib import Path

import crystalbox  # noqa: F401
from crystalbox.calibrate.photo import read_linear
from crystalbox.calibrate.photo_scene import PhotoScene
from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots


def test_relative_photo_path_is_recorded_absolute(tmp_path, monkeypatch):
    st = PhotoSettings(width=120, height=80, supersample=1)
    write_shots(simulate_shots(PhotoScene.default(120, 80), seed=1, settings=st, shots=("white",)),
                tmp_path / "shots")
    monkeypatch.chdir(tmp_path)
    img = read_linear(Path("shots") / "white.dng", decode="superpixel", what="white sheet")
    recorded = Path(img.metadata()["path"])
    assert recorded.is_absolute() and recorded == (tmp_path / "shots" / "white.dng").resolve()
    os.chdir("/")
    assert recorded.is_file()
