"""Pose and intrinsics from 2D-3D correspondences: PnP start, then joint refinement.

1. Start: for coplanar world points OpenCV's IPPE (Collins & Bartoli 2014, "Infinitesimal
   Plane-based Pose Estimation") gives the two poses a plane admits
   (``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE)``); the better one by reprojection error among
   those that put every point in front of the camera and the camera on the box's open side
   is kept.  Non-coplanar points use SQPnP (Terzakis & Lourakis 2020).  Without EXIF the
   focal length starts from the plane homography with the principal point at the image
   centre (Zhang 2000, "A flexible new technique for camera calibration", eqs. (3)-(4):
   ``h1^T w h2 = 0``, ``h1^T w h1 = h2^T w h2`` with ``w = K^-T K^-1``), else a 50 deg guess.
2. Refinement: minimise ``sum (r_i / sigma)^2`` over rotation vector, translation, focal
   length, principal point and radial distortion ``k1, k2`` with nlopt's LD_LBFGS, on a
   parameterisation scaled by the Jacobian's column norms (so every scaled parameter moves
   the image by about one pixel-norm per unit).  ``r`` holds the point reprojection
   residuals (pixels) and, for edge features (3D segments seen as image edges), the
   distance of each detected edge sample to the projected segment along its normal.
   Each edge is weighed by ``sigma / sigma_edge`` (its own robust scatter; never above
   1), so dark, noisy edges count as much as their precision deserves.
   Weak Gaussian priors keep unobservable parameters put (the principal point when all
   points are coplanar).  Gross outliers are rejected (residual above
   ``max(4 x 1.4826 MAD, 0.5 px)``) and the problem is solved again.
3. Uncertainty: the Gauss-Newton covariance, with each edge's samples counted once per
   independent footprint -- the sandwich covariance with every edge's residual
   autocorrelation along it (:func:`correlation_factors`, :func:`correlated_covariance`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..camera import Camera, intrinsic_matrix
from ..errors import UserError

#: the aligner's parameters: rotation vector, translation, one focal length (square pixels,
#: fx = fy = f), principal point, radial distortion k1, k2 (OpenCV's p1 = p2 = k3 = 0)
PARAM_NAMES = ("rx", "ry", "rz", "tx", "ty", "tz", "f", "cx", "cy", "k1", "k2")


def aligner_camera(f: float, cx: float, cy: float, width: int, height: int, k1: float = 0.0,
                   k2: float = 0.0, rotation=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)) -> Camera:
    """The camera the aligner solves (square pixels, radial distortion k1, k2); ``rotation``
    a rotation vector or matrix."""
    return Camera(width, height, intrinsic_matrix(f, f, cx, cy), (k1, k2, 0.0, 0.0, 0.0),
                  rotation, t)


def params(cam: Camera) -> np.ndarray:
    """The parameter vector of ``cam`` (the order of :data:`PARAM_NAMES`)."""
    return np.concatenate([cam.rvec, cam.t, [cam.fx, cam.cx, cam.cy, cam.dist[0], cam.dist[1]]])


def with_params(cam: Camera, p) -> Camera:
    """The aligner's camera of the image size of ``cam`` with parameters ``p``."""
    p = np.asarray(p, float)
    return aligner_camera(p[6], p[7], p[8], cam.width, cam.height, p[9], p[10], p[0:3], p[3:6])


def project_jacobian(cam: Camera, X: np.ndarray):
    """Pixels (N, 2) of world points ``X`` and their derivatives d(u, v)/d(params), shape
    (2N, 11), rows u0, v0, u1, ..., columns in the order of :data:`PARAM_NAMES` (from
    OpenCV's ``projectPoints``, with ``fx = fy = f``)."""
    q, Jo = cam.project(X, jacobian=True)
    # OpenCV's columns: rvec 3, tvec 3, fx, fy, cx, cy, k1, k2, p1, p2, k3
    out = np.empty((Jo.shape[0], len(PARAM_NAMES)))
    out[:, 0:6] = Jo[:, 0:6]
    out[:, 6] = Jo[:, 6] + Jo[:, 7]
    out[:, 7:9] = Jo[:, 8:10]
    out[:, 9:11] = Jo[:, 10:12]
    return q, out


