"""Spectra for the photo simulator: lamps, camera sensitivities, paper, printed inks.

Everything is sampled on one wavelength grid, :data:`WAVELENGTHS` (380-780 nm, 5 nm);
integrals are Riemann sums on it (``sum(f * g) * 5 nm``), the same rule everywhere, so
ratios (white balance, reflectance relative to the white sheet) are exact on the grid.

Sources
-------
* Illuminants: CIE tables shipped by colour-science (``colour.SDS_ILLUMINANTS``): ``A``
  (tungsten, 2856 K), ``D65``, ``D50``, ``FL2``, ``FL11``, ``LED-B3``, ...; plus
  ``"blackbody:T"`` (Planck's law at T kelvin, :func:`crystalbox.colour.blackbody`).
* Camera sensitivities: the measured NPL sets in colour-science
  (``colour.MSDS_CAMERA_SENSITIVITIES``: ``"Nikon 5100 (NPL)"``, ``"Sigma SDMerill
  (NPL)"``), and ``"synthetic-rggb"``, a smooth three-Gaussian model of a Bayer CMOS
  (peaks 600/535/460 nm, with a secondary red lobe in the blue as real sensors have),
  stated as synthetic.
* CIE 1931 2° observer for XYZ (:func:`crystalbox.colour.cmfs` on the grid).
* Paper and inks: a *model*, not a measurement (see :func:`print_reflectance`). The print
  is made subtractively: cyan, magenta, yellow (and black) ink layers over the paper, a
  Beer-Lambert two-pass transmission ``rho(λ) = rho_paper(λ) Π_i T_i(λ)^(2 a_i)`` with the
  ink amounts ``a_i`` from a naive printer conversion of the sRGB value. Its spectra are
  therefore smooth band-stops, unlike the renderer's RGB upsampling, and its gamut is
  limited (saturated sRGB primaries come out duller), which is exactly the difference
  between virtual and printed texture the paper describes (§4.3.3, Fig. 13).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..colour import blackbody, srgb_encode

#: The simulator's wavelength grid (nm).
WAVELENGTHS = np.arange(380.0, 781.0, 5.0)
DLAMBDA = 5.0

CAMERAS = ("Nikon 5100 (NPL)", "Sigma SDMerill (NPL)", "synthetic-rggb")
ILLUMINANTS = ("A", "D65", "D50", "FL2", "FL11", "LED-B3", "blackbody:T")


def _align(sd_or_msds) -> np.ndarray:
    """Values of a colour-science (multi) spectral distribution on :data:`WAVELENGTHS`.

    Linear interpolation inside its domain, zero outside it.
    """
    wl = np.asarray(sd_or_msds.wavelengths, dtype=float)
    vals = np.asarray(sd_or_msds.values, dtype=float)
    if vals.ndim == 1:
        vals = vals[:, None]
    out = np.stack([np.interp(WAVELENGTHS, wl, vals[:, k], left=0.0, right=0.0)
                    for k in range(vals.shape[1])], axis=-1)
    return out


@lru_cache(maxsize=None)
def _illuminant_cached(name: str) -> np.ndarray:
    if name.startswith("blackbody:"):
        spd = blackbody(WAVELENGTHS, float(name.split(":", 1)[1]))
    else:
        import colour

        if name not in colour.SDS_ILLUMINANTS:
            raise KeyError(name)
        spd = _align(colour.SDS_ILLUMINANTS[name])[:, 0]
    spd = spd / spd[WAVELENGTHS == 560.0][0]  # relative, 1 at 560 nm
    spd.setflags(write=False)
    return spd


def illuminant(name: str) -> np.ndarray:
    """Relative spectral power of a lamp on :data:`WAVELENGTHS` (1 at 560 nm)."""
    return _illuminant_cached(name)


@lru_cache(maxsize=None)
def _camera_cached(name: str) -> np.ndarray:
    if name == "synthetic-rggb":
        lam = WAVELENGTHS

        def g(mu, sig):
            return np.exp(-0.5 * ((lam - mu) / sig) ** 2)

        r = g(600, 32) + 0.08 * g(445, 25)
        gr = g(535, 38)
        b = g(460, 30) + 0.03 * g(600, 40)
        s = np.stack([r, gr, b], axis=-1)
        # an IR-cut filter edge: the sensor sees nothing much beyond ~680 nm
        s *= (1.0 / (1.0 + np.exp((lam - 670.0) / 8.0)))[:, None]
    else:
        import colour

        if name not in colour.MSDS_CAMERA_SENSITIVITIES:
            raise KeyError(name)
        s = _align(colour.MSDS_CAMERA_SENSITIVITIES[name])
    s = s / s.max()
    s.setflags(write=False)
    return s


def camera_sensitivities(name: str) -> np.ndarray:
    """(n_wavelengths, 3) relative spectral sensitivities (R, G, B) of a camera, max 1."""
    return _camera_cached(name)


def integrate(spectra: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``∫ spectra(λ) weights_k(λ) dλ`` on the grid: (..., n_wl) x (n_wl, K) -> (..., K)."""
    return np.tensordot(spectra, weights, axes=([-1], [0])) * DLAMBDA


