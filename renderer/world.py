"""What the tracer renders: crystals, emitting/black surfaces, a camera, as plain data.

:class:`RenderScene` is the renderer's own view of a scene, built from the
scene format by :func:`from_scene` (:mod:`crystalbox.scenes`) or directly by
tests and benchmarks. :func:`build_mitsuba` turns it into a Mitsuba scene:

* crystals: triangle meshes (``mi.Mesh`` filled from vertices and faces,
  outward counter-clockwise triangles), with a ``null`` BSDF for the crystal
  tracer or Mitsuba's ``dielectric`` for an isotropic twin rendered by
  Mitsuba's own ``path`` integrator;
* surfaces (box walls, lamps): rectangles, one-sided, emitting along their
  normal ``edge_u x edge_v`` (inwards for box walls) as Mitsuba ``area``
  emitters whose ``radiance`` is an RGB ``bitmap`` texture, spectrally upsampled
  by Mitsuba (Jakob & Hanika 2019 coefficients, emitters scaled by the D65
  illuminant so that RGB (1, 1, 1) gives luminance 1); non-emitting surfaces
  are black (``diffuse`` with reflectance 0, no emitter).

Shapes are identified per lane by their registry id
(``dr.reinterpret_array(mi.UInt32, si.shape)``).

**Crystals in contact** (twins, intergrowths): two closed crystal meshes may share a
face, e.g. a rhomb split by a twin plane into parts with different optic-axis
orientations. :func:`find_contacts` detects this once per scene (pairs of coplanar,
overlapping triangles with opposite outward normals, within
``RenderScene.contact_tolerance_mm``) and stores, per crystal and per triangle, the
crystal on the other side (0: the ambient medium). The tracer then treats a hit on such
a triangle as a crystal-crystal interface. Scenes without contacts pay only a
bounding-box test at build time.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..optics import Medium, load_material


#: default coplanarity tolerance of touching crystal faces (mm); well below the tracer's
#: ray nudge (2e-5 (1 + |x|) mm, about 1e-3 mm at 50 mm from the origin)
CONTACT_TOLERANCE_MM = 1e-4


@dataclass
class Crystal:
    """A closed crystal: triangles counter-clockwise about the outward normal (mm)."""

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    medium: Medium

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, float)
        self.triangles = np.asarray(self.triangles, np.int64)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3 or len(self.triangles) < 4:
            raise UserError("a crystal needs (V, 3) vertices and at least 4 triangles",
                            field=f"crystals.{self.name}")
        # volume must be positive (outward orientation)
        a, b, c = (self.vertices[self.triangles[:, i]] for i in range(3))
        vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
        if vol <= 0:
            raise UserError("crystal faces must be counter-clockwise seen from outside "
                            f"(signed volume {vol:.4g} mm^3)", field=f"crystals.{self.name}")


@dataclass
class Surface:
    """A rectangle ``origin + s edge_u + t edge_v`` (s, t in [0, 1]) seen from the side of
    ``edge_u x edge_v``; texture coordinate u along edge_u, v along edge_v.

    ``texture``: (H, W, 3) linear sRGB, row 0 at v = 0; or ``rgb`` constant; ``scale``
    multiplies the radiance; ``emitting=False`` makes it black.
    """

    name: str
    origin: np.ndarray
    edge_u: np.ndarray
    edge_v: np.ndarray
    texture: np.ndarray | None = None
    rgb: tuple = (0.0, 0.0, 0.0)
    scale: float = 1.0
    emitting: bool = True
    spectrum: str | None = None  # "E" (equal energy) or "D65" instead of rgb / texture

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.edge_u, self.edge_v)
        return n / np.linalg.norm(n)


@dataclass
class PolarizerSheet:
    """An ideal linear polarizer: a thin rectangle ``origin + s edge_u + t edge_v`` in the
    ambient medium; ``axis``: world direction of the transmitted electric field;
    ``extinction``: intensity transmittance of the crossed component (0 = ideal)."""

    name: str
    origin: np.ndarray
    edge_u: np.ndarray
    edge_v: np.ndarray
    axis: np.ndarray
    extinction: float = 0.0


@dataclass
class RenderScene:
    crystals: list
    surfaces: list
    camera: object
    polarizers: list = field(default_factory=list)
    ambient: Medium = field(default_factory=lambda: Medium(load_material("vacuum")))
    name: str = "scene"
    source_hash: str = ""
    #: faces of two crystals closer than this (mm) and overlapping are in contact
    contact_tolerance_mm: float = CONTACT_TOLERANCE_MM

    def digest(self) -> str:
        """SHA-256 of the geometry, media, textures and camera (the scene hash of outputs)."""
        h = hashlib.sha256()
        h.update(self.source_hash.encode())
        for c in self.crystals:
            h.update(c.vertices.tobytes())
            h.update(c.triangles.tobytes())
            h.update(c.medium.material.name.encode())
            h.update(np.asarray(c.medium.axes).tobytes())
        for s in self.surfaces:
            for v in (s.origin, s.edge_u, s.edge_v):
                h.update(np.asarray(v, float).tobytes())
            if s.texture is not None:
                h.update(np.ascontiguousarray(s.texture, np.float32).tobytes())
            h.update(json.dumps([list(map(float, s.rgb)), s.scale, s.emitting, s.spectrum]).encode())
        for q in self.polarizers:
            for v in (q.origin, q.edge_u, q.edge_v, q.axis):
                h.update(np.asarray(v, float).tobytes())
            h.update(json.dumps([q.extinction]).encode())
        h.update(json.dumps(self.camera.to_dict(), sort_keys=True).encode())
        if self.contact_tolerance_mm != CONTACT_TOLERANCE_MM:
            h.update(json.dumps({"contact_tolerance_mm": self.contact_tolerance_mm}).encode())
        return h.hexdigest()

    def contacts(self) -> "Contacts":
        """The crystal-crystal contacts of this scene (:func:`find_contacts`), cached
        against the crystals' geometry."""
        key = (self.contact_tolerance_mm,
               tuple((id(c), c.vertices.tobytes(), c.triangles.tobytes()) for c in self.crystals))
        cached = getattr(self, "_contacts_cache", None)
        if cached is None or cached[0] != key:
            cached = (key, find_contacts(self.crystals, self.contact_tolerance_mm))
            self._contacts_cache = cached
        return cached[1]

    # effects the tracer needs to know about
    @property
    def dispersive(self) -> bool:
        return any(c.medium.material.dispersive for c in self.crystals) or \
            self.ambient.material.dispersive

    @property
    def anisotropic(self) -> bool:
        return any(c.medium.material.anisotropic for c in self.crystals)

    @property
    def absorbing(self) -> bool:
        return any(c.medium.material.absorbing for c in self.crystals)


