"""The simulator's ``crystal_radiance`` hook: the crystal shot rendered by the crystal tracer.

:func:`crystalbox.calibrate.simulate.simulate_shots` asks for the crystal shot's spectral
radiance ``(H, W, n_wl)`` on its wavelength grid and integrates it against the simulated
camera's sensitivities ``S_k`` (lens included). :func:`make_crystal_radiance` builds that
callable from a scene with a crystal:

* **Light.** The paper's model (section 4.3.1): the box walls are one-sided emitters. The
  floor emits what the lamp makes the print send back, ``E(x) L_lamp(lambda) rho(x,
  lambda)`` (``E`` the lamp's relative irradiance, ``rho`` paper, border, cell or black
  reflectance -- the same prints the simulator uses for the bare shot), the walls
  ``E(x) L_lamp rho_black``. The crystal is lit only through the walls (no shadow).
* **One render per camera channel.** The camera records ``s_k(p) = int S_k(lambda)
  L(p, lambda) d lambda``. For each channel k the tracer renders the scene with the
  floor and walls emitting the *channel signal* ``E(x) int S_k L_lamp rho(x)`` as a grey
  emitter, at one wavelength ``lambda_k`` (the channel's centroid under the lamp,
  ``int lambda S_k L_lamp / int S_k L_lamp``): exact for the camera when the crystal's
  transfer is the same over a channel's band, and carrying the crystal's dispersion and
  birefringence at ``lambda_k`` (the o and e images, walk-off, Fresnel, internal
  reflections, depth ``max_depth``).
* **Back to a spectrum.** The three channel images are returned as the spectral radiance
  ``L(p, lambda) = sum_k s_k(p) D_k(lambda)`` with ``D = S G^-1``, ``G_jk = int S_j S_k``
  (the camera's dual basis): integrating it against ``S`` gives back ``s_k`` exactly.
  It is a camera-metameric representation: right for this camera, not for another
  observer.
* **Lens distortion.** The tracer's camera is a pinhole; the simulator's true camera
  has Brown-Conrady distortion. The render is made on an undistorted canvas large enough
  to hold the distorted frame and resampled (bilinear, ``cv2.remap``) at the undistorted
  position of every distorted pixel.
* **Defect.** ``defect={"kind": "twin_plane", ...}`` splits the crystal by a plane into
  two parts, the second with its optic axis turned by ``angle_deg`` (the paper suspects
  its own crystal of such a twin, section 5: "an intergrowth of three crystals"). With
  ``"interface": "contact"`` (the default) the parts share the twin plane and the tracer
  solves the calcite-calcite interface there (:func:`crystalbox.renderer.world.find_contacts`);
  ``"interface": "air_gap"`` separates them by an air gap ``gap_mm`` (default 0.05 mm, a
  cleavage crack) instead. ``gap_mm`` is used only with the air gap. See
  :func:`split_crystal`.
"""
from __future__ import annotations

import math
import sys
from dataclasses import replace

import numpy as np

from ..errors import UserError

#: the default defect of the simulated crystal: a slab under the face towards the camera (side-3),
#: 5 mm thick, its optic axis turned by 8 degrees about the plane's normal
DEFAULT_DEFECT = {"kind": "twin_plane", "parallel_to": "side-3", "depth_mm": 5.0,
                  "angle_deg": 8.0, "interface": "contact"}


def channel_wavelengths(sens: np.ndarray, lamp: np.ndarray, wl: np.ndarray) -> np.ndarray:
    """Centroid wavelength of each camera channel under the lamp (nm), ``(3,)``."""
    w = sens * lamp[:, None]
    return (wl[:, None] * w).sum(0) / w.sum(0)


def dual_basis(sens: np.ndarray) -> np.ndarray:
    """``D (n_wl, 3)`` with ``integrate(D[:, j], S) = e_j`` (see module doc)."""
    from . import spectra

    G = spectra.integrate(sens.T, sens)  # (3, 3): row j = integral of S_j against S
    return sens @ np.linalg.inv(G).T