# -- paper and ink ----------------------------------------------------------------------
def paper_reflectance(whiteness: float = 0.88, brightener: float = 0.04,
                      tint: float = 0.0) -> np.ndarray:
    """Diffuse reflectance of an office paper: ~``whiteness`` across the visible, falling
    below ~420 nm (lignin/rosin absorption), with a small bump near 440 nm from optical
    brighteners (fluorescence treated as reflectance, so it does not depend on the lamp's
    UV -- a simplification).

    ``tint``: a paper slightly off white (cream, recycled, aged): the reflectance is
    multiplied by :func:`blue_falloff` ``(tint)``, which falls linearly from 1 at 700 nm to
    ``1 - tint`` at 400 nm (0: the untinted paper, exactly).
    """
    lam = WAVELENGTHS
    fall = 1.0 / (1.0 + np.exp(-(lam - 405.0) / 9.0))
    bump = brightener * np.exp(-0.5 * ((lam - 445.0) / 18.0) ** 2)
    rho = whiteness * (0.55 + 0.45 * fall) + bump
    if tint:
        rho = rho * blue_falloff(tint)
    return np.clip(rho, 0.0, 1.0)


def blue_falloff(fraction: float) -> np.ndarray:
    """A factor on :data:`WAVELENGTHS` falling linearly from 1 at 700 nm (and above) to
    ``1 - fraction`` at 400 nm (and below): a slightly yellow filter (a lens, a paper tint)."""
    return 1.0 - fraction * (700.0 - np.clip(WAVELENGTHS, 400, 700)) / 300.0


# -- the world around the box -------------------------------------------------------------
# Smooth approximations of typical measured curves, not measurements: they give the table
# and the room wall plausible colours (a mid-brown wood, an off-white paint) whose spectra
# differ from the paper's, which is what matters for the white-sheet shot.
def wood_reflectance() -> np.ndarray:
    """Diffuse reflectance of a varnished light wood table top (oak/beech-like): dark in
    the blue (~0.12 at 400 nm), rising through the green (~0.3 at 550 nm) to ~0.6 in the
    deep red, the shape of published wood spectra (lignin absorbs in the blue), as a
    logistic curve."""
    lam = WAVELENGTHS
    return 0.10 + 0.55 / (1.0 + np.exp(-(lam - 580.0) / 50.0))


def wall_paint_reflectance() -> np.ndarray:
    """Diffuse reflectance of an off-white (beige, magnolia) matt wall paint: ~0.62 at
    400 nm rising to ~0.82 beyond 600 nm (titanium white with a little yellow ochre)."""
    lam = WAVELENGTHS
    return 0.60 + 0.22 / (1.0 + np.exp(-(lam - 500.0) / 35.0))


def _band_stop(center, width, depth, floor=0.0):
    """Transmittance of one ink layer: a smooth dip of optical density ``depth``."""
    lam = WAVELENGTHS
    if isinstance(center, tuple):  # a broad plateau between two edges (lo, hi)
        lo, hi = center
        prof = 1.0 / (1.0 + np.exp(-(lam - lo) / width)) * 1.0 / (1.0 + np.exp((lam - hi) / width))
    else:
        prof = np.exp(-0.5 * ((lam - center) / width) ** 2)
    density = depth * prof + floor
    return 10.0 ** (-density)


@lru_cache(maxsize=None)
def ink_transmittances() -> dict:
    """One-pass transmittance of a full layer of each process ink (C, M, Y, K).

    Cyan absorbs red (600-700 nm), magenta green (~540 nm), yellow blue (~440 nm), each
    with the unwanted side absorptions real inks have; black is a near-neutral density.
    """
    t = {
        "C": _band_stop((585.0, 760.0), 18.0, 0.85) * _band_stop(470.0, 40.0, 0.05),
        "M": _band_stop(540.0, 38.0, 0.75) * _band_stop(430.0, 30.0, 0.08),
        "Y": _band_stop((360.0, 490.0), 12.0, 0.70) * _band_stop(540.0, 30.0, 0.03),
        "K": _band_stop(550.0, 400.0, 0.65, floor=0.05),
    }
    for v in t.values():
        v.setflags(write=False)
    return t


def print_reflectance(linear_rgb, *, paper: np.ndarray | None = None, gcr: float = 0.5,
                      dot_gain: float = 1.15) -> np.ndarray:
    """Reflectance spectra of printed cells with the given *intended* linear sRGB colours.

    The printer's naive conversion: the sRGB-encoded value ``e`` gives ink amounts
    ``c, m, y = (1 - e)``; grey component replacement moves ``gcr * min(c, m, y)`` into
    black; ``dot_gain`` > 1 darkens mid-tones (``a -> a^(1/dot_gain)``). Then the
    two-pass Beer-Lambert model ``rho = rho_paper * Π_i T_i^(2 a_i)``.

    Parameters
    ----------
    linear_rgb : (..., 3) intended linear sRGB in [0, 1].

    Returns
    -------
    (..., n_wavelengths) reflectance in [0, 1].
    """
    enc = srgb_encode(linear_rgb)
    cmy = 1.0 - enc
    k = gcr * cmy.min(axis=-1, keepdims=True)
    cmy = cmy - k
    amounts = np.concatenate([cmy, k], axis=-1) ** (1.0 / dot_gain)
    paper = paper_reflectance() if paper is None else np.asarray(paper, dtype=float)
    t = ink_transmittances()
    log_t = np.stack([np.log(t[n]) for n in "CMYK"], axis=0)  # (4, n_wl)
    rho = paper * np.exp(2.0 * amounts @ log_t)
    return np.clip(rho, 0.0, 1.0)
