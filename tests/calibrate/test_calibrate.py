"""Acceptance of the calibration on simulated photos with known truth.

Compared space: CIELAB (D65 white) of the *balanced camera RGB* of each printed cell (the
white sheet = 1) mapped to XYZ by the simulator's true ``camera_to_xyz_d65`` -- the same
map for the truth and the recovered colours, so ΔE2000 measures the calibration (decode,
white balance, flat field, finding and measuring the cells), not the camera's
metamerism. The truth is computed by the simulator from exact spectral integrals of the
print's reflectance under the lamp through the camera's sensitivities, with no noise,
optics or geometry (see crystalbox.calibrate.simulate).
"""
import json

import numpy as np
import pytest

from crystalbox.calibrate.core import calibrate, write_calibration
from crystalbox.calibrate.photo_scene import PhotoScene
from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
from crystalbox.colour import D65_XYZ, delta_e_2000, xyz_to_lab
from crystalbox.errors import UserError


def delta_e_xyz(xyz1, xyz2):
    """CIEDE2000 of two XYZ sets, CIELAB on the calibration's white (D65, Y = 1)."""
    return delta_e_2000(xyz_to_lab(xyz1, D65_XYZ), xyz_to_lab(xyz2, D65_XYZ))


def _run(tmp_path, seed, scene=None, **kw):
    st = PhotoSettings(width=600, height=400, **kw)
    scene = scene or PhotoScene.default(600, 400)
    shots = simulate_shots(scene, seed=seed, settings=st)
    d = tmp_path / f"shots{seed}"
    write_shots(shots, d)
    res = calibrate(d / "white.dng", d / "bare.dng", scene)
    tr = shots["truth"]
    T = np.array(tr["camera_to_xyz_d65"])
    b = res["cells"]["balanced_camera_rgb"]
    bt = np.array(tr["cells"]["balanced_camera_rgb"])
    de = delta_e_xyz(b @ T.T, bt @ T.T)
    wb = (np.array(res["white_balance"]["neutral_camera_rgb"])
          / np.array(tr["white_balance"]["neutral_camera_rgb"]) - 1)
    return de, wb, res, tr, d


CASES = [(1, "Nikon 5100 (NPL)", "A"), (2, "Nikon 5100 (NPL)", "FL11"),
         (3, "synthetic-rggb", "A"), (4, "synthetic-rggb", "LED-B3"),
         (5, "Nikon 5100 (NPL)", "D65")]


@pytest.mark.parametrize("seed,camera,illuminant", CASES)
def test_cell_colours_and_white_balance(tmp_path, seed, camera, illuminant):
    de, wb, res, tr, _ = _run(tmp_path, seed, camera_model=camera, illuminant=illuminant)
    assert np.median(de) <= 1.0, np.median(de)
    assert de.max() <= 2.0, de.max()
    assert np.abs(wb).max() <= 0.005, wb
    # the camera -> XYZ transform from the DNG's colour matrix is the simulator's one
    T = np.array(res["camera_to_xyz"]["matrix_balanced_camera_rgb_to_xyz_d65"])
    assert np.abs(T - np.array(tr["camera_to_xyz_d65"])).max() < 2e-3


def test_noise_free_is_nearly_exact(tmp_path):
    de, wb, *_ = _run(tmp_path, 7, noise=False)
    assert de.max() < 0.2 and np.abs(wb).max() < 1e-3


def test_strong_but_realistic_optics(tmp_path):
    de, wb, *_ = _run(tmp_path, 8, vignetting=0.5, defocus_px=2.0,
                      distortion=(-0.12, 0.04, 0.0, 0.0, 0.0), pose_jitter_deg=1.0,
                      lamp_beam_deg=18.0)
    assert np.median(de) <= 1.0 and de.max() <= 2.0
    assert np.abs(wb).max() <= 0.005


@pytest.mark.slow
def test_sigma_camera_needs_more_pixels(tmp_path):
    """The Foveon-like Sigma sensitivities overlap so much that camera -> XYZ amplifies
    noise ~5x; at 1200 x 800 and a well-exposed sheet the criteria hold."""
    st = PhotoSettings(width=1200, height=800, camera_model="Sigma SDMerill (NPL)",
                       illuminant="D65", exposure=0.8)
    scene = PhotoScene.default(1200, 800)
    shots = simulate_shots(scene, seed=11, settings=st)
    write_shots(shots, tmp_path / "s")
    res = calibrate(tmp_path / "s" / "white.dng", tmp_path / "s" / "bare.dng", scene)
    T = np.array(shots["truth"]["camera_to_xyz_d65"])
    de = delta_e_xyz(res["cells"]["balanced_camera_rgb"] @ T.T,
                     np.array(shots["truth"]["cells"]["balanced_camera_rgb"]) @ T.T)
    assert np.median(de) <= 1.0 and de.max() <= 2.0


def test_writes_outputs_and_scene_reads_back(tmp_path, photo_scene_file):
    from crystalbox.calibrate.photo_scene import photo_scene_from

    scene = photo_scene_from(photo_scene_file, width=600, height=400)
    shots = simulate_shots(scene, seed=3, settings=PhotoSettings(width=600, height=400))
    write_shots(shots, tmp_path / "p", scene_file=photo_scene_file)
    res = calibrate(tmp_path / "p" / "white.dng", tmp_path / "p" / "bare.dng", photo_scene_file)
    out = write_calibration(res, tmp_path / "cal")
    names = sorted(p.name for p in out.iterdir())
    assert names == ["calibration.json", "camera_to_xyz.json", "cells.json", "scene.toml",
                     "texture.exr", "white_balance.json"]
    cells = json.loads((out / "cells.json").read_text())
    assert len(cells["cells"]) == 140 and "std" in cells["cells"][0]
    # the new scene loads (through the scene loader) and its texture holds the new colours
    again = photo_scene_from(out / "scene.toml", width=600, height=400)
    want = np.clip(res["cells"]["linear_srgb"], 0, 1)
    assert np.abs(again.layout.colors - want).max() < 1e-3
    with pytest.raises(UserError, match="exists"):
        write_calibration(res, tmp_path / "cal")


