"""crystalbox.colour against closed forms of the standards and published numbers.

Each reference below is written from its source (IEC 61966-2-1, CIE 15:2004, Lam 1985's
Bradford matrix, McCamy 1992, Planck's law with CODATA 2018 constants, Sharma et al.
2005's test pairs), independent of colour-science, which crystalbox.colour calls.
"""
import numpy as np
import pytest

import crystalbox.colour as C

RNG = np.random.default_rng(20240)
KNEE_L, KNEE_V = 0.0031308, 0.04045


def _edges(knee):
    return np.array([0.0, -0.0, knee, np.nextafter(knee, 0), np.nextafter(knee, 1), 1.0,
                     np.nextafter(1.0, 0), np.nextafter(1.0, 2), 1e-12, -1e-12, -0.5, 1.5, 4.0])


def _samples(knee):
    return np.concatenate([_edges(knee), RNG.uniform(-0.2, 1.5, 20000),
                           RNG.uniform(knee * 0.5, knee * 1.5, 5000)])


# ----------------------------------------------------------------------------- sRGB curve

def iec_encode(L):
    """IEC 61966-2-1 §5.3: V = 12.92 L (L <= 0.0031308), else 1.055 L^(1/2.4) - 0.055."""
    L = np.asarray(L, float)
    with np.errstate(invalid="ignore"):
        return np.where(L <= KNEE_L, 12.92 * L, 1.055 * np.power(L, 1 / 2.4) - 0.055)


def iec_decode(V):
    """IEC 61966-2-1 §5.2: L = V / 12.92 (V <= 0.04045), else ((V + 0.055) / 1.055)^2.4."""
    V = np.asarray(V, float)
    with np.errstate(invalid="ignore"):
        return np.where(V <= KNEE_V, V / 12.92, ((V + 0.055) / 1.055) ** 2.4)


def test_srgb_encode_is_the_iec_curve_bit_for_bit():
    x = _samples(KNEE_L)
    np.testing.assert_array_equal(C.srgb_encode(x), iec_encode(np.clip(x, 0, 1)))
    assert C.srgb_encode(x).min() == 0.0 and 1 - 1e-15 < C.srgb_encode(x).max() <= 1.0
    # unclipped: the linear segment continues below 0, the power segment above 1
    np.testing.assert_array_equal(C.srgb_encode(x, clip=False), iec_encode(x))
    assert C.srgb_encode(-0.5, clip=False) == pytest.approx(-6.46)
    assert C.srgb_encode(4.0, clip=False) == pytest.approx(1.055 * 4 ** (1 / 2.4) - 0.055)


