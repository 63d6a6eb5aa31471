"""crystalbox.camera against the camera model written out: Rodrigues' formula, the
Brown-Conrady distortion and its fixed-point inverse, the pinhole projection (references
independent of OpenCV, which the camera uses), and the film / Mitsuba conventions."""
import math

import numpy as np
import pytest

from crystalbox.camera import (FILM_OFFSET, Camera, centred_intrinsics, intrinsic_matrix,
                               look_at)
from crystalbox.errors import UserError


# ---------------------------------------------------------------- references (no OpenCV)
def rotation_from_rodrigues(rvec) -> np.ndarray:
    """Rodrigues' formula: R = I + sin(theta) [k]x + (1 - cos(theta)) [k]x^2."""
    rvec = np.asarray(rvec, dtype=float).reshape(3)
    theta = float(np.linalg.norm(rvec))
    if theta < 1e-15:
        return np.eye(3)
    k = rvec / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * (Kx @ Kx)


def rodrigues_from_rotation(R) -> np.ndarray:
    """The inverse: angle from the trace, axis from the skew part (the symmetric part
    near 180 degrees, where the skew part vanishes)."""
    R = np.asarray(R, dtype=float)
    theta = np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))
    if theta < 1e-12:
        return np.zeros(3)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.pi - theta < 1e-6:
        A = (R + np.eye(3)) / 2
        axis = A[np.argmax(np.diag(A))]
        axis = axis / np.linalg.norm(axis)
        if axis @ w < 0:
            axis = -axis
        return axis * theta
    return w / (2 * np.sin(theta)) * theta


