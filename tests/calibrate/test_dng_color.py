"""DNG colour and level metadata (DNG Specification 1.4, chapters 5 and 6) against values
computed here from the spec's definitions: the 1/CCT weight of two calibration illuminants,
the ForwardMatrix formula, CameraCalibration / AnalogBalance applied to the raw data, black
levels and a linearization table on a synthetic mosaic, and LibRaw's published matrix."""
import colour
import numpy as np
import pytest
from crystalbox.calibrate import colorimetry as colo
from crystalbox.calibrate.photo import read_linear, write_dng

from crystalbox.colour import D65_XYZ
from crystalbox.errors import UserError

BLACK, WHITE = 512, 16383
# two matrices that differ substantially, as a camera's A and D65 matrices do
CM_A = np.array([[0.62, -0.05, -0.05], [-0.45, 1.25, 0.22], [-0.12, 0.28, 0.95]])
CM_D65 = np.array([[0.95, -0.32, -0.08], [-0.38, 1.18, 0.21], [-0.04, 0.14, 0.62]])
D50 = np.array([0.9642, 1.0, 0.8249])


def _xyz_of_xy(xy):
    x, y = xy
    return np.array([x / y, 1.0, (1 - x - y) / y])


def _flat(value_per_cfa, H=64, W=96):
    m = np.zeros((H, W), np.uint16)
    (a, b), (c, d) = value_per_cfa
    m[0::2, 0::2], m[0::2, 1::2], m[1::2, 0::2], m[1::2, 1::2] = a, b, c, d
    return m


def test_dual_illuminant_matrix_is_interpolated_in_inverse_cct(tmp_path):
    path = tmp_path / "dual.dng"
    write_dng(path, _flat(((4000, 4000), (4000, 4000))), black_level=BLACK, white_level=WHITE,
              color_matrices=[(17, CM_A), (21, CM_D65)], as_shot_neutral=[0.6, 1, 0.8])
    col = read_linear(path, decode="superpixel").dng_color
    assert col.calibration_illuminants == [17, 21] and col.source == "DNG"
    np.testing.assert_allclose(col.color_matrices[0], CM_A, atol=1e-4)
    np.testing.assert_allclose(col.color_matrices[1], CM_D65, atol=1e-4)
    for T0 in (3500.0, 4500.0, 5500.0):
        # a white on the Planckian locus at T0 (Kang et al. 2002), seen through the spec's
        # matrix at the spec's weight for T0
        g = (1 / T0 - 1 / 6504.0) / (1 / 2856.0 - 1 / 6504.0)
        cm0 = g * CM_A + (1 - g) * CM_D65
        white = _xyz_of_xy(colour.temperature.CCT_to_xy_Kang2002(T0))
        neutral = cm0 @ white
        T, used, source = colo.camera_to_xyz(col, neutral)
        # Kang's approximation of the locus is within 3 K of T0 (a weight within 1e-3)
        np.testing.assert_allclose(used, cm0, atol=5e-4)
        lin = (6504.0 - T0) / (6504.0 - 2856.0)  # interpolating in CCT instead would be off
        assert np.abs(used - (lin * CM_A + (1 - lin) * CM_D65)).max() > 0.02
        np.testing.assert_allclose(T @ np.ones(3), D65_XYZ, atol=1e-9)
        assert "ColorMatrix" in source and "K" in source
        # a colour: XYZ under the scene white, adapted to D65 (Bradford), white at Y = 1
        xyz = np.array([0.3, 0.2, 0.1])
        cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(white, D65_XYZ, "Bradford")
        np.testing.assert_allclose(T @ ((cm0 @ xyz) / neutral), cat @ xyz, atol=1e-3)


