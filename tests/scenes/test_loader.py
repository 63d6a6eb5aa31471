"""Loading the bundled scenes, and every kind of bad scene giving a located UserError."""
import math
import re

import numpy as np
import pytest

import crystalbox  # noqa: F401
from crystalbox.errors import UserError
from crystalbox.paths import data_path
from crystalbox.optics import conical_refraction_angle
from crystalbox.scenes import bundled_scenes, load_scene, loads_scene
from crystalbox.scenes import model as M

BUNDLED = ["calcite_box", "calcite_box_glass", "conical_refraction", "conical_refraction_30",
           "conoscopy_calcite", "conoscopy_calcite_tilted", "conoscopy_calcite_tilted_30",
           "conoscopy_biaxial", "conoscopy_biaxial_30"]


def _deg(a, b):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_scene_loads(name):
    assert name in bundled_scenes()
    s = load_scene(name)
    assert s.name == name and len(s.sha256) == 64
    for owner, medium in s.media():
        A = medium.axes
        assert np.allclose(A @ A.T, np.eye(3), atol=1e-12), owner


def test_calcite_box_matches_the_paper_settings():
    s = load_scene("calcite_box")
    cam = s.camera
    assert isinstance(cam, M.PinholeCamera)
    assert (cam.width_px, cam.height_px) == (480, 435)
    assert s.render.depth == 15 and len(s.render.spectral.wavelengths_nm) == 21
    assert s.render.spectral.span_nm() == (380.0, 780.0)
    rhomb = s.crystals[0]
    V, F, face_id = rhomb.mesh()
    assert V[:, 2].min() == pytest.approx(0.01)  # small gap above the bottom wall
    assert F.shape[1] == 3 and len(face_id) == len(F) and face_id.max() == 5
    normals, _ = rhomb.planes()
    axis = rhomb.medium.optic_axes(589.3)[0]
    for n in normals:  # 44.6 deg from every cleavage face normal (Bragg, The Crystalline State)
        assert _deg(n, axis) == pytest.approx(44.6, abs=0.05)
    # the texture covers the bottom wall; cell (0, 0) is at the far-left corner
    tp = s.texture
    assert tp.layout.border_cells == 3
    c00 = tp.cell_centers_world()[0, 0]
    assert c00[0] < 0 and c00[1] > 0 and c00[2] == 0
    u, v = tp.from_world(tp.to_world(12.5, 33.0))
    assert (float(u), float(v)) == pytest.approx((12.5, 33.0))
    # the pinhole's focal length in pixels, from sw and zn
    assert cam.to_camera().fx == pytest.approx(26.0 * 480 / 36.0)


def test_glass_twin_differs_only_in_material():
    a, b = load_scene("calcite_box"), load_scene("calcite_box_glass")
    assert b.crystals[0].material.kind == "isotropic"
    assert np.allclose(a.crystals[0].mesh()[0], b.crystals[0].mesh()[0])
    assert np.allclose(a.camera.pose.R, b.camera.pose.R)


def test_conical_refraction_plate_is_cut_perpendicular_to_a_binormal():
    for name, azimuth in (("conical_refraction", 0.0), ("conical_refraction_30", 30.0)):
        s = load_scene(name)
        layer = s.plates[0].layers[0]
        b1, b2 = layer.medium.optic_axes(589.3)
        assert _deg(b1, s.plates[0].normal) == pytest.approx(0.0, abs=1e-9)
        assert math.degrees(math.atan2(b2[1], b2[0])) == pytest.approx(azimuth, abs=1e-9)
        # 2 V_z = 96.14 deg between the binormals (Born & Wolf 15.3 (36))
        assert math.degrees(math.acos(float(b1 @ b2))) == pytest.approx(96.14, abs=0.01)
    chi = math.degrees(conical_refraction_angle(1.3, 1.4, 1.5))
    assert chi == pytest.approx(8.17, abs=0.01)
    f = s.filters[0]
    assert f.holes[0].radius_mm == 0.05 and f.thickness_mm == 2.0
    assert s.camera.screen == "S"


