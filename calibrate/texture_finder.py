"""Finding the printed texture in a photo: its outer quadrilateral and orientation.

One finder for every room that looks for the texture (calibrate's cell measurement, align's
pose), expressed over the texture's layout (:class:`crystalbox.scenes.texture.TextureLayout`,
its plane coordinates ``(u, v)`` in mm).  Candidates for the grey border's outer corners
come from three places:

- convex quadrilaterals among the contours of the photo thresholded at several levels
  (the grey border's outline against the floor or the black box);
- the outline of the region dense in edges (the coloured cells), mapped out to the outer
  corners, for a texture whose border runs out of the frame;
- when neither scores well, the lattice of cell corners grown from the middle (Shi &
  Tomasi corners, each further node predicted by a local homography), its extent matched
  to the grid's at every offset that fits -- a texture whose rows run out of the frame.

Each candidate is checked by rectifying the photo through it and scoring the grey ring's
uniformity and the cell grid's edges; a grid and its half-turn score alike, so the cell
colours decide among the best.

The sub-pixel corner locator the lattice uses (:func:`refine_corners`) is the
multi-channel gradient-orthogonality condition that OpenCV's ``cornerSubPix`` solves on one
channel (Foerstner & Guelch 1987): the corner ``q`` minimises
``sum_p sum_c (g_c(p) . (p - q))^2`` over a Gaussian window, i.e.
``q = (sum G_p)^-1 sum G_p p`` with ``G_p = sum_c g_c g_c^T``.
"""
from __future__ import annotations

import numpy as np

from ..scenes.texture import TextureLayout


# -- image preparation --------------------------------------------------------------------
def perceptual(image: np.ndarray) -> np.ndarray:
    """Float32 image (H, W, C) scaled by its 99.5th percentile and gamma 1/2.2, so dark
    cells and black walls are told apart by thresholds and gradients alike."""
    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    img = np.maximum(img, 0)
    hi = float(np.percentile(img.max(axis=2), 99.5))
    if not np.isfinite(hi) or hi <= 0:
        hi = 1.0
    return np.clip(img / hi, 0, 1.5) ** (1 / 2.2)


