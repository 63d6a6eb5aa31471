"""The bundled calcite_box scene's own camera (the paper's), which cuts off the texture's
bottom rows, through calibrate, align and compare at reduced size.

Truth from the simulator's inputs: the cells' balanced camera RGB (``truth["cells"]``), the
TRUE camera (``shots["camera"]``) -- through which each cell's inner area is projected to
tell the cells out of the frame, independently of calibrate's mapping -- and its pose for
align.
"""
import json

import numpy as np
import pytest

from crystalbox.paths import data_path

W, H = 600, 400
INNER = 0.6  # calibrate's default inner fraction


def _rotation_deg(R1, R2):
    c = (np.trace(np.asarray(R1) @ np.asarray(R2).T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


@pytest.mark.slow
def test_calcite_box_camera_through_calibrate_align_compare(tmp_path):
    from crystalbox.align.api import align_photo, load_model
    from crystalbox.calibrate.core import calibrate, write_calibration
    from crystalbox.calibrate.crystal_shot import make_crystal_radiance
    from crystalbox.calibrate.photo_scene import photo_scene_from
    from crystalbox.calibrate.simulate import (PhotoSettings, project_points, simulate_shots,
                                               write_shots)
    from crystalbox.colour import D65_XYZ, delta_e_2000, xyz_to_lab
    from crystalbox.compare.core import compare, load_pose

    path = data_path("scenes", "calcite_box.toml")
    scene = photo_scene_from(path, width=W, height=H)
    st = PhotoSettings(width=W, height=H, supersample=2)
    hook = make_crystal_radiance(scene.scene, st, spp=4, defect=None, progress=False)
    shots = simulate_shots(scene, seed=0, settings=st, crystal_radiance=hook)
    photos = tmp_path / "photos"
    write_shots(shots, photos, scene_file=str(path))
    cam = shots["camera"]

    # calibrate: the cells it measures against the truth
    res = calibrate(photos / "white.dng", photos / "bare.dng", path)
    status = res["cells"]["status"]
    m = status == "measured"
    T = np.array(shots["truth"]["camera_to_xyz_d65"])
    bt = np.array(shots["truth"]["cells"]["balanced_camera_rgb"])
    de = delta_e_2000(xyz_to_lab(res["cells"]["balanced_camera_rgb"][m] @ T.T, D65_XYZ),
                      xyz_to_lab(bt[m] @ T.T, D65_XYZ))
    assert m.sum() >= 100, res["cells"]["summary"]
    assert np.median(de) <= 1.0 and de.max() <= 2.0, (np.median(de), de.max())
    # the cells out of frame, through the true camera (full-resolution pixels)
    L = scene.layout
    t = ((np.arange(7) + 0.5) / 7 - 0.5) * INNER * L.cell_mm
    du, dv = np.meshgrid(t, t)
    c = L.cell_centers_mm()
    uv = np.stack([c[..., 0][..., None, None] + du, c[..., 1][..., None, None] + dv], -1)
    px = project_points(cam, scene.texture_to_world(uv.reshape(-1, 2))).reshape(
        L.rows, L.cols, -1, 2)
    worst = np.maximum(np.maximum(-px[..., 0], -px[..., 1]),
                       np.maximum(px[..., 0] - (W - 1), px[..., 1] - (H - 1))).max(axis=2)
    surely_out, surely_in = worst > 2.0, worst < -2.0
    # the scene's camera does cut the texture: its bottom border and part of the last row
    corners = project_points(cam, scene.texture_to_world(L.outer_corners_mm()))
    assert (corners[:, 1] > H - 1).sum() == 2 and surely_out.any()
    assert np.all(status[surely_out] == "out_of_frame"), status[surely_out]
    assert np.all(status[surely_in] != "out_of_frame")
    cal = write_calibration(res, tmp_path / "calibration")
    cells = json.loads((cal / "cells.json").read_text())
    assert cells["summary"]["out_of_frame"] == int((status == "out_of_frame").sum())

    # align on the bare shot, against the true camera
    model, spath, ssha = load_model(cal / "scene.toml")
    align_photo(photos / "bare.dng", model, tmp_path / "pose.json", scene_path=spath,
                scene_sha256=ssha)
    solved = load_pose(tmp_path / "pose.json")
    assert _rotation_deg(solved.R, cam.R) < 0.2
    dist = np.linalg.norm(cam.centre - scene.texture_center_world)
    assert np.linalg.norm(solved.centre - cam.centre) / dist < 0.01
    assert abs(solved.K[0, 0] / cam.K[0, 0] - 1) < 0.01

    # compare the crystal shot with the calibrated scene's render
    rec = compare(photos / "crystal.dng", cal / "scene.toml", tmp_path / "compare",
                  pose_path=tmp_path / "pose.json", calibration=cal, spp=16, progress=False)
    tex = rec["regions"]["uncovered texture"]["delta_e_2000"]["median"]
    assert np.isfinite(tex) and tex <= 3.0, rec["summary"]
    assert (tmp_path / "compare" / "report.html").is_file()
