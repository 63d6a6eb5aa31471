"""``crystalbox align``: camera pose and intrinsics from a photo of the box."""
from __future__ import annotations

import argparse

EPILOG = """\
what it finds, without help: the texture's grey border and every cell-grid corner (as
intersections of sub-pixel edge fits), and the silhouettes of the box walls (their top
edges and free vertical edges) where they show against what lies beyond the box.

--points FILE (JSON), to give or correct points by hand:
  {"points": [
     {"name": "box.011", "pixel": [812.4, 95.0]},
     {"name": "grid.3.4", "pixel": [640.2, 388.7]},
     {"world_mm": [10.0, 20.0, 5.0], "pixel": [500.0, 300.0], "name": "crystal tip"}],
   "replace_detected": false}
  pixel: OpenCV pixels of the full-resolution photo (centre of the top-left pixel = 0, 0;
  u right, v down).  name: grid.R.C (cell corner of row line R, column line C),
  texture.K (outer border corner K = 0..3, layout order), box.XYZ (box corner; X, Y, Z
  each 0 = low end, 1 = high end of that world axis); its world position comes from the
  scene and it replaces a detected point of that name.  world_mm: any point, in the
  scene's world frame (mm).  replace_detected: true = use only these points (>= 4).

outputs: POSE (-o), POSE with .overlay.png (the projected model over the photo) and
.camera.toml (the [camera] table for the scene file).  pose.json holds OpenCV K, dist
(k1, k2, 0, 0, 0), R, t_mm (X_cam = R X_world + t), the camera centre, the reprojection
error (median, RMS, max), every point and edge used, the input hashes and the settings.
See docs/align.md.

walls with a thickness: the scene's box.wall_thickness_mm (inner size, walls grown
outward) makes align look for both edges of each wall's top strip.  Box edges the solved
camera does not explain (a strip the model lacks, a wall the box does not have) are refused
with the reason; then set box.wall_thickness_mm, or use --no-box-edges or --points.

example:
  crystalbox align photos/bare.dng --scene calibration/scene.toml -o pose.json

exit status: 0 aligned; 2 bad input, features not found, too few points, an RMS
reprojection error above --max-reprojection-px, or box edges that disagree with the fit
(the overlay of what was found is written beside, as POSE.overlay.failed.png; an earlier
good pose, camera TOML and overlay are left as they were)."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "align", help="solve the camera (pose, focal length, principal point, distortion) "
                      "from a photo of the box",
        description="Find the box's texture grid and walls in PHOTO, solve the camera by PnP "
                    "and refine pose, focal length, principal point and radial distortion "
                    "(k1, k2) by reprojection error (nlopt).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("photo", metavar="PHOTO",
                   help="RAW/DNG (linear decode by rawpy), linear 16-bit TIFF, PNG/JPEG "
                        "(sRGB) or EXR")
    p.add_argument("--scene", required=True, metavar="SCENE",
                   help="scene file (or bundled scene name): box size and texture layout")
    p.add_argument("-o", "--output", required=True, metavar="POSE",
                   help="pose.json to write")
    p.add_argument("--points", metavar="FILE", help="hand-given points (JSON, see below)")
    p.add_argument("--photometric", action="store_true",
                   help="refine further by rendering the bare scene and minimising the image "
                        "difference (nlopt LN_BOBYQA, small images)")
    p.add_argument("--max-reprojection-px", type=float, default=None, metavar="PX",
                   help="fail when the RMS reprojection error of the inliers exceeds PX "
                        "(default 0.5: good fits measure 0.06-0.3 px; 1.0 for hand-given "
                        "points alone)")
    p.add_argument("--walls", default="left,right,back", metavar="LIST",
                   help="walls the photographed box has, comma-separated from left (x min), "
                        "right (x max), front (y min), back (y max); default left,right,back")
    p.add_argument("--focal-px", type=float, metavar="F",
                   help="starting focal length in pixels (overrides EXIF)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing POSE and its camera TOML and overlay (otherwise "
                        "they are refused before any work and left as they are)")
    p.add_argument("--no-box-edges", action="store_true",
                   help="use the floor texture only (not the wall silhouettes)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..errors import UserError
    from .api import align_photo, load_model
    from .core import AlignOptions

    if args.max_reprojection_px is not None and not (args.max_reprojection_px > 0):
        raise UserError("expected a number > 0", field="--max-reprojection-px")
    if args.focal_px is not None and not (args.focal_px > 0):
        raise UserError("expected a focal length > 0 (pixels)", field="--focal-px")
    from ..paths import prepare_output

    prepare_output(args.output, force=args.force)
    walls = [w.strip() for w in args.walls.split(",") if w.strip()]
    model, scene_path, scene_sha = load_model(args.scene, walls)
    rec = align_photo(args.photo, model, args.output, scene_path=scene_path,
                      scene_sha256=scene_sha, points_file=args.points,
                      photometric=args.photometric,
                      max_reprojection_px=args.max_reprojection_px, focal_px=args.focal_px,
                      opts=AlignOptions(use_box_edges=not args.no_box_edges))
    cam = rec["camera"]
    st = rec["reprojection_px"]["all"]
    print(f"aligned {args.photo}: f = {cam['K'][0][0]:.2f} px, principal point "
          f"({cam['K'][0][2]:.2f}, {cam['K'][1][2]:.2f}), k1 = {cam['dist'][0]:.5f}, "
          f"k2 = {cam['dist'][1]:.5f}")
    print(f"camera centre {['%.2f' % x for x in cam['center_mm']]} mm; reprojection median "
          f"{st['median']:.3f} px, RMS {st['rms']:.3f} px, max {st['max']:.3f} px over "
          f"{st['n']} features")
    for n in rec["notes"][1:]:
        print(f"  note: {n}")
    print(f"wrote {args.output}, {rec['outputs']['camera_toml']}, {rec['outputs']['overlay_png']}")
    return 0
