import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FIXTURES = HERE / "fixtures"
MUTANTS = HERE / "mutants"


def fixture_cmd(name, *args):
    return [sys.executable, str(FIXTURES / name), *args]


def mutant_cmd(name):
    return [sys.executable, str(MUTANTS / name)]
