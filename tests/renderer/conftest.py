"""Shared small scenes for the renderer tests."""
from __future__ import annotations

import pytest

import crystalbox  # noqa: F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)


@pytest.fixture(scope="session")
def mi():
    from crystalbox.jit import mitsuba

    return mitsuba("llvm_ad_spectral_polarized")
