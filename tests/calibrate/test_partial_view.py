"""Partial views: calibrate measures the cells it can see and names the others.

Each case starts from simulated shots of a camera that frames the whole texture and spoils
them as a real photo would: a crop of the mosaic (a column or rows lost), a clipped
highlight on one cell, an object over part of a cell, a scene whose grid is not the
photo's. The truth is the simulator's inputs: the cells' balanced camera RGB
(``truth["cells"]``) and the TRUE camera (``shots["camera"]``), through which each cell's
inner area is projected to tell which cells lie outside the cropped frame -- independent of
calibrate's own mapping.
"""
import json
from dataclasses import replace

import numpy as np
import pytest

from crystalbox.calibrate.core import calibrate, write_calibration
from crystalbox.calibrate.photo_scene import photo_scene_from
from crystalbox.calibrate.simulate import PhotoSettings, project_points, simulate_shots, write_shots
from crystalbox.colour import D65_XYZ, delta_e_2000, xyz_to_lab
from crystalbox.errors import UserError
from crystalbox.scenes.texture import TextureLayout

W, H = 800, 540  # cells of about 15 px in the decoded (2x2 superpixel) image
INNER = 0.6  # calibrate's default inner fraction


@pytest.fixture(scope="module")
def full_view(photo_scene_file):
    scene = photo_scene_from(photo_scene_file, width=W, height=H)
    shots = simulate_shots(scene, seed=21, settings=PhotoSettings(width=W, height=H,
                                                                  supersample=2))
    return scene, shots


def _with_mosaics(shots, white=None, bare=None):
    out = dict(shots)
    for name, m in (("white", white), ("bare", bare)):
        if m is not None:
            out[name] = dict(shots[name], mosaic=m)
    return out


def _calibrate(tmp_path, scene, shots, name):
    d = tmp_path / name
    write_shots(shots, d)
    return calibrate(d / "white.dng", d / "bare.dng", scene)


def delta_e(res, truth):
    """ΔE2000 of the measured cells against the simulator's truth (one map to XYZ for both)."""
    T = np.array(truth["camera_to_xyz_d65"])
    bt = np.array(truth["cells"]["balanced_camera_rgb"])
    m = res["cells"]["status"] == "measured"
    b = res["cells"]["balanced_camera_rgb"]
    return delta_e_2000(xyz_to_lab(b[m] @ T.T, D65_XYZ), xyz_to_lab(bt[m] @ T.T, D65_XYZ))


def inner_area_px(scene, camera, n=7):
    """Full-resolution pixels of each cell's inner area (rows, cols, n*n, 2) through the
    true camera."""
    L = scene.layout
    t = ((np.arange(n) + 0.5) / n - 0.5) * INNER * L.cell_mm
    du, dv = np.meshgrid(t, t)
    c = L.cell_centers_mm()
    uv = np.stack([c[..., 0][..., None, None] + du, c[..., 1][..., None, None] + dv], -1)
    P = scene.texture_to_world(uv.reshape(-1, 2))
    return project_points(camera, P).reshape(L.rows, L.cols, n * n, 2)


def truly_out_of_frame(scene, camera, width, height, margin=2.0):
    """(surely out, surely in): cells whose inner area crosses the frame (by more than
    ``margin`` full-resolution pixels), and cells inside it by more than the margin."""
    px = inner_area_px(scene, camera)
    lo = np.minimum(px[..., 0], px[..., 1]).min(axis=2)
    over = np.maximum(px[..., 0] - (width - 1), px[..., 1] - (height - 1)).max(axis=2)
    worst = np.maximum(-lo, over)  # > 0: some of the inner area is outside
    return worst > margin, worst < -margin


@pytest.mark.parametrize("crop", ["right_column", "bottom_rows"])
def test_crop_loses_cells_out_of_frame(tmp_path, full_view, crop):
    scene, shots = full_view
    cam = shots["camera"]
    px = inner_area_px(scene, cam)
    if crop == "right_column":
        # cut through the last column's inner area, in every row
        x_last = np.nanmin(px[:, -1, :, 0]) + 3
        cw, ch = int(x_last) // 2 * 2, H
    else:
        # lose the last two rows and cut through the third last, in every column
        y_cut = np.nanmin(px[-3, :, :, 1]) + 3
        cw, ch = W, int(y_cut) // 2 * 2
    crop_shots = _with_mosaics(shots, shots["white"]["mosaic"][:ch, :cw],
                               shots["bare"]["mosaic"][:ch, :cw])
    res = _calibrate(tmp_path, scene, crop_shots, crop)
    status = res["cells"]["status"]
    out, inside = truly_out_of_frame(scene, cam, cw, ch)
    assert out.sum() >= (10 if crop == "right_column" else 3 * 14)
    assert np.all(status[out] == "out_of_frame"), status[out]
    assert np.all(status[inside] == "measured"), status[inside]
    de = delta_e(res, shots["truth"])
    assert np.median(de) <= 1.0 and de.max() <= 2.0, (np.median(de), de.max())
    det = res["detection"]
    rows_in = int((~out).any(axis=1).sum()) if crop == "bottom_rows" else scene.layout.rows
    cols_in = int((~out).any(axis=0).sum()) if crop == "right_column" else scene.layout.cols
    assert (det["visible_rows"], det["visible_cols"]) == (rows_in, cols_in)
    # written: measured cells recoloured, the rest keep the virtual colour, flagged
    outdir = write_calibration(res, tmp_path / f"cal-{crop}")
    cells = json.loads((outdir / "cells.json").read_text())
    assert cells["summary"]["out_of_frame"] == int((status == "out_of_frame").sum())
    assert sum(cells["summary"].values()) == 140
    again = photo_scene_from(outdir / "scene.toml", width=W, height=H)
    m = status == "measured"
    assert np.abs(again.layout.colors[~m] - scene.layout.colors[~m]).max() < 1e-6  # float32 EXR
    assert np.abs(again.layout.colors[m]
                  - np.clip(res["cells"]["linear_srgb"][m], 0, 1)).max() < 1e-3
    for c in cells["cells"]:
        assert c["status"] == status[c["row"], c["col"]]
        assert (c["linear_srgb"] is None) == (c["status"] != "measured")
    cal = json.loads((outdir / "calibration.json").read_text())
    assert cal["detection"]["visible_rows"] == rows_in