# ----------------------------------------------------------------------------- contacts

@dataclass
class Contacts:
    """Crystal-crystal contacts of a scene.

    ``neighbour[i]``: (T_i,) uint32 per triangle of crystal ``i`` (0-based list index):
    index + 1 of the crystal on its other side, 0 for the ambient medium.
    ``pairs``: sorted (i + 1, j + 1) crystal codes in contact, i < j.
    ``area_mm2``: contact area per pair (as seen from the first crystal).
    """

    neighbour: list
    pairs: list
    area_mm2: dict
    tolerance_mm: float

    @property
    def any(self) -> bool:
        return bool(self.pairs)


def _triangle_frames(V, T):
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    n = np.cross(b - a, c - a)
    area2 = np.linalg.norm(n, axis=1)
    n = n / np.maximum(area2, 1e-300)[:, None]
    return a, b, c, n, 0.5 * area2


def _clip_convex(poly, edges_a, edges_b):
    """Sutherland-Hodgman: the 2D polygon ``poly`` clipped by the half-planes left of the
    edges ``edges_a[k] -> edges_b[k]`` (``(b - a) x (p - a) >= 0``) of a counter-clockwise
    convex polygon."""
    out = poly
    for a, b in zip(edges_a, edges_b):
        if len(out) == 0:
            break
        e = b - a
        side = e[0] * (out[:, 1] - a[1]) - e[1] * (out[:, 0] - a[0])  # >= 0: inside (left)
        res = []
        m = len(out)
        for i in range(m):
            p, q = out[i], out[(i + 1) % m]
            sp_, sq = side[i], side[(i + 1) % m]
            if sp_ >= 0:
                res.append(p)
            if (sp_ >= 0) != (sq >= 0):
                t = sp_ / (sp_ - sq)
                res.append(p + t * (q - p))
        out = np.asarray(res) if res else np.zeros((0, 2))
    return out