def test_srgb_encode_float32_input_is_computed_in_float64():
    # a float32 image is encoded in float64: within 1 float32 step of a float32 evaluation
    x = RNG.uniform(0, 1, 20000).astype(np.float32)
    got = C.srgb_encode(x)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, iec_encode(x.astype(float)))
    f32 = np.where(x <= KNEE_L, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    assert np.max(np.abs(got - f32)) < 2e-7


def test_srgb_decode_is_the_iec_curve():
    v = _samples(KNEE_V)
    # colour-science puts the knee at 12.92 * 0.0031308 = 0.040449936 instead of 0.04045;
    # in between the two segments differ by 7.4e-7 relative
    gap = (v > 12.92 * KNEE_L) & (v <= KNEE_V)
    assert gap.sum() > 0
    np.testing.assert_array_equal(C.srgb_decode(v[~gap]), iec_decode(v[~gap]))
    np.testing.assert_allclose(C.srgb_decode(v[gap]), iec_decode(v[gap]), rtol=7.5e-7, atol=0)
    assert np.max(np.abs(C.srgb_decode(v[gap]) / iec_decode(v[gap]) - 1)) > 1e-7
    # no 8- or 16-bit code falls in that gap: image files decode bit for bit
    for bits in (8, 16):
        codes = np.arange(2 ** bits) / (2 ** bits - 1)
        np.testing.assert_array_equal(C.srgb_decode(codes), iec_decode(codes))
    assert C.srgb_decode(128 / 255) == pytest.approx(0.2158605, abs=1e-7)


def test_srgb_round_trip_and_8bit():
    x = RNG.uniform(0, 1, 5000)
    np.testing.assert_allclose(C.srgb_decode(C.srgb_encode(x)), x, rtol=1e-12, atol=1e-15)
    x = _samples(KNEE_L)
    want = (iec_encode(np.clip(x, 0, 1)) * 255 + 0.5).astype(np.uint8)
    np.testing.assert_array_equal(C.srgb_encode_8bit(x), want)
    # every 8-bit code survives decode -> encode_8bit
    codes = np.arange(256)
    np.testing.assert_array_equal(C.srgb_encode_8bit(C.srgb_decode(codes / 255)), codes)


# ----------------------------------------------------------------------------- matrices

BT709_XY = np.array([[0.64, 0.33], [0.30, 0.60], [0.15, 0.06]])
#: Lindbloom's printed linear sRGB -> XYZ (D65) matrix, 7 digits
LINDBLOOM_SRGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                                  [0.2126729, 0.7151522, 0.0721750],
                                  [0.0193339, 0.1191920, 0.9503041]])


def npm(primaries_xy, white_xyz):
    """RGB -> XYZ from primaries and white (SMPTE RP 177): columns P_i scaled so that
    P @ (1, 1, 1) = the white."""
    x, y = primaries_xy[:, 0], primaries_xy[:, 1]
    P = np.stack([x / y, np.ones(3), (1 - x - y) / y])
    return P * np.linalg.solve(P, white_xyz)


def test_xyz_to_srgb_is_lindbloom_from_primaries_and_white():
    derived = np.linalg.inv(npm(BT709_XY, C.D65_XYZ))
    assert np.max(np.abs(C.XYZ_TO_SRGB - derived)) < 5e-8  # 7-digit rounding
    np.testing.assert_allclose(C.SRGB_TO_XYZ, LINDBLOOM_SRGB_TO_XYZ, rtol=0, atol=6e-8)
    np.testing.assert_allclose(C.SRGB_TO_XYZ @ np.ones(3), C.D65_XYZ, rtol=0, atol=1e-7)
    np.testing.assert_allclose(C.XYZ_TO_SRGB @ C.SRGB_TO_XYZ, np.eye(3), atol=1e-15)


def test_srgb_matrix_differs_from_colour_science_beyond_rounding():
    """Why the project's matrix is kept: colour-science's sRGB colourspace carries the
    4-digit matrix of IEC 61966-2-1 (3.2406, -1.5372, ...), measured 3.66e-4 away (and
    its derived matrix, from the xy white (0.3127, 0.3290), 1.9e-4 away)."""
    import colour

    cs = colour.RGB_COLOURSPACES["sRGB"]
    d = np.max(np.abs(cs.matrix_XYZ_to_RGB - C.XYZ_TO_SRGB))
    assert 3.6e-4 < d < 3.7e-4
    npm_cs = colour.normalised_primary_matrix(cs.primaries, cs.whitepoint)
    assert 1e-4 < np.max(np.abs(npm_cs - C.SRGB_TO_XYZ)) < 3e-4
    # with the project's white colour-science's derivation gives the project's matrix
    w_xy = C.D65_XYZ[:2] / C.D65_XYZ.sum()
    assert np.max(np.abs(colour.normalised_primary_matrix(cs.primaries, w_xy)
                         - LINDBLOOM_SRGB_TO_XYZ)) < 6e-8


def test_d65_whites():
    import colour

    np.testing.assert_array_equal(
        C.D65_XY, colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])
    # the XYZ white's chromaticity is D65 to 3e-5
    xy = C.D65_XYZ[:2] / C.D65_XYZ.sum()
    assert 1e-5 < np.max(np.abs(xy - C.D65_XY)) < 3e-5