def _cell_pixels_mosaic(scene, cam, r, c, frac):
    """Mosaic (full-resolution) pixel box covering ``frac`` of cell (r, c)'s side, about its
    centre, through the true camera."""
    L = scene.layout
    cu, cv = L.cell_centers_mm()[r, c]
    h = 0.5 * frac * L.cell_mm
    P = scene.texture_to_world(np.array([[cu - h, cv - h], [cu + h, cv - h], [cu + h, cv + h],
                                         [cu - h, cv + h]]))
    q = project_points(cam, P)
    x0, y0 = np.floor(q.min(0)).astype(int)
    x1, y1 = np.ceil(q.max(0)).astype(int)
    return slice(y0, y1), slice(x0, x1)


def test_a_clipped_highlight_spoils_only_its_cell(tmp_path, full_view):
    scene, shots = full_view
    cam = shots["camera"]
    bare = shots["bare"]["mosaic"].copy()
    ys, xs = _cell_pixels_mosaic(scene, cam, 4, 6, 0.2)
    bare[ys, xs] = shots["settings"].white_level  # a specular highlight at the white level
    res = _calibrate(tmp_path, scene, _with_mosaics(shots, bare=bare), "clipped")
    status = res["cells"]["status"]
    assert status[4, 6] == "clipped"
    assert (status == "measured").sum() == 139, res["cells"]["summary"]
    de = delta_e(res, shots["truth"])
    assert np.median(de) <= 1.0 and de.max() <= 2.0


def test_an_object_over_part_of_a_cell_hides_it(tmp_path, full_view):
    scene, shots = full_view
    cam = shots["camera"]
    bare = shots["bare"]["mosaic"].copy()
    black = shots["settings"].black_level
    # a dark object (a pencil) over a third of cell (3, 9)'s side, and a pale one over cell
    # (6, 2)'s middle: a quarter of its side, a third of the samples the hidden test reads
    # (the test's robust spread holds while less than half of them are covered; a box of
    # 0.35 of the side, rounded out to whole pixels, covered 59 % of them)
    ys, xs = _cell_pixels_mosaic(scene, cam, 3, 9, 0.6)
    xs = slice(xs.start, xs.start + (xs.stop - xs.start) // 3)
    bare[ys, xs] = black + 60
    ys, xs = _cell_pixels_mosaic(scene, cam, 6, 2, 0.25)
    bare[ys, xs] = np.maximum(bare[ys, xs], (0.45 * (shots["settings"].white_level - black)
                                             + black)).astype(bare.dtype)
    res = _calibrate(tmp_path, scene, _with_mosaics(shots, bare=bare), "hidden")
    status = res["cells"]["status"]
    assert status[3, 9] == "hidden" and status[6, 2] == "hidden"
    assert (status == "measured").sum() == 138, res["cells"]["summary"]
    de = delta_e(res, shots["truth"])
    assert np.median(de) <= 1.0 and de.max() <= 2.0


def test_a_scene_with_another_grid_says_what_is_visible(tmp_path, full_view):
    scene, shots = full_view
    other = replace(scene, layout=TextureLayout(8, 12, scene.layout.cell_mm, 3))
    d = tmp_path / "mismatch"
    write_shots(shots, d)
    with pytest.raises(UserError) as e:
        calibrate(d / "white.dng", d / "bare.dng", other)
    msg = str(e.value)
    assert "10 rows x 14 columns of cells are visible" in msg, msg
    assert "expects 8 rows x 12 columns" in msg, msg


def test_too_few_cells_is_refused_with_the_counts(tmp_path, full_view):
    scene, shots = full_view
    cam = shots["camera"]
    bare = shots["bare"]["mosaic"].copy()
    # a glint at the white level (one 2 x 2 superpixel) on every cell
    for r in range(scene.layout.rows):
        for c in range(scene.layout.cols):
            ys, xs = _cell_pixels_mosaic(scene, cam, r, c, 0.01)
            y0, x0 = ys.start // 2 * 2, xs.start // 2 * 2
            bare[y0:y0 + 2, x0:x0 + 2] = shots["settings"].white_level
    with pytest.raises(UserError, match=r"too few cells measured: 0 of 140 measured "
                                        r"\(140 clipped\); calibrate needs at least 8"):
        _calibrate(tmp_path, scene, _with_mosaics(shots, bare=bare), "allclipped")
