"""The suite's references against published numbers and against each other."""
import numpy as np
import pytest

from crystalbox.verify import closed_forms as cf


def test_fresnel_published_glass():
    # the figures as usually quoted: glass n = 1.5 from air at 45 deg, and at Brewster's angle
    Rs, Rp, Ts, Tp = cf.fresnel_powers(1.0, 1.5, np.cos(np.radians(45)))
    assert Rs == pytest.approx(0.092013, abs=5e-7)
    assert Rp == pytest.approx(0.008466, abs=5e-7)
    tb = cf.brewster_angle(1.0, 1.5)
    assert np.degrees(tb) == pytest.approx(56.31, abs=5e-3)
    Rs, Rp, Ts, Tp = cf.fresnel_powers(1.0, 1.5, np.cos(tb))
    assert Rs == pytest.approx(0.1479, abs=5e-5)
    assert Rp < 1e-30 and Ts == pytest.approx(1 - Rs, abs=1e-15)


def test_fresnel_energy_and_tir():
    th = np.linspace(0, np.pi / 2 - 1e-6, 1001)
    for n1, n2 in [(1.0, 1.5), (1.5, 1.0), (2.4, 1.33)]:
        Rs, Rp, Ts, Tp = cf.fresnel_powers(n1, n2, np.cos(th))
        assert np.max(np.abs(Rs + Ts - 1)) < 1e-14 and np.max(np.abs(Rp + Tp - 1)) < 1e-14
        if n1 > n2:
            beyond = th > cf.critical_angle(n1, n2)
            assert np.all(np.abs(Rs[beyond] - 1) < 1e-14) and np.all(Ts[beyond] == 0)


def test_tir_phase_difference_matches_textbook():
    # Born & Wolf 1.5 (60): tan(delta/2) = cos t sqrt(sin^2 t - n^2) / sin^2 t, n = n2/n1
    n1, n2 = 1.5, 1.0
    th = np.radians(np.linspace(42.5, 89, 50))
    rs, rp, *_ = cf.fresnel(n1, n2, np.cos(th))
    n = n2 / n1
    delta = 2 * np.arctan(np.cos(th) * np.sqrt(np.sin(th) ** 2 - n**2) / np.sin(th) ** 2)
    got = np.angle(rp / rs)  # p relative to s (our p = k x s on both waves)
    # the magnitude of the relative phase is convention-independent
    assert np.allclose(np.abs(np.sin(got)), np.sin(delta), atol=1e-13)


def test_walkoff_published():
    no, ne = 1.65834, 1.48613
    th = np.radians(45)
    assert np.degrees(cf.walkoff_ray_angle(no, ne, th) - th) == pytest.approx(6.232, abs=5e-4)
    grid = np.radians(np.linspace(30, 50, 200001))
    w = np.degrees(cf.walkoff_ray_angle(no, ne, grid) - grid)
    # published 6.270 deg from the unrounded Sellmeier indices; the 5-digit table gives 6.2695
    assert w.max() == pytest.approx(6.270, abs=1e-3)
    assert np.degrees(grid[np.argmax(w)]) == pytest.approx(41.87, abs=5e-3)


def test_binormals_published():
    V = cf.binormals(1.3, 1.4, 1.5, np.eye(3))
    two_vz = np.degrees(cf.angle_between(V[0], V[1]))
    assert two_vz == pytest.approx(96.14, abs=5e-3)
    Va = cf.binormals(1.530, 1.680, 1.685, np.eye(3))
    two_vx = 180 - np.degrees(cf.angle_between(Va[0], Va[1]))
    assert two_vx == pytest.approx(19.27, abs=5e-3)


def test_uniaxial_closed_forms_agree_with_fresnel_equation():
    """The o/e formulas and Fresnel's equation of wave normals are different closed forms."""
    rng = np.random.default_rng(1)
    m = 500
    N = cf.random_unit(rng, m)
    t = cf.unit(np.cross(N, cf.random_unit(rng, m)))
    th = rng.uniform(0, 1.4, m)
    k_in = cf.unit(np.sin(th)[:, None] * t - np.cos(th)[:, None] * N)
    c = cf.random_unit(rng, m)
    for no, ne in [(1.65834, 1.48613), (1.5, 2.0)]:
        w = cf.uniaxial_waves(cf.tangential(k_in, N), -N, c, no, ne)
        eps = no**2 * np.eye(3) + (ne**2 - no**2) * c[:, :, None] * c[:, None, :]
        for kk, nn in ((w["k_o"], w["n_o"]), (w["k_e"], w["n_e"])):
            slow, fast = cf.phase_indices(eps, kk)
            assert np.all(np.minimum(np.abs(nn - slow), np.abs(nn - fast)) < 1e-13)
            # tangential wave vector conserved (incident medium n = 1)
            assert np.max(cf.norm(nn[:, None] * cf.tangential(kk, N) - cf.tangential(k_in, N))) < 1e-14
        assert np.allclose(w["n_e"], cf.extraordinary_index(no, ne, cf.dot(w["k_e"], c)), atol=1e-14)
        assert np.all(cf.dot(w["ray_e"], -N) > 0)


def test_stokes_coherency_roundtrip_and_dop():
    rng = np.random.default_rng(2)
    d = cf.random_unit(rng, 100) * rng.uniform(0, 1, (100, 1))
    S = np.concatenate([np.ones((100, 1)), d], axis=1)
    J = cf.stokes_to_coherency2(S)
    assert np.allclose(cf.coherency2_to_stokes(J), S, atol=1e-15)
    k = np.tile([0.0, 0.0, 1.0], (100, 1))
    C = cf.to_world(J, np.tile([1.0, 0, 0], (100, 1)), np.tile([0, 1.0, 0], (100, 1)))
    assert np.allclose(cf.degree_of_polarization(C), np.linalg.norm(d, axis=1), atol=1e-7)
    assert np.allclose(cf.circularity(C, k), np.abs(d[:, 2]), atol=1e-15)


def test_eigenwave_residual_detects_wrong_index():
    eps = np.diag([1.3, 1.4, 1.5]) ** 2
    k = np.array([0.0, 0.0, 1.0])
    E = np.array([1.0, 0, 0])  # x-polarized along z: n = 1.3
    C = np.outer(E, E).astype(complex)
    assert cf.eigenwave_residual(eps, 1.3, k, C) < 1e-16
    assert cf.eigenwave_residual(eps, 1.301, k, C) > 1e-3
    assert np.allclose(cf.poynting_direction(k, C), k)
