"""Run in a subprocess by test_mitsuba_export_variants.py (Mitsuba's variant is process-global).

Usage: python _mitsuba_variants.py VARIANT OUT_DIR
Exports every bundled scene, loads each export with mi.load_file in VARIANT at a tiny
resolution, renders it with Mitsuba's own integrator and prints one JSON line: per scene the
image's shape, whether it is finite, and its mean colour (or the error Mitsuba raised); and the
mean colour of calcite_box at a larger size, for comparing the variants' colours.
"""
import json
import sys
from pathlib import Path

import numpy as np

import crystalbox  # noqa: F401  (sets up libLLVM before Mitsuba loads)
from crystalbox.jit import mitsuba
from crystalbox.scenes import bundled_scenes, load_scene
from crystalbox.scenes.mitsuba_export import to_mitsuba_xml

variant, out = sys.argv[1], Path(sys.argv[2])
mi = mitsuba(variant)
res = {"scenes": {}}
for name in bundled_scenes():
    xml = out / f"{name}.xml"
    to_mitsuba_xml(load_scene(name), xml)
    try:
        img = np.array(mi.render(mi.load_file(str(xml), resx=12, resy=11, spp=2), spp=2))
    except Exception as exc:  # what Mitsuba says is the result
        res["scenes"][name] = {"error": str(exc)[-300:]}
        continue
    res["scenes"][name] = {"shape": list(img.shape), "finite": bool(np.isfinite(img).all()),
                           "mean": img.reshape(-1, img.shape[-1]).mean(0).tolist()}
if "error" not in res["scenes"]["calcite_box"]:
    img = np.array(mi.render(mi.load_file(str(out / "calcite_box.xml"), resx=64, resy=58,
                                          spp=64), spp=64, seed=1))
    res["calcite_box_mean"] = img.reshape(-1, 3).mean(0).tolist()
print(json.dumps(res))