def distort(x, y, dist):
    """Brown-Conrady (OpenCV's k1, k2, p1, p2, k3)."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    s = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * s + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * s + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)


def undistort(xd, yd, dist, iterations=50):
    """The inverse of :func:`distort` by fixed-point iteration."""
    k1, k2, p1, p2, k3 = dist
    x, y = np.array(xd, float), np.array(yd, float)
    for _ in range(iterations):
        r2 = x * x + y * y
        s = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        x = (xd - 2 * p1 * x * y - p2 * (r2 + 2 * x * x)) / s
        y = (yd - p1 * (r2 + 2 * y * y) - 2 * p2 * x * y) / s
    return x, y


def project(K, dist, rvec, t, X):
    Xc = X @ rotation_from_rodrigues(rvec).T + t
    xd, yd = distort(Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2], dist)
    return np.stack([K[0, 0] * xd + K[0, 2], K[1, 1] * yd + K[1, 2]], 1)


def rotation_vectors(rng):
    """Random rotation vectors, with angles near 0 and near pi among them."""
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 24), [1e-14, 1e-9, 1e-6, 1e-3],
                             np.pi - np.array([1e-3, 1e-5, 1e-7, 1e-9, 1e-12, 0.0]),
                             rng.uniform(0.5, 3.0, 6)])
    return axes * angles[:, None]


def random_camera(rng, dist=None):
    W, H = 1200, 800
    f = rng.uniform(800, 2000)
    K = intrinsic_matrix(f, f * rng.uniform(0.98, 1.02), W / 2 + rng.normal(0, 20),
                         H / 2 + rng.normal(0, 20))
    if dist is None:
        dist = (rng.uniform(-0.2, 0.1), rng.uniform(-0.05, 0.1), rng.uniform(-2e-3, 2e-3),
                rng.uniform(-2e-3, 2e-3), rng.uniform(-0.02, 0.02))
    rvec = rng.normal(size=3) * rng.uniform(0, 2)
    return Camera(W, H, K, dist, rvec, rng.normal(0, 50, 3) + [0, 0, 600])


# ------------------------------------------------------------------------------- rotation
def test_rotation_vectors_match_rodrigues_formula():
    rng = np.random.default_rng(1)
    for rvec in rotation_vectors(rng):
        cam = Camera(4, 4, centred_intrinsics(4, 4, 4.0), (), rvec)
        np.testing.assert_allclose(cam.R, rotation_from_rodrigues(rvec), atol=1e-14)
        back = cam.rvec
        theta = np.linalg.norm(rvec)
        if 1e-3 <= theta <= np.pi - 1e-4:
            np.testing.assert_allclose(back, rodrigues_from_rotation(cam.R), atol=1e-10)
        # OpenCV's matrix -> vector switches to the symmetric part below sin(theta) = 1e-5
        # (zero near 0; the axis's sign undetermined near pi): good to 2e-5 rad there
        err = np.abs(rotation_from_rodrigues(back) - cam.R).max()  # ~ the angle between them
        assert err < (1e-12 if 1e-3 <= theta <= np.pi - 1e-4 else 2e-5), (theta, err)


# ------------------------------------------------------------------------- projection
def test_projection_matches_pinhole_and_brown_conrady():
    rng = np.random.default_rng(2)
    for k in range(30):
        cam = random_camera(rng)
        X = rng.uniform(-250, 250, (60, 3))
        np.testing.assert_allclose(cam.project(X), project(cam.K, cam.dist, cam.rvec, cam.t, X),
                                   atol=1e-8)
    # near-identity and near-half-turn rotations
    for rvec in rotation_vectors(rng):
        cam = Camera(640, 480, centred_intrinsics(640, 480, 700.0), (-0.1, 0.02, 1e-3, -1e-3, 0.01),
                     rvec, [0.0, 0.0, 0.0])
        X = (cam.R.T @ np.c_[rng.uniform(-0.4, 0.4, (30, 2)), np.ones(30)].T).T * 500
        np.testing.assert_allclose(cam.project(X), project(cam.K, cam.dist, rvec, cam.t, X),
                                   atol=1e-8)
    # shapes: (..., 3) -> (..., 2)
    assert cam.project(np.zeros((2, 5, 3)) + [0, 0, 100.0]).shape == (2, 5, 2)


def test_projection_jacobian_matches_differences_of_the_reference():
    rng = np.random.default_rng(3)
    cam = random_camera(rng)
    X = rng.uniform(-200, 200, (25, 3))
    _, J = cam.project(X, jacobian=True)
    assert J.shape == (50, 15)
    K, d, r, t = cam.K, np.array(cam.dist), cam.rvec, cam.t
    p0 = np.concatenate([r, t, [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], d])

    def proj(p):
        return project(intrinsic_matrix(*p[6:10]), p[10:15], p[0:3], p[3:6], X).reshape(-1)

    for k in range(15):
        h = 1e-6 * max(1.0, abs(p0[k]))
        dp = np.zeros(15)
        dp[k] = h
        num = (proj(p0 + dp) - proj(p0 - dp)) / (2 * h)
        np.testing.assert_allclose(J[:, k], num, rtol=1e-5, atol=1e-4 * max(1, np.abs(num).max()),
                                   err_msg=f"column {k}")


# ---------------------------------------------------------------------- undistortion
def test_pixel_rays_and_undistortion_invert_brown_conrady():
    rng = np.random.default_rng(4)
    for k in range(20):
        cam = random_camera(rng)
        u = rng.uniform(0, cam.width - 1, 500)
        v = rng.uniform(0, cam.height - 1, 500)
        x, y = undistort((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, cam.dist)
        C, d = cam.pixel_rays(u, v)
        ref = np.stack([x, y, np.ones_like(x)], -1) @ cam.R
        ref /= np.linalg.norm(ref, axis=1, keepdims=True)
        np.testing.assert_allclose(d, ref, atol=1e-10)
        np.testing.assert_allclose(C, -cam.R.T @ cam.t)
        np.testing.assert_allclose(cam.undistort_points(np.stack([u, v], -1)),
                                   np.stack([cam.fx * x + cam.cx, cam.fy * y + cam.cy], -1),
                                   atol=1e-7)
        # the rays project back to their pixels
        np.testing.assert_allclose(cam.project(C + 300.0 * d), np.stack([u, v], -1), atol=1e-6)


def test_undistort_image_resamples_at_the_undistorted_positions():
    """An image whose pixel (u, v) shows g(where the distortion-free camera sees that
    ray) is undistorted into g itself (bilinear, so to the interpolation error)."""
    W, H = 320, 240
    cam = Camera(W, H, centred_intrinsics(W, H, 300.0), (-0.2, 0.05, 1e-3, -2e-3, 0.0))

    def g(p):
        return np.sin(p[..., 0] / 23.0) + np.cos(p[..., 1] / 17.0)

    vv, uu = np.mgrid[0:H, 0:W].astype(float)
    img = g(cam.undistort_points(np.stack([uu, vv], -1))).astype(np.float32)
    out = cam.undistort_image(img)
    inner = (slice(30, H - 30), slice(40, W - 40))
    np.testing.assert_allclose(out[inner], g(np.stack([uu, vv], -1))[inner], atol=3e-3)


# ------------------------------------------------------------------------------ pose
def test_look_at_frame():
    rng = np.random.default_rng(5)
    for k in range(20):
        p, target = rng.normal(0, 100, 3), rng.normal(0, 100, 3)
        up = rng.normal(size=3)
        R = look_at(p, target, up)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        f = (target - p) / np.linalg.norm(target - p)
        np.testing.assert_allclose(R[2], f, atol=1e-15)
        assert R[0] @ up == pytest.approx(0.0, abs=1e-12)   # image right is horizontal
        assert (R @ up)[1] < 0                              # up is up in the image (-y)
        cam = Camera.at(64, 48, centred_intrinsics(64, 48, 50.0), R, p)
        np.testing.assert_allclose(cam.project(target[None])[0], (31.5, 23.5), atol=1e-9)
    with pytest.raises(UserError, match="parallel"):
        look_at((0, 0, 0), (0, 0, 5), (0, 0, 1))
    with pytest.raises(UserError, match="coincide"):
        look_at((1, 2, 3), (1, 2, 3))


def test_centre_and_translation():
    R = look_at((10.0, -300.0, 400.0), (0.0, 0.0, 0.0))
    C = np.array([10.0, -300.0, 400.0])
    at = Camera.at(640, 480, centred_intrinsics(640, 480, 900.0), R, C)
    assert at.centre.tobytes() == C.tobytes()                  # exactly the given point
    np.testing.assert_allclose(at.t, -R @ C)
    posed = Camera(640, 480, at.K, (), R, -R @ C)
    assert posed.centre.tobytes() == (-R.T @ (-R @ C)).tobytes()
    with pytest.raises(ValueError):
        Camera(640, 480, at.K, (), R, -R @ C, placed_at=C + 1.0)


# ---------------------------------------------------------------------- film, Mitsuba
def test_film_coordinates():
    W, H = 480, 435
    cam = Camera.at(W, H, centred_intrinsics(W, H, 346.0), look_at((0, -72, 100), (0, 5, 8)),
                    (0.0, -72.0, 100.0), aperture_radius=0.5, focus_distance=90.0)
    f = cam.film()
    assert (f.cx, f.cy) == (W / 2, H / 2)                      # exactly the film centre
    assert f.camera_to_world.tobytes() == np.ascontiguousarray(cam.R.T).tobytes()
    assert f.origin.tobytes() == cam.centre.tobytes()
    assert (f.aperture_radius, f.focus_distance) == (0.5, 90.0)
    # the film point (j + 0.5, i + 0.5) is OpenCV's pixel (j, i)
    P = cam.centre + 100.0 * (f.camera_to_world @ [(10.5 - f.cx) / f.fx, (20.5 - f.cy) / f.fy, 1])
    np.testing.assert_allclose(cam.project(P[None])[0], (10.0, 20.0), atol=1e-9)
    assert FILM_OFFSET == 0.5


def test_mitsuba_sensor_offsets_fov_and_frame():
    W, H = 1200, 800
    cam = Camera.at(W, H, intrinsic_matrix(1500.0, 1500.0, 604.3, 393.1),
                    look_at((200, -250, 420), (170, 130, 0)), (200.0, -250.0, 420.0))
    m = cam.mitsuba_sensor()
    assert m["type"] == "perspective" and m["fov_axis"] == "x"
    assert m["fov"] == pytest.approx(math.degrees(2 * math.atan(W / 3000.0)), rel=1e-12)
    assert m["principal_point_offset_x"] == pytest.approx(((W - 1) / 2 - 604.3) / W, abs=1e-15)
    assert m["principal_point_offset_y"] == pytest.approx(((H - 1) / 2 - 393.1) / H, abs=1e-15)
    M = np.array(m["to_world"])
    np.testing.assert_allclose(M[:3, 3], cam.centre)
    np.testing.assert_allclose(M[:3, 2], cam.R[2], atol=1e-15)   # Mitsuba looks along +z
    np.testing.assert_allclose(M[:3, 1], -cam.R[1], atol=1e-15)  # and has +y up
    thin = Camera.at(W, H, centred_intrinsics(W, H, 1500.0), cam.R, cam.centre,
                     aperture_radius=2.0, focus_distance=400.0)
    t = thin.mitsuba_sensor()
    assert (t["type"], t["aperture_radius"], t["focus_distance"]) == ("thinlens", 2.0, 400.0)
    assert "principal_point_offset_x" not in t   # Mitsuba's thinlens has none
    with pytest.raises(UserError, match="centre"):
        Camera.at(W, H, cam.K, cam.R, cam.centre, aperture_radius=2.0,
                  focus_distance=400.0).mitsuba_sensor()
    with pytest.raises(UserError, match="square pixels"):
        Camera(W, H, intrinsic_matrix(1500.0, 1400.0, 600, 400)).mitsuba_sensor()


# ------------------------------------------------------------------ resizing, records
def test_resized_keeps_the_film_fraction_and_crop_shifts():
    cam = Camera(1200, 800, intrinsic_matrix(1500.0, 1490.0, 604.3, 393.1), (-0.1, 0.02))
    s = cam.resized(600, 300)
    assert (s.fx, s.fy) == (750.0, 1490.0 * 300 / 800)
    assert (s.cx + 0.5) / 600 == pytest.approx((cam.cx + 0.5) / 1200, abs=1e-15)
    assert (s.cy + 0.5) / 300 == pytest.approx((cam.cy + 0.5) / 800, abs=1e-15)
    sq = cam.resized(600, 300, square_pixels=True)
    assert sq.fy == pytest.approx(745.0)
    u = cam.scaled(0.25, 300, 201)
    assert (u.fx, u.fy, u.width, u.height) == (375.0, 372.5, 300, 201)
    assert ((u.cx + 0.5) / 0.25, (u.cy + 0.5) / 0.25) == pytest.approx((cam.cx + 0.5, cam.cy + 0.5))
    c = cam.crop(-10.0, 20.0, 50, 40)
    assert (c.width, c.height, c.cx, c.cy, c.dist) == (50, 40, 614.3, 373.1, cam.dist)
    # a world point lands on the same pixel of the window, shifted by its origin
    X = np.array([[5.0, -3.0, 700.0]])
    np.testing.assert_allclose(c.project(X), cam.project(X) - [-10.0, 20.0], atol=1e-9)


def test_record_round_trip_and_validation():
    rng = np.random.default_rng(6)
    cam = random_camera(rng)
    back = Camera.from_dict(cam.to_dict())
    for a in ("K", "R", "t", "centre"):
        np.testing.assert_array_equal(getattr(back, a), getattr(cam, a))
    assert back.dist == cam.dist and (back.width, back.height) == (cam.width, cam.height)
    assert Camera(8, 8, centred_intrinsics(8, 8, 8.0), (0.1, 0.01)).dist == (0.1, 0.01, 0, 0, 0)
    for bad, fld in (({"dist": (0.1,) * 6}, "camera.distortion"),
                     ({"K": intrinsic_matrix(-1.0, 1.0, 4, 4)}, "camera.intrinsics"),
                     ({"width": 0}, "camera.resolution")):
        kw = {"width": 8, "height": 8, "K": centred_intrinsics(8, 8, 8.0)} | bad
        with pytest.raises(UserError) as e:
            Camera(**kw)
        assert e.value.field == fld
