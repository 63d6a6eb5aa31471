import importlib.util
import sys
from pathlib import Path

import pytest  # noqa: F401

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FIXTURES = HERE / "fixtures"
MUTANTS = HERE / "mutants"


def bundled_model_available() -> bool:
    return importlib.util.find_spec("crystalbox.verify.server") is not None


needs_model = pytest.mark.skipif(not bundled_model_available(),
                                 reason="the bundled model (crystalbox.verify.server) is not there yet")


def fixture_cmd(name, *args):
    return [sys.executable, str(FIXTURES / name), *args]


def mutant_cmd(name):
    return [sys.executable, str(MUTANTS / name)]
