"""Real box walls: card walls 3 mm thick seen from above show their cut tops as strips.

Truth from the simulator's inputs: ``shots["camera"]`` is the camera the photo was taken
with; the wall geometry checked against closed forms of the scene's numbers.
"""
from dataclasses import replace

import numpy as np
import pytest

from align_synth import errors

from crystalbox.align.api import align_photo
from crystalbox.align.model import AlignModel
from crystalbox.camera import Camera, intrinsic_matrix, look_at
from crystalbox.errors import UserError

W, H = 600, 400


def _camera_from_above(box_mm, seed, elevation_deg=70.0, W=W, H=H):
    """A camera in front of the box, ``elevation_deg`` above the floor, framing it all
    (the same view at any size: the focal length and the principal point's offsets scale
    with the width)."""
    rng = np.random.default_rng(seed)
    X, Y, _ = box_mm
    c = np.array([X / 2, Y / 2, 40.0])
    az, el = np.radians(8.0 - 4.0 * seed), np.radians(elevation_deg)
    eye = c + 900.0 * np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
    R = look_at(eye, c + rng.normal(0, 5, 3), up=(0, 0, 1))
    f = 1.5 * W
    K = intrinsic_matrix(f, f, (W - 1) / 2 + rng.normal(0, 4) * W / 600,
                         (H - 1) / 2 + rng.normal(0, 4) * W / 600)
    return Camera(W, H, K, (-0.06, 0.02, 0, 0, 0), R, -R @ eye)


def _shoot(tmp_path, thickness, seed, W=W, H=H, draw=None):
    """The photo of seed ``seed``'s camera; ``draw``: the simulator's seed (its noise and
    sub-pixel samples; default ``seed``)."""
    from crystalbox.calibrate.photo_scene import PhotoScene
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
    ps = replace(PhotoScene.default(W, H), wall_thickness_mm=thickness)
    cam = _camera_from_above(ps.box_mm, seed, W=W, H=H)
    st = PhotoSettings(width=W, height=H, supersample=2, defocus_px=1.0)
    shots = simulate_shots(ps, seed=seed if draw is None else draw, settings=st, camera=cam,
                           shots=("bare",))
    write_shots(shots, tmp_path / "shot")
    return ps, shots["camera"], tmp_path / "shot" / "bare.dng"


SCENE_BOX = """[box]
wall_thickness_mm = {left = 3, right = 3, back = 5}"""


def test_scene_thickness_reaches_the_align_model():
    from crystalbox.calibrate.photo_scene import photo_scene_from
    from crystalbox.paths import data_path
    from crystalbox.scenes import loads_scene
    text = data_path("scenes", "calcite_box.toml").read_text().replace("[box]", SCENE_BOX, 1)
    sc = loads_scene(text)
    Wb, Db, Hb = sc.box.size_mm
    ps = photo_scene_from(sc)
    m = AlignModel.from_photo_scene(ps)
    assert m.wall_thickness == {"x0": 3.0, "x1": 3.0, "y1": 5.0}
    edges = {n: (a, b) for n, a, b in m.box_edges()}
    # the left wall's outer top edge: 3 mm outside x = -W/2, spanning the back wall's 5 mm
    a, b = edges["wall.x0.outer_top.2"]
    ys = sorted([a[1], b[1]])
    assert np.allclose([a[0], b[0], a[2], b[2]], [-Wb / 2 - 3, -Wb / 2 - 3, Hb, Hb])
    assert np.allclose(ys, [-Db / 2, Db / 2 + 5])
    a, b = edges["wall.y1.outer_top.2"]
    assert np.allclose([a[1], b[1]], Db / 2 + 5) and np.allclose(sorted([a[0], b[0]]),
                                                                 [-Wb / 2, Wb / 2])
    # the thick walls' free ends are cut faces, not silhouettes
    assert not any(n.startswith(("wall.x0.free", "wall.x1.free")) for n in edges)


@pytest.mark.parametrize("bad", ["-1", "{ left = -2 }", "{ top = 2 }"])
def test_scene_thickness_is_checked(bad):
    from crystalbox.paths import data_path
    from crystalbox.scenes import loads_scene
    text = data_path("scenes", "calcite_box.toml").read_text().replace(
        "[box]", f"[box]\nwall_thickness_mm = {bad}", 1)
    with pytest.raises(UserError) as e:
        loads_scene(text)
    assert "box.wall_thickness_mm" in str(e.value)


def test_zero_thickness_keeps_the_box_edges():
    from crystalbox.calibrate.photo_scene import PhotoScene
    ps = PhotoScene.default(W, H)
    legacy = AlignModel.from_layout(ps.layout, box_min=(0, 0, 0), box_max=ps.box_mm,
                                    texture_origin=ps.texture_origin, texture_u=ps.texture_u,
                                    texture_v=ps.texture_v, walls=("x0", "x1", "y1"))
    zero = AlignModel.from_photo_scene(replace(ps, wall_thickness_mm=0.0))
    e0, e1 = legacy.box_edges(), zero.box_edges()
    assert [n for n, *_ in e0] == [n for n, *_ in e1]
    assert all(np.array_equal(a0, a1) and np.array_equal(b0, b1)
               for (_, a0, b0), (_, a1, b1) in zip(e0, e1))