def _polygon_area(p):
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def find_contacts(crystals, tolerance_mm: float = CONTACT_TOLERANCE_MM) -> Contacts:
    """Faces shared by two crystals (the interfaces of twins and intergrowths).

    A triangle ``t`` of crystal A is in contact with crystal B when B has triangles whose
    vertices lie within ``tolerance_mm`` of ``t``'s plane, whose outward normals are
    opposite to ``t``'s (``n_A . n_B < -0.9999``), and whose overlap with ``t`` (2D
    polygon clipping in the plane) covers ``t`` completely. A triangle only partly covered
    by another crystal's faces is refused (:class:`UserError`): the tracer decides the
    medium per triangle, so the meshes must be split along the contact's outline.
    Cost: a bounding-box test per crystal pair; plane and overlap tests only for pairs
    whose boxes touch.
    """
    K = len(crystals)
    neighbour = [np.zeros(len(c.triangles), np.uint32) for c in crystals]
    pairs, areas = [], {}
    frames = [None] * K
    boxes = [(c.vertices.min(0) - tolerance_mm, c.vertices.max(0) + tolerance_mm) for c in crystals]
    for i in range(K):
        for j in range(i + 1, K):
            lo = np.maximum(boxes[i][0], boxes[j][0])
            hi = np.minimum(boxes[i][1], boxes[j][1])
            if np.any(lo > hi):
                continue
            for k in (i, j):
                if frames[k] is None:
                    frames[k] = _triangle_frames(crystals[k].vertices, crystals[k].triangles)
            found = False
            for x, y in ((i, j), (j, i)):
                covered = _covered_triangles(frames[x], frames[y], tolerance_mm,
                                             crystals[x].name, crystals[y].name)
                if covered.size:
                    found = True
                    if np.any(neighbour[x][covered] != 0):
                        raise UserError(f"a face of crystal {crystals[x].name!r} touches two "
                                        "other crystals", field=f"crystals.{crystals[x].name}")
                    neighbour[x][covered] = y + 1
                    areas[(x + 1, y + 1)] = float(frames[x][4][covered].sum())
            if found:
                pairs.append((i + 1, j + 1))
    return Contacts(neighbour, pairs, areas, float(tolerance_mm))


