"""The simulated camera keeps square pixels when the photo's aspect ratio differs from the scene's
camera (it is a crop of the same sensor): aligning such a photo assumes fx = fy."""
import crystalbox  # noqa: F401
from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots


def test_square_pixels_at_another_aspect_ratio():
    # calcite_box's camera is 480 x 435; ask for 3:2 photos
    st = PhotoSettings(width=240, height=160, supersample=1, pose_jitter_deg=0.0, pose_jitter_mm=0.0,
                       focal_jitter=0.0, principal_jitter_px=0.0)
    from crystalbox.paths import data_path

    shots = simulate_shots(data_path("scenes", "calcite_box.toml"), seed=1, settings=st, shots=("white",))
    cam, nominal = shots["camera"], shots["scene_camera"]
    assert abs(cam.fx - cam.fy) <= 1e-9 * cam.fx
    assert abs(cam.fx / nominal.fx - 240 / nominal.width) < 1e-12
    # the principal point keeps its relative position in the frame
    assert abs((cam.cy + 0.5) / 160 - (nominal.cy + 0.5) / nominal.height) < 1e-12
