"""Spectral sampling and image formation for the crystal tracer.

A path carries ``LANES = 4`` wavelength lanes (Mitsuba's ``UnpolarizedSpectrum``).
Where nothing in the scene disperses, all four lanes share one path; where a
medium disperses, only lane 0 (the *hero* wavelength) is traced and the other
lanes are switched off (a specular chain has zero probability at any other
wavelength), and lane 0 is weighted by ``LANES``. (With the tracer's ``all_wavelengths``
a path on the fixed set carries all of it until it disperses: crystalbox.renderer.tracer.)

Two ways to pick wavelengths:

``continuous``
    Mitsuba's visible-spectrum importance sampling (Radziszewski, Boryczko &
    Alda 2009, ``mi.sample_rgb_spectrum``), 360-830 nm; the weight is 1/pdf.
    The four lanes are stratified (offsets k/4 of one uniform sample).
``fixed``
    The paper's fixed set: ``K`` wavelengths evenly spaced over
    ``[lo, hi]`` (Debelov & Kozlov: 21 over 380-780 nm). A lane picks one of
    them uniformly; the weight ``K * c_k`` makes the estimate equal to the
    trapezoid rule ``sum_k c_k f(lambda_k)`` of the observer integral.

Image formation: a response ``r_c(lambda)`` per output channel c integrates
the spectral radiance, ``C_c = int r_c(lambda) L(lambda) d lambda``. The CIE
1931 2-degree observer (Mitsuba's table ``mi.cie1931_xyz``, normalised by
``MI_CIE_Y_NORMALIZATION`` so that a unit spectrum has luminance Y = 1) gives
XYZ, and XYZ -> linear sRGB uses :data:`crystalbox.colour.XYZ_TO_SRGB` (BT.709
primaries, D65 white).
A camera's spectral sensitivities (colour-science's
``MSDS_CAMERA_SENSITIVITIES``) give camera RGB, normalised so that a unit
spectrum gives G = 1 (the green channel plays the part of Y).

The Stokes channels S0-S3 are luminance-weighted: ``S_j = int ybar L_j``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..colour import xyz_to_linear_srgb
from ..errors import UserError


def trapezoid_weights(wavelengths_nm) -> np.ndarray:
    """Trapezoid-rule weights (nm) of a sorted wavelength grid (they sum to its span); one
    wavelength gets weight 1."""
    wl = np.asarray(wavelengths_nm, float)
    if len(wl) == 1:
        return np.ones(1)
    d = np.diff(wl)
    w = np.zeros_like(wl)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w

LANES = 4

OBSERVERS = ("cie1931", "camera")


@dataclass(frozen=True)
class SpectralSettings:
    """How wavelengths are sampled and turned into colour.

    mode: ``'fixed'`` or ``'continuous'``; ``count``, ``lo_nm``, ``hi_nm``: the fixed
    set; ``observer``: ``'cie1931'`` (output linear sRGB, plus XYZ) or
    ``'camera:<name>'`` with a colour-science camera (output camera RGB).
    """

    mode: str = "fixed"
    count: int = 21
    lo_nm: float = 380.0
    hi_nm: float = 780.0
    observer: str = "cie1931"
    wavelengths_nm: tuple = ()  # an explicit fixed set (overrides count/lo/hi)

    def __post_init__(self):
        if self.wavelengths_nm:
            wl = sorted(float(x) for x in self.wavelengths_nm)
            if wl[0] < 360.0 or wl[-1] > 830.0:
                raise UserError(f"wavelengths must lie in 360-830 nm, got {wl[0]}-{wl[-1]}",
                                field="render.spectral.wavelengths_nm")
            object.__setattr__(self, "wavelengths_nm", tuple(wl))
            object.__setattr__(self, "count", len(wl))
            object.__setattr__(self, "lo_nm", wl[0])
            object.__setattr__(self, "hi_nm", wl[-1])
        if self.mode not in ("fixed", "continuous"):
            raise UserError(f"expected 'fixed' or 'continuous', got {self.mode!r}",
                            field="render.spectral.mode")
        if self.mode == "fixed":
            if not (isinstance(self.count, int) and self.count >= 1):
                raise UserError(f"expected a whole number >= 1, got {self.count!r}",
                                field="render.spectral.count")
            if not (360.0 <= self.lo_nm <= self.hi_nm <= 830.0) or (
                    self.count > 1 and self.lo_nm == self.hi_nm):
                raise UserError(f"expected 360 <= lo < hi <= 830 nm, got {self.lo_nm}-{self.hi_nm}",
                                field="render.spectral")
        if self.observer != "cie1931" and not self.observer.startswith("camera:"):
            raise UserError(f"expected 'cie1931' or 'camera:<name>', got {self.observer!r}",
                            field="render.spectral.observer")

    def fixed_wavelengths(self) -> np.ndarray:
        """The fixed set's wavelengths (nm)."""
        if self.wavelengths_nm:
            return np.array(self.wavelengths_nm)
        if self.count == 1:
            return np.array([self.lo_nm])
        return np.linspace(self.lo_nm, self.hi_nm, self.count)

    def fixed_weights(self) -> np.ndarray:
        """Trapezoid-rule weights c_k (nm) of the fixed set; they sum to hi - lo."""
        return trapezoid_weights(self.fixed_wavelengths())

    def channel_names(self) -> tuple[str, str, str]:
        return ("R", "G", "B")

    def colour_space(self) -> str:
        return "linear sRGB (BT.709, D65)" if self.observer == "cie1931" else \
            f"camera RGB of {self.observer[7:]!r} (colour-science sensitivities)"


