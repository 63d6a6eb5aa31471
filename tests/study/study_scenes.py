"""Small scenes for the study tests (imported by file name)."""
from __future__ import annotations

import copy

import numpy as np

import crystalbox  # noqa: F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)
from crystalbox.study.variants import (as_degenerate_uniaxial, constant_index,  # noqa: F401
                                       with_material, zero_absorption)


def bundled(name: str, width: int, height: int, zoom: float | None = None):
    """(RenderScene, baseline TraceSettings) of a bundled scene at ``width x height``,
    optionally with the focal lengths times ``zoom`` and the crystal centred."""
    from crystalbox.study.core import prepare

    _, rs, settings, _, _ = prepare(name, (width, height))
    if zoom:
        rs = zoomed(rs, zoom)
    return rs, settings


def zoomed(rs, zoom: float):
    """Same pose, focal lengths times ``zoom``, principal point moved so that the first
    crystal's centroid projects to the image centre."""
    from dataclasses import replace

    from crystalbox.camera import centred_intrinsics

    cam = rs.camera
    u0, v0 = cam.project(rs.crystals[0].vertices.mean(axis=0))
    K = centred_intrinsics(cam.width, cam.height, cam.fx * zoom, cam.fy * zoom)
    K[:2, 2] -= zoom * np.array([u0 - cam.cx, v0 - cam.cy])
    out = copy.copy(rs)
    out.camera = replace(cam, K=K)
    return out


def furnace(material_name: str = "bk7", *, W: int = 24, H: int = 24, emission: float = 1.0):
    """A closed cube of six walls that all emit the same constant, unpolarized radiance,
    around a calcite-shaped rhomb of ``material_name``, seen by a pinhole inside.

    In such an isothermal enclosure with lossless media the radiance is ``emission`` in
    every direction and unpolarized (Kirchhoff; energy conservation plus reciprocity), so
    nothing in the image can reveal polarization: the scene lacks the effect."""
    from crystalbox.camera import Camera
    from crystalbox.optics import Medium, load_material
    from crystalbox.renderer.world import Crystal, RenderScene, Surface
    from crystalbox.scenes.geometry import rhombohedron

    poly, _ = rhombohedron((8.0, 6.4, 4.8))
    tris, _ = poly.triangulate()
    V = poly.vertices + np.array([0.0, 0.0, 3.0])
    L = 40.0
    o = np.array([-L / 2, -L / 2, -L / 2 + 5])
    ex, ey, ez = np.eye(3) * L
    walls = []
    for name, org, u, v in (("bottom", o, ex, ey), ("top", o + ez + ey, ex, -ey),
                            ("front", o, ez, ex), ("back", o + ey, ex, ez),
                            ("left", o, ey, ez), ("right", o + ex, ez, ey)):
        walls.append(Surface(name, org, u, v, rgb=(emission,) * 3))
    centre = o + L / 2
    for s in walls:
        assert np.dot(s.normal, centre - (s.origin + (s.edge_u + s.edge_v) / 2)) > 0, s.name
    cam = Camera.looking_at(W, H, 40.0, position=(0.0, -12.0, 10.0), target=tuple(V.mean(0)))
    return RenderScene([Crystal("rhomb", V, tris, Medium(load_material(material_name)))], walls,
                       cam, name=f"furnace_{material_name}")