def _covered_triangles(fa, fb, tol, name_a, name_b):
    """Indices of A's triangles completely covered by B's opposite coplanar triangles."""
    a0, a1, a2, na, area_a = fa
    b0, b1, b2, nb, _ = fb
    out = []
    chunk = max(1, 2_000_000 // max(1, len(b0)))
    for s in range(0, len(a0), chunk):
        sl = slice(s, s + chunk)
        opposite = (na[sl] @ nb.T) < -0.9999
        # B's vertices from A's plane and A's vertices from B's plane (mm)
        off_a = np.einsum("ij,ij->i", na[sl], a0[sl])[:, None]
        off_b = np.einsum("ij,ij->i", nb, b0)[None, :]
        dist = np.zeros(opposite.shape)
        for v in (b0, b1, b2):
            dist = np.maximum(dist, np.abs(na[sl] @ v.T - off_a))
        for v in (a0, a1, a2):
            dist = np.maximum(dist, np.abs(v[sl] @ nb.T - off_b))
        cand = opposite & (dist <= tol)
        for ia_loc in np.unique(np.nonzero(cand)[0]):
            ia = s + ia_loc
            n = na[ia]
            u = a1[ia] - a0[ia]
            u /= np.linalg.norm(u)
            w = np.cross(n, u)
            to2 = lambda p: np.stack([(p - a0[ia]) @ u, (p - a0[ia]) @ w], -1)  # noqa: E731
            tri = to2(np.stack([a0[ia], a1[ia], a2[ia]]))
            got = 0.0
            for ib in np.nonzero(cand[ia_loc])[0]:
                # B's triangle, counter-clockwise about n_B = -n: clockwise in (u, w)
                q = to2(np.stack([b0[ib], b2[ib], b1[ib]]))
                piece = _clip_convex(tri, q, np.roll(q, -1, axis=0))
                got += _polygon_area(piece)
            frac = got / area_a[ia]
            if frac >= 1.0 - 1e-6:
                out.append(ia)
            elif frac > 1e-6:
                raise UserError(
                    f"crystal {name_a!r} touches crystal {name_b!r} over part of a face "
                    f"({100 * frac:.1f} % of a triangle of {area_a[ia]:.4g} mm^2): the tracer "
                    "needs whole triangles in contact; split the meshes along the contact's "
                    "outline", field=f"crystals.{name_a}")
    return np.asarray(out, np.int64)


def _rect_transform(mi, s: Surface):
    u, v = np.asarray(s.edge_u, float), np.asarray(s.edge_v, float)
    n = s.normal
    c = np.asarray(s.origin, float) + (u + v) / 2
    M = np.eye(4)
    M[:3, 0] = u / 2
    M[:3, 1] = v / 2
    M[:3, 2] = n
    M[:3, 3] = c
    return mi.ScalarTransform4f(M.tolist())


def _mesh(mi, name, V, T, bsdf):
    import drjit as dr

    props = mi.Properties()
    props["bsdf"] = bsdf
    m = mi.Mesh(name, len(V), len(T), props, False, False)
    p = mi.traverse(m)
    p["vertex_positions"] = dr.ravel(mi.Point3f(np.ascontiguousarray(V.T, np.float32)))
    p["faces"] = dr.ravel(mi.Vector3u(np.ascontiguousarray(T.T, np.uint32)))
    p.update()
    return m, (props, bsdf)  # the mesh holds raw references: the caller keeps these alive


def build_mitsuba(mi, rs: RenderScene, *, twin_path: bool = False, twin_wavelength_nm=589.3):
    """Mitsuba scene of ``rs``.

    ``twin_path=True`` gives every crystal Mitsuba's ``dielectric`` with its index at
    ``twin_wavelength_nm`` (isotropic crystals only) so Mitsuba's ``path`` can render it.
    Returns ``(scene, info)`` with ``info['crystal_of_id']``: registry id -> crystal
    index + 1 (0: not a crystal), ``info['polarizer_of_id']``: registry id ->
    polarizer index + 1, and ``info['contacts']``: the scene's :class:`Contacts` (the
    triangle order of each crystal mesh is kept, so ``prim_index`` indexes them).
    """
    import drjit as dr

    d = {"type": "scene"}
    keep = []
    for i, c in enumerate(rs.crystals):
        if twin_path:
            if c.medium.material.anisotropic:
                raise UserError(f"crystal {c.name!r} is {c.medium.kind}; Mitsuba's path integrator "
                                "renders isotropic twins only", field=f"crystals.{c.name}")
            n = float(c.medium.principal_indices(twin_wavelength_nm)[0])
            n_amb = float(rs.ambient.principal_indices(twin_wavelength_nm)[0])
            bsdf = mi.load_dict({"type": "dielectric", "int_ior": n, "ext_ior": n_amb})
        else:
            bsdf = mi.load_dict({"type": "null"})
        d[f"crystal_{i}"], held = _mesh(mi, f"crystal_{i}", c.vertices, c.triangles, bsdf)
        keep.append(held)
    for j, s in enumerate(rs.surfaces):
        sd = {"type": "rectangle", "id": f"surface_{j}", "to_world": _rect_transform(mi, s),
              "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]}}}
        if s.emitting:
            if s.spectrum is not None:
                if s.spectrum == "E":
                    rad = {"type": "uniform", "value": float(s.scale)}
                elif s.spectrum == "D65":
                    rad = {"type": "d65", "scale": float(s.scale)}
                else:
                    raise UserError(f"unknown spectrum {s.spectrum!r} (expected 'E', 'D65' or an "
                                    "RGB triple)", field=f"lamps.{s.name}.spectrum")
            elif s.texture is not None:
                tex = np.ascontiguousarray(np.asarray(s.texture, np.float32) * s.scale)
                # Mitsuba's bitmap: row 0 at v = 0 (tests/renderer/test_sensors_spectral.py)
                keep.append(tex)  # Bitmap may alias the NumPy buffer
                rad = {"type": "bitmap", "bitmap": mi.Bitmap(tex), "raw": False,
                       "filter_type": "nearest", "wrap_mode": "clamp"}
                # Mitsuba multiplies an emitter's plain RGB radiance by D65, but not a bitmap's:
                # without this wrapper an RGB texture emits as if lit by illuminant E (too red);
                # tests/renderer/test_emission_colour.py
                rad = {"type": "d65", "nested": rad}
            else:
                rad = {"type": "rgb", "value": [float(x) * s.scale for x in s.rgb]}
            sd["emitter"] = {"type": "area", "radiance": rad}
        d[f"surface_{j}"] = sd
    for j, q in enumerate(rs.polarizers):
        d[f"polarizer_{j}"] = {"type": "rectangle", "id": f"polarizer_{j}",
                               "to_world": _rect_transform(mi, Surface(q.name, q.origin, q.edge_u,
                                                                       q.edge_v)),
                               "bsdf": {"type": "null"}}
    scene = mi.load_dict(d, optimize=False)  # keep every shape (and its id) separate
    keep.extend(v for k, v in d.items() if k.startswith("crystal_"))
    crystal_of_id, polarizer_of_id = {}, {}
    for s in scene.shapes():
        sid = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0])
        crystal_of_id[sid] = 0
        if s.id().startswith("crystal_"):
            crystal_of_id[sid] = int(s.id().split("_")[1]) + 1
        elif s.id().startswith("polarizer_"):
            polarizer_of_id[sid] = int(s.id().split("_")[1]) + 1
    return scene, {"crystal_of_id": crystal_of_id, "polarizer_of_id": polarizer_of_id,
                   "contacts": rs.contacts(), "keepalive": keep}


