"""Solid geometry of a scene: convex polyhedra, the calcite cleavage rhomb, meshes.

All lengths are millimetres. A :class:`ConvexPolyhedron` is held both ways a renderer
wants it:

* as half-spaces ``normal . x <= offset`` (unit outward normals, one per face), and
* as a boundary: vertices, one polygon per face (vertex indices counter-clockwise seen
  from outside, i.e. right-handed about the outward normal), triangulated on demand.

Faces carry names (``"top"``, ``"side-1"``, ...) so the renderer and the photo
comparison can say which face a pixel sees.

Constructions
-------------
* :func:`polyhedron_from_planes`: the intersection of half-spaces (must be bounded and
  non-empty; redundant planes are an error, since a named face that does not exist is a
  mistake in the scene).
* :func:`polyhedron_from_vertices`: the convex hull; every given vertex must be a corner
  of the hull (otherwise the solid is not convex, or a vertex is inside it).
* :func:`rhombohedron`: a cleavage rhomb built from its face angle (calcite 101°55′,
  the supplementary 78°05′ follows) and three edge lengths. At the *blunt* corners the
  three face angles are all obtuse; the edge vectors ``e_i`` from a blunt corner make
  the angle ``alpha`` with each other and equal angles ``theta`` with the trigonal axis
  ``c``, with ``cos² theta = (1 + 2 cos alpha) / 3`` (symmetry about ``c``). The optic
  axis of calcite is ``c``; for equal edges it is the line through the two blunt corners.
  For ``alpha = 101°55′`` the face normals make 44.6° with ``c`` (the classical value,
  e.g. Bragg, *The Crystalline State*), which the tests check from the constructed solid.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Calcite cleavage rhomb: obtuse face angle 101°55′ (the acute one is 78°05′).
CALCITE_OBTUSE_DEG = 101.0 + 55.0 / 60.0
CALCITE_ACUTE_DEG = 78.0 + 5.0 / 60.0

_TOL = 1e-9


class GeometryError(ValueError):
    """A geometric construction is impossible; the loader turns it into a UserError."""


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n == 0.0:
        raise GeometryError(f"not a direction: {np.asarray(v).tolist()}")
    return v / n


@dataclass(frozen=True, eq=False)
class ConvexPolyhedron:
    """A bounded convex solid (mm) with named planar faces.

    Attributes
    ----------
    vertices : (V, 3) float
    faces : tuple of index tuples, one polygon per face, counter-clockwise about the
        outward normal.
    normals : (F, 3) unit outward normals.
    offsets : (F,) plane offsets: the solid is ``{x : normals @ x <= offsets}``.
    face_names : one name per face.
    """

    vertices: np.ndarray
    faces: tuple[tuple[int, ...], ...]
    normals: np.ndarray
    offsets: np.ndarray
    face_names: tuple[str, ...]

    def triangulate(self) -> tuple[np.ndarray, np.ndarray]:
        """Fan-triangulate each face: ``(triangles[M, 3] int, face_id[M] int)``.

        Triangles keep the counter-clockwise order, so ``cross(b - a, c - a)`` points
        along the outward normal.
        """
        tris, ids = [], []
        for f, poly in enumerate(self.faces):
            for k in range(1, len(poly) - 1):
                tris.append((poly[0], poly[k], poly[k + 1]))
                ids.append(f)
        return np.asarray(tris, dtype=np.int64), np.asarray(ids, dtype=np.int64)

    def transformed(self, rotation: np.ndarray, translation) -> "ConvexPolyhedron":
        """The solid moved by ``x -> rotation @ x + translation`` (rotation orthonormal)."""
        R = np.asarray(rotation, dtype=float)
        t = np.asarray(translation, dtype=float)
        n = self.normals @ R.T
        return ConvexPolyhedron(self.vertices @ R.T + t, self.faces, n,
                                self.offsets + n @ t, self.face_names)

    @property
    def centroid(self) -> np.ndarray:
        """Volume centroid (mm), from the tetrahedra fanned from the vertex mean."""
        tris, _ = self.triangulate()
        p0 = self.vertices.mean(axis=0)
        a, b, c = (self.vertices[tris[:, i]] - p0 for i in range(3))
        vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
        cen = p0 + (a + b + c) / 4.0
        return (vol[:, None] * cen).sum(axis=0) / vol.sum()

    @property
    def volume(self) -> float:
        """Volume (mm³), divergence theorem over the triangulated boundary."""
        tris, _ = self.triangulate()
        a, b, c = (self.vertices[tris[:, i]] for i in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def contains(self, points, tol: float = 1e-9) -> np.ndarray:
        """Boolean mask of points inside or on the solid."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return np.all(p @ self.normals.T <= self.offsets + tol, axis=1)

    def face_index(self, name: str) -> int:
        return self.face_names.index(name)

    def face_angles_deg(self, vertex: int) -> list[float]:
        """Interior angles (degrees) of every face polygon at ``vertex``."""
        out = []
        for poly in self.faces:
            if vertex in poly:
                k = poly.index(vertex)
                a = self.vertices[poly[k - 1]] - self.vertices[vertex]
                b = self.vertices[poly[(k + 1) % len(poly)]] - self.vertices[vertex]
                cosang = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
                out.append(math.degrees(math.acos(max(-1.0, min(1.0, cosang)))))
        return out


