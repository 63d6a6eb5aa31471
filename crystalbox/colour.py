"""Colorimetry for every room: the sRGB curve and matrices, CIELAB, CIEDE2000, chromatic
adaptation, correlated colour temperature, Planck's law and the CIE observers.

A thin layer over colour-science (Mansencal et al., https://www.colour-science.org): each
function names the colour-science definition it calls. Where a constant the project's
results depend on differs from colour-science's by more than rounding, the project's
constant is kept here, with its source, and ``tests/test_colour.py`` measures the
difference:

* :data:`XYZ_TO_SRGB` is Lindbloom's 7-digit matrix, derived from the BT.709 primaries and
  the D65 white :data:`D65_XYZ`; colour-science's ``RGB_COLOURSPACE_sRGB`` carries the
  4-digit matrix printed in IEC 61966-2-1, up to 3.7e-4 away. Every render goes through
  this matrix, so changing it would change every render.
* :func:`blackbody` passes CODATA 2018 radiation constants; colour-science's defaults
  (``c2 = 1.4388e-2 m K``, CIE 15:2004) differ from ``h c / k`` by 1.6e-5.

colour-science is imported inside the functions: importing it takes seconds, and most
commands (a render, the local model) never need it.

References
----------
-   IEC 61966-2-1:1999, *Multimedia systems and equipment - Colour measurement and
    management - Part 2-1: Default RGB colour space - sRGB*.
-   CIE 15:2004, *Colorimetry*, 3rd edition.
-   Lindbloom, B., *RGB/XYZ Matrices*, http://www.brucelindbloom.com/Eqn_RGB_XYZ_Matrix.html
-   Sharma, G., Wu, W. & Dalal, E. N. (2005). The CIEDE2000 color-difference formula.
    *Color Research & Application*, 30(1), 21-30.
-   Lam, K. M. (1985). *Metamerism and colour constancy*. PhD thesis, University of
    Bradford (the Bradford transform).
-   McCamy, C. S. (1992). Correlated color temperature as an explicit function of
    chromaticity coordinates. *Color Research & Application*, 17(2), 142-144.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .errors import UserError

#: CIE D65 chromaticity (CIE 15:2004, 4 digits), the white of CIELAB in :func:`xyz_to_lab`;
#: colour-science's ``CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]``.
D65_XY = np.array([0.3127, 0.3290])

#: D65 white, XYZ with Y = 1 (ASTM E308 tables, as Lindbloom uses): the white of
#: :data:`XYZ_TO_SRGB` (linear sRGB (1, 1, 1) within 1e-7). Its chromaticity differs from
#: :data:`D65_XY` by 3e-5.
D65_XYZ = np.array([0.95047, 1.0, 1.08883])

#: CIE XYZ (D65, Y = 1) -> linear sRGB: Lindbloom's matrix from the BT.709 primaries and
#: :data:`D65_XYZ`, 7 digits.
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])

#: Linear sRGB -> CIE XYZ (D65, Y = 1): the inverse of :data:`XYZ_TO_SRGB` (Lindbloom's
#: printed 7-digit forward matrix within 6e-8), so that a round trip returns its input.
SRGB_TO_XYZ = np.linalg.inv(XYZ_TO_SRGB)

#: colour-science's name of the CIE 1931 2-degree standard observer.
CIE_1931_2 = "CIE 1931 2 Degree Standard Observer"

#: CODATA 2018 (exact SI): Planck constant (J s), speed of light (m/s), Boltzmann constant (J/K).
PLANCK_H, LIGHT_C, BOLTZMANN_K = 6.62607015e-34, 2.99792458e8, 1.380649e-23
#: First and second radiation constants, ``c1 = 2 pi h c^2`` (W m^2), ``c2 = h c / k`` (m K).
C1 = 2.0 * np.pi * PLANCK_H * LIGHT_C ** 2
C2 = PLANCK_H * LIGHT_C / BOLTZMANN_K


# ----------------------------------------------------------------------------- sRGB curve

def srgb_encode(linear, *, clip: bool = True) -> np.ndarray:
    """
    Encode linear sRGB with the IEC 61966-2-1 transfer function (the inverse EOTF).

    Parameters
    ----------
    linear
        Linear sRGB values, any shape.
    clip
        With *True* the values are clipped to [0, 1] first, as a display or an 8-bit file
        needs. With *False* the curve is applied as it stands: its linear segment
        ``12.92 L`` continues below 0 and its power segment above 1.

    Returns
    -------
    :class:`numpy.ndarray`
        Encoded values (float64), in [0, 1] with ``clip``.

    Notes
    -----
    ``colour.models.eotf_inverse_sRGB``: ``12.92 L`` for ``L <= 0.0031308``, else
    ``1.055 L^(1/2.4) - 0.055``. The computation is in float64 whatever the input type.

    References
    ----------
    IEC 61966-2-1:1999, section 5.3.

    Examples
    --------
    >>> srgb_encode([0.0, 0.18, 1.0, 2.0]).round(6).tolist()
    [0.0, 0.461356, 1.0, 1.0]
    >>> float(srgb_encode(2.0, clip=False))  # doctest: +ELLIPSIS
    1.3532...
    """
    from colour.models import eotf_inverse_sRGB

    x = np.clip(linear, 0.0, 1.0) if clip else linear
    return np.asarray(eotf_inverse_sRGB(x), dtype=float)


def srgb_decode(encoded) -> np.ndarray:
    """
    Decode sRGB-encoded values to linear sRGB with the IEC 61966-2-1 EOTF.

    Parameters
    ----------
    encoded
        Encoded values, any shape; not clipped (the curve's linear segment continues
        below 0, its power segment above 1).

    Returns
    -------
    :class:`numpy.ndarray`
        Linear values (float64).

    Notes
    -----
    ``colour.models.eotf_sRGB``: ``V / 12.92`` for ``V <= 12.92 * 0.0031308``, else
    ``((V + 0.055) / 1.055)^2.4``. The standard puts the knee at ``V = 0.04045``; between
    0.04044994 and 0.04045 the two segments differ by 7.4e-7 relative, and no 8- or 16-bit
    code falls there.

    References
    ----------
    IEC 61966-2-1:1999, section 5.2.

    Examples
    --------
    >>> srgb_decode([0.0, 0.5, 1.0]).round(6).tolist()
    [0.0, 0.214041, 1.0]
    """
    from colour.models import eotf_sRGB

    return np.asarray(eotf_sRGB(encoded), dtype=float)


def srgb_encode_8bit(linear) -> np.ndarray:
    """
    Encode linear sRGB to 8-bit display values: :func:`srgb_encode` (clipped), times 255,
    rounded half up.

    Parameters
    ----------
    linear
        Linear sRGB values, any shape.

    Returns
    -------
    :class:`numpy.ndarray`
        ``uint8`` values.

    Examples
    --------
    >>> srgb_encode_8bit([0.0, 0.2158605, 1.0, 1.5]).tolist()
    [0, 128, 255, 255]
    """
    return (srgb_encode(linear) * 255 + 0.5).astype(np.uint8)


# ----------------------------------------------------------------------------- sRGB matrices

def xyz_to_linear_srgb(xyz) -> np.ndarray:
    """
    Convert CIE XYZ (D65, Y of the white = 1) to linear sRGB with :data:`XYZ_TO_SRGB`.

    Parameters
    ----------
    xyz
        Tristimulus values, shape (..., 3).

    Returns
    -------
    :class:`numpy.ndarray`
        Linear sRGB, shape (..., 3); not clipped (out-of-gamut colours have components
        below 0 or above 1).

    References
    ----------
    Lindbloom, *RGB/XYZ Matrices* (sRGB, D65).

    Examples
    --------
    >>> xyz_to_linear_srgb(D65_XYZ).round(6).tolist()
    [1.0, 1.0, 1.0]
    """
    return np.asarray(xyz) @ XYZ_TO_SRGB.T


def linear_srgb_to_xyz(rgb) -> np.ndarray:
    """The inverse of :func:`xyz_to_linear_srgb`: linear sRGB (..., 3) to CIE XYZ (D65, Y of
    the white = 1) with :data:`SRGB_TO_XYZ`.

    >>> linear_srgb_to_xyz([1.0, 1.0, 1.0]).round(5).tolist()
    [0.95047, 1.0, 1.08883]
    """
    return np.asarray(rgb, dtype=float) @ SRGB_TO_XYZ.T


# ----------------------------------------------------------------------------- CIELAB, ΔE

def xyz_to_lab(xyz, white=D65_XY) -> np.ndarray:
    """
    Convert CIE XYZ to CIE 1976 L*a*b* (``colour.XYZ_to_Lab``).

    Parameters
    ----------
    xyz
        Tristimulus values, shape (..., 3), on the scale where the white has Y = 1.
    white
        The reference white: chromaticity xy (2 values) or tristimulus XYZ (3 values,
        turned into xy by ``colour.XYZ_to_xy``). Default :data:`D65_XY`.

    Returns
    -------
    :class:`numpy.ndarray`
        L*a*b*, shape (..., 3), L* in [0, 100] for Y in [0, 1].

    References
    ----------
    CIE 15:2004, section 8.2.1.

    Examples
    --------
    >>> xyz_to_lab([0.20654008, 0.12197225, 0.05136952]).round(3).tolist()
    [41.528, 52.639, 26.923]
    """
    import colour

    w = np.asarray(white, dtype=float)
    if w.shape == (3,):
        w = colour.XYZ_to_xy(w)
    return colour.XYZ_to_Lab(np.asarray(xyz, dtype=float), w)


def linear_srgb_to_lab(rgb) -> np.ndarray:
    """
    Convert linear sRGB to CIE L*a*b* (white :data:`D65_XY`): :func:`linear_srgb_to_xyz`,
    negative XYZ clipped to 0 (an out-of-gamut or noisy pixel has no negative light), then
    :func:`xyz_to_lab`.

    Parameters
    ----------
    rgb
        Linear sRGB, shape (..., 3), white = 1.

    Returns
    -------
    :class:`numpy.ndarray`
        L*a*b*, shape (..., 3).

    Examples
    --------
    >>> linear_srgb_to_lab([1.0, 1.0, 1.0]).round(2).tolist()
    [100.0, 0.0, 0.01]
    """
    return xyz_to_lab(np.clip(linear_srgb_to_xyz(rgb), 0.0, None))


def delta_e_2000(lab1, lab2) -> np.ndarray:
    """
    CIEDE2000 colour difference of two CIE L*a*b* colours
    (``colour.delta_E(..., method="CIE 2000")``).

    Parameters
    ----------
    lab1, lab2
        L*a*b* colours, shape (..., 3), broadcast together.

    Returns
    -------
    :class:`numpy.ndarray`
        ΔE00, shape (...).

    References
    ----------
    Sharma, Wu & Dalal (2005).

    Examples
    --------
    >>> round(float(delta_e_2000([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485])), 4)
    2.0425
    """
    import colour

    return colour.delta_E(lab1, lab2, method="CIE 2000")


# ----------------------------------------------------------------------------- adaptation

def chromatic_adaptation_matrix(src_white_xyz, dst_white_xyz) -> np.ndarray:
    """
    The Bradford chromatic-adaptation matrix (von Kries scaling in the Bradford cone space)
    from one white to another
    (``colour.adaptation.matrix_chromatic_adaptation_VonKries(..., transform="Bradford")``).

    Parameters
    ----------
    src_white_xyz
        XYZ of the source white.
    dst_white_xyz
        XYZ of the destination white.

    Returns
    -------
    :class:`numpy.ndarray`
        The 3x3 ``M`` with ``XYZ_dst = M @ XYZ_src``; it maps the source white to the
        destination white.

    References
    ----------
    Lam (1985); Lindbloom, *Chromatic Adaptation*.

    Examples
    --------
    >>> M = chromatic_adaptation_matrix([1.09850, 1.0, 0.35585], D65_XYZ)
    >>> (M @ [1.09850, 1.0, 0.35585]).round(5).tolist()
    [0.95047, 1.0, 1.08883]
    """
    from colour.adaptation import matrix_chromatic_adaptation_VonKries

    return matrix_chromatic_adaptation_VonKries(np.asarray(src_white_xyz, dtype=float),
                                                np.asarray(dst_white_xyz, dtype=float),
                                                transform="Bradford")


def chromatic_adaptation(xyz, src_white_xyz, dst_white_xyz) -> np.ndarray:
    """
    Adapt XYZ colours seen under one white to another by :func:`chromatic_adaptation_matrix`.

    Parameters
    ----------
    xyz
        Tristimulus values, shape (..., 3).
    src_white_xyz, dst_white_xyz
        XYZ of the source and destination whites.

    Returns
    -------
    :class:`numpy.ndarray`
        Adapted XYZ, shape (..., 3).

    Examples
    --------
    >>> chromatic_adaptation([1.09850, 1.0, 0.35585], [1.09850, 1.0, 0.35585],
    ...                      D65_XYZ).round(5).tolist()
    [0.95047, 1.0, 1.08883]
    """
    return np.asarray(xyz, dtype=float) @ chromatic_adaptation_matrix(src_white_xyz,
                                                                      dst_white_xyz).T


# ----------------------------------------------------------------------------- temperature

def cct(colour_xyz_or_xy, method: str = "McCamy 1992") -> np.ndarray | float:
    """
    Correlated colour temperature by McCamy's cubic in chromaticity
    (``colour.temperature.xy_to_CCT_McCamy1992``) or by Robertson's isotemperature lines in
    CIE 1960 UCS (``colour.temperature.uv_to_CCT_Robertson1968``).

    Parameters
    ----------
    colour_xyz_or_xy
        XYZ, shape (..., 3), or chromaticity xy, shape (..., 2).
    method
        ``"McCamy 1992"`` or ``"Robertson 1968"``.

    Returns
    -------
    :class:`float` or :class:`numpy.ndarray`
        CCT in kelvin. McCamy gives errors under 2 K at illuminants A and D65, but up to
        about 10 K between them on the Planckian locus; Robertson's is within 1 K there.

    References
    ----------
    McCamy (1992); Robertson, A. R. (1968). Computation of correlated color temperature and
    distribution temperature. *Journal of the Optical Society of America*, 58(11), 1528-1535.

    Examples
    --------
    >>> round(cct(D65_XYZ), 1)
    6503.5
    """
    import colour
    from colour.temperature import uv_to_CCT_Robertson1968, xy_to_CCT_McCamy1992

    c = np.asarray(colour_xyz_or_xy, dtype=float)
    xy = colour.XYZ_to_xy(c) if c.shape[-1] == 3 else c
    if method == "McCamy 1992":
        out = xy_to_CCT_McCamy1992(xy)
    elif method == "Robertson 1968":
        out = uv_to_CCT_Robertson1968(colour.xy_to_UCS_uv(xy))[..., 0]
    else:
        raise ValueError(f"unknown CCT method {method!r}")
    return float(out) if np.ndim(out) == 0 else out


def blackbody(wavelengths_nm, temperature_K: float) -> np.ndarray:
    """
    Spectral radiance of a black body by Planck's law (``colour.colorimetry.planck_law``)
    with the CODATA 2018 radiation constants :data:`C1`, :data:`C2`.

    Parameters
    ----------
    wavelengths_nm
        Wavelengths in nanometres (> 0), any shape.
    temperature_K
        Temperature in kelvin, one value.

    Returns
    -------
    :class:`numpy.ndarray`
        Radiance ``c1 / (pi lambda^5 (exp(c2 / (lambda T)) - 1))`` in W sr^-1 m^-3, the shape
        of ``wavelengths_nm``.

    References
    ----------
    CIE 15:2004, appendix E; Tiesinga, E. et al. (2021), CODATA recommended values of the
    fundamental physical constants: 2018, *Rev. Mod. Phys.* 93, 025010.

    Examples
    --------
    >>> round(float(blackbody(500.0, 5500.0)) / 1e13, 5)
    2.04744
    """
    from colour.colorimetry import planck_law

    wl = np.asarray(wavelengths_nm, dtype=float)
    p = planck_law(wl * 1e-9, float(temperature_K), c1=C1, c2=C2, n=1.0)
    return np.reshape(p, wl.shape)


# ----------------------------------------------------------------------------- observers

@lru_cache(maxsize=None)
def observer(name: str = CIE_1931_2):
    """
    A CIE standard observer's colour-matching functions, colour-science's table
    (``colour.MSDS_CMFS[name]``), loaded once.

    Parameters
    ----------
    name
        A key of ``colour.MSDS_CMFS``, e.g. :data:`CIE_1931_2` (the default) or
        ``"CIE 1964 10 Degree Standard Observer"``.

    Returns
    -------
    :class:`colour.MultiSpectralDistributions`
        x̄, ȳ, z̄ as colour-science holds them (CIE 1931 2°: 360-830 nm, 1 nm). Shared:
        do not modify it.

    Raises
    ------
    :class:`crystalbox.errors.UserError`
        For an unknown name.

    Examples
    --------
    >>> observer().shape
    SpectralShape(360.0, 830.0, 1.0)
    """
    import colour

    if name not in colour.MSDS_CMFS:
        raise UserError(f"unknown observer {name!r}; colour-science has: "
                        f"{', '.join(sorted(colour.MSDS_CMFS.keys()))}")
    return colour.MSDS_CMFS[name]


@lru_cache(maxsize=None)
def _cmfs_table(name: str) -> tuple[np.ndarray, np.ndarray]:
    c = observer(name)
    wl = np.asarray(c.wavelengths, dtype=float)
    vals = np.asarray(c.values, dtype=float)
    wl.setflags(write=False)
    vals.setflags(write=False)
    return wl, vals


def cmfs(wavelengths_nm, name: str = CIE_1931_2) -> np.ndarray:
    """
    Colour-matching functions of :func:`observer` at the given wavelengths.

    Parameters
    ----------
    wavelengths_nm
        Wavelengths in nanometres, shape (L,).
    name
        The observer (a key of ``colour.MSDS_CMFS``).

    Returns
    -------
    :class:`numpy.ndarray`
        x̄, ȳ, z̄, shape (L, 3): linear interpolation in the table, 0 outside it (the CIE
        tables end where the functions are negligible).

    Examples
    --------
    >>> cmfs([555.0, 1000.0]).round(4).tolist()
    [[0.5121, 1.0, 0.0057], [0.0, 0.0, 0.0]]
    """
    wl_t, vals = _cmfs_table(name)
    wl = np.asarray(wavelengths_nm, dtype=float)
    return np.stack([np.interp(wl, wl_t, vals[:, j], left=0.0, right=0.0) for j in range(3)],
                    axis=-1)
