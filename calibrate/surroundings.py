"""The world around the simulated box: a table, a room wall, the lamp as a bulb.

The photo simulator (:mod:`crystalbox.calibrate.simulate`) ray-casts the box; with
``PhotoSettings.surroundings = "room"`` or a visible lamp (``lamp_radius_mm`` > 0) the rays
that leave the box meet what real photos show around it (docs/calibrate.md, "The world
around the box"). These functions are called from its ``cast_rays``: :func:`world_hits`
intersects the rays, :func:`world_light` gives those surfaces their light.
"""
from __future__ import annotations

import numpy as np

from .photo_scene import PhotoScene


def world_shown(world) -> bool:
    """Whether anything beyond the box (room, visible lamp) is to be ray-cast."""
    return world is not None and (world.surroundings != "none" or world.lamp_radius_mm > 0)


def box_faces(scene: PhotoScene):
    """The walls' rectangles: ``(name, axis, position, inner normal)`` each."""
    X0, Y0, _ = scene.box_min
    X, Y, _ = np.asarray(scene.box_mm) + np.asarray(scene.box_min)
    table = {"left": (0, X0, (1, 0, 0)), "right": (0, X, (-1, 0, 0)),
             "back": (1, Y, (0, -1, 0)), "front": (1, Y0, (0, 1, 0))}
    return [(w,) + table[w] for w in scene.walls]


def world_hits(scene: PhotoScene, origin, d, best_t, normal, lamp, world) -> np.ndarray:
    """Intersect the rays with what lies beyond the box: the walls' outer faces (the same
    black card, seen from outside), the table (the plane z = 0 beyond the box's footprint,
    up to the room wall), the room wall (the plane ``room_wall_mm`` behind the back wall,
    facing -y, from the table up) and the lamp's bulb (a sphere of ``lamp_radius_mm``).

    Updates ``best_t`` and ``normal`` in place where a ray meets one of them first; returns
    its material id there (0 elsewhere)."""
    from .simulate import MAT_BLACK, MAT_LAMP, MAT_ROOM, MAT_TABLE

    lo = np.asarray(scene.box_min, float)
    hi = lo + np.asarray(scene.box_mm, float)
    wmat = np.zeros(best_t.shape, np.int32)

    def take(t, ok, n, m):
        hit = ok & (t > 0) & (t < best_t)
        best_t[hit] = t[hit]
        normal[hit] = n
        wmat[hit] = m

    def plane_t(axis, pos):
        with np.errstate(divide="ignore", invalid="ignore"):
            return (pos - origin[axis]) / d[..., axis]

    for _, axis, pos, n_in in box_faces(scene):
        t = plane_t(axis, pos)
        P = origin + t[..., None] * d
        ok = (d @ np.asarray(n_in, float)) > 0   # arriving from outside
        for k in range(3):
            if k != axis:
                ok &= (P[..., k] >= lo[k] - 1e-9) & (P[..., k] <= hi[k] + 1e-9)
        take(t, ok, -np.asarray(n_in, float), MAT_BLACK)
    y_room = hi[1] + world.room_wall_mm
    if world.surroundings == "room":
        t = plane_t(2, 0.0)
        P = origin + t[..., None] * d
        beyond = ~((P[..., 0] >= lo[0]) & (P[..., 0] <= hi[0])
                   & (P[..., 1] >= lo[1]) & (P[..., 1] <= hi[1]))
        take(t, (d[..., 2] < 0) & beyond & (P[..., 1] <= y_room), (0.0, 0.0, 1.0), MAT_TABLE)
        t = plane_t(1, y_room)
        P = origin + t[..., None] * d
        take(t, (d[..., 1] > 0) & (P[..., 2] >= 0), (0.0, -1.0, 0.0), MAT_ROOM)
    if world.lamp_radius_mm > 0:
        # ray-sphere: |o + t d - c|² = r², d a unit vector
        oc = origin - lamp
        b = d @ oc
        disc = b * b - (oc @ oc - world.lamp_radius_mm ** 2)
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        take(t, disc > 0, (0.0, 0.0, -1.0), MAT_LAMP)
    return wmat


def world_light(scene: PhotoScene, P, irr, mat, wmat, lamp, e_centre, world):
    """Materials and irradiance of the samples with the world around the box: the walls'
    shadows on what lies beyond the box (the lamp hangs over the box, so nothing inside it
    is shadowed by them), the room's ambient light on every lit surface (``room_light``
    times the lamp's at the texture centre) and the bulb's radiance in the same unit."""
    from .simulate import MAT_LAMP, MAT_NONE, MAT_ROOM, MAT_TABLE

    mat = np.where(wmat > 0, wmat, mat)
    outside = (wmat == MAT_TABLE) | (wmat == MAT_ROOM)
    if outside.any():
        Q = P[outside]
        seg = lamp - Q
        lit = np.ones(len(Q), bool)
        lo = np.asarray(scene.box_min, float)
        hi = lo + np.asarray(scene.box_mm, float)
        for _, axis, pos, _n in box_faces(scene):
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (pos - Q[:, axis]) / seg[:, axis]
            C = Q + s[:, None] * seg
            cross = (s > 0) & (s < 1)
            for k in range(3):
                if k != axis:
                    cross &= (C[:, k] >= lo[k]) & (C[:, k] <= hi[k])
            lit &= ~cross
        irr = irr.copy()
        irr[outside] *= lit
    if world.surroundings == "room":
        irr = np.where(mat != MAT_NONE, irr + world.room_light * e_centre, irr)
    return mat, np.where(mat == MAT_LAMP, world.lamp_radiance * e_centre, irr)


def crystal_shot_with_world(signal, scene, camera, st, resp, lamp, e_centre, *,
                            jitter=None) -> np.ndarray:
    """The crystal shot's signal with the world beyond the box, which the crystal tracer
    does not render, put in where the camera sees it (weighted by the share of each pixel's
    samples that reach it; a crystal rising above the walls would be cut there).
    ``jitter``: the sub-pixel pattern of the other shots (``cast_rays``)."""
    from .simulate import MAT_LAMP, MAT_ROOM, MAT_TABLE, cast_rays

    mat, irr, _ = cast_rays(scene, camera, st.supersample, textured=True, lamp=lamp,
                            beam_deg=st.lamp_beam_deg, world=st,
                            jitter=jitter)
    world = np.isin(mat, (MAT_TABLE, MAT_ROOM, MAT_LAMP))
    share = world.mean(axis=2)[..., None]
    seen = (resp[mat] * (irr / e_centre * world)[..., None]).mean(axis=2)
    return signal * (1.0 - share) + seen