# ----------------------------------------------------------------------------- responses

def camera_sensitivities(name: str):
    """(wavelengths_nm, (3, K) responses) of a camera bundled with colour-science."""
    import colour

    table = colour.MSDS_CAMERA_SENSITIVITIES
    if name not in table:
        raise UserError(f"unknown camera {name!r}; colour-science has: {', '.join(table.keys())}",
                        field="render.spectral.observer")
    msds = table[name]
    return np.asarray(msds.wavelengths, float), np.asarray(msds.values, float).T


def response_table(settings: SpectralSettings, step_nm: float = 1.0):
    """The observer's three responses tabulated on a regular grid, 360-830 nm.

    Returns (lo_nm, step_nm, (3, K) array). Normalised so that a unit spectrum
    (1 at every wavelength) gives Y = 1 (CIE) or G = 1 (camera).
    """
    wl = np.arange(360.0, 830.0 + step_nm / 2, step_nm)
    if settings.observer == "cie1931":
        table = cie1931_table(wl)
    else:
        cwl, resp = camera_sensitivities(settings.observer[7:])
        table = np.stack([np.interp(wl, cwl, r, left=0.0, right=0.0) for r in resp])
        # unit spectrum -> G = 1 (trapezoid integral of the green curve)
        table = table / np.trapezoid(table[1], wl)
    return 360.0, step_nm, table


def cie1931_table(wl_nm: np.ndarray) -> np.ndarray:
    """CIE 1931 xbar, ybar, zbar at ``wl_nm`` from Mitsuba's table, scaled so int ybar = 1.

    Mitsuba's table, not :func:`crystalbox.colour.cmfs`: Mitsuba upsamples RGB emitters
    against it, so an RGB (1, 1, 1) emitter renders as linear sRGB (1, 1, 1). It is the
    CIE table's 5 nm entries interpolated linearly (``tests/test_colour.py`` measures it
    against the 1 nm table).
    """
    from ..jit import mitsuba

    mi = mitsuba("llvm_ad_spectral_polarized")
    xyz = mi.cie1931_xyz(mi.Float(np.asarray(wl_nm, np.float32)))
    arr = np.stack([np.asarray(xyz[i], float) for i in range(3)])
    return arr * mi.MI_CIE_Y_NORMALIZATION


# ----------------------------------------------------------------------------- Dr.Jit side

class SpectralSampler:
    """Dr.Jit wavelength sampling and response lookup for one render."""

    def __init__(self, mi, settings: SpectralSettings):
        self.mi = mi
        self.settings = settings
        lo, step, table = response_table(settings)
        self._resp_lo, self._resp_step, self._resp_n = lo, step, table.shape[1]
        self._resp = [mi.Float(table[c].astype(np.float32)) for c in range(3)]
        ybar = cie1931_table(np.arange(360.0, 830.0 + step / 2, step))[1]
        self._ybar = mi.Float(ybar.astype(np.float32))
        if settings.mode == "fixed":
            wl = settings.fixed_wavelengths()
            w = settings.count * settings.fixed_weights()
            self._fixed_wl = mi.Float(wl.astype(np.float32))
            self._fixed_w = mi.Float(w.astype(np.float32))

    def sample(self, u):
        """Wavelengths (nm) and weights for LANES stratified lanes from one uniform ``u``."""
        mi, dr = self.mi, __import__("drjit")
        wl = mi.UnpolarizedSpectrum(0.0)
        wt = mi.UnpolarizedSpectrum(0.0)
        for k in range(LANES):
            uk = u + k / LANES
            uk = dr.select(uk >= 1.0, uk - 1.0, uk)
            if self.settings.mode == "continuous":
                lam, w = mi.sample_rgb_spectrum(uk)
            else:
                K = self.settings.count
                idx = dr.minimum(mi.UInt32(uk * K), K - 1)
                lam = dr.gather(mi.Float, self._fixed_wl, idx)
                w = dr.gather(mi.Float, self._fixed_w, idx)
            wl[k] = lam
            wt[k] = w
        return wl, wt

    def _lookup(self, table, lam):
        dr = __import__("drjit")
        mi = self.mi
        x = (lam - self._resp_lo) / self._resp_step
        x = dr.clip(x, 0.0, self._resp_n - 1.0001)
        i = mi.UInt32(x)
        f = x - mi.Float(i)
        a = dr.gather(mi.Float, table, i)
        b = dr.gather(mi.Float, table, i + 1)
        return dr.lerp(a, b, f)

    def response(self, lam):
        """(r_0, r_1, r_2) of the observer at wavelength ``lam`` (Float)."""
        return tuple(self._lookup(t, lam) for t in self._resp)

    def ybar(self, lam):
        return self._lookup(self._ybar, lam)


def to_output_colour(settings: SpectralSettings, tristimulus: np.ndarray) -> np.ndarray:
    """(..., 3) integrated responses -> output colour (linear sRGB or camera RGB)."""
    if settings.observer == "cie1931":
        return xyz_to_linear_srgb(tristimulus)
    return tristimulus