def split_crystal(crystal, *, normal, offset_mm: float, angle_deg: float, gap_mm: float = 0.0,
                  axis_turn=(0.0, 0.0, 1.0)):
    """Split a convex renderer crystal by the plane ``normal . x = offset`` into two parts.

    Part A: ``normal . x <= offset - gap/2`` (the original medium); part B:
    ``normal . x >= offset + gap/2``, its medium's axes turned by ``angle_deg`` about
    ``axis_turn`` (world). With ``gap_mm = 0`` the parts share the cut face (a twin plane
    the tracer treats as a crystal-crystal interface). Returns two
    :class:`crystalbox.renderer.world.Crystal`.
    ``crystal`` must carry ``planes`` (normals, offsets) in ``crystal.source_planes``
    or be given as ``(planes, medium, name)``.
    """
    from ..optics import Medium
    from ..renderer.world import Crystal
    from ..scenes.geometry import polyhedron_from_planes

    (N, d), medium, name = crystal
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    k = np.asarray(axis_turn, float)
    k = k / np.linalg.norm(k)
    a = math.radians(angle_deg)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    Rturn = np.eye(3) + math.sin(a) * Kx + (1 - math.cos(a)) * Kx @ Kx
    Nu = N / np.linalg.norm(N, axis=1, keepdims=True)
    du = d / np.linalg.norm(N, axis=1)
    whole = polyhedron_from_planes(Nu, du)
    scale = float(np.ptp(whole.vertices, axis=0).max())
    parts = []
    for sign, med in ((1.0, medium), (-1.0, Medium(medium.material,
                                                   np.asarray(medium.axes) @ Rturn.T))):
        cut = sign * offset_mm - gap_mm / 2
        # a face of the whole crystal bounds the part only if some of its corners lie
        # strictly on the kept side (faces cut away entirely, or parallel to the cut
        # beyond it, are dropped)
        side = whole.vertices @ (sign * n) - cut
        keep = np.array([np.any(side[list(f)] < -1e-9 * scale) for f in whole.faces])
        NN = np.vstack([Nu[keep], sign * n])
        dd = np.concatenate([du[keep], [cut]])
        try:
            poly = polyhedron_from_planes(NN, dd)
        except ValueError as exc:
            raise UserError(f"the twin plane does not cut the crystal into two parts: {exc}",
                            field="defect.offset_mm") from None
        tris, _ = poly.triangulate()
        parts.append(Crystal(f"{name}-{'A' if sign > 0 else 'B'}", poly.vertices, tris, med))
    return parts


def _material_of_floor(pscene, points):
    """Material ids of the simulator (paper, border, cell, black) at floor points."""
    from .simulate import MAT_BLACK, MAT_BORDER, MAT_CELL0, MAT_PAPER

    uv = pscene.world_to_texture(points)
    L = pscene.layout
    cu, cv = L.width_mm / 2, L.height_mm / 2
    on_sheet = ((np.abs(uv[..., 0] - cu) <= pscene.sheet_mm[0] / 2)
                & (np.abs(uv[..., 1] - cv) <= pscene.sheet_mm[1] / 2))
    mat = np.where(on_sheet, MAT_PAPER, MAT_BLACK).astype(np.int32)
    r, c, region = L.cell_index(uv[..., 0], uv[..., 1])
    mat = np.where(on_sheet & (region == 0), MAT_BORDER, mat)
    mat = np.where(on_sheet & (region == 1), MAT_CELL0 + r * L.cols + c, mat)
    return mat


def _texel_points(s, px_per_mm: float):
    """World points (H, W, 3) of a renderer Surface's texel centres (row 0 at v = 0)."""
    a = float(np.linalg.norm(s.edge_u))
    b = float(np.linalg.norm(s.edge_v))
    W = max(2, int(round(a * px_per_mm)))
    H = max(2, int(round(b * px_per_mm)))
    su = (np.arange(W) + 0.5) / W
    tv = (np.arange(H) + 0.5) / H
    ss, tt = np.meshgrid(su, tv)
    return (np.asarray(s.origin, float) + ss[..., None] * np.asarray(s.edge_u, float)
            + tt[..., None] * np.asarray(s.edge_v, float))


