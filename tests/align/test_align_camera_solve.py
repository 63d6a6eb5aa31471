"""The camera model and the solver, on synthetic correspondences with known truth."""
import numpy as np
import pytest

from align_synth import look_at_camera, rotation_error_deg

from crystalbox.camera import Camera
from crystalbox.align import solve as S
from crystalbox.align.model import AlignModel
from crystalbox.errors import UserError


def _project_closed_form(cam: Camera, X):
    """OpenCV's pinhole + radial model written out (independent of cv2.projectPoints)."""
    Xc = X @ cam.R.T + cam.t
    x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
    r2 = x * x + y * y
    k1, k2 = cam.dist[:2]
    s = 1 + k1 * r2 + k2 * r2 * r2
    return np.stack([cam.fx * x * s + cam.cx, cam.fy * y * s + cam.cy], 1)


def _model():
    return AlignModel(box_min=(0, 0, 0), box_max=(340, 260, 160), cells=(14, 10), cell_mm=10.0,
                      texture_origin=(70.0, 210.0, 0.0), texture_u=(1, 0, 0), texture_v=(0, -1, 0),
                      walls=("left", "right", "back"))


CAM = look_at_camera([200, -250, 420], [170, 130, 0], 1500.0, 1200, 800, cx=604.3, cy=393.1,
                     k1=-0.08, k2=0.03)


def test_projection_matches_closed_form_and_jacobian_matches_differences():
    rng = np.random.default_rng(0)
    X = rng.uniform([0, 0, 0], [340, 260, 160], (50, 3))
    q, J = S.project_jacobian(CAM, X)
    np.testing.assert_allclose(q, _project_closed_form(CAM, X), atol=1e-9)
    p = S.params(CAM)
    for k, name in enumerate(S.PARAM_NAMES):
        h = 1e-6 * max(1.0, abs(p[k]))
        dp = np.zeros_like(p)
        dp[k] = h
        num = (_project_closed_form(S.with_params(CAM, p + dp), X)
               - _project_closed_form(S.with_params(CAM, p - dp), X)) / (2 * h)
        np.testing.assert_allclose(J[:, k], num.reshape(-1), rtol=1e-4, atol=1e-4, err_msg=name)


def test_mitsuba_fov_and_principal_point_offsets():
    m = CAM.mitsuba_sensor()
    assert m["fov"] == pytest.approx(np.degrees(2 * np.arctan(1200 / 3000.0)), rel=1e-12)
    assert m["principal_point_offset_x"] == pytest.approx((599.5 - 604.3) / 1200)
    assert m["principal_point_offset_y"] == pytest.approx((399.5 - 393.1) / 800)
    M = np.array(m["to_world"])
    np.testing.assert_allclose(M[:3, 3], CAM.centre)
    # Mitsuba looks along +z of to_world: the OpenCV viewing direction R[2]
    np.testing.assert_allclose(M[:3, 2], CAM.R[2], atol=1e-12)


def test_focal_from_homography_closed_form():
    # plane z = 0: H = K [r1 r2 t] (Zhang 2000)
    H = CAM.K @ np.c_[CAM.R[:, 0], CAM.R[:, 1], CAM.t]
    assert S.focal_from_homography(H, CAM.cx, CAM.cy) == pytest.approx(CAM.fx, rel=1e-9)


def test_ippe_keeps_the_solution_with_the_camera_above_the_floor():
    m = _model()
    X = np.array(list(m.points(include_box=False).values()))
    ideal = S.aligner_camera(CAM.fx, CAM.cx, CAM.cy, 1200, 800, 0, 0, CAM.R, CAM.t)
    px = ideal.project(X)
    start = S.aligner_camera(CAM.fx, CAM.cx, CAM.cy, 1200, 800, 0, 0, np.zeros(3), np.zeros(3))
    cam = S.initial_pose(X, px, start, m.camera_side_ok)
    assert rotation_error_deg(cam.R, CAM.R) < 1e-6
    # the same points seen from below the floor have no acceptable solution
    with pytest.raises(UserError):
        S.initial_pose(X, px, start, lambda c: c[2] < 0)


def test_refine_recovers_every_parameter_from_noise_free_points():
    m = _model()
    X = np.concatenate([np.array(list(m.points(include_box=False).values())),
                        np.array(list(m.box_corners().values()))])
    px = CAM.project(X)
    start = S.aligner_camera(CAM.fx * 1.03, 599.5, 399.5, 1200, 800, 0.0, 0.0, CAM.rvec + 0.01,
                             CAM.t + 5)
    sol = S.refine(start, X, px, free=S.PARAM_NAMES)
    np.testing.assert_allclose(S.params(sol.camera), S.params(CAM), rtol=1e-6, atol=1e-6)


def test_refine_with_noise_meets_the_accuracy_it_should():
    """Non-coplanar points with 0.1 px noise: errors well inside the issue's bounds."""
    m = _model()
    rng = np.random.default_rng(4)
    X = np.concatenate([np.array(list(m.points(include_box=False).values())),
                        np.array(list(m.box_corners().values()))])
    px = CAM.project(X) + rng.normal(0, 0.1, (len(X), 2))
    start = S.aligner_camera(CAM.fx * 0.97, 599.5, 399.5, 1200, 800, 0.0, 0.0, CAM.rvec - 0.01,
                             CAM.t)
    cam = S.refine(start, X, px, free=S.PARAM_NAMES).camera
    assert rotation_error_deg(cam.R, CAM.R) < 0.05
    assert abs(cam.fx / CAM.fx - 1) < 0.002
    assert np.linalg.norm(cam.centre - CAM.centre) / np.linalg.norm(CAM.centre) < 0.001


def test_edge_observations_constrain_like_points():
    """Samples along a projected segment pin the camera through their normal distances."""
    m = _model()
    X = np.array(list(m.points(include_box=False).values()))
    px = CAM.project(X)
    edges = []
    for name, a, b in m.box_edges(kinds=("top", "free", "floor", "crease")):
        s = np.linspace(0.05, 0.95, 40)
        P = a + s[:, None] * (b - a)
        q = CAM.project(P)
        edges.append(S.EdgeObservation(name, a, b, q))
    start = S.aligner_camera(CAM.fx * 1.02, 599.5, 399.5, 1200, 800, 0.0, 0.0, CAM.rvec, CAM.t)
    sol = S.refine(start, X, px, edges, free=S.PARAM_NAMES)
    np.testing.assert_allclose(S.params(sol.camera), S.params(CAM), rtol=1e-5, atol=1e-5)
    assert max(np.abs(r).max() for r in sol.edge_residuals) < 1e-4
