"""Per-pixel sample points of a pass: independent (PCG32) or Owen-scrambled Sobol'.

``stratified`` gives the ``spp`` samples of a pixel within one pass the first ``spp`` points
of a three-dimensional Sobol' sequence (pixel x, pixel y, wavelength), each dimension
Owen-scrambled (nested uniform scrambling, hashed as in Burley, *Practical Hash-based Owen
Scrambling*, JCGT 9(4), 2020) with a seed drawn from (seed, pass index, pixel, dimension).
Owen scrambling keeps the Sobol' net's stratification and makes every point uniform, so the
estimate stays unbiased; distinct passes use independent scrambles, so passes stay
independent and the spread of the passes (``--target-error``) still estimates the error.

Everything here is NumPy integer arithmetic (uint32, wrapping), so a pass's points depend on
(seed, pass index, pixel, sample index) only.
"""
from __future__ import annotations

import numpy as np

SAMPLERS = ("independent", "stratified")

_M32 = np.uint64(0xFFFFFFFF)


def _direction_numbers(dim: int) -> np.ndarray:
    """The 32 direction numbers (as uint32 column masks, most significant bit first) of
    Sobol' dimension ``dim`` (0, 1, 2): van der Corput, then Joe & Kuo's first two
    primitive polynomials (x + 1 with m = 1; x^2 + x + 1 with m = 1, 3)."""
    v = np.zeros(32, np.uint64)
    if dim == 0:
        for i in range(32):
            v[i] = np.uint64(1) << np.uint64(31 - i)
        return v.astype(np.uint32)
    s, a, m = {1: (1, 0, [1]), 2: (2, 1, [1, 3])}[dim]
    mm = list(m)
    for i in range(s, 32):
        x = mm[i - s] ^ (mm[i - s] << s)
        for k in range(1, s):
            if (a >> (s - 1 - k)) & 1:
                x ^= mm[i - k] << k
        mm.append(x)
    for i in range(32):
        v[i] = np.uint64(mm[i]) << np.uint64(31 - i)
    return (v & _M32).astype(np.uint32)


_DIRS = [_direction_numbers(d) for d in range(3)]


def sobol(index: np.ndarray, dim: int) -> np.ndarray:
    """The uint32 Sobol' coordinates (fractions x 2^32) of points ``index`` in ``dim``."""
    index = np.asarray(index, np.uint32)
    out = np.zeros(index.shape, np.uint32)
    v = _DIRS[dim]
    for bit in range(32):
        sel = ((index >> np.uint32(bit)) & np.uint32(1)).astype(bool)
        if not sel.any():
            if not (index >> np.uint32(bit)).any():
                break
            continue
        out[sel] ^= v[bit]
    return out


def _reverse_bits(x: np.ndarray) -> np.ndarray:
    x = x.astype(np.uint32)
    x = ((x >> np.uint32(1)) & np.uint32(0x55555555)) | ((x & np.uint32(0x55555555)) << np.uint32(1))
    x = ((x >> np.uint32(2)) & np.uint32(0x33333333)) | ((x & np.uint32(0x33333333)) << np.uint32(2))
    x = ((x >> np.uint32(4)) & np.uint32(0x0F0F0F0F)) | ((x & np.uint32(0x0F0F0F0F)) << np.uint32(4))
    x = ((x >> np.uint32(8)) & np.uint32(0x00FF00FF)) | ((x & np.uint32(0x00FF00FF)) << np.uint32(8))
    return (x >> np.uint32(16)) | (x << np.uint32(16))


def hash32(x: np.ndarray) -> np.ndarray:
    """A 32-bit integer hash (the 'lowbias32' mixer by C. Wellons)."""
    x = np.asarray(x, np.uint32).copy()
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return x


def owen_scramble(x: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Nested uniform (Owen) scrambling of uint32 fractions ``x``: Laine & Karras'
    permutation on the reversed bits, in which each bit flips by a hash of the bits above it
    (Burley 2020, with his constants)."""
    with np.errstate(over="ignore"):
        r = _reverse_bits(x)
        r = r + np.asarray(seed, np.uint32)
        r ^= r * np.uint32(0x6C50B47C)
        r ^= r * np.uint32(0xB82F1E52)
        r ^= r * np.uint32(0xC7AFE638)
        r ^= r * np.uint32(0x8D22F6E6)
    return _reverse_bits(r)


def stratified_points(seed: int, pass_index: int, n_pixels: int, spp: int) -> np.ndarray:
    """(3, n_pixels * spp) float32 points in [0, 1): pixel-sample offsets x, y and the
    wavelength coordinate; lane ``i`` is sample ``i % spp`` of pixel ``i // spp``."""
    lane = np.arange(n_pixels * spp, dtype=np.uint64)
    pix = (lane // np.uint64(spp)).astype(np.uint32)
    j = (lane % np.uint64(spp)).astype(np.uint32)
    with np.errstate(over="ignore"):
        base = hash32(np.uint32((int(seed) * 0x9E3779B1 + int(pass_index) * 0x85EBCA77 + 0x2545F491)
                                & 0xFFFFFFFF))
        out = np.empty((3, lane.size), np.float32)
        for d in range(3):
            s = hash32(hash32(pix ^ base) + np.uint32(0x68E31DA4 * (d + 1) & 0xFFFFFFFF))
            u = owen_scramble(sobol(j, d), s)
            # 24 bits: exact in float32 and strictly below 1
            out[d] = (u >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))
    return out
