"""``crystalbox align`` end to end: a simulated DNG of the bundled calcite_box scene."""
import json
import re

import numpy as np
import pytest

from align_synth import rotation_error_deg

from crystalbox.cli import main
from crystalbox.paths import data_path

W, H = 640, 580  # the scene camera's aspect (480 x 435), so pixels stay square


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    from crystalbox.calibrate.photo_scene import photo_scene_from
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
    d = tmp_path_factory.mktemp("align_cli")
    ps = photo_scene_from(data_path("scenes", "calcite_box.toml"), W, H)
    shots = simulate_shots(ps, seed=7, settings=PhotoSettings(width=W, height=H),
                           shots=("bare",))
    write_shots(shots, d / "sim")
    return d, shots["camera"], ps


def test_cli_writes_pose_camera_block_and_overlay(shot, capsys):
    d, truth, ps = shot
    out = d / "pose.json"
    rc = main(["align", str(d / "sim" / "bare.dng"), "--scene", "calcite_box", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    rec = json.loads(out.read_text())
    cam = rec["camera"]
    assert rec["format"] == "crystalbox-pose/1" and rec["status"] == "ok"
    assert len(rec["photo"]["sha256"]) == 64 and len(rec["scene"]["sha256"]) == 64
    assert rec["crystalbox_version"]
    # this scene's camera sees the floor only: looser bounds (principal point unobservable)
    assert rotation_error_deg(cam["R"], truth.R) < 0.3
    dist = np.linalg.norm(truth.centre - ps.texture_center_world)
    assert np.linalg.norm(np.array(cam["center_mm"]) - truth.centre) / dist < 0.005
    assert cam["K"][0][0] == pytest.approx(truth.fx, rel=0.005)
    assert rec["reprojection_px"]["all"]["median"] < 0.3
    # the start came from the scene's camera (no EXIF in simulated DNGs); 1-sigma given
    assert "scene" in rec["photo"]["focal_start_source"]
    u = rec["uncertainty_1sigma"]
    assert 0 < u["f"] < 0.05 * cam["K"][0][0] and len(u["centre_mm"]) == 3
    assert len(rec["points"]) > 100 and all(len(p["world_mm"]) == 3 for p in rec["points"])
    # the reprojected pixels are the camera's projection of the world points
    from crystalbox.camera import Camera
    c = Camera.from_dict(cam)
    P = np.array([p["world_mm"] for p in rec["points"]])
    np.testing.assert_allclose(c.project(P), [p["reprojected"] for p in rec["points"]], atol=1e-6)
    assert (d / "pose.overlay.png").is_file() and (d / "pose.camera.toml").is_file()
    # the camera block loads in the scene format and is the same camera
    from crystalbox.scenes import loads_scene
    text = data_path("scenes", "calcite_box.toml").read_text()
    text = re.sub(r"\[camera\].*?(?=\[render\])", rec["scene_camera_toml"] + "\n", text, flags=re.S)
    sc = loads_scene(text, data_path("scenes", "calcite_box.toml"))
    assert sc.camera.kind == "opencv"
    np.testing.assert_allclose(sc.camera.to_camera().K, cam["K"], rtol=1e-12)
    np.testing.assert_allclose(sc.camera.pose.R, cam["R"], atol=1e-9)
    np.testing.assert_allclose(sc.camera.pose.origin, cam["center_mm"], atol=1e-6)


def test_cli_manual_points_alone(shot, tmp_path, capsys):
    """replace_detected: only hand-given points (here: the true projections of named
    features, as a careful user would click them)."""
    d, truth, ps = shot
    from crystalbox.align.api import load_model
    model, _, _ = load_model("calcite_box")
    names = [f"grid.{r}.{c}" for r in (0, 5, 10) for c in (0, 7, 14)] + ["texture.0", "texture.1"]
    pts = model.points()
    world = np.array([pts[n] for n in names])
    px = truth.project(world)
    f = tmp_path / "clicked.json"
    f.write_text(json.dumps({"points": [{"name": n, "pixel": p.tolist()} for n, p in zip(names, px)],
                             "replace_detected": True}))
    out = tmp_path / "pose.json"
    rc = main(["align", str(d / "sim" / "bare.dng"), "--scene", "calcite_box", "-o", str(out),
               "--points", str(f), "--focal-px", str(truth.fx * 1.02)])
    assert rc == 0, capsys.readouterr().err
    rec = json.loads(out.read_text())
    assert {p["source"] for p in rec["points"]} == {"manual"}
    assert rotation_error_deg(rec["camera"]["R"], truth.R) < 0.5


def test_cli_bad_points_file_names_the_field(shot, tmp_path, capsys):
    d, _, _ = shot
    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"points": [{"name": "grid.1.1", "pixel": [1.0]}]}))
    rc = main(["align", str(d / "sim" / "bare.dng"), "--scene", "calcite_box", "-o",
               str(tmp_path / "p.json"), "--points", str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and "points[0].pixel" in err and "Traceback" not in err
    assert not (tmp_path / "p.json").exists()


def test_cli_photo_without_features_fails_with_overlay(tmp_path, capsys):
    import cv2
    img = np.full((300, 400, 3), 10, np.uint8)
    cv2.imwrite(str(tmp_path / "dark.png"), img)
    rc = main(["align", str(tmp_path / "dark.png"), "--scene", "calcite_box", "-o",
               str(tmp_path / "pose.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "not found" in err
    assert (tmp_path / "pose.overlay.failed.png").is_file()
    assert not (tmp_path / "pose.json").exists() and not (tmp_path / "pose.overlay.png").exists()


def test_cli_reprojection_bound_keeps_the_last_good_outputs(shot, tmp_path, capsys):
    """A fit over the bound is refused; the outputs of an earlier good run stay byte for byte
    (its overlay too: the failed run's goes beside it), and without --force an existing pose is
    refused before any work."""
    d, _, _ = shot
    args = ["align", str(d / "sim" / "bare.dng"), "--scene", "calcite_box", "-o",
            str(tmp_path / "pose.json")]
    assert main(args) == 0
    names = ("pose.json", "pose.overlay.png", "pose.camera.toml")
    before = {n: (tmp_path / n).read_bytes() for n in names}
    capsys.readouterr()
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    rc = main(args + ["--force", "--max-reprojection-px", "0.001"])
    err = capsys.readouterr().err
    assert rc == 2 and "exceeds the bound" in err and "pose.overlay.failed.png" in err
    assert (tmp_path / "pose.overlay.failed.png").is_file()
    assert {n: (tmp_path / n).read_bytes() for n in names} == before


def test_cli_help_documents_the_points_format(capsys):
    with pytest.raises(SystemExit):
        main(["align", "--help"])
    out = capsys.readouterr().out
    for word in ("replace_detected", "world_mm", "grid.R.C", "box.XYZ", "pixel"):
        assert word in out
