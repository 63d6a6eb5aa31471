"""Run in a subprocess by test_mitsuba_export.py (Mitsuba's variant is process-global).

Usage: python _mitsuba_check.py OUT_DIR
Exports (1) a top-down view of calcite_box's texture without the crystal and (2) the
isotropic twin calcite_box_glass at a tiny resolution, loads both with mi.load_file,
renders them with Mitsuba's own `path` integrator (scalar_rgb) and prints one JSON line:
the mean absolute difference between Mitsuba's top-down image and the texture projected
through the camera model by NumPy (independent of the exporter), and statistics of the
twin's image.
"""
import json
import re
import sys
from pathlib import Path

import numpy as np

import crystalbox  # noqa: F401  (sets up libLLVM before Mitsuba loads)
from crystalbox.paths import data_path
from crystalbox.scenes import load_scene, loads_scene
from crystalbox.scenes.mitsuba_export import to_mitsuba_xml

out = Path(sys.argv[1])
text = data_path("scenes", "calcite_box.toml").read_text()
top = re.sub(r"pose = \{ look_at.*", "pose = { look_at = { origin_mm = [5.0, -3.0, 119.0], "
             "target_mm = [5.0, -3.0, 0.0], up = [0.0, 1.0, 0.0] } }", text)
top = re.sub(r"\[\[crystals\]\].*?(?=\[camera\])", "", top, flags=re.S)
top = top.replace("resolution = [480, 435]", "resolution = [96, 87]")
scene_top = loads_scene(top, data_path("scenes", "top_view.toml"))
to_mitsuba_xml(scene_top, out / "top.xml")

twin = load_scene("calcite_box_glass")
warnings = to_mitsuba_xml(twin, out / "twin.xml")

import mitsuba as mi  # noqa: E402

mi.set_variant("scalar_rgb")
img = np.array(mi.render(mi.load_file(str(out / "top.xml")), spp=4))
cam = scene_top.camera.to_camera()
H, W = img.shape[:2]
jj, ii = np.meshgrid(np.arange(W), np.arange(H))  # pixel centres (OpenCV's integers)
o, d = cam.pixel_rays(jj, ii)
p = o + (-o[2] / d[..., 2])[..., None] * d
u, v = scene_top.texture.from_world(p)
expected = scene_top.texture.layout.sample(u, v)
# ignore pixels within half a pixel footprint of a cell edge (box filter mixes there)
s = scene_top.texture.layout.cell_mm
foot = 1.0 * abs(o[2]) / cam.fx
fu, fv = np.mod(u, s), np.mod(v, s)
clean = (np.minimum(fu, s - fu) > foot) & (np.minimum(fv, s - fv) > foot)
diff = float(np.abs(img - expected)[clean].mean())
mirrored = float(np.abs(img[:, ::-1] - expected)[clean].mean())

scene = mi.load_file(str(out / "twin.xml"), resx=64, resy=58, spp=4)
twin_img = np.array(mi.render(scene, spp=4))
print(json.dumps({"diff": diff, "mirrored": mirrored, "expected_mean": float(expected.mean()),
                  "twin_shape": list(twin_img.shape), "twin_mean": float(twin_img.mean()),
                  "twin_finite": bool(np.all(np.isfinite(twin_img))),
                  "warnings": warnings}))