# ----------------------------------------------------------------------------- from the scene format

def _seen_from_outside(surf: Surface, camera) -> bool:
    """The camera's centre lies on the back (outer) side of this wall's plane."""
    n = np.cross(surf.edge_u, surf.edge_v)  # the emitting, inward side
    return float(np.dot(np.asarray(camera.centre, float) - surf.origin, n)) < 0


def _wall_surface(wall, placement, px_per_mm: float) -> Surface:
    """A box wall as a :class:`Surface`, its texture rasterised at ``px_per_mm``."""
    from ..scenes.texture import read_image_linear

    a, b = wall.size_mm
    u = np.asarray(wall.u_axis, float) * a
    v = np.asarray(wall.v_axis, float) * b
    origin = np.asarray(wall.origin, float)
    flip = np.dot(np.cross(u, v), wall.inward_normal) < 0
    tex, rgb = None, tuple(wall.rgb)
    if wall.kind == "image":
        tex = read_image_linear(wall.image)
    elif wall.kind == "layout":
        W = max(1, int(round(a * px_per_mm)))
        H = max(1, int(round(b * px_per_mm)))
        s = (np.arange(W) + 0.5) / W * a
        t = (np.arange(H) + 0.5) / H * b
        ss, tt = np.meshgrid(s, t)
        pts = (np.asarray(wall.origin, float) + ss[..., None] * wall.u_axis
               + tt[..., None] * wall.v_axis)
        lu, lv = placement.from_world(pts)
        tex = placement.layout.sample(lu, lv, outside_rgb=tuple(wall.rgb)).astype(np.float32)
    if flip:  # emit along the inward normal: run v the other way (rows reversed)
        origin, v = origin + v, -v
        tex = None if tex is None else np.ascontiguousarray(tex[::-1])
    return Surface(wall.name, origin, u, v, texture=tex, rgb=rgb,
                   scale=float(wall.scale), emitting=bool(wall.emits))


def camera_from_scene(cam):
    """The renderer's camera for a scene camera (crystalbox.scenes.model): a
    :class:`crystalbox.camera.Camera` or a :class:`~.sensors.Conoscope`."""
    from . import sensors
    from ..camera import look_at

    if hasattr(cam, "to_camera"):
        camera = cam.to_camera()
        if camera.has_distortion:
            raise UserError("lens distortion is not rendered; undistort the photo instead "
                            "(cv2.undistort) and give distortion = []", field="camera.distortion")
        return camera
    if cam.kind == "conoscope":
        R = look_at(np.zeros(3), -np.asarray(cam.axis, float), cam.up).T
        return sensors.Conoscope(cam.width_px, cam.height_px, float(cam.na),
                                 np.asarray(cam.focus_mm, float), R)
    raise UserError(f"camera kind {cam.kind!r} is not rendered by the crystal tracer yet "
                    "(pinhole, thin_lens, opencv and conoscope are)", field="camera.kind")