@dataclass
class EdgeObservation:
    """Detected image samples ``pixels`` (M, 2) of the world segment ``a -> b``."""

    name: str
    a: np.ndarray
    b: np.ndarray
    pixels: np.ndarray
    #: where along ``a -> b`` (0..1) each sample was looked for, when known
    params: np.ndarray | None = None


@dataclass
class Solution:
    camera: Camera
    point_residuals: np.ndarray  # (N, 2) px, reprojected - detected
    point_inliers: np.ndarray  # (N,) bool
    edge_residuals: list = field(default_factory=list)  # per edge: (M,) px
    edge_inliers: list = field(default_factory=list)
    free: tuple = ()
    iterations: int = 0
    nlopt_result: int = 0
    #: 1-sigma uncertainties of the free parameters (and centre_mm, rotation_deg)
    std: dict = field(default_factory=dict)
    #: per edge, the variance factor of its correlated samples (:func:`correlation_factors`)
    edge_correlation: list = field(default_factory=list)


def is_coplanar(X: np.ndarray, rel_tol: float = 1e-6) -> bool:
    X = np.asarray(X, float)
    if len(X) < 4:
        return True
    s = np.linalg.svd(X - X.mean(0), compute_uv=False)
    return s[2] <= rel_tol * max(s[0], 1e-300)


def focal_from_homography(H: np.ndarray, cx: float, cy: float) -> float | None:
    """Focal length (px) from a plane-to-image homography with principal point ``(cx, cy)``
    and square pixels (Zhang 2000, eqs. (3)-(4)); None when the view is fronto-parallel
    or the constraints are inconsistent (negative f^2)."""
    T = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]])
    Hc = T @ np.asarray(H, float)
    h1, h2 = Hc[:, 0], Hc[:, 1]
    # w = diag(1/f^2, 1/f^2, 1): unknown a = 1/f^2
    # h1^T w h2 = a (h1x h2x + h1y h2y) + h1z h2z = 0
    # h1^T w h1 - h2^T w h2 = a (|h1xy|^2 - |h2xy|^2) + h1z^2 - h2z^2 = 0
    A = np.array([h1[0] * h2[0] + h1[1] * h2[1], h1[0] ** 2 + h1[1] ** 2 - h2[0] ** 2 - h2[1] ** 2])
    b = -np.array([h1[2] * h2[2], h1[2] ** 2 - h2[2] ** 2])
    denom = A @ A
    if denom <= 0:
        return None
    a = (A @ b) / denom
    if not np.isfinite(a) or a <= 0:
        return None
    return float(1 / np.sqrt(a))


def initial_pose(X: np.ndarray, px: np.ndarray, cam0: Camera, side_ok=None) -> Camera:
    """Pose by PnP for the intrinsics of ``cam0`` (see the module docstring)."""
    import cv2
    X = np.ascontiguousarray(np.asarray(X, float).reshape(-1, 3))
    px = np.ascontiguousarray(np.asarray(px, float).reshape(-1, 2))
    if len(X) < 4:
        raise UserError(f"too few points for a pose: {len(X)} found, at least 4 needed")
    candidates = []
    if is_coplanar(X):
        ok, rvecs, tvecs, errs = cv2.solvePnPGeneric(X, px, cam0.K, cam0.dist_coeffs,
                                                     flags=cv2.SOLVEPNP_IPPE)
    else:
        ok, rvecs, tvecs, errs = cv2.solvePnPGeneric(X, px, cam0.K, cam0.dist_coeffs,
                                                     flags=cv2.SOLVEPNP_SQPNP)
    for rv, tv in zip(rvecs, tvecs):
        cam = replace(cam0, R=rv.reshape(3), t=tv.reshape(3))
        front = cam.in_front(X).all()
        side = side_ok(cam.centre) if side_ok is not None else True
        err = np.sqrt(np.mean(np.sum((cam.project(X) - px) ** 2, axis=1)))
        candidates.append((not (front and side), err, cam))
    if not candidates:
        raise UserError("no camera pose explains the points (PnP found no solution)")
    candidates.sort(key=lambda c: (c[0], c[1]))
    bad, err, cam = candidates[0]
    if bad:
        raise UserError("no PnP solution puts the points in front of the camera with the camera "
                        "on the box's open side; check the point correspondences")
    return cam


