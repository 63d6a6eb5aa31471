"""compare: geometry regions, the crystal-shot hook, the demo pipeline and its report."""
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


def test_dual_basis_gives_back_the_signal():
    from crystalbox.calibrate import spectra
    from crystalbox.calibrate.simulate import PhotoSettings, system_sensitivity
    from crystalbox.compare.crystal_shot import dual_basis

    sens = system_sensitivity(PhotoSettings())
    s = np.array([[0.3, 0.7, 0.1], [2.0, 0.0, 0.5]])
    np.testing.assert_allclose(spectra.integrate(s @ dual_basis(sens).T, sens), s, atol=1e-12)


def test_crystal_shot_equals_bare_shot_away_from_the_crystal():
    """Where no crystal is in the way, the tracer-rendered shot is the simulator's bare shot."""
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots
    from crystalbox.compare.crystal_shot import make_crystal_radiance
    from crystalbox.compare.demo import demo_scene_text

    import tempfile, pathlib
    d = pathlib.Path(tempfile.mkdtemp())
    scene = d / "scene.toml"
    scene.write_text(demo_scene_text())
    st = PhotoSettings(width=200, height=134, supersample=1, noise=False, defocus_px=0.0)
    sh = simulate_shots(scene, seed=3, settings=st,
                        crystal_radiance=make_crystal_radiance(scene, st, spp=2))
    b, c = sh["bare"]["signal"], sh["crystal"]["signal"]
    m = np.zeros(b.shape[:2], bool)
    m[5:35, 10:190] = True   # the far part of the texture and walls
    r = np.median(c[m] / np.maximum(b[m], 1e-9), axis=0)
    np.testing.assert_allclose(r, 1.0, atol=0.01)


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    from crystalbox.compare.demo import run_demo

    out = tmp_path_factory.mktemp("demo")
    rec = run_demo(out, quick=True, progress=False)
    return out, rec


@pytest.mark.slow
def test_demo_top_face_agrees_better_than_side_faces(demo_run):
    out, rec = demo_run
    st = rec["regions"]
    assert (out / "compare" / "metrics.json").is_file()
    assert json.loads((out / "compare" / "metrics.json").read_text())["regions"] == st
    assert st["top face"]["delta_e_2000"]["median"] < st["side faces"]["delta_e_2000"]["median"]


@pytest.mark.slow
def test_demo_uncovered_texture_delta_e(tmp_path):
    """Acceptance (issue 9): after calibration the uncovered texture agrees to median ΔE2000 <= 1.5,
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
    # the photo and render occupy the top of the page: many coloured (non-grey) pixels
    top = im[150:450, :900].astype(float)
    assert (top.std(axis=2) > 20).mean() > 0.05