def test_xyz_srgb_conversions():
    X = RNG.uniform(-0.1, 1.2, (5000, 3))
    np.testing.assert_array_equal(C.xyz_to_linear_srgb(X), X @ C.XYZ_TO_SRGB.T)
    np.testing.assert_allclose(C.linear_srgb_to_xyz(C.xyz_to_linear_srgb(X)), X, atol=1e-14)
    np.testing.assert_allclose(C.linear_srgb_to_xyz(X), X @ LINDBLOOM_SRGB_TO_XYZ.T, atol=2e-7)
    np.testing.assert_allclose(C.xyz_to_linear_srgb(C.D65_XYZ), np.ones(3), atol=1e-7)


# ----------------------------------------------------------------------------- CIELAB, ΔE

def cie_lab(xyz, white_xyz):
    """CIE 15:2004 §8.2.1: f(t) = t^(1/3) for t > (6/29)^3, else t / (3 (6/29)^2) + 4/29."""
    t = np.asarray(xyz, float) / white_xyz
    d = 6 / 29
    f = np.where(t > d ** 3, np.cbrt(t), t / (3 * d * d) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def white_of(xy):
    return np.array([xy[0] / xy[1], 1.0, (1 - xy[0] - xy[1]) / xy[1]])


def test_xyz_to_lab_is_cie_15():
    X = np.concatenate([RNG.uniform(0, 1.2, (5000, 3)), RNG.uniform(0, 0.01, (1000, 3)),
                        [[0, 0, 0], list(C.D65_XYZ)]])
    np.testing.assert_allclose(C.xyz_to_lab(X), cie_lab(X, white_of(C.D65_XY)), atol=1e-10)
    # a white given as XYZ is its own L* = 100, a* = b* = 0
    np.testing.assert_allclose(C.xyz_to_lab(X, C.D65_XYZ), cie_lab(X, C.D65_XYZ), atol=1e-10)
    np.testing.assert_allclose(C.xyz_to_lab(C.D65_XYZ, C.D65_XYZ), [100, 0, 0], atol=1e-12)


def test_linear_srgb_to_lab_clips_negative_xyz():
    rgb = RNG.uniform(-0.3, 1.3, (5000, 3))
    xyz = np.clip(rgb @ np.linalg.inv(C.XYZ_TO_SRGB).T, 0, None)
    np.testing.assert_allclose(C.linear_srgb_to_lab(rgb), cie_lab(xyz, white_of(C.D65_XY)),
                               atol=1e-10)


#: Sharma, Wu & Dalal (2005), Table 1: pairs 1, 2, 3, 7, 17, 18, 25, 26, 31, 34
SHARMA_2005 = [
    ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
    ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
    ((50.0, 2.8361, -74.0200), (50.0, 0.0, -82.7485), 3.4412),
    ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
    ((50.0, 2.5, 0.0), (73.0, 25.0, -18.0), 27.1492),
    ((50.0, 2.5, 0.0), (61.0, -5.0, 29.0), 22.8977),
    ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
    ((63.0109, -31.0961, -5.8663), (62.8187, -29.7946, -4.0864), 1.2630),
    ((22.7233, 20.0904, -46.6940), (23.0331, 14.9730, -42.5619), 2.0373),
    ((2.0776, 0.0795, -1.1350), (0.9033, -0.0636, -0.5514), 0.9082),
]


def test_delta_e_2000_sharma_pairs():
    a = np.array([p[0] for p in SHARMA_2005])
    b = np.array([p[1] for p in SHARMA_2005])
    want = np.array([p[2] for p in SHARMA_2005])
    np.testing.assert_allclose(C.delta_e_2000(a, b), want, atol=5e-5)
    np.testing.assert_allclose(C.delta_e_2000(b, a), want, atol=5e-5)  # symmetric
    assert np.all(C.delta_e_2000(a, a) == 0)


# ----------------------------------------------------------------------------- adaptation

#: Lam (1985): the Bradford cone-response matrix
BRADFORD = np.array([[0.8951, 0.2664, -0.1614], [-0.7502, 1.7135, 0.0367],
                     [0.0389, -0.0685, 1.0296]])


def bradford(src, dst):
    """Von Kries scaling in the Bradford cone space: inv(M) diag(M dst / M src) M."""
    return np.linalg.inv(BRADFORD) @ np.diag((BRADFORD @ dst) / (BRADFORD @ src)) @ BRADFORD


def test_chromatic_adaptation_is_bradford():
    whites = RNG.uniform(0.4, 1.6, (500, 3))
    whites[:, 1] = 1.0
    for w in whites:
        np.testing.assert_allclose(C.chromatic_adaptation_matrix(w, C.D65_XYZ),
                                   bradford(w, C.D65_XYZ), rtol=0, atol=1e-14)
    w = whites[0]
    np.testing.assert_allclose(C.chromatic_adaptation_matrix(w, C.D65_XYZ) @ w, C.D65_XYZ,
                               atol=1e-14)
    X = RNG.uniform(0, 1, (100, 3))
    np.testing.assert_allclose(C.chromatic_adaptation(X, w, C.D65_XYZ),
                               X @ bradford(w, C.D65_XYZ).T, atol=1e-14)


# ----------------------------------------------------------------------------- temperature

def mccamy(xyz):
    """McCamy (1992): n = (x - 0.3320) / (0.1858 - y), CCT = 449 n^3 + 3525 n^2 + 6823.3 n
    + 5520.33."""
    xyz = np.asarray(xyz, float)
    x, y = xyz[..., 0] / xyz.sum(-1), xyz[..., 1] / xyz.sum(-1)
    n = (x - 0.3320) / (0.1858 - y)
    return 449.0 * n ** 3 + 3525.0 * n ** 2 + 6823.3 * n + 5520.33


def test_cct_is_mccamy():
    # whites between CIE A and the blue sky, with random brightness
    x = RNG.uniform(0.25, 0.46, 3000)
    y = 0.1858 + (RNG.uniform(0.06, 0.24, 3000))
    XYZ = np.stack([x / y, np.ones_like(x), (1 - x - y) / y], -1) * RNG.uniform(0.1, 3, (3000, 1))
    np.testing.assert_allclose(C.cct(XYZ), mccamy(XYZ), rtol=1e-13)
    assert C.cct(XYZ[7]) == pytest.approx(float(mccamy(XYZ[7])), rel=1e-13)
    xy = XYZ[:, :2] / XYZ.sum(-1, keepdims=True)
    np.testing.assert_allclose(C.cct(xy), mccamy(XYZ), rtol=1e-12)
    # CIE illuminant A (2856 K) and D65 (6504 K): McCamy's fit within 2 K
    assert C.cct([0.44757, 0.40745]) == pytest.approx(2856, abs=2)
    assert C.cct([0.31271, 0.32902]) == pytest.approx(6504, abs=2)


def planck(wl_nm, T):
    """Planck's law, spectral radiance c1 / (pi lambda^5 (exp(c2 / (lambda T)) - 1)) with
    CODATA 2018 (h, c, k exact)."""
    h, c, k = 6.62607015e-34, 2.99792458e8, 1.380649e-23
    lam = np.asarray(wl_nm, float) * 1e-9
    return 2 * h * c * c / lam ** 5 / (np.exp(h * c / (lam * k * T)) - 1)


@pytest.mark.parametrize("T", [1500.0, 2856.0, 5000.0, 6504.0, 12000.0])
def test_blackbody_is_planck_with_codata(T):
    wl = np.concatenate([np.arange(300.0, 1001.0, 0.5), RNG.uniform(200, 2000, 3000)])
    np.testing.assert_allclose(C.blackbody(wl, T), planck(wl, T), rtol=1e-13)
    assert C.blackbody(wl.reshape(-1, 2), T).shape == (wl.size // 2, 2)
    # Wien's displacement law, b = 2.897771955e-3 m K (CODATA 2018)
    fine = np.linspace(2.897771955e6 / T * 0.99, 2.897771955e6 / T * 1.01, 20001)
    assert fine[np.argmax(C.blackbody(fine, T))] == pytest.approx(2.897771955e6 / T, rel=1e-5)


def test_blackbody_constants_differ_from_colour_science_defaults():
    """Why CODATA constants are passed: colour-science's default c2 = 1.4388e-2 m K
    (CIE 15:2004) is 1.6e-5 above h c / k; a lamp's relative spectrum moves by up to
    1e-4 (2000 K, 380-780 nm)."""
    from colour.colorimetry import planck_law

    assert C.C2 == pytest.approx(1.438776877e-2, rel=1e-9)
    wl = np.arange(380.0, 781.0, 5.0)
    ours = C.blackbody(wl, 2000.0)
    theirs = planck_law(wl * 1e-9, 2000.0)
    rel = np.abs(ours / ours[36] - theirs / theirs[36]) / (ours / ours[36])
    assert 5e-5 < rel.max() < 2e-4


# ----------------------------------------------------------------------------- observers

def test_cmfs_cie_1931_published_values():
    # CIE 15:2004 table, CIE 1931 2-degree observer
    np.testing.assert_allclose(C.cmfs([450.0, 555.0, 600.0]),
                               [[0.3362, 0.0380, 1.77211], [0.5121, 1.0, 0.00575],
                                [1.0622, 0.631, 0.0008]], atol=5e-5)
    np.testing.assert_array_equal(C.cmfs([300.0, 359.0, 831.0, 1000.0]), np.zeros((4, 3)))
    # linear interpolation between the 1 nm entries; the table integrates to 106.857
    mid = C.cmfs([600.5])[0]
    np.testing.assert_allclose(mid, 0.5 * (C.cmfs([600.0])[0] + C.cmfs([601.0])[0]), rtol=1e-15)
    assert C.cmfs(np.arange(360.0, 831.0))[:, 1].sum() == pytest.approx(106.857, abs=1e-3)
    assert C.observer() is C.observer(C.CIE_1931_2)
    assert C.observer("CIE 1964 10 Degree Standard Observer").shape.interval == 1


def test_unknown_observer_is_a_user_error():
    from crystalbox.errors import UserError

    with pytest.raises(UserError, match="unknown observer"):
        C.observer("CIE 2031")


def test_mitsuba_cie_table_against_cmfs():
    """The renderer keeps Mitsuba's CIE 1931 table (:func:`crystalbox.renderer.spectral.
    cie1931_table`), so that an RGB (1, 1, 1) emitter, upsampled by Mitsuba, renders as
    (1, 1, 1): it is the CIE table's 5 nm entries (float32) interpolated linearly. At the
    5 nm nodes (the fixed 21-wavelength set lies on them) it matches the CIE 1 nm table
    within 6e-8; between them it departs by up to 0.016 (418 nm)."""
    from crystalbox.renderer.spectral import cie1931_table
    from crystalbox.jit import mitsuba

    mi = mitsuba("llvm_ad_spectral_polarized")
    nodes = np.arange(360.0, 831.0, 5.0)
    raw = cie1931_table(nodes).T / mi.MI_CIE_Y_NORMALIZATION
    assert np.max(np.abs(raw - C.cmfs(nodes))) < 1e-7
    wl = np.arange(360.0, 831.0, 1.0)
    d = np.abs(cie1931_table(wl).T / mi.MI_CIE_Y_NORMALIZATION - C.cmfs(wl)).max()
    assert 0.015 < d < 0.017
