"""Texture layout, camera model and RAW I/O, each against an independent value."""
import numpy as np
import pytest

from crystalbox.errors import UserError
from crystalbox.scenes.texture import (TextureLayout, default_layout, layout_from_dict,
                                       srgb_decode, srgb_encode)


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


def test_srgb_transfer_matches_colour_science():
    import colour

    x = np.linspace(0, 1, 101)
    assert np.allclose(srgb_encode(x), colour.cctf_encoding(x, function="sRGB"), atol=1e-9)
    assert np.allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)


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


def test_dng_round_trip_and_bad_files(tmp_path):
    from crystalbox.calibrate.rawio import read_linear, write_dng

    rng = np.random.default_rng(2)
    H, W = 64, 96
    mosaic = rng.integers(600, 15000, (H, W)).astype(np.uint16)
    cm = np.array([[0.9, -0.3, -0.1], [-0.4, 1.2, 0.2], [-0.05, 0.15, 0.7]])
    write_dng(tmp_path / "x.dng", mosaic, black_level=512, white_level=16383,
              color_matrices=[(17, cm), (21, 0.9 * cm)], as_shot_neutral=[0.5, 1.0, 0.7])
    img = read_linear(tmp_path / "x.dng")
    m = (mosaic.astype(float) - 512) / (16383 - 512)
    expect = np.stack([m[0::2, 0::2], (m[0::2, 1::2] + m[1::2, 0::2]) / 2, m[1::2, 1::2]], -1)
    assert np.abs(img.rgb - expect).max() < 1e-6
    assert [i for i, _ in img.color_matrices] == [17, 21]
    assert np.allclose(img.color_matrices[0][1], cm, atol=1e-4)
    assert np.allclose(img.as_shot_neutral, [0.5, 1.0, 0.7], atol=1e-5)
    # LibRaw's own linear decode agrees on a flat patch
    flat = np.full((H, W), 4000, np.uint16)
    flat[0::2, 0::2], flat[1::2, 1::2] = 8000, 2000
    write_dng(tmp_path / "f.dng", flat, black_level=512, white_level=16383,
              color_matrices=[(21, cm)], as_shot_neutral=[1, 1, 1])
    lib = read_linear(tmp_path / "f.dng", decode="libraw")
    centre = lib.rgb[20:40, 30:60].reshape(-1, 3).mean(0)
    assert np.allclose(centre, (np.array([8000, 4000, 2000]) - 512) / 15871, rtol=2e-3)
    # not a RAW, truncated RAW
    (tmp_path / "n.dng").write_text("hello")
    with pytest.raises(UserError, match="not a RAW"):
        read_linear(tmp_path / "n.dng", what="white sheet")
    data = (tmp_path / "x.dng").read_bytes()
    (tmp_path / "t.dng").write_bytes(data[: len(data) // 3])
    with pytest.raises(UserError, match="t.dng"):
        read_linear(tmp_path / "t.dng", what="bare texture")
