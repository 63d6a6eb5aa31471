"""How well align solves a thick-walled box seen from above, per seed: rotation (deg), centre
(relative to the camera distance) and focal errors against the simulator's true camera, the
RMS reprojection error, or the refusal. The cameras and scene are the ones of
tests/align/test_thick_walls.py (3 mm walls, 70 deg elevation, 600 x 400).

    .venv/bin/python scripts/align_thick_walls.py [--supersample N] [--seeds 0,1,2,3]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "align"))


def main() -> int:
    import crystalbox  # noqa: F401  (libLLVM before drjit)
    from align_synth import errors
    from test_thick_walls import H, W, _camera_from_above

    from crystalbox.align.api import align_photo
    from crystalbox.align.model import AlignModel
    from crystalbox.calibrate.photo_scene import PhotoScene
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
    from crystalbox.camera import Camera
    from crystalbox.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--supersample", type=int, default=2)
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--thickness-mm", type=float, default=3.0)
    a = ap.parse_args()
    print("seed  rotation_deg  centre_%  focal_%  rms_px")
    for seed in (int(s) for s in a.seeds.split(",")):
        ps = replace(PhotoScene.default(W, H), wall_thickness_mm=a.thickness_mm)
        st = PhotoSettings(width=W, height=H, supersample=a.supersample, defocus_px=1.0)
        shots = simulate_shots(ps, seed=seed, settings=st,
                               camera=_camera_from_above(ps.box_mm, seed), shots=("bare",))
        with tempfile.TemporaryDirectory() as d:
            write_shots(shots, Path(d) / "shot")
            try:
                rec = align_photo(Path(d) / "shot" / "bare.dng", AlignModel.from_photo_scene(ps),
                                  Path(d) / "pose.json")
            except UserError as exc:
                print(f"{seed:4d}  refused: {exc.detail[:120]}")
                continue
        t = shots["camera"]
        e = errors(Camera.from_dict(rec["camera"]), t.R, t.centre, t.fx, ps.texture_center_world)
        print(f"{seed:4d}  {e['rot_deg']:12.4f}  {100 * e['pos_rel']:8.3f}  "
              f"{100 * e['f_rel']:7.3f}  {rec['reprojection_px']['all']['rms']:6.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
