import pytest

import crystalbox  # noqa: F401  (libLLVM before drjit)


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """The quick demo, run once for every test that reads its outputs (not to be modified)."""
    from crystalbox.compare.demo import run_demo

    out = tmp_path_factory.mktemp("demo")
    rec = run_demo(out, quick=True, progress=False)
    return out, rec