def make_crystal_radiance(scene, settings, *, spp: int | None = None, max_depth: int | None = None,
                          defect: dict | None = None, px_per_mm: float = 4.0, seed: int = 1,
                          progress: bool = False, record: dict | None = None):
    """The ``crystal_radiance(context)`` callable for :func:`simulate_shots` (module doc).

    ``scene``: a loaded scene or path with a ``[box]``, a bottom-wall ``[texture]`` and
    crystals; ``settings``: the :class:`PhotoSettings` of the simulation (for the camera
    sensitivities); ``spp``: samples per pixel per channel render (default
    ``supersample**2``); ``record``: a dict that receives what was done (timings, channel
    wavelengths, defect) for truth.json.
    """
    from ..scenes import load_scene

    sc = load_scene(scene) if not hasattr(scene, "crystals") else scene
    if not sc.crystals:
        raise UserError("the scene has no crystal to photograph", field="crystals")
    if defect is not None and defect.get("kind") != "twin_plane":
        raise UserError(f"unknown defect kind {defect.get('kind')!r}; expected 'twin_plane'",
                        field="defect.kind")

    def crystal_radiance(ctx: dict) -> np.ndarray:
        import time

        import cv2

        from ..camera import Camera, centred_intrinsics
        from ..renderer import spectral as sp
        from ..renderer.render import render
        from ..renderer.tracer import TraceSettings
        from ..renderer.world import RenderScene, from_scene
        from .simulate import MAT_BLACK, material_responses, system_sensitivity

        t_start = time.perf_counter()
        cam = ctx["camera"]
        wl = np.asarray(ctx["wavelengths"], float)
        sens = system_sensitivity(settings)
        pscene = ctx["scene"]
        irr = ctx["irradiance"]
        lamp = ctx["lamp_radiance"]
        # channel signal of each material: int S_k * (radiance spectrum)
        resp = material_responses({k: ctx[f"{k}_radiance"] for k in
                                   ("black", "paper", "border")} | {
                                   "cells": ctx["cell_radiance"]}, sens)
        lam_k = channel_wavelengths(sens, lamp, wl)

        rs0 = from_scene(sc, px_per_mm=px_per_mm)
        crystals = list(rs0.crystals)
        applied_defect = None
        if defect is not None:
            c0 = sc.crystals[0]
            planes = c0.planes()
            if planes is None:
                raise UserError("a twin plane needs a convex crystal", field="crystals")
            N, d = planes
            names = list(c0.face_names)
            face = defect.get("parallel_to", "side-1")
            if face not in names:
                raise UserError(f"no face {face!r}; the crystal's faces are {names}",
                                field="defect.parallel_to")
            fi = names.index(face)
            depth = float(defect.get("depth_mm", 5.0))
            n = N[fi] / np.linalg.norm(N[fi])
            off = d[fi] / np.linalg.norm(N[fi]) - depth
            # part A keeps the bulk (n . x <= off), part B is the slab under the face
            interface = defect.get("interface", "contact")
            if interface not in ("contact", "air_gap"):
                raise UserError(f"unknown twin-plane interface {interface!r}; expected "
                                "'contact' or 'air_gap'", field="defect.interface")
            gap = float(defect.get("gap_mm", 0.05)) if interface == "air_gap" else 0.0
            if interface == "air_gap" and not gap > 0:
                raise UserError(f"an air gap needs gap_mm > 0, got {gap}", field="defect.gap_mm")
            partA, partB = split_crystal(((N, d), c0.medium, c0.name), normal=n, offset_mm=off,
                                         angle_deg=float(defect.get("angle_deg", 8.0)),
                                         gap_mm=gap, axis_turn=defect.get("axis_turn", n))
            crystals = [partA, partB] + crystals[1:]
            applied_defect = dict(defect, interface=interface, gap_mm=gap)

        # undistorted canvas holding the distorted frame
        H, W = cam.height, cam.width
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
        ui, vi = np.moveaxis(cam.undistort_points(np.stack([xx, yy], -1)), -1, 0)
        x0, x1 = int(math.floor(ui.min())) - 2, int(math.ceil(ui.max())) + 2
        y0, y1 = int(math.floor(vi.min())) - 2, int(math.ceil(vi.max())) + 2
        Wc, Hc = x1 - x0 + 1, y1 - y0 + 1
        rcam = replace(cam, dist=()).crop(x0, y0, Wc, Hc)
        n_spp = int(spp or max(1, ctx.get("supersample", 2)) ** 2)

        def surfaces_for(k):
            out = []
            for s in rs0.surfaces:
                P = _texel_points(s, px_per_mm if s.name == "bottom" else 1.0)
                nrm = np.broadcast_to(s.normal, P.shape)
                e = irr(P.reshape(-1, 3), nrm.reshape(-1, 3)).reshape(P.shape[:2])
                if s.name == "bottom":
                    mat = _material_of_floor(pscene, P)
                elif s.name in pscene.walls:
                    mat = np.full(P.shape[:2], MAT_BLACK)
                else:  # no such wall in the photographed box (e.g. the open front)
                    mat = np.zeros(P.shape[:2], np.int32)
                out.append((s, resp[mat, k] * e))
            # Mitsuba's bitmap upsampling is bounded by 1: hand it textures scaled into [0, 1]
            top = max(float(g.max()) for _, g in out) or 1.0
            return [replace(s, texture=np.repeat((g / top).astype(np.float32)[..., None], 3, -1),
                            scale=1.0, emitting=True) for s, g in out], top

        def tracer_settings(lam):
            ss = sp.SpectralSettings(mode="fixed", wavelengths_nm=(float(lam),))
            return TraceSettings(max_depth=max_depth or sc.render.depth, spectral=ss)

        chans = []
        for k in range(3):
            st = tracer_settings(lam_k[k])
            # the emitter's radiance per unit texture value at lam_k: a crystal-free
            # reference of a uniform floor of value 1 seen straight on
            # (a bitmap like the scene's, so the same upsampling path is measured)
            floor = next(s for s in rs0.surfaces if s.name == "bottom")
            ref = RenderScene([], [replace(floor, texture=np.ones((2, 2, 3), np.float32),
                                           scale=1.0, emitting=True)],
                              Camera.at(4, 4, centred_intrinsics(4, 4, 4.0),
                                        np.diag([1.0, -1.0, -1.0]),
                                        np.asarray(floor.origin)
                                        + (floor.edge_u + floor.edge_v) / 2 + [0.0, 0.0, 50.0]),
                              ambient=rs0.ambient, name="unit-floor")
            ref_img, _ = render(ref, st, spp=1, seed=seed)
            unit = float(np.median(ref_img[..., 3]))
            if not unit > 0:
                raise RuntimeError(f"the unit-floor reference rendered {unit} at {lam_k[k]:.1f} nm")
            surfs, top = surfaces_for(k)
            rs = RenderScene(crystals, surfs, rcam, ambient=rs0.ambient,
                             name=f"{sc.name}-crystal-shot-{'RGB'[k]}", source_hash=sc.sha256)
            t0 = time.perf_counter()
            img, meta = render(rs, st, spp=n_spp, seed=seed + k)
            if progress:
                print(f"  crystal shot, camera channel {'RGB'[k]} at {lam_k[k]:.0f} nm: "
                      f"{Wc}x{Hc}, {n_spp} spp, {time.perf_counter() - t0:.1f} s",
                      file=sys.stderr, flush=True)
            chans.append(img[..., 3] * (top / unit))  # S0 = ybar-weighted radiance / unit
        ideal = np.stack(chans, -1).astype(np.float32)
        mapx = (ui - x0).astype(np.float32)
        mapy = (vi - y0).astype(np.float32)
        signal = cv2.remap(ideal, mapx, mapy, interpolation=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)
        D = dual_basis(sens)
        if record is not None:
            record.update({
                "method": "one tracer render per camera channel at its centroid wavelength; "
                          "spectrum = camera dual basis (crystalbox.calibrate.crystal_shot)",
                "channel_wavelengths_nm": lam_k.tolist(), "spp": n_spp,
                "canvas": [Wc, Hc, x0, y0], "defect": applied_defect,
                "crystals": [c.name for c in crystals],
                "contacts": [[crystals[i - 1].name, crystals[j - 1].name]
                             for i, j in RenderScene(crystals, [], rcam).contacts().pairs],
                "seconds": time.perf_counter() - t_start})
        return signal.astype(np.float64) @ D.T

    return crystal_radiance
