"""export-mitsuba: the XML loads in Mitsuba and its `path` integrator renders it.

Mitsuba's variant is process-global (and crystalbox.jit caches it), so the rendering
runs in a subprocess (_mitsuba_check.py).
"""
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import crystalbox  # noqa: F401
from crystalbox.scenes import bundled_scenes, load_scene, to_mitsuba_xml


def test_round_trip_renders_the_texture_and_the_glass_twin(tmp_path):
    script = Path(__file__).with_name("_mitsuba_check.py")
    r = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    # Mitsuba's image of the bottom wall equals the layout projected through our pinhole
    # model by NumPy (pixels away from cell edges), and not its mirror image
    assert res["diff"] < 1e-3 * res["expected_mean"]
    assert res["mirrored"] > 0.2 * res["expected_mean"]
    assert res["twin_shape"] == [58, 64, 3] and res["twin_finite"]
    assert res["twin_mean"] > 0.05
    assert any("one index" in w for w in res["warnings"])


@pytest.mark.parametrize("name", [n for n in bundled_scenes()])
def test_every_bundled_scene_exports_valid_xml(tmp_path, name):
    scene = load_scene(name)
    warnings = to_mitsuba_xml(scene, tmp_path / f"{name}.xml")
    root = ET.parse(tmp_path / f"{name}.xml").getroot()
    assert root.tag == "scene" and root.find("sensor") is not None
    if any(m.anisotropic for _, m in [(o, med.material) for o, med in scene.media()]):
        assert any("no crystal model" in w for w in warnings)
    for f in root.iter("string"):
        if f.get("name") == "filename":
            assert (tmp_path / f.get("value")).is_file()
