"""The simulator's crystal shot (crystalbox.calibrate.crystal_shot) against the simulator's own
bare shot and the closed form of the camera's dual basis."""
import numpy as np

import crystalbox  # noqa: F401  (libLLVM before drjit)


def test_dual_basis_gives_back_the_signal():
    from crystalbox.calibrate import spectra
    from crystalbox.calibrate.crystal_shot import dual_basis
    from crystalbox.calibrate.simulate import PhotoSettings, system_sensitivity

    sens = system_sensitivity(PhotoSettings())
    s = np.array([[0.3, 0.7, 0.1], [2.0, 0.0, 0.5]])
    np.testing.assert_allclose(spectra.integrate(s @ dual_basis(sens).T, sens), s, atol=1e-12)


def test_crystal_shot_equals_bare_shot_away_from_the_crystal(tmp_path):
    """Where no crystal is in the way, the tracer-rendered shot is the simulator's bare shot."""
    from crystalbox.calibrate.crystal_shot import make_crystal_radiance
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots
    from crystalbox.compare.demo import demo_scene_text

    scene = tmp_path / "scene.toml"
    scene.write_text(demo_scene_text())
    st = PhotoSettings(width=200, height=134, supersample=1, noise=False, defocus_px=0.0)
    sh = simulate_shots(scene, seed=3, settings=st,
                        crystal_radiance=make_crystal_radiance(scene, st, spp=2))
    b, c = sh["bare"]["signal"], sh["crystal"]["signal"]
    m = np.zeros(b.shape[:2], bool)
    m[5:35, 10:190] = True   # the far part of the texture and walls
    r = np.median(c[m] / np.maximum(b[m], 1e-9), axis=0)
    np.testing.assert_allclose(r, 1.0, atol=0.01)