def _order_face(vertices: np.ndarray, idx: list[int], normal: np.ndarray) -> tuple[int, ...]:
    """Sort coplanar vertex indices counter-clockwise about ``normal``."""
    pts = vertices[idx]
    c = pts.mean(axis=0)
    u = pts[0] - c
    u = u - np.dot(u, normal) * normal
    u = _unit(u)
    w = np.cross(normal, u)
    ang = np.arctan2((pts - c) @ w, (pts - c) @ u)
    return tuple(int(idx[i]) for i in np.argsort(ang))


def _merge_close(points: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge points closer than ``1e-7 * scale``; returns (unique points, inverse index)."""
    key = np.round(points / (1e-7 * max(scale, 1e-12))).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return points[first], inverse.reshape(-1)


def polyhedron_from_planes(normals, offsets, names=None) -> ConvexPolyhedron:
    """Intersection of the half-spaces ``normal_i . x <= offset_i`` (mm).

    Normals need not be unit (they and the offsets are scaled together). Raises
    :class:`GeometryError` when the intersection is empty, flat or unbounded, or when a
    plane does not bound a face (redundant), naming that plane.
    """
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    N = np.asarray(normals, dtype=float).reshape(-1, 3)
    d = np.asarray(offsets, dtype=float).reshape(-1)
    if len(N) != len(d):
        raise GeometryError("one offset per plane is needed")
    if len(N) < 4:
        raise GeometryError(f"a bounded solid needs at least 4 planes, got {len(N)}")
    lens = np.linalg.norm(N, axis=1)
    if np.any(lens == 0) or not np.all(np.isfinite(lens)):
        raise GeometryError(f"plane {int(np.argmin(lens))} has a zero normal")
    N = N / lens[:, None]
    d = d / lens
    names = tuple(names) if names is not None else tuple(f"face-{i}" for i in range(len(N)))
    # Chebyshev centre: max r s.t. N x + r <= d (also detects empty/unbounded solids)
    res = linprog(c=[0, 0, 0, -1], A_ub=np.hstack([N, np.ones((len(N), 1))]), b_ub=d,
                  bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if res.status == 3:
        raise GeometryError("the planes do not enclose a bounded solid (it is open on "
                            "some side)")
    if res.status != 0 or res.x[3] <= 1e-9:
        raise GeometryError("the half-spaces have no common interior (empty or flat solid)")
    interior = res.x[:3]
    # bounded iff no direction escapes: maximise +-x, +-y, +-z over the solid
    for axis in np.vstack([np.eye(3), -np.eye(3)]):
        r = linprog(c=-axis, A_ub=N, b_ub=d, bounds=[(None, None)] * 3, method="highs")
        if r.status == 3:
            raise GeometryError("the planes do not enclose a bounded solid (it is open "
                                f"towards {axis.astype(int).tolist()})")
    from scipy.spatial import QhullError

    try:
        hs = HalfspaceIntersection(np.hstack([N, -d[:, None]]), interior)
    except QhullError:
        raise GeometryError("the planes do not form a proper solid") from None
    pts = hs.intersections
    if not np.all(np.isfinite(pts)):
        raise GeometryError("the planes do not enclose a bounded solid")
    scale = float(np.ptp(pts, axis=0).max())
    verts, _ = _merge_close(pts, scale)
    faces = []
    for i in range(len(N)):
        on = np.nonzero(np.abs(verts @ N[i] - d[i]) <= 1e-7 * max(scale, 1.0))[0]
        if len(on) < 3:
            raise GeometryError(f"plane {i} ('{names[i]}') does not bound a face of the "
                                "solid (it is redundant or touches only an edge/corner)")
        faces.append(_order_face(verts, list(on), N[i]))
    used = sorted({v for f in faces for v in f})
    remap = {v: k for k, v in enumerate(used)}
    verts = verts[used]
    faces = tuple(tuple(remap[v] for v in f) for f in faces)
    return ConvexPolyhedron(verts, faces, N, d, names)


def polyhedron_from_vertices(vertices, names=None, tol: float = 1e-7) -> ConvexPolyhedron:
    """Convex hull of ``vertices`` (mm); coplanar hull facets are merged into one face.

    Every given vertex must be a corner of the hull: a vertex inside the hull or in the
    middle of a face or edge means the listed solid is not convex (or has a stray
    point), and raises :class:`GeometryError` naming it. ``names`` (optional) are
    assigned to the merged faces in the order of :func:`_face_order` (by the outward
    normal's direction: sorted by descending z, then y, then x).
    """
    from scipy.spatial import ConvexHull, QhullError

    V = np.asarray(vertices, dtype=float)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 4:
        raise GeometryError("expected at least 4 vertices [x, y, z]")
    if not np.all(np.isfinite(V)):
        raise GeometryError("vertices must be finite numbers")
    scale = float(np.ptp(V, axis=0).max())
    try:
        hull = ConvexHull(V)
    except QhullError:
        raise GeometryError("the vertices are flat (coplanar) or degenerate; a solid is "
                            "needed") from None
    # merge coplanar facets (same plane within tol)
    eq = hull.equations  # n . x + c <= 0 inside, n unit
    planes: list[tuple[np.ndarray, float]] = []
    for n, c in zip(eq[:, :3], eq[:, 3]):
        if not any(np.allclose(n, m, atol=1e-9 + tol) and abs(-c - o) <= tol * max(scale, 1)
                   for m, o in planes):
            planes.append((n, -c))
    N = np.array([p[0] for p in planes])
    d = np.array([p[1] for p in planes])
    corners = []
    for i in range(len(V)):
        on = np.abs(N @ V[i] - d) <= tol * max(scale, 1.0)
        inside = np.all(N @ V[i] - d <= tol * max(scale, 1.0))
        if not inside:  # cannot happen for a hull; defensive
            raise GeometryError(f"vertex {i} is outside its own hull")
        if on.sum() < 3:
            where = "inside the solid" if on.sum() == 0 else "on a face or an edge, not a corner"
            raise GeometryError(
                f"vertex {i} {V[i].tolist()} lies {where}: the listed solid is not convex "
                "(use a mesh for non-convex crystals)")
        corners.append(i)
    order = _face_order(N)
    N, d = N[order], d[order]
    if names is not None and len(names) != len(N):
        raise GeometryError(f"{len(names)} face names given but the hull has {len(N)} faces")
    faces = []
    for i in range(len(N)):
        on = list(np.nonzero(np.abs(V @ N[i] - d[i]) <= tol * max(scale, 1.0))[0])
        faces.append(_order_face(V, on, N[i]))
    names = tuple(names) if names is not None else tuple(f"face-{i}" for i in range(len(N)))
    return ConvexPolyhedron(V.copy(), tuple(faces), N, d, names)


def _face_order(normals: np.ndarray) -> np.ndarray:
    """Deterministic face order: by descending n_z, then n_y, then n_x (rounded)."""
    r = np.round(normals, 9)
    return np.lexsort((-r[:, 0], -r[:, 1], -r[:, 2]))


def rhombohedron(edges_mm=(1.0, 1.0, 1.0), obtuse_deg: float = CALCITE_OBTUSE_DEG
                 ) -> tuple[ConvexPolyhedron, np.ndarray]:
    """A cleavage rhomb lying on a face, and its trigonal (optic) axis ``c``.

    ``edges_mm = (a, b, c)``: lengths of the three edge families. The rhomb lies on the
    face spanned by the ``a`` and ``b`` edges, in the plane ``z = 0`` with the solid
    above it, the ``a`` edge of the bottom face along +x, and the bottom face's centre at
    the origin. Face names: ``"bottom"``, ``"top"`` (parallel to it), and the side faces
    ``"side-1"`` .. ``"side-4"`` (side-1 and side-3 contain ``a`` edges, side-2 and
    side-4 ``b`` edges; side-1 and side-2 are the ones whose outward normals have a
    negative y and positive x component respectively -- see the printed normals).

    Returns ``(polyhedron, c_axis)`` with ``c_axis`` a unit vector pointing up (z > 0),
    parallel to the trisector of the three edges at a blunt corner.
    """
    a_len, b_len, c_len = (float(x) for x in edges_mm)
    if min(a_len, b_len, c_len) <= 0:
        raise GeometryError("rhombohedron edges must be > 0 mm")
    if not (90.0 < obtuse_deg < 120.0):
        raise GeometryError("the obtuse face angle must be between 90 and 120 degrees")
    alpha = math.radians(obtuse_deg)
    cos2 = (1.0 + 2.0 * math.cos(alpha)) / 3.0
    theta = math.acos(math.sqrt(cos2))
    # edge directions from a blunt corner, symmetric about z (the c axis)
    e = np.array([[math.sin(theta) * math.cos(p), math.sin(theta) * math.sin(p), math.cos(theta)]
                  for p in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)])
    A, B, C = a_len * e[0], b_len * e[1], c_len * e[2]
    # rotate so that the (A, B) face is the bottom (outward normal -z) and A is along +x
    n_ab = _unit(np.cross(A, B))  # points to the side of C? choose the outward one
    if np.dot(n_ab, C) > 0:
        n_ab = -n_ab  # outward normal of the face through the origin spanned by A, B
    z_new = -n_ab
    x_new = _unit(A)
    y_new = np.cross(z_new, x_new)
    R = np.array([x_new, y_new, z_new])  # rows: new axes in old coordinates
    A, B, C = R @ A, R @ B, R @ C
    c_axis = R @ np.array([0.0, 0.0, 1.0])
    if c_axis[2] < 0:
        c_axis = -c_axis
    corners = np.array([i * A + j * B + k * C for k in (0, 1) for j in (0, 1) for i in (0, 1)])
    corners -= (A + B) / 2.0  # bottom face centred on the origin
    # faces by planes through the corners: name them by their outward normals
    normals = [np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0])]  # bottom, top
    offsets = [float(np.max(corners @ n)) for n in normals]
    names = ["bottom", "top"]
    side = []
    for u, w in ((A, C), (B, C)):
        n = _unit(np.cross(u, w))
        side.append(n)
    n_a, n_b = side  # n_a: normal of faces containing A and C edges
    cand = []
    for n in (n_a, -n_a, n_b, -n_b):
        cand.append((n, float(np.max(corners @ n))))
    # side-1: A-face with n_y < 0; side-3 its opposite; side-2: B-face with larger n_x
    a_faces = sorted(cand[:2], key=lambda t: t[0][1])
    b_faces = sorted(cand[2:], key=lambda t: -t[0][0])
    ordered = [a_faces[0], b_faces[0], a_faces[1], b_faces[1]]
    for k, (n, o) in enumerate(ordered, start=1):
        normals.append(n)
        offsets.append(o)
        names.append(f"side-{k}")
    poly = polyhedron_from_planes(np.array(normals), np.array(offsets), names)
    return poly, c_axis


def box_polyhedron(size_mm, names=("top", "bottom", "side-1", "side-2", "side-3", "side-4")
                   ) -> ConvexPolyhedron:
    """Axis-aligned box ``[-w/2, w/2] x [-d/2, d/2] x [0, h]`` (a slab for plates)."""
    w, dd, h = (float(x) for x in size_mm)
    N = np.array([[0, 0, 1], [0, 0, -1], [0, -1, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0]], float)
    off = np.array([h, 0.0, dd / 2, w / 2, dd / 2, w / 2])
    return polyhedron_from_planes(N, off, names)


# ----------------------------------------------------------------------------- meshes

@dataclass(frozen=True, eq=False)
class TriangleMesh:
    """A closed triangle mesh (mm) with a face-group name per triangle."""

    vertices: np.ndarray
    triangles: np.ndarray
    face_id: np.ndarray
    face_names: tuple[str, ...] = field(default=("mesh",))

    def transformed(self, rotation, translation) -> "TriangleMesh":
        R = np.asarray(rotation, dtype=float)
        return TriangleMesh(self.vertices @ R.T + np.asarray(translation, float),
                            self.triangles, self.face_id, self.face_names)

    @property
    def volume(self) -> float:
        a, b, c = (self.vertices[self.triangles[:, i]] for i in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _check_closed(tris: np.ndarray) -> None:
    """Each undirected edge must be used exactly twice, once in each direction."""
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    und = np.sort(e, axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    if np.any(counts != 2):
        raise GeometryError(f"the mesh is not closed: {int(np.sum(counts != 2))} edges are not "
                            "shared by exactly two triangles (a crystal must be a closed solid)")
    _, dcounts = np.unique(e, axis=0, return_counts=True)
    if np.any(dcounts != 1):
        raise GeometryError("the mesh's triangles are not consistently oriented")


def load_obj(path: Path) -> TriangleMesh:
    """Wavefront OBJ: ``v`` and ``f`` records (polygons fanned), groups from ``g``/``o``.

    Only geometry is read: materials, normals and texture coordinates are ignored.
    """
    verts, tris, ids, names = [], [], [], []
    current = None
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            try:
                if parts[0] == "v":
                    verts.append([float(x) for x in parts[1:4]])
                elif parts[0] in ("g", "o"):
                    current = " ".join(parts[1:]) or None
                elif parts[0] == "f":
                    idx = []
                    for tok in parts[1:]:
                        k = int(tok.split("/")[0])
                        idx.append(k - 1 if k > 0 else len(verts) + k)
                    if current is None:
                        current = "mesh"
                    if current not in names:
                        names.append(current)
                    for j in range(1, len(idx) - 1):
                        tris.append((idx[0], idx[j], idx[j + 1]))
                        ids.append(names.index(current))
            except (ValueError, IndexError):
                raise GeometryError(f"line {lineno}: cannot read {parts[0]!r} record") from None
    return _finish_mesh(verts, tris, ids, names or ["mesh"])


def load_ply(path: Path) -> TriangleMesh:
    """PLY (ascii, binary_little_endian or binary_big_endian): vertex x, y, z and
    face vertex_indices (polygons fanned); other properties are skipped."""
    with open(path, "rb") as fh:
        if fh.readline().strip() != b"ply":
            raise GeometryError("not a PLY file (first line is not 'ply')")
        fmt, elements = None, []
        while True:
            line = fh.readline()
            if not line:
                raise GeometryError("PLY header has no end_header")
            tok = line.decode("ascii", "replace").split()
            if not tok or tok[0] in ("comment", "obj_info"):
                continue
            if tok[0] == "format":
                fmt = tok[1]
            elif tok[0] == "element":
                elements.append([tok[1], int(tok[2]), []])
            elif tok[0] == "property":
                elements[-1][2].append(tok[1:])
            elif tok[0] == "end_header":
                break
        body = fh.read()
    types = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
             "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
             "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
             "float64": "f8"}
    verts, faces = None, []
    if fmt == "ascii":
        nums = body.decode("ascii", "replace").split()
        pos = 0
        for name, count, props in elements:
            rows = []
            for _ in range(count):
                row = []
                for p in props:
                    if p[0] == "list":
                        n = int(nums[pos]); pos += 1
                        row.append([float(x) for x in nums[pos:pos + n]]); pos += n
                    else:
                        row.append(float(nums[pos])); pos += 1
                rows.append(row)
            if name == "vertex":
                pn = [p[-1] for p in props]
                verts = [[r[pn.index(k)] for k in "xyz"] for r in rows]
            elif name == "face":
                pn = [p[-1] for p in props]
                key = "vertex_indices" if "vertex_indices" in pn else "vertex_index"
                faces = [[int(i) for i in r[pn.index(key)]] for r in rows]
    elif fmt in ("binary_little_endian", "binary_big_endian"):
        end = "<" if fmt == "binary_little_endian" else ">"
        pos = 0
        for name, count, props in elements:
            if all(p[0] != "list" for p in props):
                dt = np.dtype([(p[1], end + types[p[0]]) for p in props])
                arr = np.frombuffer(body, dtype=dt, count=count, offset=pos)
                pos += dt.itemsize * count
                if name == "vertex":
                    verts = np.stack([arr[k].astype(float) for k in "xyz"], axis=1)
                continue
            rows = []
            for _ in range(count):
                row = {}
                for p in props:
                    if p[0] == "list":
                        ct, it = np.dtype(end + types[p[1]]), np.dtype(end + types[p[2]])
                        n = int(np.frombuffer(body, ct, 1, pos)[0]); pos += ct.itemsize
                        row[p[3]] = np.frombuffer(body, it, n, pos).astype(int); pos += it.itemsize * n
                    else:
                        t = np.dtype(end + types[p[0]])
                        row[p[1]] = np.frombuffer(body, t, 1, pos)[0]; pos += t.itemsize
                rows.append(row)
            if name == "face":
                key = "vertex_indices" if rows and "vertex_indices" in rows[0] else "vertex_index"
                faces = [list(r[key]) for r in rows]
    else:
        raise GeometryError(f"unsupported PLY format {fmt!r}")
    if verts is None:
        raise GeometryError("PLY file has no vertex element")
    tris = [(f[0], f[j], f[j + 1]) for f in faces for j in range(1, len(f) - 1)]
    return _finish_mesh(verts, tris, [0] * len(tris), ["mesh"])


def _finish_mesh(verts, tris, ids, names) -> TriangleMesh:
    V = np.asarray(verts, dtype=float).reshape(-1, 3)
    T = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    if len(T) == 0:
        raise GeometryError("the mesh has no faces")
    if T.min() < 0 or T.max() >= len(V):
        raise GeometryError("a face refers to a vertex that does not exist")
    _check_closed(T)
    mesh = TriangleMesh(V, T, np.asarray(ids, dtype=np.int64), tuple(names))
    if mesh.volume < 0:  # inward-facing: flip to outward normals
        mesh = TriangleMesh(V, T[:, ::-1].copy(), mesh.face_id, mesh.face_names)
    return mesh


def load_mesh(path: Path) -> TriangleMesh:
    """Read a PLY or OBJ mesh (by suffix)."""
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return load_obj(path)
    if suffix == ".ply":
        return load_ply(path)
    raise GeometryError(f"unsupported mesh format {suffix!r}: expected .ply or .obj")


def write_ply(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """Binary little-endian PLY with float32 vertices and int32 triangle indices."""
    V = np.ascontiguousarray(vertices, dtype="<f4")
    T = np.asarray(triangles, dtype="<i4")
    header = (f"ply\nformat binary_little_endian 1.0\ncomment written by crystalbox\n"
              f"element vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\n"
              f"element face {len(T)}\nproperty list uchar int vertex_indices\nend_header\n")
    rec = np.empty(len(T), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = T
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(V.tobytes())
        fh.write(rec.tobytes())
