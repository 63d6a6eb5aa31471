"""Visual tests: the thin-plate model against closed forms, the measurements on known images."""
from __future__ import annotations

import math

import numpy as np
import pytest

import crystalbox  # noqa: F401  (sets DRJIT_LIBLLVM_PATH before Dr.Jit loads)
from crystalbox.verify import visual_measure as vm


def test_rotation_between_recovers_a_known_turn():
    from scipy.ndimage import rotate

    rng = np.random.default_rng(1)
    H = 128
    r, phi = vm.pixel_polar((H, H))
    img = np.cos(0.3 * r) * (1 + np.cos(3 * phi + 0.4)) + 0.3 * np.sin(5 * phi) * (r / 64)
    img += 0.02 * rng.standard_normal(img.shape)
    turned = rotate(img, 17.3, reshape=False, order=3, mode="nearest")  # counter-clockwise on screen
    assert abs(vm.rotation_between(img, turned) - 17.3) < 0.1


def test_measure_ring_on_a_synthetic_double_ring():
    H = 200
    px = 0.02  # mm
    c = np.array([0.31, -0.12])  # mm
    x = (np.arange(H) + 0.5 - H / 2) * px
    xx, yy = np.meshgrid(x, -x)
    r = np.hypot(xx - c[0], yy - c[1])
    R, w = 1.2, 0.12
    img = np.exp(-((r - (R - w)) / 0.05) ** 2) + 0.9 * np.exp(-((r - (R + w)) / 0.05) ** 2)
    m = vm.measure_ring(img, pixel_mm=px)
    assert np.allclose(m["centre"], c, atol=0.01)
    assert abs(m["dark_radius"] - R) < 0.02
    assert abs(m["bright_radii"][0] - (R - w)) < 0.02 and abs(m["bright_radii"][1] - (R + w)) < 0.02
    assert m["contrast"] < 0.2


def test_conical_ring_closed_form_matches_d_tan_chi():
    from crystalbox.optics import conical_refraction_angle

    n = (1.3, 1.4, 1.5)
    ea, eb, eg = (1 / x**2 for x in n)
    V = math.atan2(math.sqrt(ea - eb), math.sqrt(eb - eg))
    b = np.array([math.sin(V), 0.0, math.cos(V)])
    ring = vm.conical_ring_expected(*n, np.eye(3), b, 20.0)
    chi = conical_refraction_angle(*n)
    assert abs(math.degrees(chi) - 8.17) < 0.01  # the figure quoted for (1.3, 1.4, 1.5)
    assert abs(ring["chi"] - chi) < 1e-9         # the largest ray angle is the cone's apex angle
    assert ring["roundness"] < 1e-9
    # the exit points form a circle through the entry point, so its centre is half a diameter away
    assert abs(np.linalg.norm(ring["centre"]) - ring["diameter"] / 2) < 1e-9


def test_mallard_2V_of_the_hypothetical_crystal():
    D, twoV, sinE = vm.mallard_separation(1.3, 1.4, 1.5, 0.97, 100.0)
    assert abs((180 - twoV) - 96.14) < 0.01      # 2V_z = 96.14 deg (tan^2 V_z formula)
    assert abs(sinE - 0.9356) < 1e-4


def test_normal_incidence_transmittance_is_the_fresnel_product():
    """Parallel polarizers, normal incidence through a thin section: prod 4 n1 n2 / (n1 + n2)^2."""
    from crystalbox.renderer import thinplate as tp
    from crystalbox.scenes.loader import load_scene

    sc = load_scene("conoscopy_calcite")
    layers = tp.stack_from_plate(sc.plates[0])
    wl = np.array([500.0, 589.3])
    d = np.array([[0.0, 0.0, -1.0]])
    E = tp.transmitted_field(layers, sc.ambient, d, wl, [1.0, 0.0, 0.0], [0, 0, 1.0])
    T = tp.analyzer_power(E, [1.0, 0.0, 0.0], d)[0]
    for k, w in enumerate(wl):
        ns = [1.0] + [float(layer.medium.principal_indices(w)[0]) for layer in layers] + [1.0]
        expect = np.prod([4 * a * b / (a + b) ** 2 for a, b in zip(ns[:-1], ns[1:])])
        assert abs(T[k] / expect - 1) < 1e-9
    assert np.all(tp.analyzer_power(E, [0.0, 1.0, 0.0], d) < 1e-20)  # optic axis along the beam


