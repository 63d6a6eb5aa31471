"""compare: geometry regions, the texture in the matched render, the demo pipeline and its report."""
import json
import shutil
import subprocess

import numpy as np
import pytest

import crystalbox  # noqa: F401  (libLLVM before drjit)


def test_crystal_hits_cube_closed_form():
    """A ray down the axis of the unit cube [-1, 1]^3 from z = 5 enters the top at t = 4."""
    from crystalbox.compare.regions import crystal_hits

    N = np.vstack([np.eye(3), -np.eye(3)])
    d0 = np.ones(6)
    C = np.array([0.0, 0.0, 5.0])
    dirs = np.array([[[0.0, 0.0, -1.0], [0.1, 0.0, -0.99498743710662], [0.6, 0.0, -0.8]]])
    t, face = crystal_hits(C, dirs, N, d0)
    assert t[0, 0] == pytest.approx(4.0) and face[0, 0] == 2          # +z plane
    assert t[0, 1] == pytest.approx(4.0 / 0.99498743710662) and face[0, 1] == 2
    assert np.isinf(t[0, 2])


def test_matched_render_shows_each_cell_where_the_scene_puts_it(tmp_path):
    """One render through compare's matched camera: the colour at every uncovered cell centre
    (projected by the scene's placement, crystalbox.scenes) follows that cell's layout colour,
    not the layout's flipped in v or in u (the renderer draws texture row 0 at v = 0)."""
    from crystalbox.compare.core import pose_from_scene, render_matched
    from crystalbox.compare.demo import demo_scene_text
    from crystalbox.compare.regions import TEXTURE, region_labels
    from crystalbox.scenes.loader import loads_scene

    sc = loads_scene(demo_scene_text(), tmp_path / "scene.toml")
    pose = pose_from_scene(sc)
    k = 4  # a quarter of the demo camera's 1200 x 800
    W, H = pose.width // k, pose.height // k
    cam = pose.scaled(1 / k, W, H)
    img, _ = render_matched(sc, cam, spp=4)
    labels, _ = region_labels(sc, cam)
    Xc = sc.texture.cell_centers_world() @ cam.R.T + cam.t
    px = Xc @ cam.K.T
    x = np.round(px[..., 0] / px[..., 2]).astype(int)
    y = np.round(px[..., 1] / px[..., 2]).astype(int)
    inside = (x >= 1) & (x < W - 1) & (y >= 1) & (y < H - 1)
    seen = inside & (labels[np.clip(y, 0, H - 1), np.clip(x, 0, W - 1)] == TEXTURE)
    assert seen.sum() > 50
    got = np.stack([img[y[seen] + dy, x[seen] + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)]).mean(0)
    colors = sc.texture.layout.colors

    def corr(c):
        return np.corrcoef(got.ravel(), c[seen].ravel())[0, 1]

    assert corr(colors) > 0.95
    assert corr(colors[::-1]) < 0.6 and corr(colors[:, ::-1]) < 0.6


@pytest.mark.slow
def test_demo_top_face_agrees_better_than_side_faces(demo_run):
    out, rec = demo_run
    st = rec["regions"]
    assert (out / "compare" / "metrics.json").is_file()
    assert json.loads((out / "compare" / "metrics.json").read_text())["regions"] == st
    assert st["top face"]["delta_e_2000"]["median"] < st["side faces"]["delta_e_2000"]["median"]


@pytest.mark.slow
def test_demo_uncovered_texture_delta_e(tmp_path):
    """Acceptance: after calibration the uncovered texture agrees to median ΔE2000 <= 1.5,
    and the top face better than the side faces, on the full-size demo (1200x800; about 2.5 min here).
    The quick size measures 1.6-1.7: its 800x540 cells are too few pixels for the edges' share."""
    from crystalbox.compare.demo import run_demo

    rec = run_demo(tmp_path / "full", quick=False, progress=False)
    st = rec["regions"]
    assert st["uncovered texture"]["delta_e_2000"]["median"] <= 1.5
    assert st["top face"]["delta_e_2000"]["median"] < st["side faces"]["delta_e_2000"]["median"]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium")
def test_report_opens_in_chromium(demo_run, tmp_path):
    import cv2

    out, _ = demo_run
    html = out / "compare" / "report.html"
    assert "http://" not in html.read_text() and "https://" not in html.read_text()
    shot = tmp_path / "shot.png"
    p = subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu",
                        "--disable-background-networking", "--disable-component-update",
                        "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'u'}",
                        "--enable-logging=stderr", "--v=0", "--window-size=1400,1000",
                        f"--screenshot={shot}", html.as_uri()],
                       capture_output=True, text=True, timeout=120)
    console = [ln for ln in p.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert console == []
    im = cv2.imread(str(shot))
    assert im is not None and im.shape[0] > 500
    # the verdict opens the page, on its pass colour (#d8f0d8; BGR here)
    head = im[:120].astype(float)
    assert (np.abs(head - [216, 240, 216]).max(axis=2) < 6).mean() > 0.02
    # the photo and render follow in the first screen: many coloured (non-grey) pixels
    first = im[:, :900].astype(float)
    assert (first.std(axis=2) > 20).mean() > 0.05
