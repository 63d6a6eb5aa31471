"""Colour transfer functions shared by the pipeline."""
from __future__ import annotations

import numpy as np


def srgb_decode(encoded) -> np.ndarray:
    """Linear values of sRGB-encoded ones in [0, 1] (the IEC 61966-2-1 decoding curve)."""
    import colour

    return np.asarray(colour.cctf_decoding(np.asarray(encoded, dtype=float), function="sRGB"))