def test_retarder_strip_matches_the_transmission_formula():
    """A calcite plate with the axis in the plane at 45 deg: T_x/(T_x + T_par) = sin^2(pi d dn / lambda)."""
    from crystalbox.renderer import thinplate as tp
    from crystalbox.optics import Medium, axes_from_optic_axis, load_material

    cal = load_material("calcite")
    wl = np.array([450.0, 550.0, 650.0])
    d_mm = np.array([0.001, 0.0037, 0.0081])
    med = Medium(cal, axes_from_optic_axis(np.array([1.0, 1.0, 0.0]) / math.sqrt(2)))
    dirs = np.tile([0.0, 0.0, -1.0], (3, 1))
    E = tp.transmitted_field([tp.StackLayer("p", med, d_mm)], load_material("vacuum"), dirs, wl,
                             [1.0, 0.0, 0.0], [0, 0, 1.0])
    Tx = tp.analyzer_power(E, [0.0, 1.0, 0.0], dirs)
    Tp = tp.analyzer_power(E, [1.0, 0.0, 0.0], dirs)
    n = cal.principal_indices(wl)
    dn = np.asarray(n[0]) - np.asarray(n[2])
    ref = np.sin(np.pi * d_mm[:, None] * 1e6 * dn[None, :] / wl[None, :]) ** 2
    # the o and e faces' transmittances differ slightly (n_o != n_e): < 2e-4 here
    assert np.max(np.abs(Tx / (Tx + Tp) - ref)) < 2e-4


@pytest.mark.slow
def test_calcite_rings_and_michel_levy_at_reduced_size():
    from crystalbox.verify import visual

    cfg = visual.Config(rings_px=112, wedge_steps=16, wedge_wl_step_nm=10.0)
    r = visual.test_calcite_rings(cfg)
    assert r.passed, r.as_dict()
    m = visual.test_michel_levy(cfg)
    assert m.passed and m.measured["mean_dE2000"] < 1.0, m.as_dict()


@pytest.mark.slow
def test_rings_measurement_catches_a_wrong_thickness():
    """The ring test must fail for a plate 2 % thicker than the formula is told (no self-fulfilling test)."""
    from dataclasses import replace

    from crystalbox.renderer import thinplate as tp
    from crystalbox.scenes.loader import load_scene

    sc = load_scene("conoscopy_calcite")
    plate = sc.plates[0]
    layers = tuple(replace(layer, thickness_mm=layer.thickness_mm * 1.02) if layer.anisotropic else layer
                   for layer in plate.layers)
    sc2 = replace(sc, plates=(replace(plate, layers=layers),))
    im = tp.conoscope_image(sc2, resolution=112, wavelengths_nm=[589.3])
    meas = vm.dark_ring_radii(im.T[..., 0])
    n_o, _, n_e = (float(x) for x in plate.layers[2].medium.principal_indices(589.3))
    th = vm.retardation_ring_radii(60000.0, n_o, n_e, 589.3, 0.85, 56)
    k = min(len(meas), len(th))
    assert np.max(np.abs(meas[:k] / th[:k] - 1)) > 0.005


def test_cli_visual_reports_and_exit_status(tmp_path, monkeypatch):
    """--visual writes report.json/html and PNGs; exit 1 when a test fails, 0 otherwise."""
    from crystalbox.verify import visual, visual_report

    def fake_run(cfg, progress=None, client=None):
        return [visual.Result("a", "4.2", "s", 1.0, 1.0, "t", "pass", images={"img": np.zeros((4, 4))}),
                visual.Result("b", "4.1", "s", None, None, "t", "blocked", {"reason": "why"})]

    monkeypatch.setattr(visual, "run", fake_run)

    class A:
        output = str(tmp_path / "rep")
        full = False
        quiet = True

    assert visual_report.run_visual(A) == 0
    import json

    doc = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert doc["passed"] and not doc["complete"] and doc["tests"][1]["details"]["reason"] == "why"
    assert (tmp_path / "rep" / "img.png").exists() and (tmp_path / "rep" / "report.html").exists()

    def failing(cfg, progress=None, client=None):
        return [visual.Result("a", "4.2", "s", 2.0, 1.0, "t", "FAIL")]

    monkeypatch.setattr(visual, "run", failing)
    assert visual_report.run_visual(A) == 1