def linear(image: np.ndarray) -> np.ndarray:
    """Float32 image (H, W, C) scaled by its 99.5th percentile, still linear in radiance.

    Sub-pixel locations are measured on this one: blur is linear in radiance, so a blurred
    step stays symmetric about the edge here, while any tone curve (the gamma of
    :func:`perceptual`) would shift its apparent position towards the dark side."""
    img = np.asarray(image, np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    hi = float(np.percentile(np.maximum(img, 0).max(axis=2), 99.5))
    if not np.isfinite(hi) or hi <= 0:
        hi = 1.0
    return img / hi


def luminance(img: np.ndarray) -> np.ndarray:
    return img.mean(axis=2) if img.ndim == 3 else img


# -- the outer quadrilateral --------------------------------------------------------------
def _order_ccw(q: np.ndarray) -> np.ndarray:
    c = q.mean(0)
    a = np.arctan2(q[:, 1] - c[1], q[:, 0] - c[0])
    return q[np.argsort(a)]


def quad_candidates(gray: np.ndarray, min_area_frac: float = 0.01) -> list[np.ndarray]:
    """Convex quadrilaterals (4, 2) among the contours at several threshold levels."""
    import cv2
    H, W = gray.shape
    g8 = np.clip(gray * 255, 0, 255).astype(np.uint8)
    otsu, _ = cv2.threshold(g8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    levels = sorted({int(otsu), int(0.5 * otsu), int(0.75 * otsu), int(otsu + 0.5 * (255 - otsu)),
                     int(np.percentile(g8, 50)), int(np.percentile(g8, 80))})
    out: list[np.ndarray] = []
    kernel = np.ones((3, 3), np.uint8)
    for lev in levels:
        if lev <= 0 or lev >= 255:
            continue
        for inv in (False, True):
            b = (g8 > lev) if not inv else (g8 <= lev)
            b = cv2.morphologyEx(b.astype(np.uint8), cv2.MORPH_OPEN, kernel)
            contours, _ = cv2.findContours(b, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
            for c in contours:
                area = cv2.contourArea(c)
                if area < min_area_frac * H * W or area > 0.97 * H * W:
                    continue
                hull = cv2.convexHull(c)
                if cv2.contourArea(hull) > 1.15 * area:  # not convex enough to be the quad
                    continue
                peri = cv2.arcLength(hull, True)
                for eps in (0.01, 0.02, 0.04):
                    ap = cv2.approxPolyDP(hull, eps * peri, True)
                    if len(ap) == 4:
                        q = _order_ccw(ap.reshape(4, 2).astype(float))
                        # a quad touching the image frame is a cut-off region, not the texture
                        if (q[:, 0].min() > 1 and q[:, 1].min() > 1 and q[:, 0].max() < W - 2
                                and q[:, 1].max() < H - 2):
                            out.append(q)
                        break
    # de-duplicate
    uniq: list[np.ndarray] = []
    for q in out:
        if not any(np.abs(q - u).max() < 3 for u in uniq):
            uniq.append(q)
    return uniq


def _rectify(img: np.ndarray, layout: TextureLayout, Hst2px: np.ndarray, ppc: int) -> np.ndarray:
    """The texture rectified at ``ppc`` pixels per cell (rows t, columns s)."""
    import cv2
    c = layout.cell_mm
    Wt, Ht = layout.width_mm, layout.height_mm
    S = np.diag([c / ppc, c / ppc, 1.0])
    S[:2, 2] = 0.5 * c / ppc  # rectified pixel centres at (k + 1/2) / ppc cells
    M = Hst2px @ S
    size = (int(round(Wt / c * ppc)), int(round(Ht / c * ppc)))
    return cv2.warpPerspective(img, M, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def score_quad(img: np.ndarray, layout: TextureLayout, quad_px: np.ndarray, ppc: int = 8):
    """How much the photo through ``quad_px`` (texture.0..3) looks like the texture.

    Returns (score, rectified cell means (ny, nx, C)).  Score = grid-edge contrast ratio
    (gradient energy on the cell boundaries over that at the cell centres) divided by
    (1 + 10 x the grey ring's relative spread); a wrong quad or orientation scores low.
    """
    import cv2
    Hh = cv2.getPerspectiveTransform(layout.outer_corners_mm().astype(np.float32),
                                     quad_px.astype(np.float32))
    r = _rectify(img, layout, Hh, ppc)
    valid = _rectify(np.ones(img.shape[:2], np.float32), layout, Hh, ppc) > 0.999
    b, nx, ny = layout.border_cells, layout.cols, layout.rows
    lum = r.mean(axis=2) if r.ndim == 3 else r
    # grey ring, away from its edges
    m = ppc // 3
    ring = np.zeros(lum.shape, bool)
    ring[m:b * ppc - m, m:-m] = True
    ring[-b * ppc + m:-m, m:-m] = True
    ring[m:-m, m:b * ppc - m] = True
    ring[m:-m, -b * ppc + m:-m] = True
    vals = lum[ring & valid]
    spread = float(np.std(vals) / max(np.mean(vals), 1e-6)) if vals.size > 20 else 1.0
    # cell region gradient energy on boundaries vs centres
    cells = r[b * ppc:(b + ny) * ppc, b * ppc:(b + nx) * ppc]
    cl = cells.reshape(cells.shape[0], cells.shape[1], -1)
    vc = valid[b * ppc:(b + ny) * ppc, b * ppc:(b + nx) * ppc]
    if vc.mean() < 0.5:  # most of the grid would be outside the photo
        return 0.0, np.zeros((ny, nx, cl.shape[2]))
    gx = np.abs(np.diff(cl, axis=1)).sum(2) * (vc[:, 1:] & vc[:, :-1])
    gy = np.abs(np.diff(cl, axis=0)).sum(2) * (vc[1:] & vc[:-1])
    col = np.arange(gx.shape[1]) + 1
    on_x = (col % ppc == 0)
    row = np.arange(gy.shape[0]) + 1
    on_y = (row % ppc == 0)
    e_on = gx[:, on_x].mean() + gy[on_y, :].mean()
    e_off = gx[:, ~on_x].mean() + gy[~on_y, :].mean() + 1e-6
    grid = float(e_on / e_off)
    means = cl.reshape(ny, ppc, nx, ppc, -1)[:, 1:-1, :, 1:-1].mean(axis=(1, 3))
    return grid / (1 + 10 * spread), means


def find_texture_quad(img: np.ndarray, layout: TextureLayout, grad: np.ndarray | None = None,
                      *, by_colour: bool = True):
    """The outer quad (texture.0..3 in pixels, not yet sub-pixel), its score and the
    candidates worth trying, best first.

    Candidates: convex quadrilaterals among the thresholded photo's contours (the grey
    border's outline), the outline of the edge-dense cell region, and -- when neither
    scores well (the border runs out of the frame) -- the lattice of cell corners grown
    from the middle.  Each is tried in the 8 corner orderings and scored (:func:`score_quad`);
    among those within 10 % of the best, the cell colours decide with ``by_colour`` (normalised
    correlation of the rectified cell means with the layout's colours): a grid and its
    half-turn fit the corners equally well, only the colours tell them apart."""
    import cv2
    gray = luminance(img)
    cands = quad_candidates(gray)
    # the cell grid's own outline (the border may be cut off by the frame), mapped to the
    # outer corners through its homography
    outer = layout.outer_corners_mm().astype(np.float32)
    b = layout.border_mm
    Wt, Ht = layout.width_mm, layout.height_mm
    inner = np.array([[b, b], [Wt - b, b], [Wt - b, Ht - b], [b, Ht - b]], np.float32)
    for q in grid_region_candidates(img):
        for flip in (False, True):
            qq = q[::-1] if flip else q
            for k in range(4):
                o = np.roll(qq, -k, axis=0).astype(np.float32)
                Hq = cv2.getPerspectiveTransform(inner, o)
                cands.append(cv2.perspectiveTransform(outer[None], Hq)[0].astype(float))
    scored = []
    for q in cands:
        for flip in (False, True):
            qq = q[::-1] if flip else q
            for k in range(4):
                o = np.roll(qq, -k, axis=0)
                sc, means = score_quad(img, layout, o)
                scored.append((sc, o, means))
    if grad is not None and max((x[0] for x in scored), default=0.0) < 3.0:
        # no clear outline: the lattice of cell corners (the border may be out of frame)
        for o in lattice_quads(grad, layout):
            sc, means = score_quad(img, layout, o)
            scored.append((sc, o, means))
    if not scored:
        return None, 0.0, []
    scored.sort(key=lambda x: -x[0])
    best = scored[0][0]
    good = [x for x in scored if x[0] >= 0.9 * best]
    if by_colour and img.ndim == 3 and img.shape[2] == 3:
        ref = np.asarray(layout.colors, float)
        ref = ref ** (1 / 2.2)
        ref = (ref - ref.mean()) / (ref.std() + 1e-12)

        def corr(means):
            mm = (means - means.mean()) / (means.std() + 1e-12)
            return float((mm * ref).mean()) if mm.shape == ref.shape else -1.0
        good.sort(key=lambda x: -corr(x[2]))
    return good[0][1], good[0][0], [x[1] for x in good[:8]]


def grid_region_candidates(img: np.ndarray) -> list[np.ndarray]:
    """Quadrilaterals around the region dense in edges (the coloured cells), for a texture
    whose grey border runs out of the frame: the gradient energy, smoothed over about a
    cell, thresholded (Otsu), its largest blob's hull reduced to four corners and pulled in
    by the smoothing radius."""
    import cv2
    lum = luminance(img).astype(np.float32)
    g = np.hypot(cv2.Sobel(lum, cv2.CV_32F, 1, 0), cv2.Sobel(lum, cv2.CV_32F, 0, 1))
    H, W = lum.shape
    out = []
    for frac in (0.015, 0.03):
        sig = frac * max(H, W)
        e = cv2.GaussianBlur(g, (0, 0), sig)
        e8 = np.clip(255 * e / max(float(e.max()), 1e-12), 0, 255).astype(np.uint8)
        _, bw = cv2.threshold(e8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        n, lab, stats, _ = cv2.connectedComponentsWithStats(bw)
        if n < 2:
            continue
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[k, cv2.CC_STAT_AREA] < 0.01 * H * W:
            continue
        cnts, _ = cv2.findContours((lab == k).astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
        hull = cv2.convexHull(max(cnts, key=cv2.contourArea))
        peri = cv2.arcLength(hull, True)
        for eps in (0.02, 0.04, 0.06):
            ap = cv2.approxPolyDP(hull, eps * peri, True)
            if len(ap) == 4:
                q = _order_ccw(ap.reshape(4, 2).astype(float))
                c = q.mean(0)
                d = q - c
                q = c + d * (1 - 1.0 * sig / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1))
                out.append(q)
                break
    return out


# -- sub-pixel corners --------------------------------------------------------------------
_PLANES: dict = {}


def _planes(images: np.ndarray) -> list:
    """The channels of an (H, W, K) array as contiguous planes, split once per array (the
    samplers run many times over the same image)."""
    import weakref
    key = id(images)
    hit = _PLANES.get(key)
    if hit is not None and hit[0]() is images:
        return hit[1]
    planes = [np.ascontiguousarray(images[:, :, k]) for k in range(images.shape[2])]
    try:
        ref = weakref.ref(images, lambda _r, k=key: _PLANES.pop(k, None))
    except TypeError:
        return planes
    _PLANES[key] = (ref, planes)
    return planes


def sample_stack(images: np.ndarray, xy: np.ndarray, linear: bool = False) -> np.ndarray:
    """Sample a (H, W, K) float32 stack at points xy (..., 2) (bicubic, or bilinear)."""
    import cv2
    shp = xy.shape[:-1]
    flat = xy.reshape(-1, 2).astype(np.float32)
    n = len(flat)
    cols = 1024  # OpenCV's maps must stay below 32767 on each side
    rows = max(1, -(-n // cols))
    pad = np.zeros((rows * cols, 2), np.float32)
    pad[:n] = flat
    mx = pad[:, 0].reshape(rows, cols)
    my = pad[:, 1].reshape(rows, cols)
    chans = []
    for plane in _planes(images):
        chans.append(cv2.remap(plane, mx, my, cv2.INTER_LINEAR if linear else cv2.INTER_CUBIC,
                               borderMode=cv2.BORDER_REPLICATE).reshape(-1)[:n])
    return np.stack(chans, axis=-1).reshape(shp + (images.shape[2],))


def gradients(img: np.ndarray, sigma: float = 0.8) -> np.ndarray:
    """Per-channel gradients (H, W, 2C) after a light Gaussian smoothing."""
    import cv2
    out = []
    for c in range(img.shape[2]):
        ch = cv2.GaussianBlur(np.ascontiguousarray(img[:, :, c]), (0, 0), sigma)
        out.append(cv2.Sobel(ch, cv2.CV_32F, 1, 0, ksize=3) / 8)
        out.append(cv2.Sobel(ch, cv2.CV_32F, 0, 1, ksize=3) / 8)
    return np.stack(out, axis=-1)


def refine_corners(grad: np.ndarray, pts: np.ndarray, half: np.ndarray, iters: int = 8):
    """Multi-channel ``cornerSubPix`` (see the module docstring), vectorised over corners.

    ``half`` (N,) is each corner's window half-size in pixels.  Returns refined points
    (N, 2) and a strength (smallest eigenvalue of ``sum G_p``, per window sample)."""
    pts = np.asarray(pts, float).copy()
    half = np.asarray(half, float)
    n = 9
    g = np.linspace(-1, 1, 2 * n + 1)
    ox, oy = np.meshgrid(g, g)
    off = np.stack([ox.ravel(), oy.ravel()], axis=1)  # (P, 2) in units of half
    w = np.exp(-0.5 * (off ** 2).sum(1) / 0.5 ** 2)  # Gaussian window, sigma = half/2
    strength = np.zeros(len(pts))
    C = grad.shape[2] // 2
    for _ in range(iters):
        P = pts[:, None, :] + off[None, :, :] * half[:, None, None]  # (N, P, 2)
        gr = sample_stack(grad, P, linear=True).reshape(len(pts), -1, C, 2)  # (N, P, C, 2)
        G = np.einsum("npci,npcj->npij", gr, gr) * w[None, :, None, None]
        A = G.sum(1)
        b = np.einsum("npij,npj->ni", G, P)
        det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] ** 2
        ok = det > 1e-12
        inv = np.zeros_like(A)
        inv[ok, 0, 0] = A[ok, 1, 1] / det[ok]
        inv[ok, 1, 1] = A[ok, 0, 0] / det[ok]
        inv[ok, 0, 1] = inv[ok, 1, 0] = -A[ok, 0, 1] / det[ok]
        new = np.einsum("nij,nj->ni", inv, b)
        step = new - pts
        # never move more than half a window in one step
        lim = np.linalg.norm(step, axis=1) > half * 0.5
        step[lim] *= (half[lim] * 0.5 / np.linalg.norm(step[lim], axis=1))[:, None]
        pts[ok] += step[ok]
        tr = A[:, 0, 0] + A[:, 1, 1]
        strength = 0.5 * (tr - np.sqrt(np.maximum(tr ** 2 - 4 * det, 0))) / w.sum()
        if np.abs(step[ok]).max(initial=0) < 1e-3:
            break
    return pts, strength


# -- the cell lattice, for a texture whose outline is not all in the frame ----------------
def corner_candidates(grad: np.ndarray, max_n: int = 3000, rel: float = 0.005) -> np.ndarray:
    """Local maxima of the smallest eigenvalue of the multi-channel structure tensor
    (Shi & Tomasi 1994), smoothed over 1.5 px: (N, 2) pixels, strongest first."""
    import cv2
    gx, gy = grad[:, :, 0::2], grad[:, :, 1::2]
    a = cv2.GaussianBlur((gx * gx).sum(2), (0, 0), 1.5)
    b = cv2.GaussianBlur((gx * gy).sum(2), (0, 0), 1.5)
    c = cv2.GaussianBlur((gy * gy).sum(2), (0, 0), 1.5)
    lam = 0.5 * (a + c - np.sqrt((a - c) ** 2 + 4 * b * b))
    peak = (lam == cv2.dilate(lam, np.ones((7, 7), np.uint8))) & (lam > rel * lam.max())
    ys, xs = np.nonzero(peak)
    order = np.argsort(-lam[ys, xs])[:max_n]
    return np.stack([xs[order], ys[order]], axis=1).astype(float)


def grow_lattice(cands: np.ndarray, seed: int, grad: np.ndarray, shape) -> dict:
    """Grow a projective lattice of corners from candidate ``seed``: its nearest
    neighbour gives the first basis vector, the nearest one at more than 45 deg from it the
    second; every further node is predicted by a local homography through the nodes
    already found (within three steps) and taken from the candidates within a quarter of
    the local spacing.  Returns {(i, j): (u, v)}."""
    import cv2
    from scipy.spatial import cKDTree
    tree = cKDTree(cands)
    p0 = cands[seed]
    d, idx = tree.query(p0, k=9)
    vecs = cands[idx[1:]] - p0
    a = vecs[0]
    ang = np.abs(np.arctan2(vecs[:, 1], vecs[:, 0]) - np.arctan2(a[1], a[0]))
    ang = np.minimum(ang % np.pi, np.pi - ang % np.pi)
    sec = np.nonzero(ang > np.radians(45))[0]
    if not len(sec):
        return {}
    b = vecs[sec[0]]
    if min(np.linalg.norm(a), np.linalg.norm(b)) < 4:
        return {}
    nodes = {(0, 0): p0, (1, 0): p0 + a, (0, 1): p0 + b}
    _, st0 = refine_corners(grad, np.array([p0, p0 + a, p0 + b]),
                            np.full(3, 0.3 * min(np.linalg.norm(a), np.linalg.norm(b))))
    min_strength = 0.1 * float(np.median(st0))
    H, W = shape
    frontier = [(-1, 0), (0, -1), (1, 1), (2, 0), (0, 2), (1, -1), (-1, 1)]
    tried = set(frontier) | set(nodes)
    while frontier:
        nxt = []
        for (i, j) in frontier:
            near = [(k, v) for k, v in nodes.items() if abs(k[0] - i) <= 3 and abs(k[1] - j) <= 3]
            src = np.array([k for k, _ in near], np.float64)
            dst = np.array([v for _, v in near], np.float64)
            if len(near) < 3 or np.linalg.matrix_rank(src - src.mean(0), tol=1e-6) < 2:
                continue  # not yet predictable: wait for more neighbours
            if len(near) >= 8:
                Hm, _ = cv2.findHomography(src, dst, 0)
            else:
                A, _, _, _ = np.linalg.lstsq(np.c_[src, np.ones(len(src))], dst, rcond=None)
                Hm = np.vstack([A.T, [0, 0, 1]])
            if Hm is None:
                continue
            q3 = cv2.perspectiveTransform(np.array([[[i, j], [i + 1, j], [i, j + 1]]],
                                                   np.float64), Hm)[0]
            pr = q3[0]
            spacing = min(np.linalg.norm(q3[1] - pr), np.linalg.norm(q3[2] - pr))
            if not (0 <= pr[0] < W and 0 <= pr[1] < H):
                continue
            dd, k = tree.query(pr)
            found = None
            if dd < 0.25 * spacing:
                found = cands[k]
            else:  # no candidate there: refine a corner at the prediction itself
                q, strength = refine_corners(grad, pr[None], np.array([0.3 * spacing]))
                if np.linalg.norm(q[0] - pr) < 0.2 * spacing and strength[0] > min_strength:
                    found = q[0]
            if found is not None:
                nodes[(i, j)] = found
                for nb in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                    if nb not in tried:
                        tried.add(nb)
                        nxt.append(nb)
        frontier = nxt
    return nodes


def find_lattice(grad: np.ndarray) -> dict:
    """The largest lattice of cell corners grown from near the middle of the photo (five
    seeds tried): {(i, j): (u, v)}, empty when fewer than 12 corners were found."""
    H, W = grad.shape[:2]
    cands = corner_candidates(grad)
    if len(cands) < 12:
        return {}
    # seed: the candidate nearest the centroid of the strongest half
    cen = cands[: max(12, len(cands) // 2)].mean(0)
    seeds = np.argsort(np.linalg.norm(cands - cen, axis=1))[:5]
    best_nodes: dict = {}
    for sd in seeds:
        nodes = grow_lattice(cands, int(sd), grad, (H, W))
        if len(nodes) > len(best_nodes):
            best_nodes = nodes
    return best_nodes if len(best_nodes) >= 12 else {}


def lattice_extent(nodes: dict) -> tuple[int, int]:
    """(rows, columns) of cells spanned by a lattice of corners: steps along j and i."""
    if not nodes:
        return 0, 0
    ij = np.array(list(nodes.keys()))
    ei, ej = ij.max(0) - ij.min(0)
    return int(ej), int(ei)


def lattice_quads(grad: np.ndarray, layout: TextureLayout, nodes: dict | None = None) -> list[np.ndarray]:
    """Candidate outer quads (texture.0..3 in pixels) from the corner lattice (``nodes``, or
    :func:`find_lattice`): the lattice's extent is matched to the grid's (cols+1) x (rows+1)
    corners in every orientation and, where the lattice is cut by the frame, at every offset
    that fits."""
    import cv2
    best_nodes = find_lattice(grad) if nodes is None else nodes
    if len(best_nodes) < 12:
        return []
    ij = np.array(list(best_nodes.keys()), float)
    px = np.array(list(best_nodes.values()), float)
    Hl, _ = cv2.findHomography(ij, px, cv2.RANSAC, 2.0)
    if Hl is None:
        return []
    i0, j0 = ij.min(0)
    ei, ej = ij.max(0) - ij.min(0)  # extent in steps
    nx, ny = layout.cols, layout.rows
    c, bmm = layout.cell_mm, layout.border_mm
    out = []
    outer_st = layout.outer_corners_mm()
    # texture (u, v) -> grid step indices (s, t) = ((u - b)/c, (v - b)/c); lattice (i, j) is
    # one of the 8 symmetries of (s, t), offset
    for swap in (False, True):
        gi, gj = (ny, nx) if swap else (nx, ny)
        if ei > gi or ej > gj:
            continue
        for si in (1, -1):
            for sj in (1, -1):
                for oi in range(int(gi - ei) + 1):
                    for oj in range(int(gj - ej) + 1):
                        st = (outer_st - bmm) / c  # grid-step coordinates of the outer corners
                        s_, t_ = (st[:, 1], st[:, 0]) if swap else (st[:, 0], st[:, 1])
                        # visible s in [oi, oi + ei] -> i in [i0, i0 + ei], either way round
                        li = i0 + (s_ - oi) if si > 0 else i0 + ei - (s_ - oi)
                        lj = j0 + (t_ - oj) if sj > 0 else j0 + ej - (t_ - oj)
                        q = cv2.perspectiveTransform(np.stack([li, lj], 1)[None].astype(np.float64),
                                                     Hl)[0]
                        out.append(q)
    return out
