"""The photo reader (crystalbox.calibrate.photo) against values computed independently of it:
DNG samples written by pidng, TIFF/EXR/PNG samples written by tifffile/OpenEXR/OpenCV, the
IEC 61966-2-1 curve, and a feature's position in both RAW decodes."""
import numpy as np
import pytest

from crystalbox.calibrate.photo import read_linear, write_dng
from crystalbox.errors import UserError

BLACK, WHITE = 512, 16383
CM = np.array([[0.9, -0.3, -0.1], [-0.4, 1.2, 0.2], [-0.05, 0.15, 0.7]])


def _dng(path, mosaic, **kw):
    write_dng(path, mosaic, black_level=BLACK, white_level=WHITE,
              color_matrices=kw.pop("color_matrices", [(17, CM), (21, 0.9 * CM)]),
              as_shot_neutral=kw.pop("as_shot_neutral", [0.5, 1.0, 0.7]), **kw)
    return path


def _iec_decode(e):
    e = np.asarray(e, np.float64)
    return np.where(e <= 0.04045, e / 12.92, ((e + 0.055) / 1.055) ** 2.4)


def test_dng_superpixels_bit_exact_and_tags(tmp_path):
    rng = np.random.default_rng(2)
    H, W = 64, 96
    mosaic = rng.integers(600, 15000, (H, W)).astype(np.uint16)
    img = read_linear(_dng(tmp_path / "x.dng", mosaic, exposure_time_s=0.01, make="Acme",
                           model="Z 9"), decode="superpixel")
    # RGGB: each channel (sample - black) / (white - black) in float32, the two greens averaged
    f = np.float32
    m = (mosaic.astype(f) - f(BLACK)) / f(WHITE - BLACK)
    expect = np.stack([m[0::2, 0::2], (m[0::2, 1::2] + m[1::2, 0::2]) / f(2), m[1::2, 1::2]], -1)
    np.testing.assert_array_equal(img.rgb, expect)
    assert img.rgb.dtype == np.float32 and img.decode == "superpixel" and img.kind == "raw"
    assert img.full_size == (W, H) and (img.scale, img.offset) == (2.0, 0.5)
    assert img.black_level == [BLACK] * 4 and img.white_level == WHITE
    assert img.dng_color.calibration_illuminants == [17, 21] and img.dng_color.source == "DNG"
    np.testing.assert_allclose(img.dng_color.color_matrices[0], CM, atol=1e-4)
    np.testing.assert_allclose(img.dng_color.color_matrices[1], 0.9 * CM, atol=1e-4)
    np.testing.assert_allclose(img.as_shot_neutral, [0.5, 1.0, 0.7], atol=1e-5)
    assert img.exif["make"] == "Acme" and img.camera == "Acme Z 9"
    assert img.exposure_time_s == pytest.approx(0.01)
    assert img.focal_px is None and img.focal_source == "none"
    assert not img.clipped.any()


def test_full_decode_level_and_clipping(tmp_path):
    flat = np.full((64, 96), 4000, np.uint16)
    flat[0::2, 0::2], flat[1::2, 1::2] = 8000, 2000
    flat[10, 20] = WHITE
    lib = read_linear(_dng(tmp_path / "f.dng", flat, color_matrices=[(21, CM)],
                           as_shot_neutral=[1, 1, 1]), decode="full")
    assert lib.rgb.shape == (64, 96, 3) and (lib.scale, lib.offset) == (1.0, 0.0)
    centre = lib.rgb[30:50, 40:80].reshape(-1, 3).mean(0)
    # unit white balance: LibRaw's daylight multipliers are not applied
    np.testing.assert_allclose(centre, (np.array([8000, 4000, 2000]) - BLACK) / (WHITE - BLACK),
                               rtol=2e-3)
    assert lib.clipped[10, 20] and lib.clipped.sum() == 1
    sp = read_linear(tmp_path / "f.dng", decode="superpixel")
    assert sp.clipped[5, 10] and sp.clipped.sum() == 1


def test_both_decodes_put_a_feature_where_the_camera_matrix_says(tmp_path):
    """A grey spot at a known full-resolution position, found in each decode and mapped back
    through the image's geometry; a projected point through K_full_to_image lands on it too."""
    H, W = 96, 128
    K = np.array([[300.0, 0, 61.3], [0, 300.0, 45.8], [0, 0, 1]])
    X = np.array([2.0, -1.0, 100.0])
    x0, y0 = (K @ X)[:2] / X[2]
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    spot = 1000 + 9000 * np.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / (2 * 3.0 ** 2))
    path = _dng(tmp_path / "spot.dng", np.round(spot).astype(np.uint16))

    def centroid(img):
        lum = img.rgb.mean(-1).astype(float)
        lum = np.clip(lum - np.median(lum), 0, None)
        gy, gx = np.mgrid[0:lum.shape[0], 0:lum.shape[1]]
        return np.array([(gx * lum).sum(), (gy * lum).sum()]) / lum.sum()

    for decode in ("full", "superpixel"):
        img = read_linear(path, decode=decode)
        c = centroid(img)
        np.testing.assert_allclose(img.to_full(*c), [x0, y0], atol=0.03)
        Ki = img.K_full_to_image(K)
        np.testing.assert_allclose((Ki @ X)[:2] / X[2], c, atol=0.03 / img.scale)


