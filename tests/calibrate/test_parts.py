"""Texture layout and camera model, each against an independent value."""
import numpy as np
import pytest

from crystalbox.errors import UserError
from crystalbox.scenes.texture import TextureLayout, default_layout, layout_from_dict


def test_layout_geometry_closed_form():
    L = default_layout()
    assert (L.width_mm, L.height_mm) == ((14 + 6) * 10.0, (10 + 6) * 10.0)
    assert L.cell_rect_mm(0, 0) == (30.0, 30.0, 40.0, 40.0)
    g = L.cell_corners_mm()
    assert g.shape == (11, 15, 2) and np.allclose(g[-1, -1], [170.0, 130.0])
    assert np.allclose(L.inner_corners_mm()[2], [170.0, 130.0])
    img = L.rasterize(2.0)
    assert img.shape == (320, 400, 3)
    # the centre pixel of cell (r, c) holds its colour; the border is grey
    for r, c in [(0, 0), (4, 7), (9, 13)]:
        u0, v0, u1, v1 = L.cell_rect_mm(r, c)
        assert np.allclose(img[int((v0 + v1)), int((u0 + u1))], L.colors[r, c], atol=1e-6)
    assert np.allclose(img[5, 5], L.border_rgb)


def test_layout_from_dict_errors_name_the_field():
    base = {"rows": 2, "cols": 3, "cell_mm": 5.0}
    with pytest.raises(UserError, match="texture.colors"):
        layout_from_dict(base | {"colors": [[0.1, 0.2, 0.3]] * 5}, "s.toml")
    with pytest.raises(UserError, match="texture.palette"):
        layout_from_dict(base | {"palette": "nope"}, "s.toml")
    with pytest.raises(UserError, match="texture.cell_mm"):
        layout_from_dict({"rows": 2, "cols": 3, "cell_mm": -1}, "s.toml")
    with pytest.raises(UserError, match="texture.image"):
        layout_from_dict(base | {"image": "missing.exr"}, "s.toml")


def test_layout_image_round_trip(tmp_path):
    """A rasterised texture written as EXR reads back to the same cell colours."""
    import OpenEXR

    rng = np.random.default_rng(1)
    L = TextureLayout(4, 5, 8.0, colors=rng.uniform(0.05, 0.9, (4, 5, 3)), border_rgb=(0.3,) * 3)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {"RGB": L.rasterize(3.0)}) as f:
        f.write(str(tmp_path / "t.exr"))
    L2 = layout_from_dict({"rows": 4, "cols": 5, "cell_mm": 8.0, "image": "t.exr"},
                          str(tmp_path / "scene.toml"))
    assert np.allclose(L2.colors, L.colors, atol=1e-6)
    assert np.allclose(L2.border_rgb, 0.3, atol=1e-6)