def _edge_association(cam: Camera, edge: EdgeObservation, n_dense: int = 400):
    """3D points on the segment nearest (in the image) to each sample, and the image
    normals of the projected segment there."""
    s = np.linspace(0.0, 1.0, n_dense)
    P = edge.a[None, :] + s[:, None] * (edge.b - edge.a)[None, :]
    front = cam.in_front(P)
    P, s = P[front], s[front]
    q = cam.project(P)
    d2 = ((edge.pixels[:, None, :] - q[None, :, :]) ** 2).sum(-1)
    k = np.argmin(d2, axis=1)
    k0 = np.clip(k - 1, 0, len(s) - 1)
    k1 = np.clip(k + 1, 0, len(s) - 1)
    tangent = q[k1] - q[k0]
    tn = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = tangent / np.maximum(tn, 1e-12)
    # refine the parameter by projecting the sample onto the local chord
    ds = (s[k1] - s[k0])
    along = ((edge.pixels - q[k0]) * tangent).sum(1) / np.maximum(tn[:, 0], 1e-12)
    s_best = np.clip(s[k0] + along * ds, 0.0, 1.0)
    X = edge.a[None, :] + s_best[:, None] * (edge.b - edge.a)[None, :]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return X, normal


def residuals(cam: Camera, X: np.ndarray, px: np.ndarray, edges: list[EdgeObservation]):
    """Point residuals (N, 2) and, per edge, signed normal distances (M,) in pixels."""
    rp = cam.project(X) - px if len(X) else np.zeros((0, 2))
    re = []
    for e in edges:
        Xe, n = _edge_association(cam, e)
        re.append(((cam.project(Xe) - e.pixels) * n).sum(1))
    return rp, re