def test_forward_matrix_path(tmp_path):
    A = np.array([[0.7, 0.2, 0.05], [0.28, 0.75, -0.03], [0.02, -0.15, 0.95]])
    fm = A @ np.diag(np.linalg.solve(A, D50))     # FM (1, 1, 1) = D50, as the spec requires
    ab, cc = np.array([0.95, 1.0, 1.05]), np.diag([1.1, 1.0, 0.9])
    path = tmp_path / "fm.dng"
    write_dng(path, _flat(((4000, 4000), (4000, 4000))), black_level=BLACK, white_level=WHITE,
              color_matrices=[(21, CM_D65)], forward_matrices=[fm], camera_calibrations=[cc],
              analog_balance=ab, as_shot_neutral=[0.5, 1, 0.7])
    col = read_linear(path, decode="superpixel").dng_color
    np.testing.assert_allclose(col.forward_matrices[0], fm, atol=1e-4)
    np.testing.assert_allclose(col.camera_calibrations[0], cc, atol=1e-4)
    np.testing.assert_allclose(col.analog_balance, ab, atol=1e-6)
    n = np.array([0.55, 1.0, 0.72])
    T, _, source = colo.camera_to_xyz(col, n)
    assert "ForwardMatrix" in source
    np.testing.assert_allclose(T @ np.ones(3), D65_XYZ, atol=1e-9)
    # the spec: CameraToXYZ_D50 = FM inv(diag(inv(AB CC) n)) inv(AB CC), then Bradford to D65
    abcc_inv = np.linalg.inv(np.diag(ab) @ cc)
    cam = np.array([0.31, 0.52, 0.18])
    xyz_d50 = fm @ np.diag(1 / (abcc_inv @ n)) @ abcc_inv @ cam
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(D50, D65_XYZ, "Bradford")
    np.testing.assert_allclose(T @ (cam / n), cat @ xyz_d50, atol=5e-4)


