"""Finding the scene's known features in a photo, to sub-pixel precision, without help.

The features (see :mod:`crystalbox.align.model` for their names and world coordinates):

- the texture's outer border and orientation: the texture finder shared with calibrate
  (:mod:`crystalbox.calibrate.texture_finder`);
- the cell-grid corners: predicted through the plane homography (later through the
  solved camera) and refined by the finder's multi-channel ``cornerSubPix``
  (:func:`crystalbox.calibrate.texture_finder.refine_corners`);
- edges: every grid line, the border's outer sides and the box's edges, sampled along
  their predicted image curves by profiles across them; an edge sample is the peak of
  ``e(d) = sum_c (dI_c/dd)^2`` along the profile, located to sub-pixel precision by a
  parabola through ``log e`` at the three samples about the maximum (exact for a Gaussian
  blur of a step).  A symmetric blur (defocus) leaves a straight edge's location
  unbiased, which a blurred L- or T-junction is not; the solver therefore fits the edge
  samples as point-to-curve distances and uses the corners mainly to start.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..calibrate.texture_finder import sample_stack
from ..camera import Camera
from .model import AlignModel
from .solve import EdgeObservation


@dataclass
class Detection:
    """What was found: named points (pixels), edge samples, the outer quad, notes."""

    points: dict = field(default_factory=dict)  # name -> (u, v)
    edges: list = field(default_factory=list)  # EdgeObservation
    quad: np.ndarray | None = None  # (4, 2) px of texture.0..3
    homography: np.ndarray | None = None  # texture mm -> px
    notes: list = field(default_factory=list)
    score: float = 0.0


# -- edge samples -------------------------------------------------------------------------
def sample_edges(img: np.ndarray, centres: np.ndarray, normals: np.ndarray, reach: np.ndarray,
                 *, half_width: float = 4.0, step: float = 0.5, noise: float | None = None,
                 ramp: bool = False, strip: int = 0):
    """Sub-pixel edge positions along profiles ``centre + d normal``.

    Two steps.  Search: the largest ``sum_c (dI_c/dd)^2`` for ``|d| <= reach`` (pixel
    steps, lightly smoothed) gives the edge to about a pixel.  Locate: on a profile of
    half-width ``w = half_width`` centred there, the normalised profile
    ``p(d) = (I(d) - I_lo) / (I_hi - I_lo)`` (plateaus ``I_lo, I_hi`` from the outer
    quarters) has ``integral_{-w}^{w} p dd = w - d_edge`` for any blur symmetric about
    the edge (the area, or first-moment, edge locator; Tabatabai & Mitchell 1984 use the
    same moment-preservation idea), so ``d_edge = w - integral p``; linear in the image,
    hence free of the ripple that peak-fitting an interpolated derivative has.  Channels
    are combined weighted by contrast squared; the locate step runs twice, recentred.
    With ``ramp`` each plateau is a fitted line (a shading ramp, as on a wall lit at a
    grazing angle), removed on its own side of the edge before the area is taken.  With
    ``strip = k`` every profile is the mean of ``2k + 1`` parallel profiles one pixel apart
    along the edge (dark, noisy edges).

    Returns (positions (N, 2), ok (N,)); ``ok`` needs the contrast
    ``sqrt(sum_c (I_hi - I_lo)^2)`` above 6 x the plateaus' own spread (local noise, and
    any texture there) and above 3 x ``noise`` (the global per-channel std).
    """
    centres = np.asarray(centres, float)
    normals = np.asarray(normals, float)
    N = len(centres)
    reach = np.broadcast_to(np.asarray(reach, float), (N,))
    # search
    L = int(np.ceil(reach.max()))
    d = np.arange(-L, L + 1, 0.5)
    P = centres[:, None, :] + d[None, :, None] * normals[:, None, :]
    v = sample_stack(img, P, linear=True)
    dv = np.diff(v, axis=1)
    e = (dv ** 2).sum(-1)
    e = 0.25 * e[:, :-2] + 0.5 * e[:, 1:-1] + 0.25 * e[:, 2:]
    dm = 0.5 * (d[1:] + d[:-1])[1:-1]
    e = np.where(np.abs(dm)[None, :] <= reach[:, None], e, -1)
    off = dm[np.argmax(e, axis=1)]
    ok = np.abs(off) < reach - 0.5
    # locate (area method), twice
    w = float(half_width)
    dd = np.arange(-w, w + 1e-9, step)
    q = max(1, int(round(0.25 * len(dd))))
    trap = np.full(len(dd), step)
    trap[0] = trap[-1] = step / 2
    contrast = np.zeros(N)
    spread = np.zeros(N)
    tangents = np.stack([normals[:, 1], -normals[:, 0]], axis=1)
    along = np.arange(-strip, strip + 1, dtype=float)
    for _ in range(2):
        P = ((centres + off[:, None] * normals)[:, None, None, :]
             + dd[None, :, None, None] * normals[:, None, None, :]
             + along[None, None, :, None] * tangents[:, None, None, :])
        v = sample_stack(img, P, linear=True).mean(axis=2)  # (N, D, C)
        lo = v[:, :q].mean(1)
        hi = v[:, -q:].mean(1)
        if ramp:
            # plateaus as lines I ~ m + s d (a wall lit at a grazing angle is a ramp): the
            # step is measured against the lines extended to the edge
            dl, dh = dd[:q], dd[-q:]
            s_lo = ((v[:, :q] - lo[:, None]) * (dl - dl.mean())[None, :, None]).sum(1) / (
                ((dl - dl.mean()) ** 2).sum())
            s_hi = ((v[:, -q:] - hi[:, None]) * (dh - dh.mean())[None, :, None]).sum(1) / (
                ((dh - dh.mean()) ** 2).sum())
            lo_line = lo[:, None] + s_lo[:, None] * (dd - dl.mean())[None, :, None]
            hi_line = hi[:, None] + s_hi[:, None] * (dd - dh.mean())[None, :, None]
            base = np.where(dd[None, :, None] < 0, lo_line, hi_line) - np.where(
                dd[None, :, None] < 0, lo[:, None], hi[:, None])
            v = v - base  # the ramps removed, plateaus flat at lo and hi
        c = hi - lo  # (N, C)
        wc = c ** 2
        num = ((v - lo[:, None, :]) * trap[None, :, None]).sum(1)  # integral of I - lo
        # per channel: d_edge = w - integral(I - lo)/(hi - lo); weighted by contrast^2
        with np.errstate(divide="ignore", invalid="ignore"):
            de = (wc * w - num * c).sum(1) / wc.sum(1)
        de = np.where(np.isfinite(de), de, 0.0)
        off = off + np.clip(de, -w / 2, w / 2)
        contrast = np.sqrt(wc.sum(1))
        # local noise: the plateaus' spread about their means
        spread = np.sqrt(0.5 * (((v[:, :q] - lo[:, None]) ** 2).mean((1, 2))
                                + ((v[:, -q:] - hi[:, None]) ** 2).mean((1, 2))) * v.shape[2])
    ok &= np.abs(off) < reach
    # an edge must stand out of the local noise, and of the global noise where that is lower
    ok &= contrast > 6 * spread
    if noise is not None:
        ok &= contrast > 3 * noise
    return centres + off[:, None] * normals, ok


def estimate_noise(img: np.ndarray) -> float:
    """Robust per-channel noise std from the median absolute Laplacian-like residual."""
    r = img[1:-1, 1:-1] - 0.25 * (img[:-2, 1:-1] + img[2:, 1:-1] + img[1:-1, :-2] + img[1:-1, 2:])
    return float(1.4826 * np.median(np.abs(r)) / np.sqrt(1.25))


def model_segments(model: AlignModel, include_box: bool = True, box_kinds=("top", "free")):
    """World segments to look for as edges: (name, a, b, sample fractions, kind)."""
    segs = []
    g = model.texture_to_world(model.grid_st())  # (ny+1, nx+1, 3)
    nyp, nxp = g.shape[:2]
    fr_cell = np.array([0.3, 0.5, 0.7])
    for i in range(nxp):
        f = ((np.arange(nyp - 1)[:, None] + fr_cell[None, :]) / (nyp - 1)).ravel()
        segs.append((f"gridline.c{i}", g[0, i], g[-1, i], f, "grid"))
    for j in range(nyp):
        f = ((np.arange(nxp - 1)[:, None] + fr_cell[None, :]) / (nxp - 1)).ravel()
        segs.append((f"gridline.r{j}", g[j, 0], g[j, -1], f, "grid"))
    n_b = 6 * (max(model.cells) + 2 * model.border_cells)
    fb = np.linspace(0.04, 0.96, n_b)
    for name, a, b in model.texture_edges():
        segs.append((name, a, b, fb, "border"))
    if include_box:
        for name, a, b in model.box_edges(kinds=box_kinds):
            wall, kind = name.split(".")[1:3]
            t = model.wall_thickness.get(wall, 0.0)
            if kind == "outer_top":
                continue  # found with its strip's inner edge
            if kind == "top" and t > 0:
                # a strip: its ends, where it meets the neighbouring walls' strips, are left
                # out (there a profile across it crosses the other strip)
                m = min(0.2, max(0.02, 4 * t / np.linalg.norm(b - a)))
                segs.append((name, a, b, np.linspace(m, 1 - m, 150), "strip"))
            else:
                segs.append((name, a, b, np.linspace(0.02, 0.98, 150), "box"))
    return segs


def detect_edges(img: np.ndarray, model: AlignModel, cam: Camera, *, reach_px: float,
                 noise: float, include_box: bool = True, box_reach_px: float | None = None,
                 box_kinds=("top", "free")):
    """Edge samples of every model segment, predicted through ``cam``."""
    edges = []
    W, H = cam.width, cam.height
    # a wall seen from outside is kept: the real box's walls are opaque (black paper,
    # section 4.3.2), so their tops are silhouettes from either side; where a photo's wall
    # is not there (the simulator's one-sided walls), the samples find no consistent edge
    # and the solver's per-edge rejection drops them
    for name, a, b, fr, kind in model_segments(model, include_box, box_kinds):
        P = a[None, :] + fr[:, None] * (b - a)[None, :]
        front = cam.in_front(P)
        if front.sum() < 3:
            continue
        P, fr = P[front], fr[front]
        q = cam.project(P)
        eps = 1e-3 * np.linalg.norm(b - a)
        q2 = cam.project(P + eps * (b - a) / np.linalg.norm(b - a))
        t = q2 - q
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
        n = np.stack([-t[:, 1], t[:, 0]], axis=1)
        reach = box_reach_px if (kind in ("box", "strip") and box_reach_px) else reach_px
        inside = (q[:, 0] > reach + 2) & (q[:, 0] < W - reach - 3) & (q[:, 1] > reach + 2) & (q[:, 1] < H - reach - 3)
        if kind == "strip":
            edges += _strip_edges(img, model, cam, name, P[inside], fr[inside], q[inside],
                                  reach, noise)
            continue
        if inside.sum() < 3:
            continue
        q, n, fr = q[inside], n[inside], fr[inside]
        box = kind == "box"
        pos, ok = sample_edges(img, q, n, reach, noise=noise, ramp=box, strip=3 if box else 0)
        if ok.sum() >= 3:
            edges.append(EdgeObservation(name=name, a=a, b=b, pixels=pos[ok], params=fr[ok]))
    return edges


def _strip_edges(img, model: AlignModel, cam: Camera, name: str, P, fr, q, reach, noise):
    """The inner and outer edge samples of a thick wall's top strip (:mod:`.strips`), whose
    inner edge ``name`` is sampled at world points ``P`` (fractions ``fr``, pixels ``q``)."""
    from .strips import sample_strips

    wall, _, k = name.split(".")[1:4]
    a, b = next((a, b) for n_, a, b in model.box_edges(kinds=("top",)) if n_ == name)
    oa, ob = model.outer_top_edge(wall, a, b)
    across = 0 if wall in ("x0", "x1") else 1
    Po = P.copy()
    Po[:, across] = oa[across]
    front = cam.in_front(Po)
    P, fr, q, Po = P[front], fr[front], q[front], Po[front]
    if len(P) < 3:
        return []
    qo = cam.project(Po)
    W, H = cam.width, cam.height
    inside = (qo[:, 0] > reach + 2) & (qo[:, 0] < W - reach - 3) & (qo[:, 1] > reach + 2) & (
        qo[:, 1] < H - reach - 3)
    if inside.sum() < 3:
        return []
    pin, pout, ok = sample_strips(img, q[inside], qo[inside], reach, noise=noise)
    if ok.sum() < 3:
        return []
    L = ob - oa
    fo = ((Po[inside][ok] - oa) @ L) / (L @ L)
    return [EdgeObservation(name=name, a=a, b=b, pixels=pin[ok], params=fr[inside][ok]),
            EdgeObservation(name=f"wall.{wall}.outer_top.{k}", a=oa, b=ob, pixels=pout[ok],
                            params=fo)]


def _fit_line(pts: np.ndarray):
    """Total-least-squares line through pts: (point, unit direction, rms distance)."""
    c = pts.mean(0)
    u, s, vt = np.linalg.svd(pts - c, full_matrices=False)
    rms = s[-1] / np.sqrt(len(pts)) if len(s) > 1 else np.inf
    return c, vt[0], rms


def corners_from_edges(model: AlignModel, edges: list, max_rms: float = 0.5) -> dict:
    """Grid corners as intersections of the two grid lines through them, each line fitted
    (total least squares) to its edge samples within one cell of the corner -- a local
    straight-line fit, unbiased under symmetric blur like the edge samples themselves,
    unlike a blurred junction's gradient-orthogonality corner.  Returns name -> (u, v)."""
    nx, ny = model.cells
    by_name = {e.name: e for e in edges if e.params is not None}
    out = {}
    for i in range(nx + 1):
        ei = by_name.get(f"gridline.c{i}")
        if ei is None:
            continue
        for j in range(ny + 1):
            ej = by_name.get(f"gridline.r{j}")
            if ej is None:
                continue
            si = np.abs(ei.params * ny - j) <= 1.0
            sj = np.abs(ej.params * nx - i) <= 1.0
            if si.sum() < 3 or sj.sum() < 3:
                continue
            c1, d1, r1 = _fit_line(ei.pixels[si])
            c2, d2, r2 = _fit_line(ej.pixels[sj])
            if r1 > max_rms or r2 > max_rms:
                continue
            A = np.array([d1, -d2]).T
            if abs(np.linalg.det(A)) < 0.2:  # lines nearly parallel in the image
                continue
            t = np.linalg.solve(A, c2 - c1)
            out[f"grid.{j}.{i}"] = c1 + t[0] * d1
    return out


def grid_corner_half_window(model: AlignModel, Hst2px: np.ndarray) -> np.ndarray:
    """Per grid corner, 0.3 x the local cell size in pixels (min over directions)."""
    import cv2
    st = model.grid_st().reshape(-1, 2)
    c = model.cell_mm
    base = cv2.perspectiveTransform(st[None].astype(np.float64), Hst2px)[0]
    du = cv2.perspectiveTransform((st + [c, 0])[None].astype(np.float64), Hst2px)[0] - base
    dv = cv2.perspectiveTransform((st + [0, c])[None].astype(np.float64), Hst2px)[0] - base
    size = np.minimum(np.linalg.norm(du, axis=1), np.linalg.norm(dv, axis=1))
    return base, np.clip(0.3 * size, 2.0, 20.0), size

