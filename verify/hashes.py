"""The hashes that name the suites' inputs: a result is comparable with another only when they agree.

The numerical suite's requests and expected values are fixed by its source
(``verify/numerical/``, ``closed_forms.py``, ``batch.py``, ``protocol.py``); the visual suite's
by its measuring code, the thin-plate model and the colour module (the scenes have their own
hashes, ``Scene.sha256``).
"""
from __future__ import annotations

from pathlib import Path

from ..paths import sha256_files

_HERE = Path(__file__).resolve().parent


def numerical_suite_sha256() -> str:
    """16 hex digits of the numerical suite's source."""
    paths = sorted((_HERE / "numerical").glob("*.py")) + [_HERE / n for n in ("closed_forms.py", "batch.py",
                                                                              "protocol.py")]
    return sha256_files(*paths)[:16]


def visual_suite_sha256() -> str:
    """16 hex digits of the visual suite's measuring code and the models it runs."""
    from .. import colour

    return sha256_files(_HERE / "visual.py", _HERE / "visual_measure.py", _HERE / "../renderer/thinplate.py",
                        Path(colour.__file__))[:16]
