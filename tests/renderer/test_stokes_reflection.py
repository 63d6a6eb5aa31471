"""Stokes output against Fresnel: unpolarized light reflected by glass (n = 1.5) at 45 deg.

The camera looks at a thick glass slab at 45 deg incidence in the y-z plane and sees the
mirror image of a small white panel (nothing else emits). Reflected light is partly
s-polarized, E along world x = image right (e1 of the output basis), so
S1/S0 = (R_s - R_p)/(R_s + R_p) and S0 = (R_s + R_p)/2 Y_panel, with R_s = 0.092013,
R_p = 0.008466 (Fresnel, Born & Wolf §1.5.3), S2 = S3 = 0. (S1/S0 is exact per path; S0 carries
the binomial noise of choosing reflection with probability R.) Light refracted into the slab and
reflected at its bottom leaves 53 mm away and misses the panel.
"""
from __future__ import annotations

import numpy as np

import crystalbox  # noqa: F401


def test_reflected_stokes_matches_fresnel():
    from crystalbox.camera import Camera
    from crystalbox.optics import Medium, material_from_dict
    from crystalbox.renderer.render import render
    from crystalbox.renderer.tracer import TraceSettings
    from crystalbox.renderer.world import Crystal, RenderScene, Surface
    from crystalbox.scenes.geometry import box_polyhedron

    slab = box_polyhedron((400.0, 400.0, 50.0))
    tris, _ = slab.triangulate()
    V = slab.vertices - np.array([0.0, 0.0, 50.0])  # top face at z = 0
    glass = Medium(material_from_dict({"kind": "isotropic", "index": {"n": {"n": 1.5}}}))
    s45 = np.sqrt(0.5)
    refl = np.array([0.0, s45, s45])
    c = 200.0 * refl  # panel centre, facing the origin
    u = np.array([30.0, 0.0, 0.0])
    v = np.cross(-refl, u)
    v = 30.0 * v / np.linalg.norm(v)  # u x v points back to the origin
    panel = Surface("panel", c - u / 2 - v / 2, u, v, rgb=(1.0, 1.0, 1.0))
    assert np.dot(panel.normal, -refl) > 0.999
    cam = Camera.looking_at(16, 16, 1.0, position=tuple(300.0 * np.array([0.0, -s45, s45])),
                            target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0))
    st = TraceSettings(max_depth=6)
    spp = 1024
    img, _ = render(RenderScene([Crystal("slab", V, tris, glass)], [panel], cam), st,
                    spp=spp, seed=0)
    direct_cam = Camera.looking_at(8, 8, 1.0, position=(0.0, 0.0, 0.0), target=tuple(c),
                                   up=(0.0, 0.0, 1.0))
    direct, _ = render(RenderScene([], [panel], direct_cam), st, spp=256, seed=1)
    Rs, Rp = 0.092013, 0.008466
    S0, S1, S2, S3 = (img[..., k].mean() for k in (3, 4, 5, 6))
    Y = direct[..., 3].mean()
    print("S0/Y", S0 / Y, "S1/S0", S1 / S0, "S2/S0", S2 / S0, "S3/S0", S3 / S0, "Y", Y)
    # each path reflects with probability R = (Rs + Rp)/2 (weight 1): binomial noise
    R = (Rs + Rp) / 2
    n_paths = img.shape[0] * img.shape[1] * spp
    sigma = np.sqrt((1 - R) / (R * n_paths))
    np.testing.assert_allclose(S1 / S0, (Rs - Rp) / (Rs + Rp), atol=2e-3)
    np.testing.assert_allclose(S0 / Y, R, rtol=4 * sigma)
    assert abs(S2) < 1e-3 * S0 and abs(S3) < 1e-3 * S0