def correlation_factors(edge_residuals, edge_inliers, edges, *, min_samples: int = 20,
                        max_lag: int = 30) -> np.ndarray:
    """Per edge, ``tau = 1 + 2 sum_k rho_k``: the variance of a smooth function of its
    samples' noise over what independent samples would give (the integrated
    autocorrelation time of the residuals along the edge; Geyer 1992's initial positive
    sequence estimator, lags summed in pairs while their sum stays positive, at most
    ``max_lag``).

    Neighbouring samples share pixels -- a wall's profile is the mean of 7 parallel
    profiles a pixel apart, samples lie 2-3 px apart, interpolation and demosaicking spread
    each pixel further -- so ~150 samples along an edge carry the information of far fewer.
    The camera moves an edge's samples by a smooth function of the position along it, so
    the long-run (zero-frequency) variance is what matters.  Never below 1; an edge with
    fewer than ``min_samples`` inliers takes the median of the others (1 if none).
    """
    tau = np.full(len(edges), np.nan)
    for k, (r, m, e) in enumerate(zip(edge_residuals, edge_inliers, edges)):
        n = int(m.sum())
        if n < min_samples:
            continue
        order = np.argsort(e.params[m], kind="stable") if e.params is not None else slice(None)
        x = np.asarray(r, float)[m][order]
        x = x - x.mean()
        c0 = float(x @ x)
        if c0 <= 0:
            tau[k] = 1.0
            continue
        L = min(max_lag, n // 4)
        rho = np.array([1.0] + [float(x[:-j] @ x[j:]) / c0 for j in range(1, L + 1)])
        total = 0.0
        for j in range(0, L, 2):
            pair = rho[j] + rho[j + 1]
            if pair <= 0:
                break
            total += pair
        tau[k] = max(1.0, 2 * total - 1)
    good = np.isfinite(tau)
    tau[~good] = float(np.median(tau[good])) if good.any() else 1.0
    return tau


def correlated_covariance(J: np.ndarray, tau: np.ndarray, sigma: float) -> np.ndarray:
    """Covariance of the least-squares estimate with Jacobian ``J`` (weighted residual
    rows) when the noise of row ``i`` is shared with its neighbours, variance factor
    ``tau[i]`` (:func:`correlation_factors`; 1 for independent rows and the priors).

    The fit's weights ignore the correlation, so the estimate's covariance is the sandwich
    ``sigma^2 A^-1 (J^T diag(tau) J) A^-1`` with ``A = J^T J``: the normal matrix counts
    every row once, the noise that a family's rows share counts tau times.
    """
    A = J.T @ J
    B = J.T @ (np.asarray(tau, float)[:, None] * J)
    Ai = np.linalg.inv(A)
    return sigma ** 2 * Ai @ B @ Ai


def refine(cam0: Camera, X: np.ndarray, px: np.ndarray, edges: list[EdgeObservation] | None = None,
           *, free: tuple[str, ...] = PARAM_NAMES, priors: dict | None = None,
           reject: bool = True, outer: int = 4, max_eval: int = 2000,
           point_correlation: float = 1.0) -> Solution:
    """Joint refinement by reprojection error with nlopt LD_LBFGS (see module docstring).

    ``priors`` maps a parameter name to ``(mean, sigma)``; sigma in that parameter's units,
    weighed against the data's robust noise level.  ``point_correlation`` (a number or one
    per point): how many points share each of the measurements a point is made of (2 for
    grid-line intersections whose line fits reach one cell either side: every sample
    serves two corners along its line); it inflates the points' part of the covariance,
    not the fit.
    """
    import nlopt

    X = np.asarray(X, float).reshape(-1, 3)
    px = np.asarray(px, float).reshape(-1, 2)
    edges = list(edges or [])
    priors = dict(priors or {})
    free_idx = np.array([PARAM_NAMES.index(n) for n in free], int)
    pt_in = np.ones(len(X), bool)
    ed_in = [np.ones(len(e.pixels), bool) for e in edges]
    cam = cam0
    sigma = 1.0
    edge_w = np.ones(len(edges))  # per-edge weight sigma / sigma_edge
    result = 0
    n_iter = 0
    for it in range(outer):
        # fix edge associations for this round
        assoc = [_edge_association(cam, e) for e in edges]
        Xp = X[pt_in]
        pxp = px[pt_in]
        Xe = [a[0][m] for a, m in zip(assoc, ed_in)]
        ne = [a[1][m] for a, m in zip(assoc, ed_in)]
        pe = [e.pixels[m] for e, m in zip(edges, ed_in)]
        we = [np.full(int(m.sum()), w) for m, w in zip(ed_in, edge_w)]
        we_all = np.concatenate(we) if we else np.zeros(0)
        Xe_all = np.concatenate(Xe) if Xe else np.zeros((0, 3))
        ne_all = np.concatenate(ne) if ne else np.zeros((0, 2))
        pe_all = np.concatenate(pe) if pe else np.zeros((0, 2))
        p0 = params(cam)
        prior_idx = [(PARAM_NAMES.index(k), m, s) for k, (m, s) in priors.items()]

        def full_res_jac(p):
            c = with_params(cam, p)
            parts, jacs = [], []
            if len(Xp):
                q, J = project_jacobian(c, Xp)
                parts.append((q - pxp).reshape(-1))
                jacs.append(J)
            if len(Xe_all):
                q, J = project_jacobian(c, Xe_all)
                J = J.reshape(-1, 2, J.shape[1])
                parts.append(((q - pe_all) * ne_all).sum(1) * we_all)
                jacs.append((J * ne_all[:, :, None]).sum(1) * we_all[:, None])
            for k, m, s in prior_idx:
                w = sigma / s
                parts.append(np.array([(p[k] - m) * w]))
                row = np.zeros((1, len(p)))
                row[0, k] = w
                jacs.append(row)
            return np.concatenate(parts), np.concatenate(jacs, axis=0)

        r0, J0 = full_res_jac(p0)
        scale = np.linalg.norm(J0[:, free_idx], axis=0)
        scale = np.where(scale > 0, scale, 1.0)

        def to_p(x):
            p = p0.copy()
            p[free_idx] = p0[free_idx] + x / scale
            return p

        best = {"f": np.inf, "x": np.zeros(len(free_idx))}

        def objective(x, grad):
            r, J = full_res_jac(to_p(x))
            if grad.size > 0:
                grad[:] = 2 * (J[:, free_idx].T @ r) / scale
            val = float(r @ r)
            if val < best["f"]:
                best["f"], best["x"] = val, np.array(x, float)
            return val

        x = np.zeros(len(free_idx))
        for attempt in range(3):
            f_before = best["f"]
            opt = nlopt.opt(nlopt.LD_LBFGS, len(free_idx))
            opt.set_min_objective(objective)
            opt.set_ftol_rel(1e-15)
            opt.set_xtol_abs(1e-9)
            opt.set_maxeval(max_eval)
            try:
                x = opt.optimize(np.asarray(x, float))
                result = opt.last_optimize_result()
                n_iter += opt.get_numevals()
                break
            except Exception:  # noqa: BLE001 -- nlopt's SWIG errors (runtime_error, roundoff)
                # L-BFGS's line search can give up (at the noise floor of the cost, or on a
                # poor curvature estimate): restart from the best point evaluated so far
                n_iter += opt.get_numevals()
                x = best["x"]
                result = nlopt.ROUNDOFF_LIMITED
                if best["f"] >= f_before * (1 - 1e-9):  # no progress since the last try
                    break
        if best["f"] < float("inf") and objective(np.asarray(x), np.zeros(0)) > best["f"]:
            x = best["x"]
        cam = with_params(cam, to_p(np.asarray(x)))
        # robust noise level and outlier rejection
        rp, re = residuals(cam, X, px, edges)
        all_r = np.concatenate([np.linalg.norm(rp, axis=1)[pt_in] / np.sqrt(2)]
                               + [np.abs(r)[m] for r, m in zip(re, ed_in)])
        if len(all_r):
            mad = 1.4826 * np.median(np.abs(all_r))
            sigma = max(mad, 1e-3)
        # each edge weighed by its own robust scatter (dark, noisy edges count less), never
        # above the common weight
        for k, (r, m) in enumerate(zip(re, ed_in)):
            if m.sum() >= 5:
                se = 1.4826 * np.median(np.abs(r[m] - np.median(r[m])))
                edge_w[k] = min(1.0, sigma / max(se, 1e-6))
        if reject and it < outer - 1:
            thr = max(4 * sigma, 0.5)
            new_pt = np.linalg.norm(rp, axis=1) / np.sqrt(2) <= thr
            # samples against their own edge's scatter (sigma / weight)
            new_ed = [np.abs(r) <= max(4 * sigma / w, 0.5) for r, w in zip(re, edge_w)]
            # an edge whose samples sit off the model consistently (a shading gradient,
            # a wrong association) is dropped whole
            for k, r in enumerate(re):
                if len(r) and np.median(np.abs(r)) > max(3 * sigma, 0.3):
                    new_ed[k] = np.zeros(len(r), bool)
            changed = (new_pt != pt_in).any() or any((a != b).any() for a, b in zip(new_ed, ed_in))
            pt_in, ed_in = new_pt, new_ed
            if not changed and it >= 1:
                break
    rp, re = residuals(cam, X, px, edges)
    # 1-sigma uncertainties of the free parameters at the solution (the last round's
    # inliers, weights and priors): the Gauss-Newton covariance sigma^2 (J^T J)^-1 made
    # honest for correlated samples (see correlated_covariance)
    std: dict = {}
    tau = correlation_factors(re, ed_in, edges)
    try:
        _, Jf = full_res_jac(params(cam))
        Jf = Jf[:, free_idx]
        pt_tau = np.broadcast_to(np.asarray(point_correlation, float), (len(X),))[pt_in]
        rows = np.concatenate([np.repeat(pt_tau, 2)] + [np.full(int(m.sum()), t)
                                                          for m, t in zip(ed_in, tau)])
        rows = np.concatenate([rows, np.ones(len(Jf) - len(rows))])  # the priors
        cov = correlated_covariance(Jf, rows, sigma)
        for k, i in enumerate(free_idx):
            std[PARAM_NAMES[i]] = float(np.sqrt(max(cov[k, k], 0.0)))
        # the camera centre C = -R^T t, propagated through a numerical Jacobian
        p = params(cam)
        Jc = np.zeros((3, len(free_idx)))
        for k, i in enumerate(free_idx):
            h = 1e-6 * max(1.0, abs(p[i]))
            dp = np.zeros_like(p)
            dp[i] = h
            Jc[:, k] = (with_params(cam, p + dp).centre - with_params(cam, p - dp).centre) / (2 * h)
        std["centre_mm"] = np.sqrt(np.clip(np.diag(Jc @ cov @ Jc.T), 0, None)).tolist()
        rot = [k for k, i in enumerate(free_idx) if i < 3]
        if rot:
            std["rotation_deg"] = float(np.degrees(np.sqrt(np.trace(cov[np.ix_(rot, rot)]))))
        std["residual_sigma_px"] = float(sigma)
    except (np.linalg.LinAlgError, ValueError, NameError):
        std = {}
    return Solution(camera=cam, point_residuals=rp, point_inliers=pt_in, edge_residuals=re,
                    edge_inliers=ed_in, free=tuple(free), iterations=n_iter, nlopt_result=result,
                    std=std, edge_correlation=[float(t) for t in tau])
