"""The alignment pipeline: photo + scene geometry (+ hand-given points) -> camera.

Stages (each feeds the next; see :mod:`.features` and :mod:`.solve`):

1. find the texture's outer quadrilateral and its orientation;
2. predict the cell-grid corners through the plane homography, refine them (multi-channel
   ``cornerSubPix``), fit the homography again (RANSAC) and start the focal length from it
   (Zhang 2000) unless EXIF gave one;
3. pose by IPPE (both plane solutions tried; the one with the camera above the floor on
   the box's open side and the smaller reprojection error is kept);
4. refine pose, focal length and ``k1`` on the corners;
5. sample every model edge (grid lines, the border's sides, the box edges) across its
   predicted image curve, refine everything together, sample again closer, refine again.

Free parameters: pose, ``f``, ``k1``, ``k2`` always; the principal point is free with a
weak prior at the image centre (sigma: 2 % of the image width), which non-coplanar
features (the walls' silhouettes, hand-given points off the floor) determine.  With all
features on the floor plane only the lens distortion pattern tells where the principal
point is -- well across the tilt axis, often poorly along it: a coordinate whose 1-sigma
exceeds ``pp_hold_std_px`` (2 px) is then held at the image centre.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..camera import Camera
from ..calibrate import texture_finder as TF
from .model import AlignModel
from . import features as F
from . import solve as S


@dataclass
class AlignOptions:
    use_box_edges: bool = True
    #: which box edges to look for (see AlignModel.box_edges): silhouettes by default
    box_edge_kinds: tuple = ("top", "free")
    pp_prior_frac: float = 0.02
    #: when every feature lies on the floor, a principal-point coordinate whose 1-sigma
    #: exceeds pp_hold_std_px is held at the centre with this sigma (fraction of W)
    planar_pp_sigma_frac: float | None = 0.001
    pp_hold_std_px: float = 2.0
    k2_prior: float = 0.25
    f_prior_frac: float | None = None  # relative sigma of an EXIF focal length prior
    fov_guess_deg: float = 50.0


@dataclass
class AlignResult:
    camera: Camera
    solution: S.Solution
    detection: F.Detection
    point_names: list
    world: np.ndarray
    pixels: np.ndarray
    notes: list = field(default_factory=list)
    coplanar: bool = True
    manual_names: set = field(default_factory=set)
    focal_source: str = "none"


def _grid_arrays(model: AlignModel):
    names, world, st = [], [], []
    G = model.grid_st()
    Xw = model.texture_to_world(G)
    for j in range(G.shape[0]):
        for i in range(G.shape[1]):
            names.append(f"grid.{j}.{i}")
            world.append(Xw[j, i])
            st.append(G[j, i])
    return names, np.array(world), np.array(st)


def _free_and_priors(cam: Camera, opts: AlignOptions, f_exif: float | None, stage: str):
    W, H = cam.width, cam.height
    pri = {"cx": ((W - 1) / 2, opts.pp_prior_frac * W), "cy": ((H - 1) / 2, opts.pp_prior_frac * W),
           "k2": (0.0, opts.k2_prior)}
    if f_exif is not None and opts.f_prior_frac:
        pri["f"] = (f_exif, opts.f_prior_frac * f_exif)
    if stage == "corners":
        free = ("rx", "ry", "rz", "tx", "ty", "tz", "f", "k1")
        pri = {k: v for k, v in pri.items() if k in free}
    else:
        free = S.PARAM_NAMES
    return free, pri


def _inside(pts, margin, W, H):
    m = np.asarray(margin, float)
    return (pts[:, 0] > m) & (pts[:, 1] > m) & (pts[:, 0] < W - 1 - m) & (pts[:, 1] < H - 1 - m)


def _texture_start(img, lin, grad, noise, model, f_guess, f_is_exif, det, f_source="given"):
    """Stages 1-3: the outline, the grid corners, a homography, a focal length, a pose.
    Returns (camera, corners (N, 2), good (N,)) or None."""
    import cv2
    names, Xg, STg = _grid_arrays(model)
    Hh, Ww = img.shape[:2]
    cx0, cy0 = (Ww - 1) / 2, (Hh - 1) / 2
    from_scene = f_source.startswith("the scene")
    quad, qscore, alternatives = TF.find_texture_quad(img, model.layout, grad,
                                                      by_colour=model.cell_rgb is not None)
    det.score = qscore
    if quad is None or qscore <= 1.5:
        det.notes.append("texture outline not found" if quad is None else
                         f"texture outline unclear (score {qscore:.2f} <= 1.5)")
        if quad is not None:
            det.quad = quad
        return None
    det.quad = quad
    trials = []
    for q in alternatives:
        H0 = cv2.getPerspectiveTransform(model.outer_st().astype(np.float32), q.astype(np.float32))
        pred, half, size = F.grid_corner_half_window(model, H0)
        ref, strength = TF.refine_corners(grad, pred, half)
        good = (np.linalg.norm(ref - pred, axis=1) < 0.35 * size) & (strength > 25 * noise ** 2)
        good &= _inside(pred, half, Ww, Hh)
        if good.sum() < 8:
            continue
        Hr, _ = cv2.findHomography(STg[good], ref[good], cv2.RANSAC, 1.0)
        if Hr is None:
            continue
        # once more, predicted through the refined homography
        pred2, half2, size2 = F.grid_corner_half_window(model, Hr)
        ref2, strength2 = TF.refine_corners(grad, pred2, half2)
        good2 = (np.linalg.norm(ref2 - pred2, axis=1) < 0.25 * size2) & (
            strength2 > 25 * noise ** 2) & _inside(pred2, half2, Ww, Hh)
        if good2.sum() < 8:
            continue
        Hr2, _ = cv2.findHomography(STg[good2], ref2[good2], cv2.RANSAC, 1.0)
        Hr2 = Hr2 if Hr2 is not None else Hr
        f0, src = f_guess, f_source
        if not f_is_exif and not from_scene:
            fz = S.focal_from_homography(Hr2 @ np.linalg.inv(model.texture_plane_homography()),
                                         cx0, cy0)
            if fz is not None and 0.2 * Ww < fz < 20 * Ww:
                f0, src = fz, "plane homography (Zhang 2000)"
        cam0 = S.aligner_camera(f0, cx0, cy0, Ww, Hh)
        try:
            c = S.initial_pose(Xg[good2], ref2[good2], cam0, model.camera_side_ok)
        except UserError:
            continue
        err = np.median(np.linalg.norm(c.project(Xg[good2]) - ref2[good2], axis=1))
        trials.append((err, c, ref2, good2, Hr2, q, src))
        if err < 0.5:  # candidates come best first (grid score, then cell colours)
            break
    if not trials:
        det.notes.append("texture outline found but its cell grid was not (or no pose puts "
                         "the camera above the floor on the box's open side)")
        return None
    # the first (preferred) candidate that fits about as well as the best: a grid and its
    # 180-degree turn fit equally; only the cell colours (the candidates' order) tell them
    best = min(t[0] for t in trials)
    err, cam, ref, good, Hbest, q, src = next(t for t in trials if t[0] <= 1.5 * best + 0.05)
    det.quad, det.homography = q, Hbest
    det.notes.append(f"texture found: outline score {qscore:.2f}, {int(good.sum())} of "
                     f"{len(good)} grid corners; start f = {cam.fx:.1f} px from {src}")
    return cam, ref, good


def detect_and_solve(image: np.ndarray, model: AlignModel, *, f_guess: float | None = None,
                     f_is_exif: bool = False, f_source: str = "none", manual: list | None = None,
                     detect: bool = True, opts: AlignOptions | None = None) -> AlignResult:
    """Find the features in ``image`` (linear RGB or grey, any scale) and solve the camera.

    ``f_guess``: starting focal length (px), with ``f_is_exif`` when it came from EXIF (else
    the plane homography gives the start when it can).  ``manual``: list of
    ``(name or None, world (3,), pixel (2,))`` given by hand; a named point replaces the
    detected one of that name.  ``detect=False`` uses the hand-given points only.
    Raises :class:`UserError` (the partial :class:`F.Detection` attached as
    ``.detection``) when too little is found.
    """
    opts = opts or AlignOptions()
    img = TF.perceptual(image)  # for finding things
    lin = TF.linear(image)  # for locating them
    Hh, Ww = img.shape[:2]
    noise = F.estimate_noise(lin)
    det = F.Detection()
    det.notes.append(f"noise (fraction of the 99.5th percentile, per channel): {noise:.4g}")
    manual = list(manual or [])
    man_names = {m[0] for m in manual if m[0]}
    man_world = np.array([m[1] for m in manual], float).reshape(-1, 3)
    man_px = np.array([m[2] for m in manual], float).reshape(-1, 2)
    man_label = [m[0] or f"manual.{k}" for k, m in enumerate(manual)]
    names, Xg, STg = _grid_arrays(model)
    cx0, cy0 = (Ww - 1) / 2, (Hh - 1) / 2
    if f_guess is None:
        f_guess = (Ww / 2) / np.tan(np.radians(opts.fov_guess_deg) / 2)
        f_source = f"guess ({opts.fov_guess_deg:g} deg horizontal field)"
    grad = TF.gradients(lin) if detect else None

    def fail(msg):
        err = UserError(msg)
        err.detection = det
        raise err

    start = _texture_start(img, lin, grad, noise, model, f_guess, f_is_exif, det,
                           f_source) if detect else None
    if start is not None:
        cam, ref, good = start
        if "plane homography" in det.notes[-1]:
            f_source = "plane homography (Zhang 2000)"
    else:
        if len(manual) < 4:
            fail("the texture and its cell grid were not found in the photo ("
                 + "; ".join(det.notes[1:]) + "); give at least 4 points with --points"
                 if detect else f"too few points: {len(manual)} given, at least 4 needed")
        cam0 = S.aligner_camera(f_guess, cx0, cy0, Ww, Hh)
        cam = S.initial_pose(man_world, man_px, cam0, model.camera_side_ok)
        ref = np.zeros((len(names), 2))
        good = np.zeros(len(names), bool)
        det.notes.append(f"pose started from {len(manual)} hand-given points")

    def points_now(ref, good):
        keep = [k for k in range(len(names)) if good[k] and names[k] not in man_names]
        nm = [names[k] for k in keep] + man_label
        Xw = np.concatenate([Xg[keep], man_world])
        px = np.concatenate([ref[keep].reshape(-1, 2), man_px])
        return nm, Xw, px

    f_exif = f_guess if f_is_exif else None
    nm, Xw, px = points_now(ref, good)
    free, pri = _free_and_priors(cam, opts, f_exif, "corners")
    if not detect and len(Xw) < 8:
        free = free[:7]  # pose and f only: too few points for distortion
    sol = S.refine(cam, Xw, px, free=free, priors=pri)
    cam = sol.camera
    edges: list = []
    use_edges: list = []
    pt_corr = 1.0
    if detect:
        # edges: wide reach first, then closer as the camera improves.  The box edges are
        # searched widely at first: the floor-only start can put them pixels away.
        cell_px = 20.0
        if det.homography is not None:
            _, _, size = F.grid_corner_half_window(model, det.homography)
            cell_px = float(np.percentile(size, 10))
        r0 = float(np.clip(0.35 * cell_px, 2.5, 8.0))
        rounds = ((r0, 25.0), (3.0, 8.0), (3.0, 3.0))
        for rnd, (reach, box_reach) in enumerate(rounds):
            edges = F.detect_edges(lin, model, cam, reach_px=reach, noise=noise,
                                   include_box=opts.use_box_edges, box_reach_px=box_reach,
                                   box_kinds=opts.box_edge_kinds)
            if det.homography is not None:
                # gradient-orthogonality corners, predicted through the camera (the first
                # round's points; kept for the record)
                pred = cam.project(Xg)
                _, half, size = F.grid_corner_half_window(model, det.homography)
                ref, strength = TF.refine_corners(grad, pred, half)
                good = (np.linalg.norm(ref - pred, axis=1) < 0.25 * size) & (
                    strength > 25 * noise ** 2)
                good &= (pred[:, 0] > 0) & (pred[:, 0] < Ww - 1) & (pred[:, 1] > 0) & (
                    pred[:, 1] < Hh - 1)
            if rnd == 0:
                nm, Xw, px = points_now(ref, good)
                use_edges = edges
            else:
                # later rounds: the corners as grid-line intersections (unbiased by blur)
                lc = F.corners_from_edges(model, edges)
                keep = [k for k, n in enumerate(names) if n in lc and n not in man_names]
                nm = [names[k] for k in keep] + man_label
                Xw = np.concatenate([Xg[keep], man_world])
                px = np.concatenate([np.array([lc[names[k]] for k in keep]).reshape(-1, 2),
                                     man_px])
                use_edges = [e for e in edges if not e.name.startswith("gridline.")]
                # a line corner's two line fits reach one cell either side: every grid-line
                # sample serves two corners along its line (the points' covariance counts
                # them so, see solve.refine)
                pt_corr = np.concatenate([np.full(len(keep), 2.0), np.ones(len(man_label))])
                if len(keep) < 8:  # too few line corners: every edge sample instead
                    use_edges = edges
            if len(Xw) + sum(len(e.pixels) for e in use_edges) < 12:
                fail(f"too few features found: {len(Xw)} points and "
                     f"{sum(len(e.pixels) for e in use_edges)} edge samples")
            # the wide first search may catch a wrong edge: the principal point and k2 stay
            # put until the edges have been found again from a better camera
            free, pri = _free_and_priors(cam, opts, f_exif, "corners" if rnd == 0 else "all")
            sol = S.refine(cam, Xw, px, use_edges, free=free, priors=pri,
                           point_correlation=pt_corr)
            cam = sol.camera
    allX = np.concatenate([Xw] + [np.stack([e.a, e.b]) for e in use_edges]) if use_edges else Xw
    coplanar = S.is_coplanar(allX, 1e-3)
    held = []
    if coplanar and opts.planar_pp_sigma_frac is not None:
        # one view of a plane does not fix the principal point: only the distortion pattern
        # does, for the coordinate across the tilt axis (measured 1-sigma 0.1-0.3 px) but
        # often not along it (5-6 px on the simulator's default view, where it then drifted
        # up to 12 px): a coordinate the data leave looser than pp_hold_std_px is held at
        # the image centre
        held = [c for c in ("cx", "cy") if sol.std.get(c, np.inf) > opts.pp_hold_std_px]
        if held:
            free, pri = _free_and_priors(cam, opts, f_exif, "all")
            centre = {"cx": (Ww - 1) / 2, "cy": (Hh - 1) / 2}
            for c in held:
                pri[c] = (centre[c], opts.planar_pp_sigma_frac * Ww)
            sol = S.refine(cam, Xw, px, use_edges, free=free, priors=pri,
                           point_correlation=pt_corr)
            cam = sol.camera
    det.edges = use_edges
    det.points = {n: p for n, p in zip(nm, px)}
    res = AlignResult(camera=cam, solution=sol, detection=det, point_names=nm, world=Xw,
                      pixels=px, notes=det.notes, coplanar=coplanar,
                      manual_names=set(man_label), focal_source=f_source)
    if coplanar:
        res.notes.append("all features used lie on the floor plane" + (
            f": principal point {' and '.join(held)} held at the image centre (not "
            "determined by this planar view)" if held else
            "; the distortion pattern determined the principal point"))
    sf = sol.std.get("f")
    if sf is not None and sf > 0.005 * cam.fx:
        res.notes.append(f"the focal length is poorly determined by this view: +-{100 * sf / cam.fx:.1f} % "
                         "(1 sigma); a view closer to face-on to the floor couples it with the "
                         "distance -- give it with --focal-px or EXIF, or tilt the camera more")
    return res



def inconsistent_box_edges(res: AlignResult, model: AlignModel, min_samples: int = 20,
                           min_offset_px: float = 0.5, min_scatter_px: float = 0.6,
                           k_sigma: float = 5.0) -> list:
    """Box edges found in the photo that the solved camera does not explain.

    Over each wall edge with at least ``min_samples`` samples (inliers or not) of a wall
    the camera sees from inside: its median offset from the projected edge above
    ``max(min_offset_px, k_sigma sigma)``, or its robust scatter (1.4826 MAD) above
    ``max(min_scatter_px, (k_sigma - 1) sigma)``, ``sigma`` the fit's robust residual.
    Noise gives a median near 0 and a scatter near the edge's own noise (0.1-0.4 px
    measured on the simulator's dark walls); an edge the model puts between two real
    edges -- the two sides of a wall's top strip, when the model lacks the wall's
    thickness -- sits off by a pixel or catches either side (a scatter of a pixel). A wall
    seen from outside is left out: its outer face is not modelled. Returns
    ``[(name, median_px, scatter_px, samples)]``."""
    sigma = float(res.solution.std.get("residual_sigma_px", 0.0) or 0.0)
    (x0, y0, _), (x1, y1, _) = model.box_min, model.box_max
    cx, cy, _ = res.camera.centre
    inside = {"x0": cx > x0, "x1": cx < x1, "y0": cy > y0, "y1": cy < y1}
    out = []
    for e, r in zip(res.detection.edges, res.solution.edge_residuals):
        if not e.name.startswith("wall.") or len(r) < min_samples \
                or not inside[e.name.split(".")[1]]:
            continue
        med = float(np.median(r))
        scatter = float(1.4826 * np.median(np.abs(r - med)))
        if abs(med) > max(min_offset_px, k_sigma * sigma) \
                or scatter > max(min_scatter_px, (k_sigma - 1) * sigma):
            out.append((e.name, med, scatter, len(r)))
    return out
