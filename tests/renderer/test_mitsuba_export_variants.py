"""export-mitsuba's XML loads and renders in Mitsuba's RGB and spectral variants alike: every
bundled scene, tiny resolution, 2 spp, in scalar_rgb and scalar_spectral (no libLLVM needed),
each variant in its own subprocess (_mitsuba_variants.py; the variant is process-global).

The wall texture's colours survive the spectral upsampling: the spectral render of calcite_box
has the RGB render's mean colour (the RGB variant reads the texels as they are; its image is
checked against the texture projected by NumPy in tests/scenes/test_mitsuba_export.py)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import crystalbox  # noqa: F401
from crystalbox.scenes import bundled_scenes

VARIANTS = ("scalar_rgb", "scalar_spectral")


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    script = Path(__file__).with_name("_mitsuba_variants.py")
    out = {}
    for variant in VARIANTS:
        folder = tmp_path_factory.mktemp(variant)
        r = subprocess.run([sys.executable, str(script), variant, str(folder)],
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        out[variant] = json.loads(r.stdout.strip().splitlines()[-1])
    return out


@pytest.mark.parametrize("variant", VARIANTS)
def test_every_bundled_scene_loads_and_renders(renders, variant):
    scenes = renders[variant]["scenes"]
    assert sorted(scenes) == sorted(bundled_scenes())
    for name, r in scenes.items():
        assert "error" not in r, (name, r.get("error"))
        assert r["shape"] == [11, 12, 3] and r["finite"], name
    for name in ("calcite_box", "calcite_box_glass"):  # the emitting textured wall is seen
        assert min(scenes[name]["mean"]) > 0.05, (name, scenes[name]["mean"])


def test_spectral_upsampling_keeps_the_texture_colour(renders):
    assert all("calcite_box_mean" in renders[v] for v in VARIANTS), "calcite_box did not load"
    rgb = np.array(renders["scalar_rgb"]["calcite_box_mean"])
    spectral = np.array(renders["scalar_spectral"]["calcite_box_mean"])
    # 64 x 58 px x 64 spp: Monte Carlo noise of the mean well under 1 %; the bare bitmap
    # (illuminant E instead of D65) would be some 20 % redder
    np.testing.assert_allclose(spectral, rgb, rtol=0.02)
