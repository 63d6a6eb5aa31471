"""Regions of the image from the scene's geometry, projected through the solved camera.

Every pixel's camera ray (OpenCV pinhole, undistorted: ``d = R^T K^-1 (u, v, 1)``,
pixel centres at integers) is intersected with every convex crystal by slab clipping
(Kay & Kajiya 1986 generalised to half-spaces ``n_i . x <= d_i``): the ray enters at
``t_in = max_{n_i . d < 0} (d_i - n_i . C) / (n_i . d)`` and leaves at ``t_out = min`` over
the planes it leaves by; it hits when ``t_in < t_out`` and ``t_out > 0``. The entry plane
is the face the camera sees (the front-most visible face per pixel, across crystals by
the smallest ``t_in``). Pixels whose ray reaches the textured floor (``z = 0`` inside the
texture) without meeting a crystal are the *uncovered texture*; a margin around the
crystals' silhouettes is taken out of it (registration residuals, defocus).
"""
from __future__ import annotations

import numpy as np

#: label of pixels that are neither texture nor crystal
OTHER = 0
#: label of the uncovered texture
TEXTURE = 1
#: crystal faces are FACE0 + 32 * crystal_index + face_index
FACE0 = 2


def crystal_hits(C, d, normals, offsets):
    """(t_in, face) of rays ``C + t d`` entering the convex solid; ``t_in = inf`` on a miss."""
    N = np.asarray(normals, float)
    off = np.asarray(offsets, float)
    nd = d @ N.T                     # (H, W, F)
    nc = off - N @ C                 # (F,) signed distances (inside > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tp = nc / nd
    entering = nd < 0
    leaving = nd > 0
    t_in = np.where(entering, tp, -np.inf)
    face = np.argmax(t_in, axis=-1)
    t_in_max = np.take_along_axis(t_in, face[..., None], -1)[..., 0]
    t_out = np.where(leaving, tp, np.inf).min(-1)
    # rays parallel to a plane outside it never enter
    parallel_out = ((nd == 0) & (nc < 0)).any(-1)
    hit = (t_in_max < t_out) & (t_out > 0) & ~parallel_out & (t_in_max > 0)
    return np.where(hit, t_in_max, np.inf), face


def region_labels(scene, camera, *, margin_px: int = 3):
    """Label image (H, W) int32 and the region table for ``scene`` seen by ``camera`` (a
    :class:`crystalbox.camera.Camera`, undistorted).

    Returns ``(labels, regions)``: ``regions`` maps label -> ``{"name", "kind",
    "crystal", "face"}``; kinds are ``texture`` and ``face``.
    """
    import cv2

    width, height = camera.width, camera.height
    v, u = np.mgrid[0:height, 0:width].astype(float)
    C, d = camera.pixel_rays(u, v)
    best = np.full((height, width), np.inf)
    labels = np.zeros((height, width), np.int32)
    regions = {TEXTURE: {"name": "uncovered texture", "kind": "texture", "crystal": None,
                         "face": None}}
    for ci, c in enumerate(scene.crystals):
        planes = c.planes()
        if planes is None:  # a mesh crystal: not split into faces here
            continue
        t_in, face = crystal_hits(C, d, *planes)
        closer = t_in < best
        best = np.where(closer, t_in, best)
        labels = np.where(closer, FACE0 + 32 * ci + face, labels)
        for fi, name in enumerate(c.face_names):
            regions[FACE0 + 32 * ci + fi] = {
                "name": f"{c.name} {name}" if len(scene.crystals) > 1 else f"{name} face",
                "kind": "face", "crystal": c.name, "face": name}
    covered = np.isfinite(best)
    if scene.texture is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = -C[2] / d[..., 2]
        P = C + np.where(np.isfinite(tf) & (tf > 0), tf, 0.0)[..., None] * d
        u, v = scene.texture.from_world(P)
        L = scene.texture.layout
        on_tex = (tf > 0) & (u >= 0) & (u <= L.width_mm) & (v >= 0) & (v <= L.height_mm)
        free = on_tex & ~covered
        if margin_px > 0:
            k = np.ones((2 * margin_px + 1, 2 * margin_px + 1), np.uint8)
            near = cv2.dilate(covered.astype(np.uint8), k) > 0
            edge = cv2.erode(on_tex.astype(np.uint8), k) == 0
            free &= ~near & ~edge
        labels = np.where(free, TEXTURE, labels)
    if margin_px > 0:  # keep faces away from edges between faces and the silhouette
        k = np.ones((2 * margin_px + 1, 2 * margin_px + 1), np.uint8)
        for lab in [x for x in regions if x >= FACE0]:
            m = (labels == lab).astype(np.uint8)
            if m.any():
                inner = cv2.erode(m, k) > 0
                labels = np.where((labels == lab) & ~inner, -1, labels)
    return labels, regions
