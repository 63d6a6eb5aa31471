"""``crystalbox demo``: the whole pipeline on bundled data.

1. the demo scene: ``data/scenes/calcite_box.toml`` with a taller box (360 mm) and an
   OpenCV camera inside it, 330 mm above the floor, that frames the whole texture (so every
   cell is measured and recoloured; calcite_box's own camera sees only part of it);
2. simulated photos (:mod:`crystalbox.calibrate.simulate`): white sheet, bare texture and
   the crystal shot rendered by the crystal tracer (:mod:`crystalbox.calibrate.crystal_shot`),
   the real crystal carrying a twin plane the virtual one lacks (by default);
3. ``calibrate`` (white + bare) -> texture.exr and the calibrated scene;
4. ``align`` on the bare-texture shot (same tripod and settings as the crystal shot);
5. ``compare`` the crystal shot with the calibrated scene's render -> report.html.
"""
from __future__ import annotations

import re
import time
from pathlib import Path

from ..calibrate.crystal_shot import DEFAULT_DEFECT

CAMERA = """[camera]
kind = "opencv"
resolution = [1200, 800]
fx = 1700.0
fy = 1700.0
cx = 599.5
cy = 399.5
pose = { look_at = { origin_mm = [0.0, -70.0, 330.0], target_mm = [0.0, 4.0, 0.0], up = [0.0, 0.0, 1.0] } }

"""

def demo_scene_text() -> str:
    from ..paths import data_path

    text = data_path("scenes", "calcite_box.toml").read_text()
    text = re.sub(r"\[camera\].*?(?=\[render\])", CAMERA, text, flags=re.S)
    text = text.replace("size_mm = [200.0, 160.0, 120.0]", "size_mm = [200.0, 160.0, 360.0]")
    text = text.replace('name = "calcite_box"', 'name = "calcite_box_demo"')
    # turned half a turn about z so that the faces leaning towards the camera (side-3,
    # side-2) face it
    text = text.replace("position_mm = [0.0, 0.0, 0.01]",
                        'position_mm = [0.0, 0.0, 0.01]\nrotate = [{ axis = [0.0, 0.0, 1.0], angle_deg = 180.0 }]')
    return ("# crystalbox demo: calcite_box with a taller box and a camera inside it that sees "
            "the whole texture\n" + text)


def run_demo(out_dir, *, quick: bool = False, defect: dict | None = DEFAULT_DEFECT,
             seed: int = 3, spp: int | None = None, progress: bool = True) -> dict:
    """Run the pipeline (module doc) into ``out_dir``; returns the compare record."""
    from ..align.api import align_photo, load_model
    from ..calibrate.core import calibrate, write_calibration
    from ..calibrate.crystal_shot import make_crystal_radiance
    from ..calibrate.photo_scene import photo_scene_from
    from ..calibrate.simulate import PhotoSettings, simulate_shots, write_shots
    from .core import compare

    t_all = time.perf_counter()

    def say(s):
        if progress:
            print(f"[{time.perf_counter() - t_all:6.1f} s] {s}", flush=True)

    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    scene = out / "scene.toml"
    scene.write_text(demo_scene_text())
    w, h = (800, 540) if quick else (1200, 800)
    st = PhotoSettings(width=w, height=h, supersample=2 if quick else 3)
    n_spp = spp or (16 if quick else 36)
    say(f"1/5 simulating the photos ({w}x{h}; crystal shot by the tracer, {n_spp} spp per "
        f"channel{', twin plane ' + str(defect['angle_deg']) + ' deg' if defect else ''})")
    rec: dict = {}
    photo_scene = photo_scene_from(scene, width=w, height=h)
    hook = make_crystal_radiance(photo_scene.scene, st, spp=n_spp, defect=defect,
                                 progress=progress, record=rec)
    shots = simulate_shots(photo_scene, seed=seed, settings=st, crystal_radiance=hook)
    shots["truth"]["crystal_shot_render"] = rec
    photos = out / "photos"
    write_shots(shots, photos, scene_file=str(scene))
    say("2/5 calibrating (white sheet + bare texture)")
    res = calibrate(photos / "white.dng", photos / "bare.dng", photo_scene)
    cal_dir = write_calibration(res, out / "calibration", force=True)
    say("3/5 aligning the camera on the bare-texture shot")
    model, spath, ssha = load_model(cal_dir / "scene.toml")
    arec = align_photo(photos / "bare.dng", model, out / "pose.json", scene_path=spath,
                       scene_sha256=ssha)
    say(f"    reprojection RMS {arec['reprojection_px']['all']['rms']:.3f} px")
    say("4/5 rendering the calibrated scene and 5/5 comparing")
    record = compare(photos / "crystal.dng", cal_dir / "scene.toml", out / "compare",
                     pose_path=out / "pose.json", calibration=cal_dir, spp=4 * n_spp,
                     progress=progress, title="crystalbox demo: calcite rhomb, photo vs render")
    say(f"done: {record['summary']}")
    say(f"report: {out / 'compare' / 'report.html'}")
    return record
