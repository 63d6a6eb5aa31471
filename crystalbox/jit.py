"""Dr.Jit / Mitsuba loading in one place.

Everything in crystalbox that needs Dr.Jit arrays gets them from here, so the
libLLVM check runs first and the variant is chosen consistently.

Precision is a first-class choice: the local model is written once against a
:class:`Precision` namespace (``F32`` or ``F64``) and runs in either.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from . import _llvm

DEFAULT_VARIANT = "llvm_ad_spectral_polarized"


@lru_cache(maxsize=None)
def drjit():
    _llvm.require()
    import drjit as dr

    return dr


def mitsuba(variant: str = DEFAULT_VARIANT):
    """Import Mitsuba with ``variant`` set (LLVM variants check libLLVM first).

    The variant is Mitsuba's global state, so it is set on every call where it differs: a module
    cached with the variant another caller chose last would build, e.g., scalar_rgb shapes for an
    LLVM render ("Broadcast from type mitsuba.Mesh to mitsuba.Shape")."""
    if variant.startswith("llvm"):
        _llvm.require()
    import mitsuba as mi

    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi


@dataclass(frozen=True)
class Precision:
    """The array types one precision uses (Dr.Jit LLVM backend, AD-capable)."""

    name: str
    Float: type
    UInt: type
    Bool: type
    Int: type
    eps: float

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return f"Precision({self.name})"


@lru_cache(maxsize=None)
def precision(name: str = "float64") -> Precision:
    """``precision('float32')`` or ``precision('float64')``."""
    drjit()
    import drjit.llvm.ad as ad

    if name in ("float32", "f32", "single"):
        return Precision("float32", ad.Float, ad.UInt, ad.Bool, ad.Int, 2.0**-24)
    if name in ("float64", "f64", "double"):
        return Precision("float64", ad.Float64, ad.UInt, ad.Bool, ad.Int, 2.0**-53)
    raise ValueError(f"unknown precision {name!r}: expected 'float32' or 'float64'")


#: Dr.Jit reads a NumPy array's memory in place and compiles the load's alignment into the
#: kernel: an array that happens to sit on a 64-byte boundary gives another kernel (another
#: hash) than one that does not, so the same computation misses the kernel cache by chance
ALIGN_BYTES = 64


def aligned(a):
    """A C-contiguous copy of ``a`` on a :data:`ALIGN_BYTES` boundary, for Dr.Jit arrays made
    from NumPy: the kernel then does not depend on where NumPy allocated."""
    import numpy as np

    a = np.asarray(a)
    buf = np.empty(a.nbytes + ALIGN_BYTES, np.uint8)
    start = (-buf.ctypes.data) % ALIGN_BYTES
    out = buf[start:start + a.nbytes].view(a.dtype).reshape(a.shape)
    out[...] = a
    return out
