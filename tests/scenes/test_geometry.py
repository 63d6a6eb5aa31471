"""Geometry: the calcite rhomb against the published angles, polyhedra, meshes."""
import math

import numpy as np
import pytest

import crystalbox  # noqa: F401
from crystalbox.scenes import geometry as g


def _deg(a, b):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(a, b))))))


def test_rhomb_face_angles_are_the_cleavage_angles():
    poly, _ = g.rhombohedron((1.0, 1.0, 1.0))
    angles = sorted({round(a, 6) for v in range(8) for a in poly.face_angles_deg(v)})
    assert angles == pytest.approx([78 + 5 / 60, 101 + 55 / 60], abs=1e-6)


def test_optic_axis_through_blunt_corners_is_44_6_deg_from_every_face_normal():
    # calcite's cleavage rhomb: the optic axis runs through the two blunt corners (three obtuse
    # face angles) and makes 44.6 deg with the normal of every cleavage face
    poly, c_axis = g.rhombohedron((1.0, 1.0, 1.0))
    blunt = [v for v in range(8) if all(a > 90 for a in poly.face_angles_deg(v))]
    assert len(blunt) == 2
    diagonal = poly.vertices[blunt[1]] - poly.vertices[blunt[0]]
    diagonal /= np.linalg.norm(diagonal)
    assert _deg(diagonal, c_axis) == pytest.approx(0.0, abs=1e-6)
    for n in poly.normals:
        assert _deg(n, diagonal) == pytest.approx(44.6, abs=0.05)


def test_unequal_rhomb_keeps_angles_and_lies_on_its_bottom_face():
    poly, c_axis = g.rhombohedron((40.0, 32.0, 22.0))
    for n in poly.normals:
        assert _deg(n, c_axis) == pytest.approx(44.6, abs=0.05)
    bottom = poly.face_index("bottom")
    assert np.allclose(poly.normals[bottom], [0, 0, -1])
    assert poly.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    # volume of the parallelepiped: a b c sqrt(1 - 3 cos^2 + 2 cos^3)
    ca = math.cos(math.radians(g.CALCITE_OBTUSE_DEG))
    expected = 40 * 32 * 22 * math.sqrt(1 - 3 * ca**2 + 2 * ca**3)
    assert poly.volume == pytest.approx(expected, rel=1e-10)


def test_triangles_face_outward():
    poly, _ = g.rhombohedron((3.0, 2.0, 1.0))
    tris, ids = poly.triangulate()
    V = poly.vertices
    n = np.cross(V[tris[:, 1]] - V[tris[:, 0]], V[tris[:, 2]] - V[tris[:, 0]])
    assert np.all(np.einsum("ij,ij->i", n, poly.normals[ids]) > 0)


def test_planes_and_vertices_give_the_same_cube():
    N = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
    cube = g.polyhedron_from_planes(N, [1] * 6)
    assert cube.volume == pytest.approx(8.0)
    hull = g.polyhedron_from_vertices(cube.vertices)
    assert hull.volume == pytest.approx(8.0)
    assert len(hull.faces) == 6


def test_non_convex_vertices_and_bad_planes_are_refused():
    cube = [[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    with pytest.raises(g.GeometryError, match="inside the solid"):
        g.polyhedron_from_vertices(cube + [[0.5, 0.5, 0.5]])
    with pytest.raises(g.GeometryError, match="not a corner|on a face"):
        g.polyhedron_from_vertices(cube + [[0.5, 0.5, 1.0]])
    with pytest.raises(g.GeometryError, match="bounded"):
        g.polyhedron_from_planes([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], [1] * 4)
    with pytest.raises(g.GeometryError, match="redundant"):
        N = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [1, 0, 0]]
        g.polyhedron_from_planes(N, [1, 1, 1, 1, 1, 1, 5])


def test_mesh_round_trip_ply_and_obj(tmp_path):
    poly, _ = g.rhombohedron((2.0, 2.0, 1.0))
    tris, _ = poly.triangulate()
    g.write_ply(tmp_path / "r.ply", poly.vertices, tris)
    m = g.load_mesh(tmp_path / "r.ply")
    assert m.volume == pytest.approx(poly.volume, rel=1e-6)  # float32 vertices
    lines = [f"v {x} {y} {z}" for x, y, z in poly.vertices]
    lines += ["g top"] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in tris[::-1]]  # inward
    (tmp_path / "r.obj").write_text("\n".join(lines))
    m2 = g.load_mesh(tmp_path / "r.obj")
    assert m2.volume == pytest.approx(poly.volume, rel=1e-12)  # flipped to outward
    (tmp_path / "open.obj").write_text("\n".join(lines[:-1]))
    with pytest.raises(g.GeometryError, match="not closed"):
        g.load_mesh(tmp_path / "open.obj")
