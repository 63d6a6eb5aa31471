"""Inputs: the scene geometry, photo files with and without EXIF, the points file."""
import json

import numpy as np
import pytest

from crystalbox.align.model import AlignModel
from crystalbox.align.points import load_points
from crystalbox.calibrate.photo import DIAG_35MM, focal_px_from_exif, read_linear
from crystalbox.errors import UserError


def test_model_from_the_photo_scene_matches_the_scene_texture_placement():
    from crystalbox.calibrate.photo_scene import photo_scene_from
    from crystalbox.scenes import load_scene
    sc = load_scene("calcite_box")
    m = AlignModel.from_photo_scene(photo_scene_from(sc))
    L = sc.texture.layout
    np.testing.assert_allclose(m.texture_to_world(m.outer_st()), sc.texture.outer_corners_world(),
                               atol=1e-12)
    c = L.cell_corners_mm()
    np.testing.assert_allclose(m.texture_to_world(m.grid_st()),
                               sc.texture.to_world(c[..., 0], c[..., 1]), atol=1e-12)
    assert m.points()["grid.0.0"] == pytest.approx(sc.texture.to_world(c[0, 0, 0], c[0, 0, 1]))
    W, D, Hb = sc.box.size_mm
    assert m.box_corners()["box.111"].tolist() == [W / 2, D / 2, Hb]
    assert m.walls == ("x0", "x1", "y1")  # left, right, back


def test_camera_side_check():
    m = AlignModel(box_min=(0, 0, 0), box_max=(100, 100, 50), cells=(4, 4), cell_mm=10,
                   texture_origin=(10, 10, 0), walls=("left", "back"))
    assert m.camera_side_ok([50, -100, 40])  # in front, through the open front
    assert not m.camera_side_ok([50, 200, 40])  # behind the back wall, below its top
    assert m.camera_side_ok([50, 200, 80])  # behind it but looking over it
    assert not m.camera_side_ok([50, 50, -10])  # under the floor


def test_focal_length_from_exif_tags():
    # 18 mm lens, 5.2 um pixels: 4883.3 px per inch
    exif = {"focal_length_mm": 18.0, "focal_plane_x_resolution": 25.4 / 0.0052,
            "focal_plane_resolution_unit": 2}
    f, src = focal_px_from_exif(exif, 4000, 3000)
    assert f == pytest.approx(18.0 / 0.0052) and "FocalPlane" in src
    f, src = focal_px_from_exif({"focal_length_35mm": 50.0}, 3000, 2000)
    assert f == pytest.approx(50.0 * np.hypot(3000, 2000) / DIAG_35MM) and "35mm" in src
    assert focal_px_from_exif({"focal_length_mm": 18.0}, 100, 100) == (None, "none")


def test_tiff_with_exif_focal_tags_and_png_without(tmp_path):
    import cv2
    import tifffile
    img = (np.random.default_rng(0).uniform(0, 1, (40, 60, 3)) * 65535).astype(np.uint16)
    # TIFF/EP puts FocalLength and FocalPlaneXResolution in IFD0
    tifffile.imwrite(tmp_path / "p.tif", img, photometric="rgb",
                     extratags=[(37386, 5, 1, (35, 1), False),
                                (41486, 5, 1, (5000, 1), False),
                                (41488, 3, 1, 3, False)])  # pixels per cm
    ph = read_linear(tmp_path / "p.tif", decode="full")
    assert ph.exif["focal_length_mm"] == 35.0
    assert ph.focal_px == pytest.approx(35.0 * 5000 / 10.0)
    np.testing.assert_allclose(ph.rgb, img.astype(np.float32) / 65535, atol=1e-7)
    cv2.imwrite(str(tmp_path / "p.png"), np.full((20, 30, 3), 128, np.uint8))
    ph = read_linear(tmp_path / "p.png", decode="full")
    assert ph.focal_px is None and ph.rgb.shape == (20, 30, 3)
    # sRGB 128/255 decodes to linear 0.2158605
    assert ph.rgb.mean() == pytest.approx(0.2158605, abs=1e-6)
    with pytest.raises(UserError, match="does not exist"):
        read_linear(tmp_path / "missing.dng", decode="full")
    (tmp_path / "junk.dng").write_bytes(b"not a raw file at all" * 10)
    with pytest.raises(UserError):
        read_linear(tmp_path / "junk.dng", decode="full")


MODEL = AlignModel(box_min=(0, 0, 0), box_max=(100, 100, 50), cells=(4, 3), cell_mm=10,
                   texture_origin=(10, 10, 0))


def _write(tmp_path, doc):
    p = tmp_path / "pts.json"
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


def test_points_file_named_and_world_points(tmp_path):
    p = _write(tmp_path, {"points": [{"name": "grid.1.2", "pixel": [10, 20]},
                                     {"name": "box.011", "pixel": [1.5, 2.5]},
                                     {"world_mm": [1, 2, 3], "pixel": [5, 6]}]})
    pts, replace = load_points(p, MODEL)
    assert not replace
    assert pts[0][0] == "grid.1.2"
    np.testing.assert_allclose(pts[0][1], [10 + 30 + 20, 10 + 30 + 10, 0])
    np.testing.assert_allclose(pts[1][1], [0, 100, 50])
    np.testing.assert_allclose(pts[2][1], [1, 2, 3])


@pytest.mark.parametrize("doc, field", [
    ('{"points": [', None),
    ({"point": []}, "points"),
    ({"points": [{"name": "grid.9.9", "pixel": [1, 2]}]}, "points[0].name"),
    ({"points": [{"pixel": [1, 2]}]}, "points[0]"),
    ({"points": [{"name": "box.000", "pixel": [1, "a"]}]}, "points[0].pixel"),
    ({"points": [{"world_mm": [1, 2], "pixel": [1, 2]}]}, "points[0].world_mm"),
    ({"points": [{"name": "box.000", "pixel": [1, 2], "px": 3}]}, "points[0].px"),
    ({"points": [{"name": "box.000", "pixel": [1, 2]}], "replace_detected": True}, "points"),
])
def test_points_file_errors_name_the_field(tmp_path, doc, field):
    with pytest.raises(UserError) as e:
        load_points(_write(tmp_path, doc), MODEL)
    assert "pts.json" in str(e.value)
    if field:
        assert e.value.field == field


def test_scene_camera_focal_hint():
    from crystalbox.align.api import scene_focal_hint
    # calcite_box: pinhole zn = 26 mm on a back wall sw = 36 mm, 480 px: f = zn M / sw
    f, src = scene_focal_hint("calcite_box", 960, 870)
    assert f == pytest.approx(26.0 * 960 / 36.0) and "pinhole" in src
    assert scene_focal_hint("calcite_box", 1200, 800) is None  # another aspect