def test_tiff_16_bit_linear_8_bit_srgb(tmp_path):
    import tifffile

    rng = np.random.default_rng(0)
    img16 = rng.integers(0, 65536, (40, 60, 3)).astype(np.uint16)
    tifffile.imwrite(tmp_path / "p16.tif", img16, photometric="rgb",
                     extratags=[(271, 2, 0, "Acme", False), (33434, 5, 1, (1, 250), False)])
    ph = read_linear(tmp_path / "p16.tif", decode="superpixel")  # demosaiced: full size anyway
    np.testing.assert_allclose(ph.rgb, img16 / 65535.0, rtol=0, atol=3e-8)
    assert ph.encoding == "linear" and ph.kind == "tiff" and ph.scale == 1.0
    assert ph.exif["make"] == "Acme" and ph.exposure_time_s == pytest.approx(0.004)
    assert ph.clipped.sum() == (img16 == 65535).any(-1).sum()
    img8 = np.arange(256, dtype=np.uint8).reshape(16, 16)
    tifffile.imwrite(tmp_path / "g8.tif", img8)
    ph = read_linear(tmp_path / "g8.tif", decode="full")
    assert ph.encoding == "sRGB" and ph.rgb.shape == (16, 16, 3)
    np.testing.assert_allclose(ph.rgb[..., 1], _iec_decode(img8 / 255.0), atol=1e-7)


def test_exr_linear(tmp_path):
    import OpenEXR

    rgb = np.random.default_rng(1).uniform(0, 3, (20, 30, 3)).astype(np.float32)
    hdr = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(hdr, {"RGB": rgb}).write(str(tmp_path / "p.exr"))
    ph = read_linear(tmp_path / "p.exr", decode="full")
    np.testing.assert_array_equal(ph.rgb, rgb)
    assert ph.kind == "exr" and ph.encoding == "linear" and not ph.clipped.any()
    OpenEXR.File(hdr, {"R": rgb[..., 0]}).write(str(tmp_path / "r.exr"))
    with pytest.raises(UserError, match="no R, G, B or Y") as e:
        read_linear(tmp_path / "r.exr", decode="full")
    assert e.value.file.endswith("r.exr")


def test_png_srgb_decode_matches_the_iec_formula_and_jpeg_exif(tmp_path):
    import cv2
    from PIL import Image
    from PIL.ExifTags import IFD

    v8 = np.arange(256, dtype=np.uint8).reshape(16, 16)
    cv2.imwrite(str(tmp_path / "p.png"), np.stack([v8, v8[::-1], v8.T], -1)[..., ::-1])
    ph = read_linear(tmp_path / "p.png", decode="full")
    np.testing.assert_allclose(ph.rgb[..., 0], _iec_decode(v8 / 255.0), rtol=0, atol=1e-7)
    np.testing.assert_allclose(ph.rgb[..., 2], _iec_decode(v8.T / 255.0), rtol=0, atol=1e-7)
    assert ph.encoding == "sRGB" and ph.white_level == 255 and ph.kind == "png"
    # 16 bits per channel: every bit kept
    v16 = np.random.default_rng(3).integers(0, 65536, (20, 24, 3)).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "d.png"), v16[..., ::-1])
    ph = read_linear(tmp_path / "d.png", decode="full")
    np.testing.assert_allclose(ph.rgb, _iec_decode(v16 / 65535.0), rtol=0, atol=1e-7)
    # JPEG EXIF through Pillow: focal length from FocalLengthIn35mmFilm
    ex = Image.Exif()
    ex[271] = "Acme"
    ex.get_ifd(IFD.Exif)[41989] = 50
    Image.fromarray(np.full((40, 60, 3), 128, np.uint8)).save(tmp_path / "e.jpg", exif=ex)
    ph = read_linear(tmp_path / "e.jpg", decode="full")
    assert ph.kind == "jpeg" and ph.exif == {"make": "Acme", "focal_length_35mm": 50.0}
    assert ph.focal_px == pytest.approx(50.0 * np.hypot(60, 40) / np.hypot(36, 24))


@pytest.mark.parametrize("name, content, match", [
    ("n.dng", b"hello", "not a RAW"),
    ("n.tif", b"hello", "not a readable TIFF"),
    ("n.png", b"hello", "not a readable PNG"),
    ("n.exr", b"hello", "not a readable EXR"),
    ("n.bmp", b"BM", "unknown type"),
])
def test_not_a_photo_names_the_file(tmp_path, name, content, match):
    (tmp_path / name).write_bytes(content)
    with pytest.raises(UserError, match=match) as e:
        read_linear(tmp_path / name, decode="full", what="white sheet")
    assert e.value.file == str(tmp_path / name) and "white sheet" in str(e.value)


@pytest.mark.parametrize("name", ["t.dng", "t.png", "t.jpg", "t.tif"])
def test_truncated_files_name_the_file(tmp_path, name):
    import cv2

    src = tmp_path / ("src" + name[1:])
    img = np.random.default_rng(4).integers(0, 255, (64, 96, 3)).astype(np.uint8)
    if name.endswith(".dng"):
        _dng(src, np.random.default_rng(4).integers(600, 15000, (64, 96)).astype(np.uint16))
    else:
        cv2.imwrite(str(src), img)
    data = src.read_bytes()
    (tmp_path / name).write_bytes(data[: len(data) // 3])
    with pytest.raises(UserError) as e:
        read_linear(tmp_path / name, decode="superpixel")
    assert e.value.file == str(tmp_path / name)


def test_missing_file_and_bad_decode(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        read_linear(tmp_path / "missing.dng", decode="full")
    with pytest.raises(ValueError, match="decode"):
        read_linear(tmp_path / "missing.dng", decode="libraw")
