"""How well align solves a simulated box, per seed: rotation (deg), centre (relative to the
camera distance) and focal errors against the simulator's true camera, the reprojection
error, or the refusal.

``--case thick`` (the default): a thick-walled box seen from above, the cameras and scene of
tests/align/test_thick_walls.py (3 mm walls, 70 deg elevation, 600 x 400 unless
``--size``), through
``align_photo`` (RMS of all residuals).  ``--case walls``: the ideal box of
tests/align/test_align_acceptance.py (thin walls, random views of the whole box, 1200 x
800); ``--case texture``: the simulator's own camera, the texture alone (1200 x 800); both
through ``detect_and_solve`` (medians of the point and of all residuals, as that test and
docs/align.md's "Accuracy, measured" quote them).

``--draws K`` takes every seed's camera with K noise draws (the simulator's seed
``seed + 1000 k``, k = 0..K-1), and the calibration of align's reported 1-sigma is
printed: per draw the signed errors of the rotation vector (rx, ry, rz), the camera centre
(x, y, z) and the focal length over their reported 1-sigma, and at the end the fractions of
those |z| within 1 and 2 sigma (|N(0, 1)|: 68.3 % and 95.4 %) and their median (0.674).
``--independent`` reports the covariance as if every sample were independent (every
correlation factor 1: the plain Gauss-Newton ``sigma^2 (J^T J)^-1``), for comparison.

    .venv/bin/python scripts/align_thick_walls.py [--case thick|walls|texture]
        [--supersample N] [--seeds 0,1,2,3] [--size WxH] [--draws K] [--independent]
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
    from align_synth import errors, wide_sim_camera
    from test_thick_walls import H, W, _camera_from_above

    from crystalbox.align.api import align_photo
    from crystalbox.align.core import detect_and_solve
    from crystalbox.align.model import AlignModel
    from crystalbox.align.output import reprojection_stats
    from crystalbox.calibrate.photo import read_linear
    from crystalbox.calibrate.photo_scene import PhotoScene
    from crystalbox.calibrate.simulate import PhotoSettings, simulate_shots, write_shots
    from crystalbox.camera import Camera
    from crystalbox.errors import UserError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", choices=("thick", "walls", "texture"), default="thick")
    ap.add_argument("--supersample", type=int, default=None,
                    help="sub-pixel samples per axis (default 2 for thick, 3 otherwise: "
                         "what the tests use)")
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--thickness-mm", type=float, default=3.0)
    ap.add_argument("--size", default=None,
                    help="WIDTHxHEIGHT of the photo (default 600x400 for thick, 1200x800 "
                         "otherwise)")
    ap.add_argument("--draws", type=int, default=1,
                    help="noise draws per seed's camera (simulator seeds seed + 1000 k)")
    ap.add_argument("--independent", action="store_true",
                    help="1-sigma as if every sample were independent (for comparison)")
    a = ap.parse_args()
    import numpy as np
    if a.independent:
        import crystalbox.align.solve as S
        plain = S.correlated_covariance
        S.correlated_covariance = lambda J, tau, sigma: plain(J, np.ones(len(J)), sigma)
    zs = []
    thick = a.case == "thick"
    ss = a.supersample or (2 if thick else PhotoSettings().supersample)
    Wp, Hp = ((int(x) for x in a.size.lower().split("x")) if a.size else
              ((W, H) if thick else (1200, 800)))
    print(f"case {a.case}, {Wp}x{Hp}, supersample {ss}")
    print("seed  rotation_deg  centre_%  focal_%  " + ("rms_px" if thick else
                                                       "median_points_px  median_all_px")
          + "  1-sigma (rotation_deg centre_% focal_%)")
    runs = [(seed, seed + 1000 * k) for seed in (int(s) for s in a.seeds.split(","))
            for k in range(a.draws)]
    for seed, draw in runs:
        if thick:
            ps = replace(PhotoScene.default(Wp, Hp), wall_thickness_mm=a.thickness_mm)
            cam = _camera_from_above(ps.box_mm, seed, W=Wp, H=Hp)
            st = PhotoSettings(width=Wp, height=Hp, supersample=ss, defocus_px=1.0)
        else:
            ps = PhotoScene.default(Wp, Hp)
            cam, defocus = (wide_sim_camera(seed, Wp, Hp, ps.box_mm)
                            if a.case == "walls" else (None, 1.2))
            st = PhotoSettings(width=Wp, height=Hp, supersample=ss, defocus_px=defocus)
        shots = simulate_shots(ps, seed=draw, settings=st, camera=cam, shots=("bare",))
        with tempfile.TemporaryDirectory() as d:
            write_shots(shots, Path(d) / "shot")
            dng = Path(d) / "shot" / "bare.dng"
            try:
                if thick:
                    rec = align_photo(dng, AlignModel.from_photo_scene(ps),
                                      Path(d) / "pose.json")
                    solved = Camera.from_dict(rec["camera"])
                    std = rec["uncertainty_1sigma"]
                    tail = f"{rec['reprojection_px']['all']['rms']:6.3f}"
                else:
                    r = detect_and_solve(read_linear(dng, decode="full").rgb,
                                         AlignModel.from_photo_scene(ps))
                    solved, rs = r.camera, reprojection_stats(r)
                    std = r.solution.std
                    tail = f"{rs['points']['median']:16.3f}  {rs['all']['median']:13.3f}"
            except UserError as exc:
                print(f"{draw:4d}  refused: {exc.detail[:120]}")
                continue
        t = shots["camera"]
        e = errors(solved, t.R, t.centre, t.fx, ps.texture_center_world)
        dist = np.linalg.norm(t.centre - ps.texture_center_world)
        line = (f"{draw:4d}  {e['rot_deg']:12.4f}  {100 * e['pos_rel']:8.3f}  "
                f"{100 * e['f_rel']:7.3f}  {tail}  1-sigma {std.get('rotation_deg', np.nan):.4f}"
                f" {100 * np.linalg.norm(std.get('centre_mm', np.nan)) / dist:.3f}"
                f" {100 * std.get('f', np.nan) / t.fx:.3f}")
        if a.draws > 1:
            err = np.concatenate([solved.rvec - t.rvec, solved.centre - t.centre,
                                  [solved.fx - t.fx]])
            sig = np.concatenate([[std.get(k, np.nan) for k in ("rx", "ry", "rz")],
                                  std.get("centre_mm", [np.nan] * 3), [std.get("f", np.nan)]])
            z = err / sig
            zs.append(z)
            line += "  z(r, C, f) " + " ".join(f"{v:+5.2f}" for v in z)
        print(line, flush=True)
    if zs:
        az = np.abs(np.concatenate(zs))
        az = az[np.isfinite(az)]
        print(f"calibration over {len(zs)} draws, {len(az)} values |error| / reported 1-sigma: "
              f"within 1: {100 * np.mean(az <= 1):.0f} % (68.3), within 2: "
              f"{100 * np.mean(az <= 2):.0f} % (95.4), within 3: {100 * np.mean(az <= 3):.0f} %"
              f" (99.7), median {np.median(az):.2f} (0.674), max {az.max():.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
