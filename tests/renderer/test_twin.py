"""Crystals in contact: a twin plane between two calcite parts (crystal-crystal interfaces).

(a) A rhomb split by an oblique plane into two parts with the SAME optic axis must render
    like the unsplit rhomb (the contact is optically invisible: the local model gives the
    same mode with power 1 across it); block t-statistics of the pixel differences.
(b) With the upper part's optic axis turned by 90 deg about the twin-plane normal, looking
    straight down through the top face: the o-wave of the upper part enters the lower part
    as its e-wave and vice versa (at normal incidence the principal planes of the two parts
    are crossed), so the texture is seen twice, shifted by ``(h/2) tan(walk-off)`` along the
    optic-axis projection of the upper part and of the lower part only: separation
    ``(h/2) tan(w) (p_B - p_A)``, ``|sep| = d / sqrt(2)`` (d = h tan w of the unsplit rhomb,
    as in test_doubling.py); and with the axis turned by an oblique rotation the image differs
    from the untwinned one wherever the crystal is seen, and only there.
(c) Furnace: two touching lossless crystals (calcite/calcite with different orientations,
    calcite/BK7) in a closed uniformly emitting box stay invisible and unpolarized.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from renderer_scenes import box_with_crystal, xcorr_peaks


def _blocks_t(D, b=6, mask=None):
    """Student t of the mean of D over each b x b block (inside ``mask``), and the two-sided
    0.1 % Bonferroni bound for the largest |t| of that many blocks (t with b*b - 1 degrees of freedom)."""
    t = []
    H, W = D.shape
    for i in range(0, H - b + 1, b):
        for j in range(0, W - b + 1, b):
            if mask is not None and not mask[i:i + b, j:j + b].all():
                continue
            d = D[i:i + b, j:j + b].ravel()
            s = d.std(ddof=1)
            t.append(d.mean() / (s / np.sqrt(d.size)) if s > 0 else 0.0)
    return np.asarray(t), stats.t.ppf(1 - 0.001 / (2 * max(len(t), 1)), df=b * b - 1)


def _rhomb(edges, material="calcite"):
    from crystalbox.optics import Medium, axes_from_optic_axis, load_material
    from crystalbox.scenes.geometry import rhombohedron

    poly, c = rhombohedron(edges)
    return poly, c, Medium(load_material(material), axes_from_optic_axis(c))


def _split(poly, med, normal, offset, angle_deg=0.0, axis_turn=(0.0, 0.0, 1.0)):
    from crystalbox.calibrate.crystal_shot import split_crystal

    return split_crystal(((poly.normals, poly.offsets), med, "rhomb"), normal=normal,
                         offset_mm=offset, angle_deg=angle_deg, gap_mm=0.0, axis_turn=axis_turn)


def _oblique_scene(crystals, W=42):
    """A textured floor, the rhomb on it, a camera looking obliquely at it (top and two
    side faces visible: paths cross the twin plane after refraction and reflections)."""
    from crystalbox.camera import Camera
    from crystalbox.renderer.world import RenderScene, Surface

    rng = np.random.default_rng(0)
    tex = rng.uniform(0.05, 1.0, (80, 80, 1)).repeat(3, axis=2).astype(np.float32)
    floor = Surface("floor", np.array([-40.0, -40.0, -0.01]), np.array([80.0, 0, 0]),
                    np.array([0, 80.0, 0]), texture=tex)
    cam = Camera.looking_at(W, W, 34.0, position=(12.0, -38.0, 40.0), target=(0.0, 0.0, 5.0))
    return RenderScene(list(crystals), [floor], cam)


def _settings(depth):
    from crystalbox.renderer import spectral as sp
    from crystalbox.renderer.tracer import TraceSettings

    return TraceSettings(max_depth=depth,
                         spectral=sp.SpectralSettings(mode="fixed", wavelengths_nm=(589.3,)))


def test_contacts_found_once_per_face():
    """Detection: the cut faces of the two parts, and nothing else; none with a gap;
    a partial overlap is refused with a message naming the crystals."""
    from crystalbox.calibrate.crystal_shot import split_crystal
    from crystalbox.errors import UserError
    from crystalbox.renderer.world import Crystal, find_contacts
    from crystalbox.scenes.geometry import box_polyhedron

    poly, c, med = _rhomb((20.0, 16.0, 11.0))
    A, B = _split(poly, med, (0.3, 0.2, 1.0), 5.0)
    ct = find_contacts([A, B])
    assert ct.pairs == [(1, 2)]
    # the contact area is the cut polygon's area, computed independently from its corners
    n = np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])
    cut = [f for f, nn in zip(A.vertices[A.triangles], np.cross(
        A.vertices[A.triangles[:, 1]] - A.vertices[A.triangles[:, 0]],
        A.vertices[A.triangles[:, 2]] - A.vertices[A.triangles[:, 0]])) if nn @ n > 0
           and abs(f.mean(0) @ n - 5.0) < 1e-9]
    area = sum(0.5 * np.linalg.norm(np.cross(t[1] - t[0], t[2] - t[0])) for t in cut)
    assert abs(ct.area_mm2[(1, 2)] - area) < 1e-9 * area and abs(ct.area_mm2[(2, 1)] - area) < 1e-6 * area
    assert (ct.neighbour[0] > 0).sum() == len(cut) and set(ct.neighbour[0].tolist()) == {0, 2}
    gapped = split_crystal(((poly.normals, poly.offsets), med, "rhomb"), normal=(0.3, 0.2, 1.0),
                           offset_mm=5.0, angle_deg=0.0, gap_mm=0.05)
    assert not find_contacts(gapped).any
    # a small box standing on a big one: part of the big one's top face is in contact
    big = box_polyhedron((10.0, 10.0, 2.0))
    small = box_polyhedron((4.0, 4.0, 2.0))
    tb, _ = big.triangulate()
    ts, _ = small.triangulate()
    zb = big.vertices[:, 2].max() - small.vertices[:, 2].min()
    crystals = [Crystal("big", big.vertices, tb, med),
                Crystal("small", small.vertices + [0.0, 0.0, zb], ts, med)]
    with pytest.raises(UserError, match="'big' touches crystal 'small' over part of a face"):
        find_contacts(crystals)


@pytest.mark.slow
def test_identical_twin_is_invisible():
    from crystalbox.renderer.render import render
    from crystalbox.renderer.world import Crystal

    poly, c, med = _rhomb((20.0, 16.0, 11.0))
    tris, _ = poly.triangulate()
    whole = Crystal("rhomb", poly.vertices, tris, med)
    parts = _split(poly, med, (0.3, 0.2, 1.0), 5.0)
    st = _settings(40)
    spp = 96
    img_w, meta_w = render(_oblique_scene([whole]), st, spp=spp, seed=1)
    img_s, meta_s = render(_oblique_scene(parts), st, spp=spp, seed=2)
    n_paths = img_s.shape[0] * img_s.shape[1] * spp
    # without the contact the paths crossing the cut would leave into "air" and then meet
    # the other part's faces from inside with the wrong medium: they would be lost
    assert meta_s["paths_lost"] <= 1e-4 * n_paths, meta_s["paths_lost"]
    assert meta_s["paths_truncated_at_max_depth"] <= 1e-3 * n_paths
    D = img_s[..., 3] - img_w[..., 3]
    t, bound = _blocks_t(D)
    print(f"identical twin: max |t| = {np.max(np.abs(t)):.2f} over {len(t)} blocks "
          f"(bound {bound:.2f}); mean difference {D.mean():.3g} of {img_w[..., 3].mean():.3g}")
    assert np.max(np.abs(t)) < bound
    assert abs(D.mean()) < 5 * D.std(ddof=1) / np.sqrt(D.size)
    # chi^2 of all block t-statistics (each ~ t(35), variance 35/33)
    chi2 = float(np.sum(t**2) / (35 / 33))
    assert chi2 < stats.chi2.ppf(0.999, len(t)), chi2


@pytest.mark.slow
def test_turned_twin_changes_only_what_is_seen_through_it():
    from crystalbox.renderer.render import render
    from crystalbox.renderer.world import Crystal

    poly, c, med = _rhomb((20.0, 16.0, 11.0))
    tris, _ = poly.triangulate()
    whole = Crystal("rhomb", poly.vertices, tris, med)
    parts = _split(poly, med, (0.3, 0.2, 1.0), 5.0, angle_deg=50.0, axis_turn=(1.0, -0.5, 0.3))
    st = _settings(40)
    rs_w = _oblique_scene([whole])
    img_w, _ = render(rs_w, st, spp=64, seed=1)
    img_s, meta = render(_oblique_scene(parts), st, spp=64, seed=2)
    # pixels whose rays cannot meet the crystal: outside the projected convex hull
    from scipy.spatial import Delaunay

    cam = rs_w.camera
    proj = cam.project(poly.vertices)
    hull = Delaunay(proj)
    H, W = img_w.shape[:2]
    yy, xx = np.mgrid[0:H, 0:W]
    centres = np.stack([xx, yy], -1).reshape(-1, 2)  # OpenCV's pixel centres
    # grow the silhouette by a pixel (pixel footprints, not centres)
    inside = np.zeros(H * W, bool)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            inside |= hull.find_simplex(centres + [dx, dy]) >= 0
    inside = inside.reshape(H, W)
    D = img_s[..., 3] - img_w[..., 3]
    t_out, bound = _blocks_t(D, mask=~inside)
    # the noise of a difference, from a second render of the untwinned rhomb: inside the
    # silhouette the twinned image must differ far beyond it (a shifted random texture
    # averages out over blocks, so per-pixel mean squares are compared)
    img_w2, _ = render(rs_w, st, spp=64, seed=3)
    D0 = img_w2[..., 3] - img_w[..., 3]
    ratio_in = float(np.mean(D[inside] ** 2) / np.mean(D0[inside] ** 2))
    ratio_out = float(np.mean(D[~inside] ** 2) / np.mean(D0[~inside] ** 2))
    print(f"turned twin: outside {len(t_out)} blocks max |t| {np.max(np.abs(t_out)):.2f} "
          f"(bound {bound:.2f}), mean-square difference / noise: inside {ratio_in:.2f} "
          f"({inside.sum()} px), outside {ratio_out:.2f} ({(~inside).sum()} px)")
    assert len(t_out) >= 5
    assert np.max(np.abs(t_out)) < bound  # the floor seen directly: unchanged
    assert ratio_out < 1.0 + 6 * math.sqrt(2.0 / (~inside).sum())
    # seen through the twin plane: changed (under the null the ratio is 1 +- sqrt(2/n))
    assert ratio_in > 1.0 + 12 * math.sqrt(2.0 / inside.sum())
    assert meta["paths_lost"] <= 1e-4 * H * W * 64


@pytest.mark.slow
def test_crossed_twin_swaps_o_and_e_images():
    """Straight down through the top face; the upper half's optic axis turned 90 deg about
    the (horizontal) twin plane's normal: two images, separated by (h/2) tan w (p_B - p_A)."""
    from crystalbox.camera import Camera
    from crystalbox.optics import load_material
    from crystalbox.renderer.render import render
    from crystalbox.renderer.world import RenderScene, Surface

    poly, c, med = _rhomb((40.0, 32.0, 22.0))
    h = poly.vertices[:, 2].max() - poly.vertices[:, 2].min()
    lower, upper = _split(poly, med, (0.0, 0.0, 1.0), h / 2, angle_deg=90.0,
                          axis_turn=(0.0, 0.0, 1.0))
    V_shift = np.array([0.0, 0.0, 0.01])
    for p in (lower, upper):
        p.vertices = p.vertices + V_shift
    top = poly.faces[poly.face_index("top")]
    centre = poly.vertices[list(top)].mean(axis=0)
    rng = np.random.default_rng(0)
    L = 120.0
    tex = rng.uniform(0.05, 1.0, (480, 480, 1)).repeat(3, axis=2).astype(np.float32)
    floor = Surface("floor", np.array([-L / 2, -L / 2, 0.0]), np.array([L, 0, 0]),
                    np.array([0, L, 0]), texture=tex)
    W = 112
    span = 16.0
    cam = Camera.looking_at(W, W, math.degrees(2 * math.atan(span / 2 / 1500.0)),
                            position=(centre[0], centre[1], 1500.0),
                            target=(centre[0], centre[1], 0.0), up=(0.0, 1.0, 0.0))
    st = _settings(8)
    img, meta = render(RenderScene([lower, upper], [floor], cam), st, spp=16, seed=1)
    bare, _ = render(RenderScene([], [floor], cam), st, spp=4, seed=2)
    xc, (p1, p2, p3), (r1, r2, _) = xcorr_peaks(img[..., 3], bare[..., 3], 3)
    sep = r2 - r1
    # prediction (589.3 nm): each half walks the e-wave off by (h/2) tan w along its own
    # optic axis' projection; image x = world x, image y = -world y
    n_o, _, n_e = (float(x) for x in load_material("calcite").principal_indices(589.3))
    theta_wave = math.acos(abs(c[2]))
    walk = math.atan((n_o / n_e) ** 2 * math.tan(theta_wave)) - theta_wave
    px_per_mm = cam.fx / 1500.0
    p_A = np.array([c[0], c[1]]) / np.hypot(c[0], c[1])
    p_B = np.array([-p_A[1], p_A[0]])  # turned 90 deg about z
    pred_world = 0.5 * h * math.tan(walk) * (p_B - p_A) * px_per_mm
    pred = np.array([pred_world[0], -pred_world[1]])
    err = min(np.linalg.norm(sep - pred), np.linalg.norm(sep + pred))
    untwinned = h * math.tan(walk) * px_per_mm
    print(f"crossed twin: separation {sep} px, predicted +-{pred} px (|d| {np.linalg.norm(pred):.2f}"
          f" px; untwinned {untwinned:.2f} px); third peak {xc[p3] / xc[p1]:.2f} of the first")
    assert err < 0.05 * np.linalg.norm(pred), (sep, pred)
    # two images of about equal weight, and no third (the o->o and e->e couplings vanish)
    assert xc[p2] > 0.5 * xc[p1]
    assert xc[p3] < 0.25 * xc[p1]
    assert meta["paths_lost"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("second", ["calcite", "bk7"])
def test_touching_crystals_vanish_in_a_furnace(second):
    from crystalbox.optics import Medium, load_material, rotation_matrix
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings

    R = rotation_matrix((1.0, 2.0, 3.0), 37.0)
    rs = box_with_crystal("calcite", R)
    empty = box_with_crystal("calcite", R)
    empty.crystals = []
    from crystalbox.scenes.geometry import polyhedron_from_vertices

    V0 = rs.crystals[0].vertices
    poly = polyhedron_from_vertices(V0)
    med = rs.crystals[0].medium
    A, B = _split(poly, med, (0.4, -0.3, 1.0), float(V0.mean(0) @ (np.array([0.4, -0.3, 1.0])
                                                                   / np.linalg.norm([0.4, -0.3, 1.0]))),
                  angle_deg=55.0, axis_turn=(0.2, 1.0, 0.1))
    if second != "calcite":
        B.medium = Medium(load_material(second))
    rs.crystals = [A, B]
    assert rs.contacts().pairs == [(1, 2)]
    st = TraceSettings(max_depth=40)
    img, meta = render(rs, st, spp=128, seed=1)
    ref, _ = render(empty, st, spp=128, seed=2)
    n = img.shape[0] * img.shape[1] * 128
    assert meta["paths_truncated_at_max_depth"] <= 10
    assert meta["paths_lost"] <= 1e-4 * n
    D = img[..., 3] - ref[..., 3]
    t, bound = _blocks_t(D)
    print(f"furnace calcite+{second}: max |t| {np.max(np.abs(t)):.2f} (bound {bound:.2f}), "
          f"mean ratio {img[..., 3].mean() / ref[..., 3].mean():.5f}")
    assert np.max(np.abs(t)) < bound
    assert abs(D.mean()) < 5 * D.std(ddof=1) / np.sqrt(D.size)
    for k in (4, 5, 6):
        s = img[..., k]
        assert abs(s.mean()) < 5 * s.std(ddof=1) / np.sqrt(D.size) + 1e-4, (second, k, s.mean())