def test_camera_calibration_and_analog_balance_undo_the_cameras_own_gains(tmp_path):
    """A camera whose channels are CC AB times the reference camera's: with those tags, the
    same scene gives the same XYZ; without them, it does not."""
    H, W = 64, 96
    white_cam = CM_D65 @ _xyz_of_xy(colour.temperature.CCT_to_xy_Kang2002(4200.0))
    paint_cam = CM_D65 @ np.array([0.25, 0.18, 0.09])
    gains = np.array([1.1 * 1.2, 1.0, 0.9 * 0.8])       # CC diag(1.1, 1, 0.9), AB (1.2, 1, 0.8)
    results = []
    for k, g in enumerate((np.ones(3), gains)):
        scale = 9000.0 / (g * white_cam).max()
        m = np.zeros((H, W))
        for y in range(0, H, 2):
            for x in range(0, W, 2):
                c = g * (white_cam if x < W // 2 else paint_cam)
                m[y:y + 2, x:x + 2] = np.array([[c[0], c[1]], [c[1], c[2]]]) * scale + BLACK
        kw = {} if k == 0 else {"camera_calibrations": [np.diag([1.1, 1.0, 0.9])] * 2,
                                "analog_balance": [1.2, 1.0, 0.8]}
        path = tmp_path / f"cam{k}.dng"
        write_dng(path, np.round(m).astype(np.uint16), black_level=BLACK, white_level=WHITE,
                  color_matrices=[(17, CM_A), (21, CM_D65)], as_shot_neutral=[1, 1, 1], **kw)
        ph = read_linear(path, decode="superpixel")
        n = ph.rgb[:, : W // 4 - 2].reshape(-1, 3).mean(0)
        b = ph.rgb[:, W // 4 + 2:].reshape(-1, 3).mean(0) / n
        T, _, source = colo.camera_to_xyz(ph.dng_color, n)
        results.append(T @ b)
        if k == 1:
            assert "CameraCalibration and AnalogBalance" in source
            bare = colo.DngColor(ph.dng_color.calibration_illuminants,
                                 ph.dng_color.color_matrices)
            ignored = colo.camera_to_xyz(bare, n)[0] @ b
    np.testing.assert_allclose(results[1], results[0], atol=2e-4)
    assert np.abs(ignored - results[0]).max() > 5e-3


@pytest.mark.parametrize("pattern_shape", [(2, 2), (4, 4)])
def test_black_levels_and_linearization_recover_linear_values(tmp_path, pattern_shape):
    rng = np.random.default_rng(11)
    H, W = 64, 96
    pattern = 500 + rng.integers(0, 40, pattern_shape)
    dh = np.round(rng.uniform(-3, 3, W), 2)
    dv = np.round(rng.uniform(0, 5, H), 2)
    black = np.tile(pattern, (H // pattern_shape[0], W // pattern_shape[1])) + dh[None] + dv[:, None]
    # stored 12-bit values through a square-law table to 0..WHITE (DNG: linear = table[stored])
    table = np.round(WHITE * (np.arange(4096) / 4095.0) ** 2).astype(int)
    v = rng.uniform(0.02, 0.9, (H, W))
    scale = WHITE - black.max()                      # DNG: 1 / (WhiteLevel - max black)
    stored = np.searchsorted(table, black + v * scale).clip(0, 4095)
    path = tmp_path / "lin.dng"
    write_dng(path, stored.astype(np.uint16), black_level=pattern, white_level=WHITE,
              color_matrices=[(21, CM_D65)], as_shot_neutral=[1, 1, 1],
              black_level_delta_h=dh, black_level_delta_v=dv, linearization_table=table)
    sp = read_linear(path, decode="superpixel")
    lin = (table[stored] - black) / scale             # the spec's linear value of each sample
    expect = np.stack([lin[0::2, 0::2], (lin[0::2, 1::2] + lin[1::2, 0::2]) / 2,
                       lin[1::2, 1::2]], -1)
    np.testing.assert_allclose(sp.rgb, expect, atol=1e-5)
    np.testing.assert_allclose(expect[..., 0], v[0::2, 0::2], atol=2e-3)  # table's step
    assert sp.levels["linearization_table_entries"] == 4096
    assert "BlackLevelDeltaH" in sp.levels["black"] and sp.levels["largest_black_level"] == \
        pytest.approx(black.max(), abs=1e-3)
    # the full decode of a flat linear scene is flat: the column and row offsets are gone
    flat = np.searchsorted(table, black + 0.3 * scale).clip(0, 4095)
    write_dng(path, flat.astype(np.uint16), black_level=pattern, white_level=WHITE,
              color_matrices=[(21, CM_D65)], as_shot_neutral=[1, 1, 1],
              black_level_delta_h=dh, black_level_delta_v=dv, linearization_table=table)
    full = read_linear(path, decode="full").rgb[8:-8, 8:-8]
    truth = ((table[flat] - black) / scale)[8:-8, 8:-8]
    np.testing.assert_allclose(full.mean((0, 1)), truth.mean(), atol=1e-3)
    assert full.std((0, 1)).max() < 3 * truth.std() + 1e-4


def test_libraw_matrix_for_a_file_without_dng_colour_tags(tmp_path):
    path = tmp_path / "canon.dng"
    write_dng(path, _flat(((4000, 4000), (4000, 4000))), black_level=BLACK, white_level=WHITE,
              color_matrices=[], as_shot_neutral=[0.5, 1, 0.7], make="Canon",
              model="EOS 5D Mark II")
    col = read_linear(path, decode="superpixel").dng_color
    assert col.source == "LibRaw" and col.calibration_illuminants == [21]
    # the Adobe DNG Converter's D65 ColorMatrix of the EOS 5D Mark II, x 10000 (dcraw's table)
    adobe = np.array([[4716, 603, -830], [-7798, 15474, 2480], [-1496, 1937, 6651]]) / 1e4
    np.testing.assert_allclose(col.color_matrices[0], adobe, atol=1e-4)
    T, _, source = colo.camera_to_xyz(col, [0.5, 1, 0.7])
    assert source.startswith("LibRaw") and np.allclose(T @ np.ones(3), D65_XYZ)
    unknown = tmp_path / "unknown.dng"
    write_dng(unknown, _flat(((4000, 4000), (4000, 4000))), black_level=BLACK,
              white_level=WHITE, color_matrices=[], as_shot_neutral=[1, 1, 1])
    assert read_linear(unknown, decode="superpixel").dng_color is None
    with pytest.raises(UserError, match="no colour matrix"):
        colo.camera_to_xyz(None, [1, 1, 1])


def test_as_shot_white_xy_gives_the_neutral(tmp_path):
    xy = np.array([0.38, 0.37])
    path = tmp_path / "xy.dng"
    write_dng(path, _flat(((4000, 4000), (4000, 4000))), black_level=BLACK, white_level=WHITE,
              color_matrices=[(21, CM_D65)], as_shot_neutral=None, as_shot_white_xy=xy)
    ph = read_linear(path, decode="superpixel")
    n = CM_D65 @ _xyz_of_xy(xy)
    np.testing.assert_allclose(ph.as_shot_neutral, n / n.max(), atol=1e-4)
    assert ph.dng_color.as_shot_neutral is None


def test_bad_colour_tag_is_a_user_error(tmp_path):
    path = tmp_path / "bad.dng"
    write_dng(path, _flat(((4000, 4000), (4000, 4000))), black_level=BLACK, white_level=WHITE,
              color_matrices=[(21, CM_D65)], as_shot_neutral=[1, 1, 1],
              analog_balance=[1.0, 1.0])
    with pytest.raises(UserError, match="AnalogBalance"):
        read_linear(path, decode="superpixel")
