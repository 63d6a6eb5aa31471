"""Small scenes shared by the renderer tests (imported by file name)."""
from __future__ import annotations

import numpy as np

import crystalbox  # noqa: F401


def small_bundled(name: str, width: int, height: int, **kw):
    """(RenderScene, TraceSettings, spp, seed) of a bundled scene at a reduced resolution."""
    from crystalbox.renderer.settings import settings_from_scene
    from crystalbox.scenes.loader import load_scene

    class A:
        resolution = (width, height)
        spectral = kw.get("spectral")
        observer = "cie1931"
        depth = kw.get("depth")
        no_polarization = False
        spp = None
        seed = None

    return settings_from_scene(load_scene(name), A)


def box_with_crystal(material: str, axes=None, *, emission=1.0, size=8, W=24, H=24):
    """A closed box (all six walls emit the same constant radiance) around a crystal (furnace)."""
    from crystalbox.camera import Camera
    from crystalbox.optics import Medium, load_material
    from crystalbox.renderer.world import Crystal, RenderScene, Surface
    from crystalbox.scenes.geometry import rhombohedron

    poly, c = rhombohedron((size, size * 0.8, size * 0.6))
    tris, _ = poly.triangulate()
    V = poly.vertices + np.array([0.0, 0.0, 3.0])
    med = Medium(load_material(material), np.eye(3) if axes is None else np.asarray(axes))
    L = 40.0
    surfaces = []
    # six inward-facing walls of the cube [-L/2, L/2]^3 shifted up
    o = np.array([-L / 2, -L / 2, -L / 2 + 5])
    ex, ey, ez = np.eye(3) * L
    for name, org, u, v in (("bottom", o, ex, ey), ("top", o + ez + ey, ex, -ey),
                            ("front", o, ez, ex), ("back", o + ey, ex, ez),
                            ("left", o, ey, ez), ("right", o + ex, ez, ey)):
        surfaces.append(Surface(name, org, u, v, rgb=(emission,) * 3))
    for s in surfaces:  # all normals must point into the box
        centre = s.origin + (s.edge_u + s.edge_v) / 2
        assert np.dot(s.normal, o + np.array([L, L, L]) / 2 - centre) > 0, s.name
    cam = Camera.looking_at(W, H, 50.0, position=(0.0, -15.0, 14.0), target=tuple(V.mean(0)))
    return RenderScene([Crystal("c", V, tris, med)], surfaces, cam, name=f"furnace_{material}")


def zoom_on_crystal(rs, zoom: float):
    """The same camera pose with focal lengths times ``zoom`` and the principal point moved
    so the first crystal's centroid projects to the image centre (exercises cx, cy)."""
    from dataclasses import replace

    from crystalbox.camera import centred_intrinsics

    cam = rs.camera
    u0, v0 = cam.project(rs.crystals[0].vertices.mean(axis=0))
    K = centred_intrinsics(cam.width, cam.height, cam.fx * zoom, cam.fy * zoom)
    K[:2, 2] -= zoom * np.array([u0 - cam.cx, v0 - cam.cy])
    rs.camera = replace(cam, K=K)
    return rs


def xcorr_peaks(image, reference, n: int, exclude_px: float = 5.0):
    """Cross-correlation of two square images (means removed, ``image`` against ``reference``,
    fftshifted so zero shift is the centre) and its ``n`` highest peaks, each found outside
    ``exclude_px`` of the earlier ones. Returns (xc, peaks as index tuples, peaks refined to
    sub-pixel (x, y) by a parabola through the neighbours along each axis)."""
    a = image - image.mean()
    b = reference - reference.mean()
    xc = np.fft.fftshift(np.real(np.fft.ifft2(np.fft.fft2(a) * np.conj(np.fft.fft2(b)))))
    masked = xc.copy()
    yy, xx = np.mgrid[:xc.shape[0], :xc.shape[1]]
    peaks = []
    for _ in range(n):
        p = np.unravel_index(np.argmax(masked), xc.shape)
        peaks.append(p)
        masked[(yy - p[0]) ** 2 + (xx - p[1]) ** 2 < exclude_px ** 2] = -np.inf

    def refine(p):
        out = []
        for ax in (1, 0):
            f = []
            for dlt in (-1, 0, 1):
                q = list(p)
                q[ax] += dlt
                f.append(xc[tuple(q)])
            out.append(p[ax] + 0.5 * (f[0] - f[2]) / (f[0] - 2 * f[1] + f[2]))
        return np.array(out)

    return xc, peaks, [refine(p) for p in peaks]
