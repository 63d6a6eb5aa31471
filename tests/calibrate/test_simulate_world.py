"""The photo simulator's world around the box: the lamp-lit table and room wall, the lamp in
frame, the tinted paper, and the truth a sheet finder is judged by.

Expected values come from the simulator's inputs: spectral integrals of the reflectances
written out here (the paper model, the wood, the lamp, the camera), the materials of the ray
cast, and the true camera -- never from calibrate.
"""
import json

import numpy as np
import pytest
from crystalbox.calibrate import spectra
from crystalbox.calibrate.photo_scene import PhotoScene
from crystalbox.calibrate.simulate import (
    MAT_BLACK,
    MAT_BORDER,
    MAT_CELL0,
    MAT_LAMP,
    MAT_PAPER,
    MAT_TABLE,
    PhotoSettings,
    simulate_shots,
)

from crystalbox.errors import UserError

SMALL = PhotoSettings(width=600, height=400, supersample=2)
ROOM = SMALL.with_overrides({"surroundings": "room"})


def _sensitivity(st: PhotoSettings) -> np.ndarray:
    """The camera's channels behind the slightly yellow lens, from the settings' numbers."""
    lam = spectra.WAVELENGTHS
    lens = 1.0 - st.lens_yellowing * (700.0 - np.clip(lam, 400.0, 700.0)) / 300.0
    return spectra.camera_sensitivities(st.camera_model) * lens[:, None]


def _response(reflectance, st: PhotoSettings) -> np.ndarray:
    """Camera RGB of a reflectance under the lamp, as a Riemann sum on the 5 nm grid."""
    lamp = spectra.illuminant(st.illuminant)
    sens = _sensitivity(st)
    return (np.asarray(reflectance)[:, None] * lamp[:, None] * sens).sum(axis=0) * 5.0


def _superpixels(mosaic: np.ndarray, black: int) -> np.ndarray:
    """RGGB mosaic -> (H/2, W/2, 3) camera RGB, black subtracted."""
    m = mosaic.astype(float) - black
    return np.stack([m[0::2, 0::2], 0.5 * (m[0::2, 1::2] + m[1::2, 0::2]), m[1::2, 1::2]], -1)


