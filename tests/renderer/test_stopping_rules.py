"""Render to a target: --target-error stops when the estimated relative RMSE (from the
spread of independent passes) is reached, --time-budget when the time is up, and the metadata says
which. The estimate itself is checked against the actual error of the image against a reference."""
import numpy as np

import crystalbox  # noqa: F401
from crystalbox.camera import Camera, centred_intrinsics
from crystalbox.renderer.render import render
from crystalbox.renderer.tracer import TraceSettings
from crystalbox.renderer.world import Crystal, RenderScene, Surface
from crystalbox.optics import Medium, load_material


def _scene():
    rng = np.random.default_rng(0)
    tex = rng.uniform(0.1, 0.9, (8, 8, 3)).astype(np.float32)
    floor = Surface("floor", np.array([-20.0, -20, 0]), np.array([40.0, 0, 0]), np.array([0, 40.0, 0]),
                    texture=tex)
    V = np.array([[x, y, z] for x in (-5, 5) for y in (-5, 5) for z in (1, 9)], float)
    F = np.array([[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
                  [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]])
    # make every triangle counter-clockwise about the outward normal
    c = V.mean(0)
    for i, t in enumerate(F):
        n = np.cross(V[t[1]] - V[t[0]], V[t[2]] - V[t[0]])
        if np.dot(n, V[t].mean(0) - c) < 0:
            F[i] = t[[0, 2, 1]]
    cube = Crystal("cube", V, F, Medium(load_material("bk7")))
    cam = Camera.at(24, 24, centred_intrinsics(24, 24, 30.0), np.diag([1.0, -1, -1]), [0, 0, 30.0])
    return RenderScene([cube], [floor], cam)


def test_target_error_and_time_budget():
    rs = _scene()
    st = TraceSettings()
    ref, _ = render(rs, st, spp=2048, seed=11, pass_spp=256)
    img, meta = render(rs, st, spp=4096, seed=3, pass_spp=8, target_error=0.03)
    assert meta["stop_reason"] == "target_error" and meta["spp"] < 4096
    est = meta["estimated_relative_rmse"]
    assert est <= 0.03
    # the estimate is honest: the actual relative RMSE of the luminance against the reference
    Y = lambda a: a[..., :3] @ np.array([0.2126, 0.7152, 0.0722])
    actual = np.sqrt(np.mean((Y(img) - Y(ref)) ** 2)) / np.mean(Y(ref))
    ref_noise = est * np.sqrt(meta["spp"] / 2048)   # the reference's own noise, roughly
    assert 0.6 * est < np.sqrt(max(actual**2 - ref_noise**2, 0)) < 1.6 * est, (actual, est)
    _, meta = render(rs, st, spp=10**6, seed=3, pass_spp=8, time_budget_s=0.5)
    assert meta["stop_reason"] == "time_budget" and meta["spp"] < 10**6