def test_simulator_shows_the_top_strip():
    """The middle of the back wall's top strip images as the cut card edge, and a point just
    outside it as nothing (the box stands in the dark)."""
    from crystalbox.calibrate.photo_scene import PhotoScene
    from crystalbox.calibrate.simulate import MAT_NONE, MAT_WALL_TOP, cast_rays
    ps = replace(PhotoScene.default(W, H), wall_thickness_mm=3.0)
    cam = replace(_camera_from_above(ps.box_mm, 0), dist=())
    X, Y, Z = ps.box_mm
    mat, _, _ = cast_rays(ps, cam, 1, textured=True, lamp=ps.lamp_position(400.0),
                          beam_deg=25.0)
    on = cam.project(np.array([[X / 2, Y + 1.5, Z]]))[0]
    off = cam.project(np.array([[X / 2, Y + 8.0, Z]]))[0]
    assert mat[int(round(on[1])), int(round(on[0])), 0] == MAT_WALL_TOP
    assert mat[int(round(off[1])), int(round(off[0])), 0] == MAT_NONE


@pytest.mark.parametrize("seed", [0, 1])
def test_thick_walls_not_in_the_model_are_refused(tmp_path, seed):
    """Without the thickness the wall edges fit the wrong side of the strips (measured:
    1-3 deg, 3-9 % off, RMS 0.18-0.48 px): never a silent success."""
    from crystalbox.calibrate.photo_scene import PhotoScene
    ps, truth, dng = _shoot(tmp_path, 3.0, seed)
    model = AlignModel.from_photo_scene(replace(ps, wall_thickness_mm=0.0))
    with pytest.raises(UserError) as e:
        align_photo(dng, model, tmp_path / "pose.json")
    msg = str(e.value)
    assert "box.wall_thickness_mm" in msg and "--no-box-edges" in msg, msg
    assert (tmp_path / "pose.overlay.failed.png").exists() and not (tmp_path / "pose.json").exists()
    assert isinstance(ps, PhotoScene)


# the goals (0.05 deg, 0.1 %, 0.2 %, RMS 0.3 px) at 1200 x 800, where the strips are 7-8 px
# wide.  Seed 2 looks square at the back wall: its strip and the texture's border run along
# the pixel rows (a regular sub-pixel grid put them 0.1 px off there).  Measured, seeds 0-5:
# rotation 0.011-0.017 deg, centre 0.007-0.068 %, focal 0.002-0.057 %.  At 600 x 400 the
# sensor's noise alone gives 1-sigma of about the goals (align's own estimate: 0.06-0.10
# deg, 0.13-0.18 %, 0.11-0.17 %; docs/align.md), so the goals are not held there.
@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2])
def test_thick_walls_in_the_model_meet_the_goals(tmp_path, seed):
    ps, truth, dng = _shoot(tmp_path, 3.0, seed, W=1200, H=800)
    rec = align_photo(dng, AlignModel.from_photo_scene(ps), tmp_path / "pose.json")
    cam = Camera.from_dict(rec["camera"])
    e = errors(cam, truth.R, truth.centre, truth.fx, ps.texture_center_world)
    assert e["rot_deg"] <= 0.05, e
    assert e["pos_rel"] <= 0.001, e
    assert e["f_rel"] <= 0.002, e
    assert rec["reprojection_px"]["all"]["rms"] <= 0.3
    names = [ed["name"] for ed in rec["edges"]]
    assert any(n.startswith("wall.y1.outer_top") for n in names), names
    assert any(n.startswith("wall.x0.outer_top") for n in names), names


def _z_scores(cam: Camera, truth: Camera, std: dict) -> np.ndarray:
    """Signed errors against the simulator's camera over align's reported 1-sigma: rotation
    vector (rx, ry, rz), camera centre (x, y, z), focal length."""
    err = np.concatenate([cam.rvec - truth.rvec, cam.centre - truth.centre, [cam.fx - truth.fx]])
    sig = np.concatenate([[std[k] for k in ("rx", "ry", "rz")], std["centre_mm"], [std["f"]]])
    return err / sig


#: (camera seed, simulator seed): seed 3's camera, the one whose errors align's plain
#: Gauss-Newton 1-sigma (every sample counted as independent) understated most (measured:
#: up to 3.1 and 3.9 sigma on these two draws, 2.7 on seed 0), and seed 0's
SMALL_RUNS = ((0, 0), (3, 3), (3, 2003))


@pytest.fixture(scope="module")
def small_size_runs(tmp_path_factory):
    """600 x 400 (strips 3-4 px wide, errors as large as the goals): per run, the z-scores
    of the solved camera and the pose record."""
    out = {}
    for seed, draw in SMALL_RUNS:
        d = tmp_path_factory.mktemp(f"small{seed}_{draw}")
        ps, truth, dng = _shoot(d, 3.0, seed, draw=draw)
        rec = align_photo(dng, AlignModel.from_photo_scene(ps), d / "pose.json")
        out[seed, draw] = (_z_scores(Camera.from_dict(rec["camera"]), truth,
                                     rec["uncertainty_1sigma"]), rec)
    return out


@pytest.mark.parametrize("run", SMALL_RUNS)
def test_thick_walls_at_a_small_size_within_their_uncertainty(small_size_runs, run):
    """What align reports as its 1-sigma covers its errors: every rotation, centre and focal
    error within 3 sigma (the 150 samples along a wall, each the mean of 7 profiles a pixel
    apart, share pixels: each edge's samples count once per independent footprint)."""
    z, rec = small_size_runs[run]
    assert np.all(np.abs(z) <= 3.0), z
    assert rec["reprojection_px"]["all"]["rms"] <= 0.3
    tau = [e["correlation_factor"] for e in rec["edges"] if ".top." in e["name"]]
    assert tau and min(tau) >= 1.0, tau


def test_thick_walls_uncertainty_calibrated(small_size_runs):
    """|error| / sigma of a calibrated estimate is |N(0, 1)|, median 0.67: neither
    optimistic (the samples counted as independent gave a median of 1.8 on these runs)
    nor inflated out of use (below 0.2)."""
    z = np.abs(np.concatenate([v[0] for v in small_size_runs.values()]))
    assert 0.2 < np.median(z) < 1.5, z
