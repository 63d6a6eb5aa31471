"""A ray-cast image of the bare box (no crystal): the textured floor and the walls.

Used by the photometric refinement (``crystalbox align --photometric``) and by the align
tests to make photos of known pose.  Every surface is a Lambertian emitter of constant
radiance (the paper's virtual box, section 4.3.1: one-sided walls emitting their
texture), so a pixel's value is the radiance of the first surface its ray meets:
the floor ``z = 0`` (texture cells, the grey border, the floor outside the texture) or a
present wall.  Rays through each pixel are made exactly as OpenCV's distorted camera
maps pixels (:meth:`crystalbox.camera.Camera.pixel_rays`: OpenCV's undistortion inverts the
radial model), so the image has the camera's lens distortion.  Vectorised over all (sub)pixels.
"""
from __future__ import annotations

import numpy as np

from ..camera import Camera
from .model import AlignModel


def pixel_rays(cam: Camera, supersample: int = 1, shape: tuple[int, int] | None = None):
    """World ray origin (3,) and unit directions (H*s, W*s, 3) of the sub-pixel centres."""
    W, H = (cam.width, cam.height) if shape is None else (shape[1], shape[0])
    s = supersample
    off = (np.arange(s) + 0.5) / s - 0.5
    u = (np.arange(W)[:, None] + off[None, :]).reshape(-1)
    v = (np.arange(H)[:, None] + off[None, :]).reshape(-1)
    return cam.pixel_rays(*np.meshgrid(u, v))


def texture_radiance(model: AlignModel, st: np.ndarray, *, floor_rgb, border_rgb, cell_rgb):
    """Radiance (.., 3) of floor points given in texture mm (s, t)."""
    c = model.cell_mm
    b = model.border_cells
    nx, ny = model.cells
    Wt, Ht = model.texture_size_mm
    s, t = st[..., 0], st[..., 1]
    out = np.empty(st.shape[:-1] + (3,))
    out[...] = floor_rgb
    in_tex = (s >= 0) & (s < Wt) & (t >= 0) & (t < Ht)
    out[in_tex] = border_rgb
    i = np.floor(s / c).astype(int) - b
    j = np.floor(t / c).astype(int) - b
    in_cells = in_tex & (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    out[in_cells] = cell_rgb[j[in_cells], i[in_cells]]
    return out


def render_bare(model: AlignModel, cam: Camera, *, cell_rgb: np.ndarray | None = None,
                border_rgb=(0.18, 0.18, 0.18), floor_rgb=(0.0, 0.0, 0.0),
                wall_rgb: dict | None = None, background_rgb=(0.0, 0.0, 0.0),
                supersample: int = 2, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Linear RGB image (H, W, 3) of the bare box seen by ``cam`` (box-filtered over
    ``supersample^2`` sub-pixels).  ``wall_rgb`` maps a wall name to its radiance
    (default: black walls, 0.01)."""
    if cell_rgb is None:
        cell_rgb = model.cell_rgb
    if cell_rgb is None:
        raise ValueError("render_bare needs the cell colours (cell_rgb)")
    wall_rgb = dict(wall_rgb or {})
    H_img = cam.height if shape is None else shape[0]
    W_img = cam.width if shape is None else shape[1]
    rows = max(1, int(2_000_000 // (W_img * supersample ** 2)))
    if H_img > rows:  # in bands of rows, to bound the memory
        out = np.empty((H_img, W_img, 3))
        for r0 in range(0, H_img, rows):
            r1 = min(H_img, r0 + rows)
            band = cam.crop(0, r0, W_img, r1 - r0)
            out[r0:r1] = render_bare(model, band, cell_rgb=cell_rgb, border_rgb=border_rgb,
                                     floor_rgb=floor_rgb, wall_rgb=wall_rgb,
                                     background_rgb=background_rgb, supersample=supersample)
        return out
    C, d = pixel_rays(cam, supersample, shape)
    lo, hi = np.asarray(model.box_min), np.asarray(model.box_max)
    t_best = np.full(d.shape[:-1], np.inf)
    rgb = np.empty(d.shape)
    rgb[...] = background_rgb
    with np.errstate(divide="ignore", invalid="ignore"):
        # floor
        t = -C[2] / d[..., 2]
        P = C + t[..., None] * d
        hit = ((t > 0) & (P[..., 0] >= lo[0]) & (P[..., 0] <= hi[0]) & (P[..., 1] >= lo[1])
               & (P[..., 1] <= hi[1]))
        st = model.world_to_texture(P)
        col = texture_radiance(model, st, floor_rgb=np.asarray(floor_rgb, float),
                               border_rgb=np.asarray(border_rgb, float), cell_rgb=cell_rgb)
        rgb[hit] = col[hit]
        t_best[hit] = t[hit]
        planes = {"x0": (0, lo[0], 1), "x1": (0, hi[0], -1), "y0": (1, lo[1], 1),
                  "y1": (1, hi[1], -1)}
        for w in model.walls:
            axis, val, inward = planes[w]
            t = (val - C[axis]) / d[..., axis]
            P = C + t[..., None] * d
            # one-sided walls: seen from inside the box only (section 4.3.1)
            hit = (t > 0) & (t < t_best) & (d[..., axis] * inward < 0)
            for a in range(3):
                if a != axis:
                    hit &= (P[..., a] >= lo[a]) & (P[..., a] <= hi[a])
            rgb[hit] = np.asarray(wall_rgb.get(w, (0.01, 0.01, 0.01)), float)
            t_best[hit] = t[hit]
    s = supersample
    H, W = rgb.shape[0] // s, rgb.shape[1] // s
    return rgb.reshape(H, s, W, s, 3).mean(axis=(1, 3))