def test_cli_end_to_end(tmp_path, photo_scene_file, capsys):
    from crystalbox.cli import main

    assert main(["simulate-photo", str(photo_scene_file), "-o", str(tmp_path / "sim"),
                 "--seed", "4", "--size", "600x400", "--set", "vignetting=0.3",
                 "--crystal-spp", "4"]) == 0
    truth = json.loads((tmp_path / "sim" / "truth.json").read_text())
    assert truth["settings"]["vignetting"] == 0.3 and "white" in truth["files"]
    # the crystal shot is the tracer's render of the scene's rhomb: it differs from the bare shot
    assert "crystal" in truth["files"]
    import rawpy

    raw = {k: rawpy.imread(str(tmp_path / "sim" / f"{k}.dng")).raw_image_visible.astype(float)
           for k in ("bare", "crystal")}
    h, w = (s // 16 * 16 for s in raw["bare"].shape)
    blocks = {k: v[:h, :w].reshape(h // 16, 16, w // 16, 16).mean((1, 3)) for k, v in raw.items()}
    diff = np.abs(blocks["crystal"] - blocks["bare"]) > 0.1 * blocks["bare"].mean()
    assert 0.01 < diff.mean() < 0.5   # the rhomb covers a part of the view, not all of it
    assert main(["calibrate", "--white", str(tmp_path / "sim" / "white.dng"), "--bare",
                 str(tmp_path / "sim" / "bare.dng"), "--scene", str(photo_scene_file), "-o",
                 str(tmp_path / "cal")]) == 0
    assert main(["simulate-photo", str(photo_scene_file), "-o", str(tmp_path / "x"),
                 "--set", "nope=1"]) == 2
    assert "nope" in capsys.readouterr().err


def test_bad_inputs_are_refused_and_nothing_is_written(tmp_path):
    scene = PhotoScene.default(600, 400)
    d = tmp_path / "ok"
    write_shots(simulate_shots(scene, seed=1, settings=PhotoSettings(width=600, height=400)), d)
    # clipped white sheet
    dc = tmp_path / "clip"
    write_shots(simulate_shots(scene, seed=1, settings=PhotoSettings(width=600, height=400,
                                                                     exposure=1.4)), dc)
    with pytest.raises(UserError, match="clipped"):
        calibrate(dc / "white.dng", dc / "bare.dng", scene)
    # texture not found: the white sheet given as the bare shot
    with pytest.raises(UserError, match="texture .10 rows x 14 columns. was not found"):
        calibrate(d / "white.dng", d / "white.dng", scene)
    # the scene's grid does not match the photo: the print has twice as many, half-size cells
    L = scene.layout
    from crystalbox.scenes.texture import TextureLayout, palette_colors

    fine = TextureLayout(L.rows * 2, L.cols * 2, L.cell_mm / 2, L.border_cells * 2,
                         L.border_rgb, palette_colors("paper", L.rows * 2, L.cols * 2))
    df = tmp_path / "fine"
    write_shots(simulate_shots(PhotoScene.default(600, 400, fine), seed=1,
                               settings=PhotoSettings(width=600, height=400)), df)
    with pytest.raises(UserError, match="does not match"):
        calibrate(df / "white.dng", df / "bare.dng", scene)
    # not a RAW
    (tmp_path / "junk.dng").write_bytes(b"not a raw file at all")
    with pytest.raises(UserError, match="not a RAW"):
        calibrate(tmp_path / "junk.dng", d / "bare.dng", scene)
    assert not (tmp_path / "cal").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".calibrate-")]


def test_tiff_input_gets_a_fitted_matrix(tmp_path):
    """Linear TIFFs have no colour matrix: it is fitted to the texture's nominal colours."""
    from crystalbox.calibrate.photo import read_linear, write_linear_tiff

    scene = PhotoScene.default(600, 400)
    d = tmp_path / "s"
    shots = simulate_shots(scene, seed=2, settings=PhotoSettings(width=600, height=400))
    write_shots(shots, d)
    for n in ("white", "bare"):
        write_linear_tiff(tmp_path / f"{n}.tif", read_linear(d / f"{n}.dng", decode="full").rgb)
    res = calibrate(tmp_path / "white.tif", tmp_path / "bare.tif", scene)
    assert res["camera_to_xyz"]["source"].startswith("fitted")
    T = np.array(res["camera_to_xyz"]["matrix_balanced_camera_rgb_to_xyz_d65"])
    assert np.allclose(T @ np.ones(3), D65_XYZ, atol=1e-6)  # the sheet stays white
    tr = shots["truth"]
    wb = np.array(res["white_balance"]["neutral_camera_rgb"]) / np.array(
        tr["white_balance"]["neutral_camera_rgb"]) - 1
    assert np.abs(wb).max() < 0.01
    Tt = np.array(tr["camera_to_xyz_d65"])
    de = delta_e_xyz(res["cells"]["balanced_camera_rgb"] @ Tt.T,
                     np.array(tr["cells"]["balanced_camera_rgb"]) @ Tt.T)
    assert np.median(de) <= 1.0 and de.max() <= 2.5
