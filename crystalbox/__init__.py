"""crystalbox: verify photorealistic rendering of crystals against physics and photographs.

Importing the package points Dr.Jit at a usable libLLVM (see :mod:`crystalbox._llvm`)
before Dr.Jit is loaded; nothing heavy is imported here.
"""
from . import _llvm

_llvm.configure()

__version__ = "0.1.0"
