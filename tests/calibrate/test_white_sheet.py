"""The white sheet is found, not assumed: a lamp-lit table, a room wall and the lamp itself in
the white-sheet frame must not move the white balance.

Truth from the simulator's inputs: the neutral is the paper's camera response under the lamp
(``truth["white_balance"]``), the cells' balanced camera RGB are spectral integrals
(``truth["cells"]``), the sheet's outline is its corners projected through the true camera
(``truth["image_points"]["sheet_corners_px"]``) -- none of it from calibrate's arithmetic.
"""
import json

import numpy as np
import pytest

from crystalbox.calibrate import core, white as W
from crystalbox.calibrate.photo import read_linear, write_dng
from crystalbox.calibrate.photo_scene import PhotoScene
from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
from crystalbox.colour import D65_XYZ, delta_e_2000, xyz_to_lab
from crystalbox.errors import UserError

# the room, with the lamp lowered into the frame (it clips)
ROOM = PhotoSettings(width=1200, height=800, supersample=2).with_overrides(
    {"surroundings": "room", "lamp_offset_mm": "0,0,-200"})


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    scene = PhotoScene.default(1200, 800)
    shots = simulate_shots(scene, seed=4, settings=ROOM, shots=("white", "bare"))
    d = tmp_path_factory.mktemp("room")
    write_shots(shots, d)
    return scene, shots, d


def delta_e_xyz(xyz1, xyz2):
    return delta_e_2000(xyz_to_lab(xyz1, D65_XYZ), xyz_to_lab(xyz2, D65_XYZ))


def _naive_neutral(rgb):
    """What a white balance over every bright pixel gives (the threshold the sheet finder
    replaced): medians of R/G and B/G where the frame exceeds 12 % of its 99th percentile."""
    lum = rgb.mean(-1)
    m = lum > 0.12 * np.percentile(lum, 99.0)
    return np.array([np.median(rgb[..., 0][m] / rgb[..., 1][m]), 1.0,
                     np.median(rgb[..., 2][m] / rgb[..., 1][m])])


def test_lit_room_keeps_white_balance_and_colours(room):
    scene, shots, d = room
    tr = shots["truth"]
    true_n = np.array(tr["white_balance"]["neutral_camera_rgb"])
    # the case is hard: the bright pixels' median is far off the sheet's neutral
    naive = _naive_neutral(read_linear(d / "white.dng", decode="superpixel").rgb)
    assert np.abs(naive / true_n - 1).max() > 0.05, naive / true_n
    res = core.calibrate(d / "white.dng", d / "bare.dng", scene)
    wb = np.array(res["white_balance"]["neutral_camera_rgb"]) / true_n - 1
    assert np.abs(wb).max() <= 0.005, wb
    T = np.array(tr["camera_to_xyz_d65"])
    de = delta_e_xyz(res["cells"]["balanced_camera_rgb"] @ T.T,
                     np.array(tr["cells"]["balanced_camera_rgb"]) @ T.T)
    assert np.median(de) <= 1.0 and de.max() <= 2.0, (np.median(de), de.max())
    # both neutrals reported, and they agree (the simulator writes the true AsShotNeutral)
    rep = res["white_balance"]
    assert np.allclose(rep["as_shot_neutral"], true_n, rtol=1e-4)
    assert rep["as_shot_relative_difference"] < 0.005
    assert rep["lit_not_sheet_fraction_of_frame"] > 0.1
    assert not [w for w in res["warnings"] if "AsShotNeutral" in w]


def test_the_sheet_found_is_the_sheet(room):
    """The sheet mask against the truth's sheet outline (superpixels: full-resolution pixel
    p lies at image pixel (p - 0.5) / 2)."""
    import cv2

    scene, shots, d = room
    white = read_linear(d / "white.dng", decode="superpixel")
    bare = read_linear(d / "bare.dng", decode="superpixel")
    wf = W.white_flat(white)
    N = np.where(wf["valid"][..., None], bare.rgb / wf["flat"], 0).astype(np.float32)
    mapping, _ = core.locate_texture(N, wf["valid"], scene.layout)
    found = W.find_sheet(white, wf, W.texture_mask(N.shape[:2],
                                                   core.texture_outline_px(mapping, scene.layout)))
    corners = (np.array(shots["truth"]["image_points"]["sheet_corners_px"]) - 0.5) / 2
    truth = np.zeros(N.shape[:2], np.uint8)
    cv2.fillPoly(truth, [np.round(corners * 16).astype(np.int32)], 1, shift=4)
    truth = truth.astype(bool)
    sheet = found["valid"]
    iou = (sheet & truth).sum() / (sheet | truth).sum()
    assert iou > 0.95, iou
    assert found["sheet_fraction_of_frame"] == pytest.approx(truth.mean(), rel=0.05)


