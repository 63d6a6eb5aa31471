r"""Forward light tracing of "optical bench" scenes: lamp -> pinhole -> plate -> screen.

The backward crystal tracer (:mod:`crystalbox.renderer.tracer`) starts at the camera
and could hardly find a 0.05 mm pinhole. The bench of Debelov & Kozlov §4.1 (Fig. 7:
a biaxial plate cut perpendicular to a binormal, an opaque filter with a hole on
top, a screen below) is traced the other way, from the light:

* **Light through the hole.** An area lamp of constant radiance ``L`` (Lambertian,
  unpolarized) fills every direction the hole admits. A line through a cylindrical
  hole of radius ``R`` and length ``h`` is admitted iff it crosses both end disks, so
  each sample takes a uniform point on the top disk and one on the bottom disk; the
  line between them carries the power
  ``dΦ = L cos θ_1 cos θ_2 / r² dA_1 dA_2`` (radiance conserved along the line;
  ``cos θ_1 = cos θ_2 = h / r``). The sum over samples estimates the hole's
  étendue times ``L``; the closed form for two coaxial disks is
  ``G = (π²/2) [h² + 2R² − √((h² + 2R²)² − 4R⁴)]`` (:func:`disk_pair_etendue`). The
  beam's divergence (up to ``atan(2R/h)`` from the hole's axis, Fig. 7 right)
  follows from the geometry. A sample whose line, followed back, misses the lamp
  rectangle carries nothing.
* **Interfaces: the local model only.** At every face the plane-wave problem is
  solved by :func:`crystalbox.renderer.localmodel.solve` (vectorised over rays with
  Dr.Jit, float64 by default); the outgoing wave is chosen among the reflected and
  transmitted ones with probability proportional to its power
  (:func:`~crystalbox.renderer.localmodel.power`), and the sample's weight is
  multiplied by the sum of the powers (1 for these lossless media, up to rounding).
  Unpolarized light enters with the Stokes vector (1, 0, 0, 0); inside the crystal
  a sample is one eigenmode (its sheet ±1) with scalar power, and leaves as that
  mode (``mode=`` incidence).
* **Inside the crystal** a sample moves along the mode's RAY (Poynting) direction,
  ``Wave.ray``, to the next face; its wave normal (``Wave.wave_normal``) is what the
  next interface sees. Near a binormal the two eigenwaves' rays lie near the cone of
  internal conical refraction (Born & Wolf §15.3.4): that is how the ring appears, with
  no special case here. Lateral plate edges are black (absorbed).
* **Screen.** A sample leaving the lower face travels in air along its wave normal
  to the screen plane; its power is binned into an irradiance image over the screen
  rectangle (power per mm², ``float64``; column ``j`` grows with the screen's local x,
  row ``i`` with local −y, as :class:`crystalbox.scenes.model.ScreenCamera` defines).

Units: lengths in mm; the lamp's radiance is ``scale`` per nm of its equal-energy
spectrum (``spectrum = "E"``), so the image is the irradiance per nm averaged over the
scene's wavelengths (each sample draws one wavelength of the scene's set or range).
The tallies in :class:`BenchResult` (power through the hole, reflected at entry, lost
through the upper face after internal reflection, absorbed by the edges, arrived on the
screen plane, on the screen rectangle, cut by the depth limit) add up to the power
through the hole; :func:`crystalbox.verify.visual.test_conical` checks the screen power
against the closed-form Fresnel losses instead.

Model limits: one plate of one (anisotropic or isotropic) layer, one filter, one
screen, area lamps with ``spectrum = "E"``; the upper face is a crystal–air interface
(an air film under the filter, whose black underside absorbs what leaves upwards);
nothing is reflected back from the screen; no absorption inside the plate.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import UserError
from .world import lamp_rectangle

CHUNK_RAYS = 1 << 21


def disk_pair_etendue(radius_mm: float, length_mm: float, radius2_mm: float | None = None) -> float:
    """Étendue (mm² sr) of the lines crossing two coaxial parallel disks ``length_mm`` apart.

    ``G = ∫∫ cos θ_1 cos θ_2 / r² dA_1 dA_2 = (π²/2) [h² + R_1² + R_2² − √((h² + R_1² + R_2²)² − 4 R_1² R_2²)]``
    (the view factor between coaxial disks times ``π A_1``; e.g. Howell, *A Catalog of
    Radiation Heat Transfer Configuration Factors*, C-41).
    """
    r1 = float(radius_mm)
    r2 = r1 if radius2_mm is None else float(radius2_mm)
    h = float(length_mm)
    s = h * h + r1 * r1 + r2 * r2
    # s - sqrt(s² - 4 r1² r2²) without cancellation
    return 0.5 * math.pi ** 2 * (4 * r1 * r1 * r2 * r2) / (s + math.sqrt(s * s - 4 * r1 * r1 * r2 * r2))


@dataclass
class Bench:
    """The geometry and media of a bench scene, in world coordinates (mm).

    ``plate_rotation`` / ``plate_origin``: the plate's pose (local z = plate normal, the
    crystal occupies local ``z ∈ [0, thickness_mm]``); ``axes``: principal axes of the
    crystal (rows, world frame) in the order of ``indices``; ``indices(wl_nm)`` returns
    ``(3, L)`` principal indices. Hole disks: centres of the top and bottom disks,
    radius, the filter's normal. The screen: centre, rotation (columns: local x, y, z),
    size; image resolution ``(W, H)``.
    """

    scene_name: str
    material: object
    axes: np.ndarray
    plate_rotation: np.ndarray
    plate_origin: np.ndarray
    thickness_mm: float
    plate_size_mm: tuple
    ambient: object
    holes: list  # [(top_centre (3,), bottom_centre (3,), radius)]
    filter_rotation: np.ndarray
    lamps: list  # [(origin (3,), u (3,), v (3,), normal (3,), radiance)]
    screen_origin: np.ndarray
    screen_rotation: np.ndarray
    screen_size_mm: tuple
    resolution: tuple
    wavelengths_nm: tuple
    wavelength_range_nm: tuple | None
    depth: int
    seed: int
    scene_sha256: str = ""
    notes: dict = field(default_factory=dict)

    @property
    def plate_normal(self) -> np.ndarray:
        return self.plate_rotation[:, 2].copy()

    def indices(self, wl_nm) -> np.ndarray:
        wl = np.asarray(wl_nm, float)
        return np.array([np.broadcast_to(np.asarray(x, float), wl.shape)
                         for x in self.material.principal_indices(wl)])

    def turned_crystal(self, axis, angle_deg: float) -> "Bench":
        """The same bench with the crystal's axes (not the plate's faces) turned about ``axis``:
        a plate cut off the binormal (used by the tests as a mutant)."""
        from ..optics import rotation_matrix

        Rm = rotation_matrix(axis, angle_deg)
        return replace(self, axes=self.axes @ Rm.T)


def bench_from_scene(scene, *, resolution=None) -> Bench:
    """Check that ``scene`` is a bench this tracer renders and extract its geometry."""
    where = str(scene.path) if scene.path is not None else scene.name

    def bad(msg, fld):
        raise UserError(msg, file=where, field=fld)

    if scene.crystals:
        bad("the light tracer renders optical benches (plate, filter, screen); crystals are traced by "
            "`crystalbox render`", "crystals")
    if scene.polarizers:
        bad("polarizers are not traced by the bench light tracer yet", "polarizers")
    if len(scene.plates) != 1:
        bad(f"a bench needs exactly one plate, found {len(scene.plates)}", "plates")
    plate = scene.plates[0]
    if len(plate.layers) != 1:
        bad(f"plate {plate.name!r}: the light tracer handles one layer, found {len(plate.layers)}",
            f"plates.{plate.name}.layers")
    if plate.coherent:
        bad(f"plate {plate.name!r} is coherent (thin-plate interference); the light tracer traces "
            "thick plates (coherent = false)", f"plates.{plate.name}.coherent")
    if plate.edges != "black":
        bad(f"plate {plate.name!r}: only black (absorbing) edges are traced, got {plate.edges!r}",
            f"plates.{plate.name}.edges")
    if len(scene.filters) != 1 or not scene.filters[0].holes:
        bad("a bench needs exactly one filter with at least one hole", "filters")
    cam = scene.camera
    if type(cam).__name__ != "ScreenCamera":
        bad(f"the light tracer records a screen (camera kind = \"screen\"), got {type(cam).__name__}",
            "camera.kind")
    try:
        screen = scene.screen(cam.screen)
    except KeyError:
        bad(f"camera.screen names {cam.screen!r}, which is not one of the scene's screens", "camera.screen")
    if scene.ambient.kind != "isotropic":
        bad("the medium around the bench must be isotropic", "box.medium")
    lamps = []
    for lamp in scene.lamps:
        fld = f"lamps.{lamp.name}"
        if lamp.kind != "area":
            bad(f"the light tracer samples area lamps only, got kind {lamp.kind!r}", f"{fld}.kind")
        if lamp.polarization != "unpolarized":
            bad("only unpolarized lamps are traced by the bench light tracer", f"{fld}.polarization")
        if lamp.spectrum != "E":
            bad(f"the bench light tracer renders equal-energy lamps (spectrum = \"E\"), got {lamp.spectrum!r}",
                f"{fld}.spectrum")
        if lamp.cone_half_angle_deg < 90.0:
            bad("area lamps with a limited cone are not traced (Lambertian only)", f"{fld}.cone_half_angle_deg")
        lamps.append((*lamp_rectangle(lamp), float(lamp.scale)))
    if not lamps:
        bad("a bench needs a lamp (kind = \"area\")", "lamps")
    filt = scene.filters[0]
    Rf = filt.pose.rotation
    holes = []
    for k, hole in enumerate(filt.holes):
        cx, cy = hole.center_mm
        holes.append((filt.pose.point([cx, cy, filt.thickness_mm]), filt.pose.point([cx, cy, 0.0]),
                      float(hole.radius_mm)))
        if hole.radius_mm <= 0:
            bad("a hole needs a positive radius", f"filters.{filt.name}.holes[{k}].radius_mm")
    layer = plate.layers[0]
    med = layer.medium
    n_ref = np.array([float(x) for x in med.principal_indices(scene.render.spectral.reference_nm)])
    perm = np.argsort(n_ref, kind="stable")
    axes = np.asarray(getattr(med, "axes", np.eye(3)), float)[perm]

    class _Sorted:
        def __init__(self, m, p):
            self.m, self.p = m, p

        def principal_indices(self, wl):
            v = self.m.principal_indices(wl)
            return [v[i] for i in self.p]

    sp = scene.render.spectral
    res = tuple(resolution) if resolution is not None else (int(cam.width_px), int(cam.height_px))
    return Bench(scene_name=scene.name, material=_Sorted(med, perm), axes=axes,
                 plate_rotation=np.asarray(plate.pose.rotation, float),
                 plate_origin=np.asarray(plate.pose.translation, float),
                 thickness_mm=float(plate.thickness_mm), plate_size_mm=tuple(plate.size_mm),
                 ambient=scene.ambient, holes=holes, filter_rotation=np.asarray(Rf, float), lamps=lamps,
                 screen_origin=np.asarray(screen.pose.translation, float),
                 screen_rotation=np.asarray(screen.pose.rotation, float),
                 screen_size_mm=tuple(screen.size_mm), resolution=res,
                 wavelengths_nm=tuple(sp.wavelengths_nm) if sp.mode == "fixed" else (),
                 wavelength_range_nm=None if sp.mode == "fixed" else tuple(sp.range_nm),
                 depth=int(scene.render.depth), seed=int(scene.render.seed), scene_sha256=scene.sha256)


@dataclass
class BenchResult:
    """Irradiance on the screen and the energy tallies (all in lamp-radiance × mm² sr units)."""

    image: np.ndarray            # (H, W) irradiance, power per mm²
    pixel_mm: tuple              # (width, height) of a pixel on the screen
    tallies: dict
    settings: dict
    seconds: float

    def metadata(self) -> dict:
        import crystalbox

        return {"crystalbox_version": crystalbox.__version__, "renderer": "lighttrace",
                "settings": self.settings, "tallies": self.tallies, "seconds": round(self.seconds, 3)}


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _disk_points(rng, n, radius, rotation):
    r = radius * np.sqrt(rng.random(n))
    phi = 2 * math.pi * rng.random(n)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros(n)], -1)
    return local @ rotation.T


def trace(bench: Bench, rays: int, *, seed: int | None = None, depth: int | None = None,
          precision: str = "float64", chunk: int = CHUNK_RAYS) -> BenchResult:
    """Trace ``rays`` light samples through the bench; returns the screen image and the tallies."""
    t0 = time.perf_counter()
    seed = bench.seed if seed is None else int(seed)
    depth = bench.depth if depth is None else int(depth)
    if depth < 2:
        raise UserError(f"depth {depth}: the bench needs at least 2 interactions (enter and leave the plate)",
                        field="render.depth")
    rng = np.random.default_rng(seed)
    W, H = bench.resolution
    img = np.zeros(H * W)
    keys = ("through_hole", "lamp_missed", "missed_plate", "reflected_entry", "escaped_top", "edges",
            "screen_plane", "screen_image", "missed_screen", "depth_cut", "tir_events")
    tal = {k: 0.0 for k in keys}
    bounces_hist = np.zeros(depth + 1)
    # sample count per hole in proportion to its étendue
    f_axis = bench.filter_rotation[:, 2]
    G = np.array([disk_pair_etendue(r, float(np.linalg.norm(t - b))) for t, b, r in bench.holes])
    counts = np.floor(rays * G / G.sum()).astype(int)
    counts[0] += rays - counts.sum()
    for (top_c, bot_c, radius), n_hole in zip(bench.holes, counts):
        for c0 in range(0, n_hole, chunk):
            n = min(chunk, n_hole - c0)
            _trace_chunk(bench, rng, n, n_hole, top_c, bot_c, radius, f_axis, depth, precision, img, tal,
                         bounces_hist)
    pw = bench.screen_size_mm[0] / W
    ph = bench.screen_size_mm[1] / H
    image = (img / (pw * ph)).reshape(H, W)
    # power leaving the lower face at interaction k (k = 2: straight through; 4: after two
    # internal reflections, ...)
    tal["exit_by_interaction"] = bounces_hist.tolist()
    tal["etendue_mm2_sr"] = float(G.sum())
    settings = {"rays": int(rays), "seed": seed, "depth": depth, "precision": precision,
                "resolution": [W, H], "scene": bench.scene_name, "scene_sha256": bench.scene_sha256,
                "wavelengths_nm": list(bench.wavelengths_nm), "wavelength_range_nm": bench.wavelength_range_nm,
                "crystal_axes": bench.axes.tolist()}
    return BenchResult(image, (pw, ph), tal, settings, time.perf_counter() - t0)


def _trace_chunk(bench, rng, n, n_hole, top_c, bot_c, radius, f_axis, depth, precision, img, tal, hist):
    from ..jit import drjit, precision as get_precision
    from . import localmodel as itf

    dr = drjit()
    P = get_precision(precision)
    F = P.Float

    # --- light through the hole: uniform points on the two end disks
    p_top = top_c + _disk_points(rng, n, radius, bench.filter_rotation)
    p_bot = bot_c + _disk_points(rng, n, radius, bench.filter_rotation)
    seg = p_bot - p_top
    r2 = np.einsum("ij,ij->i", seg, seg)
    d = seg / np.sqrt(r2)[:, None]
    cos_t = np.abs(d @ f_axis)
    area = math.pi * radius * radius
    w = area * area * cos_t * cos_t / r2 / n_hole  # × radiance below
    # lamp seen back along the line
    L = np.zeros(n)
    for origin, eu, ev, nl, rad in bench.lamps:
        den = d @ nl
        t = np.einsum("ij,j->i", origin - p_top, nl) / np.where(den != 0, den, 1.0)
        X = p_top + t[:, None] * d
        rel = X - origin
        a = rel @ eu / (eu @ eu)
        b = rel @ ev / (ev @ ev)
        hit = (den > 0) & (t < 0) & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        L = np.where(hit & (L == 0), rad, L)
    tal["lamp_missed"] += float(np.sum(w[L == 0]))
    w = w * L
    tal["through_hole"] += float(np.sum(w))
    # wavelengths
    if bench.wavelengths_nm:
        wl = np.asarray(bench.wavelengths_nm, float)[rng.integers(0, len(bench.wavelengths_nm), n)]
    else:
        lo, hi = bench.wavelength_range_nm
        wl = lo + (hi - lo) * rng.random(n)

    # --- to the plate's upper face (plane local z = thickness)
    Rp, Op, T = bench.plate_rotation, bench.plate_origin, bench.thickness_mm
    N = Rp[:, 2]
    top_pt = Op + T * N
    dn = d @ N
    ok = dn < 0
    tt = ((top_pt - p_bot) @ N) / np.where(ok, dn, -1.0)
    X = p_bot + tt[:, None] * d
    loc = (X - Op) @ Rp
    inside = ok & (np.abs(loc[:, 0]) <= bench.plate_size_mm[0] / 2) & (np.abs(loc[:, 1]) <= bench.plate_size_mm[1] / 2)
    tal["missed_plate"] += float(np.sum(w[~inside]))
    keep = inside & (w > 0)
    X, d, w, wl = X[keep], d[keep], w[keep], wl[keep]
    if len(w) == 0:
        return

    def media(wl_l):
        n_c = bench.indices(wl_l)
        iso = bench.material.m.kind == "isotropic" if hasattr(bench.material, "m") else False
        ax = tuple(tuple(float(x) for x in bench.axes[j]) for j in range(3))
        crystal = itf.medium(P, [F(n_c[j]) for j in range(3)], ax, isotropic=bool(iso))
        n_a = np.broadcast_to(np.asarray(bench.ambient.principal_indices(wl_l)[0], float), wl_l.shape)
        air = itf.medium(P, [F(n_a)] * 3, None, isotropic=True)
        return crystal, air

    def vec(a):
        return tuple(F(np.ascontiguousarray(a[:, i])) for i in range(3))

    def arr(v):
        return np.stack([np.asarray(c, float) for c in v], -1)

    def lanes(x, m):
        if isinstance(x, (int, float)):
            return np.full(m, x, float)
        a = np.asarray(x, float)
        return np.broadcast_to(a, (m,)).copy() if a.size == 1 else a

    def choose(powers):
        """Index of the chosen wave per lane (probability ∝ power) and the sum of the powers."""
        Pm = np.maximum(np.stack(powers, -1), 0.0)
        tot = Pm.sum(-1)
        cum = np.cumsum(Pm, -1)
        u = rng.random(len(tot)) * tot
        idx = np.minimum((u[:, None] >= cum).sum(-1), Pm.shape[1] - 1)
        return idx, tot

    # --- entry: air -> crystal, unpolarized
    crystal, air = media(wl)
    sol = itf.solve(P, air, crystal, vec(np.broadcast_to(N, X.shape)), vec(d))
    stokes = tuple(F(np.full(len(w), v)) for v in (1.0, 0.0, 0.0, 0.0))
    pw = [itf.power(sol, wv, stokes) for wv in sol.waves]
    tw = [sol.waves[2], sol.waves[3]]
    # one kernel: everything read back is evaluated together (reading an unevaluated
    # variable would launch its own kernel and recompute the whole solve)
    dr.eval(pw, [(wv.ray, wv.wave_normal, wv.sheet) for wv in tw])
    outs = [(arr(wv.ray), arr(wv.wave_normal), lanes(wv.sheet, len(w))) for wv in tw]
    idx, tot = choose([np.asarray(p, float) for p in pw])
    w = w * tot
    refl = idx < 2
    tal["reflected_entry"] += float(np.sum(w[refl]))
    m = ~refl
    sel = idx[m] - 2
    ray = np.where(sel[:, None] == 0, outs[0][0][m], outs[1][0][m])
    s = np.where(sel[:, None] == 0, outs[0][1][m], outs[1][1][m])
    sheet = np.where(sel == 0, outs[0][2][m], outs[1][2][m])
    X, w, wl = X[m], w[m], wl[m]

    # --- inside the crystal: to a face along the ray, then the local model again
    exits = []  # (position, direction, weight, bounces)
    for bounce in range(2, depth + 1):
        if len(w) == 0:
            break
        tn = ray @ N
        down = tn < 0
        face_z = np.where(down, 0.0, T)
        zl = (X - Op) @ N
        dist = (face_z - zl) / np.where(tn != 0, tn, 1e-300)
        X = X + dist[:, None] * ray
        loc = (X - Op) @ Rp
        inside = (np.abs(loc[:, 0]) <= bench.plate_size_mm[0] / 2) & (np.abs(loc[:, 1]) <= bench.plate_size_mm[1] / 2) \
            & (tn != 0)
        tal["edges"] += float(np.sum(w[~inside]))
        X, w, wl, s, sheet, down = X[inside], w[inside], wl[inside], s[inside], sheet[inside], down[inside]
        if len(w) == 0:
            break
        crystal, air = media(wl)
        Nin = np.where(down[:, None], N, -N)  # into the incident medium (the crystal)
        mode = P.Int(np.where(sheet > 0, 1, -1).astype(np.int32))
        sol = itf.solve(P, crystal, air, vec(Nin), vec(s), mode=mode)
        pw = [itf.power(sol, wv, None) for wv in sol.waves]
        dr.eval(pw, [(wv.ray, wv.wave_normal, wv.sheet) for wv in sol.waves], sol.total_internal_reflection)
        outs = [(arr(wv.ray), arr(wv.wave_normal), lanes(wv.sheet, len(w))) for wv in sol.waves]
        tir = np.asarray(sol.total_internal_reflection, bool)
        idx, tot = choose([np.asarray(p, float) for p in pw])
        tal["tir_events"] += float(np.sum(w[np.broadcast_to(tir, w.shape)]))
        w = w * tot
        trans = idx >= 2
        ray_n = np.take_along_axis(np.stack([o[0] for o in outs], 1), idx[:, None, None], 1)[:, 0]
        s_n = np.take_along_axis(np.stack([o[1] for o in outs], 1), idx[:, None, None], 1)[:, 0]
        sh_n = np.take_along_axis(np.stack([o[2] for o in outs], 1), idx[:, None], 1)[:, 0]
        up_out = trans & ~down
        tal["escaped_top"] += float(np.sum(w[up_out]))
        dn_out = trans & down
        hist[bounce] += float(np.sum(w[dn_out]))
        exits.append((X[dn_out], s_n[dn_out], w[dn_out]))
        r = ~trans
        X, w, wl, ray, s, sheet = X[r], w[r], wl[r], ray_n[r], s_n[r], sh_n[r]
    tal["depth_cut"] += float(np.sum(w))

    # --- air to the screen plane
    So, Rs = bench.screen_origin, bench.screen_rotation
    Ns = Rs[:, 2]
    W, H = bench.resolution
    sw, sh = bench.screen_size_mm
    for Xe, de, we in exits:
        if len(we) == 0:
            continue
        den = de @ Ns
        t = ((So - Xe) @ Ns) / np.where(den < 0, den, -1.0)
        hitp = (den < 0) & (t >= 0)
        Y = Xe + t[:, None] * de
        loc = (Y - So) @ Rs
        tal["missed_screen"] += float(np.sum(we[~hitp]))
        tal["screen_plane"] += float(np.sum(we[hitp]))
        j = np.floor((loc[:, 0] + sw / 2) / sw * W).astype(np.int64)
        i = np.floor((sh / 2 - loc[:, 1]) / sh * H).astype(np.int64)
        on = hitp & (j >= 0) & (j < W) & (i >= 0) & (i < H)
        tal["screen_image"] += float(np.sum(we[on]))
        img += np.bincount(i[on] * W + j[on], weights=we[on], minlength=W * H)