def _blocks(mask: np.ndarray, how) -> np.ndarray:
    """A per-pixel mask (H, W) reduced over the 2x2 superpixel blocks with ``how``."""
    H, W = mask.shape
    return how(mask.reshape(H // 2, 2, W // 2, 2), axis=(1, 3))


@pytest.fixture(scope="module")
def room_shots():
    return simulate_shots(PhotoScene.default(600, 400), seed=2, settings=ROOM,
                          shots=("white", "bare"))


def test_room_white_frame_is_mostly_lit_table(room_shots):
    """The issue's failure case: among the pixels brighter than 12 % of the 99th percentile
    (what a naive white-sheet analysis takes), most are not sheet but lit table."""
    white = room_shots["white"]
    mat = white["material"]
    sheet_any = _blocks((mat == MAT_PAPER).any(-1), np.any)
    sheet_all = _blocks((mat == MAT_PAPER).all(-1), np.all)
    table_all = _blocks((mat == MAT_TABLE).all(-1), np.all)
    rgb = _superpixels(white["mosaic"], ROOM.black_level)
    lum = rgb.mean(-1)
    bright = lum > 0.12 * np.percentile(lum, 99.0)
    share_not_sheet = (bright & ~sheet_any).sum() / bright.sum()
    assert 0.5 < share_not_sheet < 0.85, share_not_sheet
    assert (bright & table_all).sum() > 0.45 * bright.sum()
    # the table is lit like a real lamp-lit table: a good fraction of the sheet
    ratio = np.median(lum[table_all]) / np.median(lum[sheet_all])
    assert 0.15 < ratio < 0.6, ratio
    # the recorded share of sheet is the ray cast's
    truth = room_shots["truth"]
    assert truth["frame"]["white"]["sheet"] == pytest.approx((mat == MAT_PAPER).mean())
    assert truth["frame"]["white"]["table"] == pytest.approx((mat == MAT_TABLE).mean())
    assert 0.1 < truth["frame"]["white"]["sheet"] < 0.4
    assert truth["surroundings"]["kind"] == "room"


def test_sheet_corners_outline_the_sheet(room_shots):
    """The projected sheet corners (truth) enclose the ray-cast sheet, and go round it in the
    texture's (u, v) order: the first corner lies by the texture's first outer corner."""
    import cv2

    truth = room_shots["truth"]
    corners = np.array(truth["image_points"]["sheet_corners_px"])
    outer = np.array(truth["image_points"]["texture_outer_px"])
    assert corners.shape == (4, 2)
    for k in range(4):
        assert np.argmin(np.linalg.norm(outer - corners[k], axis=1)) == k
    H, W = ROOM.height, ROOM.width
    poly = np.zeros((H, W), np.uint8)
    cv2.fillPoly(poly, [np.round(corners).astype(np.int32)], 1)
    sheet = (room_shots["white"]["material"] == MAT_PAPER).mean(-1)
    # the lens distortion bows the edges by a pixel or two; the areas agree closely
    assert abs(poly.mean() - sheet.mean()) < 0.02 * sheet.mean()
    assert (sheet[poly == 0] > 0.99).mean() < 0.01


def test_table_has_the_woods_colour(room_shots):
    """The table's noise-free camera signal has the chromaticity of ∫ wood lamp S_k, and at
    least the room's ambient level; its balanced response is wood / paper."""
    sig = room_shots["white"]["signal"].astype(float)
    table = (room_shots["white"]["material"] == MAT_TABLE).all(-1)
    assert table.sum() > 1000
    wood = _response(spectra.wood_reflectance(), ROOM)
    rgb = sig[table]
    chroma = rgb / rgb.sum(-1, keepdims=True)
    assert np.abs(chroma - wood / wood.sum()).max() < 1e-5
    # ambient floor: room_light times the lamp at the texture centre, in units where a white
    # diffuser there gives ∫ lamp S
    assert rgb[:, 1].min() >= ROOM.room_light * wood[1] * (1 - 1e-5)
    paper = spectra.paper_reflectance(ROOM.paper_whiteness, ROOM.paper_brightener)
    want = wood / _response(paper, ROOM)
    got = room_shots["truth"]["surroundings"]["table_balanced_camera_rgb"]
    assert np.allclose(got, want, rtol=1e-9)
    assert want[0] > want[1] > want[2]   # brown: red over green over blue


def test_sheet_stays_exposed_as_asked_with_the_room_light(room_shots):
    """``exposure`` is the sheet's level at the texture centre, lamp and room light together."""
    truth = room_shots["truth"]
    paper = spectra.paper_reflectance(ROOM.paper_whiteness, ROOM.paper_brightener)
    resp = _response(paper, ROOM)
    rng = ROOM.white_level - ROOM.black_level
    want = ROOM.exposure * rng / resp.max() / (1.0 + ROOM.room_light)
    assert truth["exposure_gain_dn"] == pytest.approx(want, rel=1e-12)


def test_lamp_in_frame_clips():
    st = ROOM.with_overrides({"lamp_offset_mm": "0,0,-200"})
    shots = simulate_shots(PhotoScene.default(600, 400), seed=0, settings=st,
                           shots=("white",))
    mat = shots["white"]["material"]
    bulb = (mat == MAT_LAMP).all(-1)
    assert bulb.sum() > 100
    assert (shots["white"]["mosaic"][bulb] == st.white_level).all()
    # where the truth says the lamp is (its centre through the true camera)
    lamp_px = np.array(shots["truth"]["image_points"]["lamp_px"])
    ys, xs = np.nonzero(bulb)
    assert np.hypot(xs.mean() - lamp_px[0], ys.mean() - lamp_px[1]) < 2.0
    centre = np.asarray(PhotoScene.default().texture_center_world)
    assert np.allclose(shots["truth"]["lamp_mm"], centre + [0, 0, st.lamp_height_mm - 200])
    assert shots["truth"]["frame"]["white"]["lamp"] > 0


def test_paper_tint_moves_the_neutral_as_its_integral_says():
    tint = 0.12
    st = SMALL.with_overrides({"paper_tint": str(tint), "noise": "false"})
    lam = spectra.WAVELENGTHS
    untinted = spectra.paper_reflectance(st.paper_whiteness, st.paper_brightener)
    tinted = untinted * (1.0 - tint * (700.0 - np.clip(lam, 400.0, 700.0)) / 300.0)
    want = _response(tinted, st)
    shots = simulate_shots(PhotoScene.default(600, 400), seed=1, settings=st,
                           shots=("white", "bare"))
    truth = shots["truth"]
    neutral = np.array(truth["white_balance"]["neutral_camera_rgb"])
    assert np.allclose(neutral, want / want[1], rtol=1e-9)
    plain = _response(untinted, st)
    assert neutral[2] < plain[2] / plain[1] * 0.985   # less blue from a cream paper
    # the white shot's sheet pixels have that neutral (noise-free signal)
    sig = shots["white"]["signal"].astype(float)
    sheet = (shots["white"]["material"] == MAT_PAPER).all(-1)
    ratio = sig[sheet] / sig[sheet][:, 1:2]
    assert np.abs(ratio - neutral).max() < 1e-5
    # the cells are printed on the tinted paper: truth = ∫ print / ∫ paper, both tinted
    L = PhotoScene.default().layout
    cell = spectra.print_reflectance(L.colors[3, 5], paper=tinted, gcr=st.ink_gcr,
                                     dot_gain=st.ink_dot_gain)
    got = np.array(truth["cells"]["balanced_camera_rgb"])[3, 5]
    assert np.allclose(got, _response(cell, st) / want, rtol=1e-9)


def test_defaults_show_the_box_alone():
    """At their defaults the new settings add nothing to the photo: only the box's materials
    are hit, the truth's neutral and exposure are the untinted paper's integrals."""
    st = PhotoSettings()
    assert (st.surroundings, st.lamp_radius_mm, st.paper_tint, st.focal_scale,
            tuple(st.lamp_offset_mm)) == ("none", 0.0, 0.0, 1.0, (0.0, 0.0, 0.0))
    shots = simulate_shots(PhotoScene.default(600, 400), seed=0, settings=SMALL,
                           shots=("white", "bare"))
    truth = shots["truth"]
    for shot in ("white", "bare"):
        mat = shots[shot]["material"]
        assert set(np.unique(mat)) <= {MAT_BLACK, MAT_PAPER, MAT_BORDER} | set(
            range(MAT_CELL0, MAT_CELL0 + 1000))
        for k in ("table", "room", "lamp", "nothing"):
            assert truth["frame"][shot][k] == 0.0
    paper = _response(spectra.paper_reflectance(0.88, 0.04), SMALL)
    assert np.allclose(truth["white_balance"]["neutral_camera_rgb"], paper / paper[1],
                       rtol=1e-12)
    rng = SMALL.white_level - SMALL.black_level
    assert truth["exposure_gain_dn"] == pytest.approx(SMALL.exposure * rng / paper.max(),
                                                      rel=1e-12)
    # the sheet at the texture centre reaches the asked exposure (noise-free signal x gain)
    cam = shots["camera"]
    u, v = cam.project(PhotoScene.default().texture_center_world)
    s = shots["white"]["signal"][round(float(v)), round(float(u))].astype(float)
    assert s.max() * truth["exposure_gain_dn"] == pytest.approx(SMALL.exposure * rng, rel=2e-3)


def test_settings_are_checked_and_the_room_preset_applies():
    assert ROOM.focal_scale == 0.4 and ROOM.lamp_radius_mm == 15.0
    own = SMALL.with_overrides({"surroundings": "room", "focal_scale": "0.7"})
    assert own.focal_scale == 0.7 and own.lamp_radius_mm == 15.0
    bad = {"surroundings": "garden", "room_light": "-1", "paper_tint": "0.9",
           "lamp_radius_mm": "-2", "focal_scale": "0", "lamp_offset_mm": "1,2"}
    for name, value in bad.items():
        with pytest.raises(UserError) as err:
            SMALL.with_overrides({name: value}).validate()
        assert err.value.field == name


def test_cli_room(tmp_path, photo_scene_file):
    from crystalbox.cli import main

    out = tmp_path / "room"
    assert main(["simulate-photo", str(photo_scene_file), "-o", str(out), "--no-crystal",
                 "--size", "300x200", "--set", "surroundings=room",
                 "--set", "supersample=1"]) == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["settings"]["surroundings"] == "room"
    assert truth["settings"]["focal_scale"] == 0.4
    assert truth["frame"]["white"]["table"] > 0.1
    assert len(truth["image_points"]["sheet_corners_px"]) == 4


def test_crystal_shot_shows_the_room_and_the_tinted_paper(tmp_path):
    """The crystal shot (the tracer renders only the box) gets the same world beyond the box
    as the bare shot, and its floor the same room light and tinted paper."""
    from crystalbox.calibrate.crystal_shot import make_crystal_radiance
    from crystalbox.compare.demo import demo_scene_text

    scene = tmp_path / "scene.toml"
    scene.write_text(demo_scene_text())
    st = PhotoSettings(width=200, height=134, supersample=1, noise=False,
                       defocus_px=0.0).with_overrides({"surroundings": "room",
                                                       "paper_tint": "0.1"})
    sh = simulate_shots(scene, seed=3, settings=st,
                        crystal_radiance=make_crystal_radiance(scene, st, spp=2))
    b, c = sh["bare"]["signal"], sh["crystal"]["signal"]
    mat = sh["bare"]["material"][..., 0]
    world = (mat == MAT_TABLE)
    assert world.sum() > 200
    np.testing.assert_allclose(c[world], b[world], rtol=1e-5)
    sheet = (mat == MAT_BORDER) | (mat >= MAT_CELL0)
    r = np.median(c[sheet] / np.maximum(b[sheet], 1e-9), axis=0)
    np.testing.assert_allclose(r, 1.0, atol=0.01)