def test_lamp_in_frame_may_clip_but_the_sheet_may_not(room, tmp_path):
    scene, shots, d = room
    white = read_linear(d / "white.dng", decode="superpixel")
    assert white.clipped.any()          # the lamp in the frame reaches the white level
    # the same frame with the sheet over-exposed is refused, naming the file and the cause
    st = ROOM.with_overrides({"exposure": "1.3"})
    over = simulate_shots(scene, seed=4, settings=st, shots=("white", "bare"))
    write_shots(over, tmp_path / "over")
    with pytest.raises(UserError, match="white sheet is clipped") as e:
        core.calibrate(tmp_path / "over" / "white.dng", tmp_path / "over" / "bare.dng", scene)
    assert "white.dng" in str(e.value)


def test_as_shot_neutral_far_from_the_sheet_warns(room, tmp_path):
    """A camera white balance preset for daylight under a tungsten lamp: the DNG's neutral is
    far from the sheet's; calibrate keeps the sheet's, reports both, and says so."""
    scene, shots, d = room
    st = shots["settings"]
    wrong = np.array(shots["truth"]["dng"]["as_shot_neutral"]) * [0.7, 1.0, 1.5]
    for name in ("white", "bare"):
        write_dng(tmp_path / f"{name}.dng", shots[name]["mosaic"], black_level=st.black_level,
                  white_level=st.white_level, color_matrices=shots["color_matrices"],
                  as_shot_neutral=wrong)
    res = core.calibrate(tmp_path / "white.dng", tmp_path / "bare.dng", scene)
    true_n = np.array(shots["truth"]["white_balance"]["neutral_camera_rgb"])
    assert np.abs(np.array(res["white_balance"]["neutral_camera_rgb"]) / true_n - 1).max() < 0.005
    assert res["white_balance"]["as_shot_relative_difference"] > 0.3
    warned = [w for w in res["warnings"] if "AsShotNeutral" in w]
    assert warned and "bound 5 %" in warned[0]
    out = core.write_calibration(res, tmp_path / "cal")
    rec = json.loads((out / "calibration.json").read_text())
    assert any("AsShotNeutral" in w for w in rec["warnings"])


def test_tinted_paper_sets_the_neutral(tmp_path):
    """An off-white (yellowish) paper: the neutral is that paper's response, as the truth's
    spectral integral says, and differs clearly from the untinted paper's."""
    scene = PhotoScene.default(1200, 800)
    st = ROOM.with_overrides({"paper_tint": "0.08"})
    shots = simulate_shots(scene, seed=5, settings=st, shots=("white", "bare"))
    write_shots(shots, tmp_path)
    res = core.calibrate(tmp_path / "white.dng", tmp_path / "bare.dng", scene)
    true_n = np.array(shots["truth"]["white_balance"]["neutral_camera_rgb"])
    plain = simulate_shots(scene, seed=5, settings=ROOM, shots=())["truth"]
    plain_n = np.array(plain["white_balance"]["neutral_camera_rgb"])
    assert np.abs(true_n / plain_n - 1).max() > 0.015
    assert np.abs(np.array(res["white_balance"]["neutral_camera_rgb"]) / true_n - 1).max() \
        <= 0.005


def test_too_little_sheet_is_refused(room, tmp_path):
    """A texture outline that falls on no sheet (a white shot of something else)."""
    scene, shots, d = room
    white = read_linear(d / "white.dng", decode="superpixel")
    wf = W.white_flat(white)
    mask = np.zeros(white.rgb.shape[:2], bool)
    mask[:20, :20] = True               # a corner of the frame: dark box, no sheet
    with pytest.raises(UserError, match="sheet|lit pixels"):
        W.find_sheet(white, wf, mask)