def test_conoscopy_plates_and_polarizers():
    s = load_scene("conoscopy_calcite")
    p = s.plates[0]
    assert p.coherent and [l.material.name for l in p.layers] == [
        "soda_lime_glass", "canada_balsam", "calcite", "canada_balsam", "soda_lime_glass"]
    crystal = p.layers[2]
    assert crystal.thickness_mm == 0.06
    assert _deg(crystal.medium.optic_axes(589.3)[0], p.normal) == pytest.approx(0, abs=1e-12)
    assert len(p.without_isotropic_layers().layers) == 1
    pol, ana = s.polarizers
    assert abs(float(pol.transmission_axis @ ana.transmission_axis)) < 1e-12  # crossed
    d, valid = s.camera.pixel_directions()
    H, W = d.shape[:2]
    # sin(theta) = NA r / r_max at the edge of the field
    edge = d[H // 2, -1]
    r = math.hypot(W / 2 - 0.5, 0.5)  # that pixel centre's distance from the image centre
    assert math.sqrt(1 - edge[2] ** 2) == pytest.approx(0.85 * r / (W / 2), rel=1e-9)
    # turned twin: the optic axis turns by 30 deg about the normal
    a = load_scene("conoscopy_calcite_tilted").plates[0].layers[2].medium.axes[2]
    b = load_scene("conoscopy_calcite_tilted_30").plates[0].layers[2].medium.axes[2]
    turn = math.degrees(math.atan2(b[1], b[0]) - math.atan2(a[1], a[0]))
    assert turn == pytest.approx(30.0, abs=1e-9)
    # biaxial: both binormals 41.93 deg from the normal (2 V_x = 83.86 deg)
    bx = load_scene("conoscopy_biaxial").plates[0]
    for b in bx.layers[2].medium.optic_axes(589.3):
        assert _deg(b, bx.normal) == pytest.approx(83.86 / 2, abs=0.01)


# ----------------------------------------------------------------------------- bad scenes

BASE = data_path("scenes", "calcite_box.toml").read_text()


def _bad(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(UserError) as info:
        load_scene(p)
    msg = str(info.value)
    assert str(p) in msg  # always names the file
    assert "Traceback" not in msg and "\n" not in msg
    return info.value


def _line_of(text, pattern):
    for i, line in enumerate(text.splitlines(), start=1):
        if re.search(pattern, line):
            return i
    raise AssertionError(pattern)


def test_invalid_toml_names_the_line(tmp_path):
    text = BASE.replace("rows = 10", "rows = = 10")
    e = _bad(tmp_path, text)
    assert e.line == _line_of(text, r"^rows = = 10") and "invalid TOML" in str(e)


def test_missing_field(tmp_path):
    text = BASE.replace("zn_mm = 26.0", "")
    e = _bad(tmp_path, text)
    assert e.field == "camera.zn_mm" and "missing" in str(e)


def test_unknown_field_with_unit_hint(tmp_path):
    text = BASE.replace("size_mm = [200.0, 160.0, 120.0]", "size = [200.0, 160.0, 120.0]")
    e = _bad(tmp_path, text)
    assert e.field == "box.size" and "size_mm" in str(e)
    assert e.line == _line_of(text, r"^size = \[200")


def test_wrong_unit_in_a_string(tmp_path):
    text = BASE.replace("zn_mm = 26.0", 'zn_mm = "2.6 cm"')
    e = _bad(tmp_path, text)
    assert e.field == "camera.zn_mm" and "plain number" in str(e)
    assert e.line == _line_of(text, r"^zn_mm")


def test_wrong_type(tmp_path):
    e = _bad(tmp_path, BASE.replace("depth = 15", 'depth = "deep"'))
    assert e.field == "render.depth" and "integer" in str(e)


def test_negative_thickness(tmp_path):
    text = data_path("scenes", "conoscopy_calcite.toml").read_text().replace(
        "thickness_mm = 0.06", "thickness_mm = -0.06")
    e = _bad(tmp_path, text)
    assert e.field == "plates[0].layers[2].thickness_mm" and "> 0" in str(e)
    assert e.line == _line_of(text, r"thickness_mm = -0.06")


def test_unknown_material(tmp_path):
    text = BASE.replace('material = "calcite"', 'material = "unobtainium"')
    e = _bad(tmp_path, text)
    assert e.field == "crystals[0].material" and "unobtainium" in str(e)
    assert "calcite" in str(e)  # lists the bundled ones
    assert e.line == _line_of(text, r'^material = "unobtainium"')


def test_bad_inline_material(tmp_path):
    text = BASE.replace('material = "calcite"',
                        'material = { kind = "uniaxial", index = { o = { n = 1.6 } } }')
    e = _bad(tmp_path, text)
    assert e.field == "crystals[0].material.index.e"


def test_non_convex_convex_crystal(tmp_path):
    cube = [[x, y, z] for x in (0, 10) for y in (0, 10) for z in (0, 10)]
    verts = cube + [[5, 5, 5]]
    shape = "shape = { kind = \"vertices\", vertices_mm = " + str(verts) + " }"
    text = re.sub(r"^shape = .*$", shape, BASE, flags=re.M).replace(
        'orientation = { optic_axis = "c" }', "orientation = { optic_axis = [0, 0, 1] }")
    e = _bad(tmp_path, text)
    assert e.field == "crystals[0].shape.vertices_mm" and "not convex" in str(e)


def test_texture_file_not_there(tmp_path):
    text = BASE.replace('palette = "paper"', 'image = "missing_texture.png"')
    e = _bad(tmp_path, text)
    assert e.field == "texture.image" and "not found" in str(e)


def test_paths_outside_the_scene_folder_are_refused(tmp_path):
    for bad, what in (("../etc/passwd.png", "'..'"), ("/etc/passwd.png", "absolute")):
        e = _bad(tmp_path, BASE.replace('palette = "paper"', f'image = "{bad}"'))
        assert what in str(e) and e.field == "texture.image"
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "link.png").symlink_to("/etc/hostname")
    e = _bad(tmp_path, BASE.replace('palette = "paper"', 'image = "sub/link.png"'))
    assert "outside" in str(e)


def test_pinhole_aspect_must_match(tmp_path):
    e = _bad(tmp_path, BASE.replace("resolution = [480, 435]", "resolution = [480, 480]"))
    assert e.field == "camera.resolution" and "sw/sh" in str(e)


def test_optic_axis_for_biaxial_is_refused(tmp_path):
    text = data_path("scenes", "conical_refraction.toml").read_text().replace(
        "orientation = { binormal = [0.0, 0.0, 1.0], axial_plane = [1.0, 0.0, 0.0], "
        "reference_nm = 589.3 }", "orientation = { optic_axis = [0.0, 0.0, 1.0] }")
    e = _bad(tmp_path, text)
    assert e.field == "plates[0].layers[0].orientation.optic_axis" and "biaxial" in str(e)


def test_screen_camera_needs_a_screen(tmp_path):
    text = data_path("scenes", "conical_refraction.toml").read_text().replace(
        'screen = "S"', 'screen = "T"')
    e = _bad(tmp_path, text)
    assert e.field == "camera.screen"


def test_spectral_range_outside_the_dispersion_formula(tmp_path):
    e = _bad(tmp_path, BASE.replace("range_nm = [380.0, 780.0]", "range_nm = [150.0, 780.0]"))
    assert e.field == "render.spectral" and "calcite" in str(e)


def test_not_a_rotation(tmp_path):
    text = BASE.replace("pose = { look_at = { origin_mm = [0.0, -72.0, 100.0], target_mm = "
                        "[0.0, 5.0, 8.0], up = [0.0, 0.0, 1.0] } }",
                        "pose = { R = [[1, 0, 0], [0, 2, 0], [0, 0, 1]], t_mm = [0, 0, 0] }")
    e = _bad(tmp_path, text)
    assert e.field == "camera.pose.R" and "orthonormal" in str(e)


def test_mesh_crystal_and_data_prefix(tmp_path):
    from crystalbox.scenes import geometry as g

    poly, _ = g.rhombohedron((4.0, 4.0, 2.0))
    tris, _ = poly.triangulate()
    g.write_ply(tmp_path / "rhomb.ply", poly.vertices, tris)
    text = re.sub(r"^shape = .*$", 'shape = { kind = "mesh", file = "rhomb.ply" }', BASE,
                  flags=re.M).replace('orientation = { optic_axis = "c" }',
                                      "orientation = { optic_axis = [0, 0, 1] }")
    s = loads_scene(text, tmp_path / "mesh.toml")
    assert not s.crystals[0].convex and s.crystals[0].planes() is None
    assert s.crystals[0].shape.volume == pytest.approx(poly.volume, rel=1e-6)


def test_the_documented_example_loads(tmp_path):
    doc = (data_path("..") / "docs" / "scene-format.md").resolve().read_text()
    example = doc.split("## Example", 1)[1].split("```toml", 1)[1].split("```", 1)[0]
    s = loads_scene(example, tmp_path / "example.toml")
    assert s.name == "small_rhomb" and s.box.walls["top"].kind == "rgb"
    assert s.texture.layout.border_cells == 3