def from_scene(scene, *, px_per_mm: float = 4.0) -> RenderScene:
    """Build the renderer's :class:`RenderScene` from a loaded :class:`crystalbox.scenes.model.Scene`."""
    where = str(scene.path) if scene.path else None
    unsupported = [(name, objs) for name, objs in (
        ("plates", scene.plates), ("filters", scene.filters), ("screens", scene.screens))
        if objs]
    if unsupported:
        names = ", ".join(f"{k} ({len(v)})" for k, v in unsupported)
        raise UserError(f"the crystal tracer does not render {names} yet; it renders box walls, "
                        "area lamps, polarizers, crystals and cameras (plates render under a "
                        "conoscope camera, through the thin-plate model)", file=where,
                        field=unsupported[0][0])
    crystals = []
    for c in scene.crystals:
        V, T, _ = c.mesh()
        crystals.append(Crystal(c.name, V, T, c.medium))
    surfaces = []
    camera = camera_from_scene(scene.camera)
    if scene.box is not None:
        for wall in scene.box.walls.values():
            placement = scene.texture if (scene.texture is not None and
                                          scene.texture.wall == wall.name) else None
            surf = _wall_surface(wall, placement, px_per_mm)
            if _seen_from_outside(surf, camera):
                # The paper's walls are one-sided: transparent from outside, opaque inside
                # (section 4.3.1). Only camera rays can meet a wall from outside (rays leaving
                # the convex box never come back), so a black wall between the camera and the
                # box is left out; an emitting one would have to be crossed, not removed.
                if surf.emitting:
                    raise UserError(f"the camera looks through the emitting {wall.name} wall from "
                                    "outside the box; put the camera inside the box or on the side "
                                    "of a black wall", file=where, field=f"box.walls.{wall.name}")
                continue
            surfaces.append(surf)
    for lamp in scene.lamps:
        surfaces.append(_lamp_surface(lamp, where))
    polarizers = []
    for q in scene.polarizers:
        c = q.corners if hasattr(q, "corners") else None
        w, h = q.size_mm
        c = q.pose.point([[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [-w / 2, h / 2, 0]])
        polarizers.append(PolarizerSheet(q.name, c[0], c[1] - c[0], c[2] - c[0],
                                         np.asarray(q.transmission_axis, float),
                                         float(q.extinction)))
    return RenderScene(crystals, surfaces, camera, polarizers=polarizers,
                       ambient=Medium(scene.ambient), name=scene.name, source_hash=scene.sha256)


def _lamp_surface(lamp, where) -> Surface:
    """An area lamp as an emitting rectangle facing ``lamp.direction`` (backward paths can
    reach only emitters with an area: point, spot and directional lamps cannot be hit)."""
    fld = f"lamps.{lamp.name}"
    if lamp.kind != "area":
        raise UserError(f"a {lamp.kind} lamp has no area, so a backward (camera -> light) path "
                        "through specular crystals never reaches it; use kind = \"area\"",
                        file=where, field=f"{fld}.kind")
    if lamp.cone_half_angle_deg < 90.0:
        raise UserError("area lamps with a limited cone are not rendered yet (Lambertian only)",
                        file=where, field=f"{fld}.cone_half_angle_deg")
    if lamp.polarization != "unpolarized":
        raise UserError("polarized lamps are not rendered yet; put a polarizer in front of an "
                        "unpolarized lamp", file=where, field=f"{fld}.polarization")
    origin, eu, ev, _ = lamp_rectangle(lamp)
    if isinstance(lamp.spectrum, str):
        if lamp.spectrum not in ("E", "D65"):
            raise UserError(f"lamp spectrum {lamp.spectrum!r} is not rendered yet (E, D65 or an "
                            "RGB triple are)", file=where, field=f"{fld}.spectrum")
        return Surface(lamp.name, origin, eu, ev, scale=float(lamp.scale), spectrum=lamp.spectrum)
    return Surface(lamp.name, origin, eu, ev, rgb=tuple(lamp.spectrum), scale=float(lamp.scale))


def lamp_rectangle(lamp):
    """An area lamp's rectangle: (corner, edge u, edge v, unit normal n), centred on its position,
    sized ``size_mm`` and facing ``direction`` (u x v along n: it emits along the lamp's direction)."""
    n = np.asarray(lamp.direction, float)
    n = n / np.linalg.norm(n)
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(ref, n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    w, h = lamp.size_mm
    origin = np.asarray(lamp.position_mm, float) - u * w / 2 - v * h / 2
    return origin, u * w, v * h, n
