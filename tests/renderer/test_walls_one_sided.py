"""Box walls are one-sided, as in the paper (section 4.3.1): transparent from outside, opaque inside.

A camera above the box sees the textured floor through the black top wall, exactly as a camera
just inside it would; a camera behind an emitting wall is refused with a message."""
import re

import numpy as np
import pytest

import crystalbox  # noqa: F401
from crystalbox.errors import UserError
from crystalbox.paths import data_path


def _scene(tmp_path, origin, target=(0.0, 0.0, 0.0)):
    text = data_path("scenes", "calcite_box.toml").read_text()
    cam = f"""[camera]
kind = "opencv"
resolution = [48, 32]
fx = 60.0
fy = 60.0
cx = 23.5
cy = 15.5
pose = {{ look_at = {{ origin_mm = {list(origin)}, target_mm = {list(target)}, up = [0.0, 1.0, 0.0] }} }}

"""
    text = re.sub(r"\[camera\].*?(?=\[render\])", cam, text, flags=re.S)
    p = tmp_path / f"s{abs(hash(origin))}.toml"
    p.write_text(text)
    from crystalbox.scenes import loader

    return loader.load_scene(p)


def _render(scene):
    from crystalbox.renderer.settings import settings_from_scene
    from crystalbox.renderer.render import render

    rs, st, _, _ = settings_from_scene(scene)
    img, _ = render(rs, st, spp=8, seed=2)
    return img[..., :3]


def test_camera_above_the_box_sees_the_floor(tmp_path):
    outside = _render(_scene(tmp_path, (0.0, 0.0, 300.0)))     # above the 120 mm box
    inside = _render(_scene(tmp_path, (0.0, 0.0, 110.0)))      # just under the top wall
    assert outside.mean() > 0.1                                # the texture, not the black top wall
    # the same floor seen from further away: similar mean colour
    np.testing.assert_allclose(outside.mean((0, 1)), inside.mean((0, 1)), rtol=0.35)


def test_camera_behind_an_emitting_wall_is_refused(tmp_path):
    from crystalbox.renderer.world import from_scene

    with pytest.raises(UserError, match="emitting bottom wall"):
        from_scene(_scene(tmp_path, (0.0, 0.0, -50.0), target=(0.0, 0.0, 10.0)))
