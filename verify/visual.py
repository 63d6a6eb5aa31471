"""The visual tests of Debelov & Kozlov §4 as measurements (``crystalbox verify --visual``).

Each test renders a bundled scene (conoscopy by the thin-plate coherent model,
:mod:`crystalbox.renderer.thinplate`; internal conical refraction by the forward light
tracer, :mod:`crystalbox.renderer.lighttrace`), measures the image (:mod:`crystalbox.verify.visual_measure`) and
compares with an independent value: a closed form (Born & Wolf ch. 15) or a
direct computation from the transmission formula. Every result carries the
measured and the expected value, the tolerance and a verdict: ``pass``,
``FAIL``, or ``blocked`` when a renderer feature the test needs is missing (the
reason is recorded).

Sizes: ``Config.ci()`` (the default, CI) renders 128-256 px images with few
wavelengths; ``Config.full()`` the scenes' own sizes.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..colour import delta_e_2000, observer, xyz_to_lab, xyz_to_linear_srgb
from . import visual_measure as vm


@dataclass
class Config:
    rings_px: int = 160          # monochromatic calcite figure (dark-ring radii)
    colour_px: int = 96          # white-light calcite figure (layers on/off, PNG)
    colour_wl: int = 21          # wavelengths of the white-light figures
    rotation_px: int = 160       # isogyre-free figures for the rotation tests
    rotation_wl: int = 8
    melatope_px: int = 224
    melatope_wl: int = 10
    zoom: int = 8                # sub-pixel zoom factor for the melatope re-render
    wedge_steps: int = 48
    wedge_wl_step_nm: float = 5.0
    conical_px: int = 128        # screen image of the light tracer (8 mm: 62.5 um pixels)
    conical_rays: int = 2_000_000
    conical_seed: int = 0
    rotation_biaxial_px: int = 256  # the biaxial pair registers on its outer isochromes: more pixels
    rotation_biaxial_wl: int = 4

    @staticmethod
    def ci() -> "Config":
        return Config()

    @staticmethod
    def quick() -> "Config":
        """The smallest sizes at which every test still measures what it should (coarser images, fewer
        wavelengths and rays; no white-light layers figure, whose ΔE is only reported). Most of what
        is left is the per-image kernel build of the thin-plate model: the melatopes need 8
        wavelengths and 192 px, with fewer the isogyre-free figure has a dark centre."""
        return Config(rings_px=96, colour_px=0, rotation_px=96, rotation_wl=4, melatope_px=192, melatope_wl=8,
                      wedge_steps=24, wedge_wl_step_nm=10.0, conical_px=96, conical_rays=300_000,
                      rotation_biaxial_px=128, rotation_biaxial_wl=3)

    @staticmethod
    def full() -> "Config":
        return Config(rings_px=400, colour_px=400, rotation_px=400, rotation_wl=21, melatope_px=400,
                      melatope_wl=21, wedge_steps=96, wedge_wl_step_nm=1.0, conical_px=256,
                      conical_rays=16_000_000)


@dataclass
class Result:
    id: str
    section: str
    statement: str
    measured: object
    expected: object
    tolerance: str
    verdict: str               # "pass" | "FAIL" | "blocked"
    details: dict = field(default_factory=dict)
    images: dict = field(default_factory=dict)   # name -> (H, W, 3) linear RGB or (H, W) grey
    seconds: float = 0.0
    #: the compared numbers, one row each: dicts made by :func:`figure`
    figures: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    def as_dict(self) -> dict:
        return {"id": self.id, "section": self.section, "statement": self.statement,
                "measured": _jsonable(self.measured), "expected": _jsonable(self.expected),
                "tolerance": self.tolerance, "verdict": self.verdict,
                "details": _jsonable(self.details), "seconds": round(self.seconds, 2),
                "images": sorted(self.images), "figures": _jsonable(self.figures)}


def figure(name: str, measured, expected, tolerance: str, unit: str, ok: bool | None) -> dict:
    """One row of a test's summary: what was measured against what, within what, in what unit;
    ``ok`` None for a figure that is only reported."""
    return {"figure": name, "measured": measured, "expected": expected, "tolerance": tolerance,
            "unit": unit, "verdict": None if ok is None else ("pass" if ok else "FAIL")}


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def _scene(name):
    from ..scenes.loader import load_scene

    return load_scene(name)


def _crystal_layer(scene):
    return [layer for layer in scene.plates[0].layers if layer.anisotropic][0]


def _verdict(ok: bool) -> str:
    return "pass" if ok else "FAIL"


# ----------------------------------------------------------------------------- conoscopy

def test_calcite_rings(cfg: Config) -> Result:
    from ..renderer import thinplate as tp

    t0 = time.perf_counter()
    sc = _scene("conoscopy_calcite")
    wl = 589.3
    res = cfg.rings_px
    im = tp.conoscope_image(sc, resolution=res, wavelengths_nm=[wl])
    T = im.T[..., 0]
    layer = _crystal_layer(sc)
    n_o, _, n_e = (float(x) for x in layer.medium.principal_indices(wl))
    r_max = res / 2
    # the rings whose dark band lies inside the field (3 px from its edge)
    expected = vm.retardation_ring_radii(layer.thickness_mm * 1e6, n_o, n_e, wl, sc.camera.na, r_max)
    expected = expected[expected < r_max - 3.0]
    measured = vm.dark_ring_radii(T, r_max=r_max)
    measured = measured[measured < r_max - 3.0]
    n = min(len(measured), len(expected))
    rel = measured[:n] / expected[:n] - 1 if n else np.array([np.inf])
    # the Maltese cross: dark along the polarizer directions
    r, phi = vm.pixel_polar(T.shape)
    inside = im.valid & (r > 3)
    on_cross = inside & (np.minimum(np.abs(np.sin(phi)), np.abs(np.cos(phi))) * r < 0.5)
    off_cross = inside & (np.abs(np.sin(2 * phi)) > 0.9)
    cross_ratio = float(T[on_cross].mean() / T[off_cross].mean())
    ok = n >= 4 and len(measured) == len(expected) and float(np.max(np.abs(rel))) <= 0.005 and cross_ratio < 0.01
    figs = [figure("dark rings inside the field", len(measured), len(expected), "equal, >= 4", "",
                   len(measured) == len(expected) and n >= 4)]
    figs += [figure(f"dark ring {m + 1} radius", measured[m], expected[m], "±0.5 %", "px",
                    abs(rel[m]) <= 0.005) for m in range(n)]
    figs.append(figure("Maltese cross / diagonal brightness", 100 * cross_ratio, 0.0, "< 1", "%",
                       cross_ratio < 0.01))
    return Result("conoscopy.calcite.rings", "4.2",
                  "calcite plate perpendicular to the optic axis, 589.3 nm: dark-ring radii follow "
                  "Gamma(s) = m lambda; Maltese cross along the polarizers",
                  {"radii_px": measured, "worst_relative_error": float(np.max(np.abs(rel))),
                   "cross_to_diagonal_ratio": cross_ratio},
                  {"radii_px": expected, "cross_to_diagonal_ratio": 0.0},
                  "|r/r_theory - 1| <= 0.5 % for every ring; cross/diagonal brightness < 1 %",
                  _verdict(ok), {"n_o": n_o, "n_e": n_e, "d_um": layer.thickness_mm * 1e3,
                                 "na": sc.camera.na, "resolution": res,
                                 "relative_errors": rel},
                  {"calcite_589nm": T / max(T.max(), 1e-12)}, time.perf_counter() - t0, figs)


def test_layers(cfg: Config) -> Result:
    """Isotropic layers on/off: same rings, brightness as the Fresnel product predicts, small ΔE."""
    from ..renderer import thinplate as tp

    t0 = time.perf_counter()
    sc = _scene("conoscopy_calcite")
    wl589 = 589.3
    res = cfg.rings_px
    on = tp.conoscope_image(sc, resolution=res, wavelengths_nm=[wl589], parallel=True)
    off = tp.conoscope_image(sc, resolution=res, wavelengths_nm=[wl589], parallel=True,
                             isotropic_layers=False)
    r_on = vm.dark_ring_radii(on.T[..., 0], r_max=res / 2)
    r_off = vm.dark_ring_radii(off.T[..., 0], r_max=res / 2)
    n = min(len(r_on), len(r_off))
    shift = float(np.max(np.abs(r_on[:n] / r_off[:n] - 1)))
    # centre: normal incidence, both waves see n_o; the parallel-analyzer transmittance is the
    # product of the faces' Fresnel transmittances 4 n1 n2 / (n1 + n2)^2 (no multiple reflections)
    plate = sc.plates[0]
    amb = float(sc.ambient.principal_indices(wl589)[0])

    def n_of(layer):
        return float(layer.medium.principal_indices(wl589)[0])

    def fresnel_product(layers):
        ns = [amb] + [n_of(x) for x in layers] + [amb]
        return float(np.prod([4 * a * b / (a + b) ** 2 for a, b in zip(ns[:-1], ns[1:])]))

    T_on_th = fresnel_product(plate.layers)
    T_off_th = fresnel_product(plate.without_isotropic_layers().layers)
    c = res // 2
    T_on = float(on.T_parallel[c - 1:c + 1, c - 1:c + 1, 0].mean())
    T_off = float(off.T_parallel[c - 1:c + 1, c - 1:c + 1, 0].mean())
    measured = {"ring_shift_max": shift, "T_centre_on": T_on, "T_centre_off": T_off}
    images = {"calcite_589nm_parallel_layers_on": on.T_parallel[..., 0] / max(on.T_parallel.max(), 1e-12)}
    figs = [figure("largest ring radius change, layers on vs off", 100 * shift, 0.0, "≤ 0.5", "%", shift <= 0.005),
            figure("centre transmittance, layers on", T_on, T_on_th, "±0.1 %", "", abs(T_on / T_on_th - 1) <= 1e-3),
            figure("centre transmittance, layers off", T_off, T_off_th, "±0.1 %", "",
                   abs(T_off / T_off_th - 1) <= 1e-3)]
    if cfg.colour_px:
        # white light: the colour difference of the two figures
        wl = np.linspace(380, 780, cfg.colour_wl)
        won = tp.conoscope_image(sc, resolution=cfg.colour_px, wavelengths_nm=wl)
        woff = tp.conoscope_image(sc, resolution=cfg.colour_px, wavelengths_nm=wl, isotropic_layers=False)
        white = tp.spectra_to_xyz(np.ones(len(wl)), wl, won.illuminant)
        dE = delta_e_2000(xyz_to_lab(won.xyz[won.valid], white),
                          xyz_to_lab(woff.xyz[woff.valid], white))
        measured.update({"mean_dE2000_on_vs_off": float(np.mean(dE)), "max_dE2000_on_vs_off": float(np.max(dE))})
        images.update({"calcite_white_layers_on": won.rgb, "calcite_white_layers_off": woff.rgb})
        figs.append(figure("mean colour difference on vs off (white light)", float(np.mean(dE)), None,
                           "reported", "ΔE2000", None))
    centre_err = max(abs(T_on / T_on_th - 1), abs(T_off / T_off_th - 1))
    ok = shift <= 0.005 and centre_err <= 1e-3
    return Result("conoscopy.calcite.layers", "4.2",
                  "the thin section's isotropic layers (cover glass, balsam, slide) on/off change the "
                  "figure only slightly: same rings; brightness by the faces' Fresnel transmittances",
                  measured,
                  {"ring_shift_max": 0.0, "T_centre_on": T_on_th, "T_centre_off": T_off_th},
                  "ring radii equal within 0.5 %; centre transmittance = Fresnel product within 0.1 %; "
                  "Delta E2000 reported",
                  _verdict(ok), {"brightness_ratio_on_off": T_on / T_off, "resolution": res,
                                 "white_light_resolution": cfg.colour_px, "radii_on_px": r_on,
                                 "radii_off_px": r_off},
                  images, time.perf_counter() - t0, figs)


def test_melatopes(cfg: Config, cache: dict) -> Result:
    from ..renderer import thinplate as tp

    t0 = time.perf_counter()
    sc = _scene("conoscopy_biaxial")
    res = cfg.melatope_px
    wl = np.linspace(400, 700, cfg.melatope_wl)
    im = tp.conoscope_image(sc, resolution=res, wavelengths_nm=wl, turns_deg=(0, 45))
    Y = im.isogyre_free()
    coarse = vm.local_minima_subpixel(Y, im.valid, count=2, fit_px=0)
    # zoomed re-render about each coarse minimum: +-2 px at 1/zoom px steps
    cam = sc.camera
    from dataclasses import replace

    cam = replace(cam, width_px=res, height_px=res)
    fine = []
    z = cfg.zoom
    offs = (np.arange(4 * z + 1) - 2 * z) / z
    for (x0, y0) in coarse:
        xs, ys = np.meshgrid(x0 + offs, y0 - offs)
        d = tp.conoscope_directions(cam, xs, ys)
        ok_r = np.hypot(xs, ys) <= res / 2
        T = np.zeros((2,) + xs.shape + (len(wl),))
        T[:, ok_r] = tp.crossed_spectra(sc, d[ok_r], wl, turns_deg=(0, 45))
        Yz = tp.spectra_to_xyz(T[0] + T[1], wl, im.illuminant)[..., 1]
        pz = vm.local_minima_subpixel(Yz, ok_r, count=1, fit_px=z // 2, edge_px=0)[0]
        # zoomed image coordinates -> conoscope pixels
        fine.append((x0 + pz[0] / z - (0.5 / z if xs.shape[1] % 2 == 0 else 0), y0 + pz[1] / z))
    fine = np.array(fine)
    D = float(np.linalg.norm(fine[0] - fine[1]))
    mat = _crystal_layer(sc).medium
    na_, nb_, ng_ = sorted(float(x) for x in mat.principal_indices(589.3))
    D_th, twoV, sinE = vm.mallard_separation(na_, nb_, ng_, cam.na, res / 2)
    sinE_meas = D / 2 * cam.na / (res / 2)
    twoV_meas = 2 * math.degrees(math.asin(min(1.0, sinE_meas / nb_)))
    rel = D / D_th - 1
    cache["biaxial"] = (im, Y)
    return Result("conoscopy.biaxial.melatopes", "4.2",
                  "biaxial (1.3, 1.4, 1.5), 60 um, acute-bisectrix cut: melatope separation D = K sin E, "
                  "sin E = n_beta sin V (Mallard's law)",
                  {"separation_px": D, "two_V_deg": twoV_meas, "melatopes_px": fine},
                  {"separation_px": D_th, "two_V_deg": twoV}, "|D/D_theory - 1| <= 1 %",
                  _verdict(abs(rel) <= 0.01),
                  {"relative_error": rel, "K_px": 2 * (res / 2) / cam.na, "coarse_px": coarse,
                   "resolution": res, "zoom": z},
                  {"biaxial_isogyre_free": Y / max(Y.max(), 1e-12), "biaxial_crossed": im.rgb},
                  time.perf_counter() - t0,
                  [figure("melatope separation D", D, D_th, "±1 %", "px", abs(rel) <= 0.01),
                   figure("optic axial angle 2V (from D)", twoV_meas, twoV, "follows D", "°", None)])


def test_rotation(cfg: Config, base: str, turned: str, symmetry: int, cache: dict,
                  resolution: int | None = None, n_wl: int | None = None, r_max_frac=0.97) -> Result:
    from ..renderer import thinplate as tp

    t0 = time.perf_counter()
    wl = np.linspace(400, 700, n_wl or cfg.rotation_wl)
    res = resolution or cfg.rotation_px
    imgs = []
    for name in (base, turned):
        sc = _scene(name)
        im = tp.conoscope_image(sc, resolution=res, wavelengths_nm=wl, turns_deg=(0, 45))
        imgs.append(im.isogyre_free())
    sa, sb = _scene(base), _scene(turned)
    # the turn between the two scenes' crystal axes, about the plate normal
    Aa = _crystal_layer(sa).medium.axes
    Ab = _crystal_layer(sb).medium.axes
    R = Ab.T @ Aa  # maps base axes onto turned axes (rows are axes)
    R = np.linalg.svd(R)[0] @ np.linalg.svd(R)[2]
    nrm = sa.plates[0].normal
    world_deg = math.degrees(math.atan2(np.dot(nrm, [R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]),
                                        np.trace(R) - np.dot(nrm, R @ nrm)))
    cam = sa.camera
    sign = vm.image_turn_sign(cam.right, cam.up, nrm)
    expected = sign * world_deg
    period = 360.0 / symmetry
    expected = (expected + period / 2) % period - period / 2
    measured = vm.rotation_between(imgs[0], imgs[1], symmetry=symmetry, r_max_frac=r_max_frac)
    err = abs((measured - expected + period / 2) % period - period / 2)
    return Result(f"conoscopy.rotation.{base}", "4.2",
                  f"turning the crystal of {base} by {world_deg:.1f} deg about the plate normal turns the "
                  "(isogyre-free) figure by the same angle",
                  {"image_turn_deg": measured}, {"image_turn_deg": expected}, "within 0.5 deg",
                  _verdict(err <= 0.5),
                  {"world_turn_deg": world_deg, "image_sense": sign, "symmetry_order": symmetry,
                   "resolution": res, "wavelengths": len(wl),
                   "note": "registered on the sum of the crossed figures with the polarizer pair at 0 and "
                           "45 deg (sin^2(delta/2): the isochromes without the isogyres, which stay with "
                           "the fixed polarizers)"},
                  {f"{base}_isogyre_free": imgs[0] / max(imgs[0].max(), 1e-12),
                   f"{turned}_isogyre_free": imgs[1] / max(imgs[1].max(), 1e-12)},
                  time.perf_counter() - t0,
                  [figure(f"image turn {base} -> {turned}", measured, expected, "±0.5", "°", err <= 0.5)])


def michel_levy_reference(retardations_nm, wavelengths_nm, birefringence, illuminant="D65"):
    """XYZ (Y of the illuminant = 1) of I(λ) = sin²(2τ) sin²(π Γ(λ)/λ), τ = 45°, by colour-science.

    ``Γ(λ) = Γ_550 Δn(λ)/Δn(550)``; integrated by ``colour.sd_to_XYZ`` (CIE 1931 2°) on a 1 nm grid.
    """
    import colour

    wl = np.arange(380.0, 781.0, 1.0)
    dn = birefringence(wl) / birefringence(np.array([550.0]))[0]
    ill = colour.SDS_ILLUMINANTS[illuminant] if illuminant != "E" else colour.sd_ones(
        colour.SpectralShape(380, 780, 1))
    cmfs = observer()
    out = []
    for g in retardations_nm:
        I = np.sin(np.pi * g * dn / wl) ** 2
        sd = colour.SpectralDistribution(dict(zip(wl, I)))
        out.append(colour.sd_to_XYZ(sd, cmfs, ill) / 100.0)
    return np.array(out)


def test_michel_levy(cfg: Config) -> Result:
    """A strip of calcite retarders (optic axis in the plate, at 45°) between crossed polarizers."""
    from ..renderer import thinplate as tp
    from ..optics import Medium, axes_from_optic_axis, load_material

    t0 = time.perf_counter()
    cal = load_material("calcite")

    def dn(w):
        n = cal.principal_indices(np.asarray(w, float))
        return np.abs(np.asarray(n[0]) - np.asarray(n[2]))

    gam = np.linspace(0.0, 1800.0, cfg.wedge_steps)  # retardation at 550 nm
    d_mm = gam / dn(np.array([550.0]))[0] * 1e-6
    oa = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)  # in the plate plane, 45 deg to the polarizer
    med = Medium(cal, axes_from_optic_axis(oa))
    layers = [tp.StackLayer("wedge", med, d_mm)]
    wl = np.arange(380.0, 780.0 + 1e-9, cfg.wedge_wl_step_nm)
    dirs = np.tile([0.0, 0.0, -1.0], (len(gam), 1))
    E = tp.transmitted_field(layers, load_material("vacuum"), dirs, wl, [1.0, 0.0, 0.0], [0, 0, 1.0])
    T_cross = tp.analyzer_power(E, [0.0, 1.0, 0.0], dirs)
    T_par = tp.analyzer_power(E, [1.0, 0.0, 0.0], dirs)
    # relative to the light the plate passes (the Michel-Levy chart is lossless): removes the
    # faces' Fresnel loss, common to both analyzer settings
    T = T_cross / (T_cross + T_par)
    xyz_model = tp.spectra_to_xyz(T, wl, "D65")
    xyz_ref = michel_levy_reference(gam, wl, dn, "D65")
    white = tp.spectra_to_xyz(np.ones(len(wl)), wl, "D65")
    dE = delta_e_2000(xyz_to_lab(xyz_model, white), xyz_to_lab(xyz_ref, white))
    dE_raw = delta_e_2000(xyz_to_lab(tp.spectra_to_xyz(T_cross, wl, "D65"), white),
                          xyz_to_lab(xyz_ref, white))
    strip = np.concatenate([np.repeat(xyz_to_linear_srgb(xyz_model)[None], 12, 0),
                            np.repeat(xyz_to_linear_srgb(xyz_ref)[None], 12, 0)])
    strip = np.repeat(strip, 4, axis=1)
    return Result("colours.michel_levy", "4.2",
                  "interference colours of a strip of retardations 0-1800 nm in white light (D65) between "
                  "crossed polarizers = Michel-Levy colours of I = sin^2(2 tau) sin^2(pi Gamma / lambda)",
                  {"mean_dE2000": float(np.mean(dE)), "max_dE2000": float(np.max(dE))},
                  {"mean_dE2000": 0.0}, "mean Delta E2000 <= 1",
                  _verdict(float(np.mean(dE)) <= 1.0),
                  {"retardations_nm": gam, "dE2000": dE,
                   "mean_dE2000_without_fresnel_normalisation": float(np.mean(dE_raw)),
                   "wavelength_step_nm": cfg.wedge_wl_step_nm,
                   "note": "model: calcite plates with the optic axis in the plane at 45 deg, normal "
                           "incidence in air, T = T_cross / (T_cross + T_parallel); reference: "
                           "colour.sd_to_XYZ of the closed form on a 1 nm grid"},
                  {"michel_levy_model_top_reference_bottom": strip}, time.perf_counter() - t0,
                  [figure("mean colour difference model vs reference", float(np.mean(dE)), 0.0, "≤ 1", "ΔE2000",
                          float(np.mean(dE)) <= 1.0),
                   figure("largest colour difference", float(np.max(dE)), 0.0, "reported", "ΔE2000", None)])


# ----------------------------------------------------------------------------- conical refraction

def conical_expected(scene) -> dict:
    """Closed-form ring of the bench scene (independent of the tracer: the eta tensor directly).

    The light crosses the plate against its normal, so the wave normal along the binormal is
    ``s = -normal`` (the ray cone for ``-s`` is the cone for ``s`` reversed: the ring on the
    lower face lies on the other side of the pinhole from the one the binormal's upper half
    suggests; see docs/visual-tests.md). Also the second binormal's projection on the plate:
    its half on the side the light comes from.
    """
    from ..optics import conical_refraction_angle

    plate = scene.plates[0]
    layer = plate.layers[0]
    mat = layer.medium
    n = sorted(float(x) for x in mat.principal_indices(589.3))
    N = np.asarray(plate.normal, float)
    ax = mat.optic_axes(589.3)
    k1 = int(np.argmax(np.abs(ax @ N)))
    s = -N  # the light's wave normal: down the binormal, through the plate
    ring = vm.conical_ring_expected(*n, _sorted_axes(mat), s, layer.thickness_mm)
    b2 = ax[1 - k1]
    b2_up = b2 if b2 @ N > 0 else -b2
    b2_proj = b2_up - (b2_up @ N) * N
    chi = conical_refraction_angle(*n)
    c = ring["centre"]
    return {"diameter_mm": ring["diameter"], "d_tan_chi_mm": layer.thickness_mm * math.tan(chi),
            "chi_deg": math.degrees(chi), "offset_mm": [float(c[0]), float(c[1])],
            "offset_azimuth_deg": math.degrees(math.atan2(c[1], c[0])),
            "second_binormal_upper_half_azimuth_deg": math.degrees(math.atan2(b2_proj[1], b2_proj[0])),
            "reflectance_normal": ((n[1] - 1) / (n[1] + 1)) ** 2, "n_beta": n[1]}


def conical_measure(image, pixel_mm: float, nsector: int = 12) -> dict:
    """Ring measurements of a screen image (visual_measure.measure_ring) plus the ring's
    azimuthal evenness: the power in ``nsector`` sectors of the annulus between the two bright
    radii, min / max (1 for the unpolarized conical ring, small for two spots)."""
    image = np.asarray(image, float)
    m = vm.measure_ring(image, pixel_mm=pixel_mm)
    H, W = image.shape
    c = np.asarray(m["centre"]) / pixel_mm
    r, phi = vm._polar_about(image.shape, c)
    r = r * pixel_mm
    lo, hi = m["bright_radii"]
    pad = 0.5 * (hi - lo)
    ann = (r >= max(lo - pad, 0)) & (r <= hi + pad)
    k = np.floor((phi + math.pi) / (2 * math.pi) * nsector).astype(int) % nsector
    sec = np.bincount(k[ann], weights=image[ann], minlength=nsector)
    m["sector_evenness"] = float(sec.min() / sec.max()) if sec.max() > 0 else 0.0
    # the power centroid: the pattern is symmetric about the ring's centre, so the centroid
    # is the centre, with far less noise than the profile-sharpness centre of measure_ring
    x = (np.arange(W) + 0.5 - W / 2) * pixel_mm
    y = (H / 2 - (np.arange(H) + 0.5)) * pixel_mm
    tot = float(image.sum())
    cen = [float(image.sum(0) @ x / tot), float(image.sum(1) @ y / tot)]
    m["centroid"] = cen
    m["centroid_azimuth_deg"] = math.degrees(math.atan2(cen[1], cen[0]))
    m["bright_radii"] = [float(x) for x in m["bright_radii"]]
    m["dark_radius"] = float(m["dark_radius"])
    m["diameter"] = float(m["diameter"])
    return m


# tolerances of the conical checks (see docs/visual-tests.md)
CONICAL_DIAMETER_TOL = 0.02     # relative
CONICAL_AZIMUTH_TOL_DEG = 0.5   # offset direction (power centroid)
CONICAL_OFFSET_TOL = 0.02       # relative, offset magnitude
CONICAL_CONTRAST_MAX = 0.5      # dark ring / mean of the bright rings
CONICAL_EVENNESS_MIN = 0.7      # sector power min / max
CONICAL_TURN_TOL_DEG = 0.5


def conical_verdicts(meas: dict, exp: dict) -> dict:
    """Pass/fail of the ring checks for one image (a dict of bools with the compared numbers)."""
    rel = meas["diameter"] / exp["diameter_mm"] - 1
    daz = (meas["centroid_azimuth_deg"] - exp["offset_azimuth_deg"] + 180) % 360 - 180
    rel_off = float(np.hypot(*meas["centroid"]) / np.hypot(*exp["offset_mm"]) - 1)
    lo, hi = meas["bright_radii"]
    double = (meas["contrast"] <= CONICAL_CONTRAST_MAX and lo < meas["dark_radius"] < hi
              and meas["sector_evenness"] >= CONICAL_EVENNESS_MIN)
    return {"diameter_rel_error": rel, "diameter_ok": abs(rel) <= CONICAL_DIAMETER_TOL,
            "azimuth_error_deg": daz, "offset_rel_error": rel_off,
            "azimuth_ok": abs(daz) <= CONICAL_AZIMUTH_TOL_DEG and abs(rel_off) <= CONICAL_OFFSET_TOL,
            "double_ring_ok": bool(double)}


def conical_energy(tallies: dict, exp: dict, rays: int, radiance: float = 1.0) -> dict:
    """Screen power against light through the hole less the faces' reflection.

    Independent value: the hole's étendue in closed form (two coaxial disks) times the lamp
    radiance, times the incoherent slab transmittance ``(1 - R)² / (1 - R²)`` with the
    normal-incidence Fresnel reflectance along the binormal, ``R = ((n_β − 1)/(n_β + 1))²``
    (both eigenwaves have the index n_β there). Tolerance: 4 σ of the binomial noise of the
    per-sample choice plus 1e-4 for the beam's obliquity (|R(2.9°) − R(0)| < 1e-4).
    """
    R = exp["reflectance_normal"]
    T_slab = (1 - R) ** 2 / (1 - R * R)
    through = tallies["through_hole"]
    expected_through = tallies["etendue_mm2_sr"] * radiance  # the lamp fills the hole's view
    frac = tallies["screen_plane"] / through
    sigma = math.sqrt(T_slab * (1 - T_slab) / rays)
    tol = 4 * sigma + 1e-4
    books = (through - tallies["reflected_entry"] - tallies["escaped_top"] - tallies["edges"]
             - tallies["depth_cut"] - tallies["missed_plate"] - tallies["missed_screen"])
    return {"screen_over_hole": frac, "expected": T_slab, "tolerance": tol,
            "ok": abs(frac - T_slab) <= tol,
            "hole_power": through, "hole_power_closed_form": expected_through,
            "hole_power_rel_error": through / expected_through - 1,
            "reflected_entry_fraction": tallies["reflected_entry"] / through, "R_normal": R,
            "escaped_top_fraction": tallies["escaped_top"] / through,
            "on_screen_rectangle_fraction": tallies["screen_image"] / through,
            "bookkeeping_residual": (books - tallies["screen_plane"]) / through}


def _conical_render(name, cfg: Config, mutate=None):
    from ..renderer import lighttrace as lt

    sc = _scene(name)
    bench = lt.bench_from_scene(sc, resolution=(cfg.conical_px, cfg.conical_px))
    if mutate is not None:
        bench = mutate(bench)
    return sc, lt.trace(bench, cfg.conical_rays, seed=cfg.conical_seed)


def test_conical(cfg: Config) -> list[Result]:
    """Internal conical refraction by the forward light tracer (section 4.1)."""
    t0 = time.perf_counter()
    sc, res0 = _conical_render("conical_refraction", cfg)
    sc30, res30 = _conical_render("conical_refraction_30", cfg)
    exp0, exp30 = conical_expected(sc), conical_expected(sc30)
    px = res0.pixel_mm[0]
    m0, m30 = conical_measure(res0.image, px), conical_measure(res30.image, px)
    v0, v30 = conical_verdicts(m0, exp0), conical_verdicts(m30, exp30)
    en = conical_energy(res0.tallies, exp0, cfg.conical_rays, float(sc.lamps[0].scale))
    turn_offset = (m30["centroid_azimuth_deg"] - m0["centroid_azimuth_deg"] + 180) % 360 - 180
    turn_reg = vm.rotation_between(res0.image, res30.image, r_max_frac=0.99)
    turn_exp = 30.0 * vm.image_turn_sign([1, 0, 0], [0, 1, 0], [0, 0, 1])
    dt = time.perf_counter() - t0
    common = {"rays": cfg.conical_rays, "resolution_px": cfg.conical_px, "pixel_mm": px,
              "render_seconds": [round(res0.seconds, 2), round(res30.seconds, 2)],
              "renderer": "crystalbox.renderer.lighttrace (forward, local model at every face)"}
    imgs = {"screen": res0.image / max(res0.image.max(), 1e-300),
            "screen_30": res30.image / max(res30.image.max(), 1e-300)}
    out = [
        Result("conical.ring_diameter", "4.1", "ring diameter (2 x dark-ring radius) = d tan chi",
               {"diameter_mm": m0["diameter"], "diameter_30_mm": m30["diameter"]},
               {"diameter_mm": exp0["diameter_mm"], "d_tan_chi_mm": exp0["d_tan_chi_mm"]},
               f"{CONICAL_DIAMETER_TOL:.0%} (both scenes)",
               _verdict(v0["diameter_ok"] and v30["diameter_ok"]),
               {**common, "rel_error": v0["diameter_rel_error"], "rel_error_30": v30["diameter_rel_error"],
                "chi_deg": exp0["chi_deg"], "profile_centre_mm": m0["centre"],
                "profile_centre_30_mm": m30["centre"], "dark_radius_mm": m0["dark_radius"],
                "dark_radius_30_mm": m30["dark_radius"], "bright_radii_mm": m0["bright_radii"],
                "bright_radii_30_mm": m30["bright_radii"], "expected_offset_mm": exp0["offset_mm"],
                "expected_offset_30_mm": exp30["offset_mm"], "centroid_mm": m0["centroid"],
                "centroid_30_mm": m30["centroid"]}, imgs, dt,
               [figure("ring diameter", m0["diameter"], exp0["diameter_mm"], f"±{CONICAL_DIAMETER_TOL:.0%}", "mm",
                       v0["diameter_ok"]),
                figure("ring diameter, plate turned 30°", m30["diameter"], exp30["diameter_mm"],
                       f"±{CONICAL_DIAMETER_TOL:.0%}", "mm", v30["diameter_ok"])]),
        Result("conical.offset", "4.1",
               "ring centre (power centroid) offset from the pinhole axis = the closed-form cone's "
               "(light travelling down the binormal): towards the second binormal's upper half",
               {"offset_mm": m0["centroid"], "offset_azimuth_deg": m0["centroid_azimuth_deg"],
                "offset_30_mm": m30["centroid"], "offset_azimuth_30_deg": m30["centroid_azimuth_deg"]},
               {"offset_mm": exp0["offset_mm"], "offset_azimuth_deg": exp0["offset_azimuth_deg"],
                "second_binormal_upper_half_azimuth_deg": exp0["second_binormal_upper_half_azimuth_deg"]},
               f"{CONICAL_AZIMUTH_TOL_DEG} deg (direction), {CONICAL_OFFSET_TOL:.0%} (magnitude), both scenes",
               _verdict(v0["azimuth_ok"] and v30["azimuth_ok"]),
               {**common, "azimuth_error_deg": v0["azimuth_error_deg"],
                "azimuth_error_30_deg": v30["azimuth_error_deg"],
                "offset_rel_error": v0["offset_rel_error"], "offset_rel_error_30": v30["offset_rel_error"],
                "expected_30": exp30["offset_mm"],
                "profile_centre_mm": m0["centre"], "profile_centre_30_mm": m30["centre"]}, {}, 0.0,
               [figure("ring centre azimuth", m0["centroid_azimuth_deg"], exp0["offset_azimuth_deg"],
                       f"±{CONICAL_AZIMUTH_TOL_DEG}", "°", abs(v0["azimuth_error_deg"]) <= CONICAL_AZIMUTH_TOL_DEG),
                figure("ring centre distance from the pinhole axis", float(np.hypot(*m0["centroid"])),
                       float(np.hypot(*exp0["offset_mm"])), f"±{CONICAL_OFFSET_TOL:.0%}", "mm",
                       abs(v0["offset_rel_error"]) <= CONICAL_OFFSET_TOL),
                figure("ring centre azimuth, plate turned 30°", m30["centroid_azimuth_deg"],
                       exp30["offset_azimuth_deg"], f"±{CONICAL_AZIMUTH_TOL_DEG}", "°",
                       abs(v30["azimuth_error_deg"]) <= CONICAL_AZIMUTH_TOL_DEG),
                figure("ring centre distance, plate turned 30°", float(np.hypot(*m30["centroid"])),
                       float(np.hypot(*exp30["offset_mm"])), f"±{CONICAL_OFFSET_TOL:.0%}", "mm",
                       abs(v30["offset_rel_error"]) <= CONICAL_OFFSET_TOL)]),
        Result("conical.double_ring", "4.1", "two bright rings with a dark ring between, even in azimuth",
               {"bright_radii_mm": m0["bright_radii"], "dark_radius_mm": m0["dark_radius"],
                "contrast": m0["contrast"], "sector_evenness": m0["sector_evenness"]},
               {"contrast_max": CONICAL_CONTRAST_MAX, "sector_evenness_min": CONICAL_EVENNESS_MIN,
                "dark_radius_mm": exp0["diameter_mm"] / 2},
               f"contrast <= {CONICAL_CONTRAST_MAX}, bright < dark < bright, sector min/max >= "
               f"{CONICAL_EVENNESS_MIN}", _verdict(v0["double_ring_ok"] and v30["double_ring_ok"]),
               {**common, "contrast_30": m30["contrast"], "sector_evenness_30": m30["sector_evenness"]}, {}, 0.0,
               [figure("dark ring / bright rings", m0["contrast"], None, f"≤ {CONICAL_CONTRAST_MAX}", "",
                       m0["contrast"] <= CONICAL_CONTRAST_MAX),
                figure("dark ring radius (between the bright rings)", m0["dark_radius"], exp0["diameter_mm"] / 2,
                       f"{m0['bright_radii'][0]:.3f} .. {m0['bright_radii'][1]:.3f}", "mm",
                       m0["bright_radii"][0] < m0["dark_radius"] < m0["bright_radii"][1]),
                figure("sector power min / max", m0["sector_evenness"], None, f"≥ {CONICAL_EVENNESS_MIN}", "",
                       m0["sector_evenness"] >= CONICAL_EVENNESS_MIN),
                figure("dark / bright, plate turned 30°", m30["contrast"], None, f"≤ {CONICAL_CONTRAST_MAX}", "",
                       m30["contrast"] <= CONICAL_CONTRAST_MAX),
                figure("sector power min / max, plate turned 30°", m30["sector_evenness"], None,
                       f"≥ {CONICAL_EVENNESS_MIN}", "", m30["sector_evenness"] >= CONICAL_EVENNESS_MIN)]),
        Result("conical.rotation_30", "4.1", "the _30 plate turns the pattern by 30 deg",
               {"offset_azimuth_turn_deg": turn_offset, "registration_turn_deg": turn_reg},
               turn_exp, f"{CONICAL_TURN_TOL_DEG} deg (both measures)",
               _verdict(abs(turn_offset - turn_exp) <= CONICAL_TURN_TOL_DEG
                        and abs(turn_reg - turn_exp) <= CONICAL_TURN_TOL_DEG), common, {}, 0.0,
               [figure("turn by the ring centres' azimuths", turn_offset, turn_exp, f"±{CONICAL_TURN_TOL_DEG}", "°",
                       abs(turn_offset - turn_exp) <= CONICAL_TURN_TOL_DEG),
                figure("turn by registration", turn_reg, turn_exp, f"±{CONICAL_TURN_TOL_DEG}", "°",
                       abs(turn_reg - turn_exp) <= CONICAL_TURN_TOL_DEG)]),
        Result("conical.energy", "4.1",
               "power on the screen = power through the pinhole less what the two faces reflect",
               en["screen_over_hole"], en["expected"], f"{en['tolerance']:.2e} (4 sigma + 1e-4)",
               _verdict(en["ok"]), {**common, **en, "tallies": res0.tallies}, {}, 0.0,
               [figure("screen power / power through the pinhole", en["screen_over_hole"], en["expected"],
                       f"±{en['tolerance']:.1e}", "", en["ok"]),
                figure("power through the pinhole vs étendue × radiance", 100 * en["hole_power_rel_error"], 0.0,
                       "reported", "%", None)]),
    ]
    return out


def _sorted_axes(medium):
    n = np.array([float(x) for x in medium.principal_indices(589.3)])
    return np.asarray(medium.axes, float)[np.argsort(n, kind="stable")]


# ----------------------------------------------------------------------------- suite

def _steps(cfg: Config, cache: dict):
    """The visual tests as (label, () -> [Result]) in report order; ``cache`` shares renders
    between steps run in one process."""
    return [
        ("calcite rings", lambda: [test_calcite_rings(cfg)]),
        ("isotropic layers", lambda: [test_layers(cfg)]),
        ("melatopes", lambda: [test_melatopes(cfg, cache)]),
        ("rotation biaxial", lambda: [test_rotation(cfg, "conoscopy_biaxial", "conoscopy_biaxial_30", 2,
                                                    cache, resolution=cfg.rotation_biaxial_px,
                                                    n_wl=cfg.rotation_biaxial_wl, r_max_frac=0.99)]),
        ("rotation calcite tilted", lambda: [test_rotation(cfg, "conoscopy_calcite_tilted",
                                                           "conoscopy_calcite_tilted_30", 1, cache)]),
        ("Michel-Levy colours", lambda: [test_michel_levy(cfg)]),
        ("conical refraction", lambda: test_conical(cfg)),
    ]


def step_task(k: int, cfg: Config) -> list[Result]:
    """Step ``k`` of :func:`_steps` on its own (a Dask task: its own cache, the same results)."""
    return _steps(cfg, {})[k][1]()


def run(cfg: Config | None = None, progress=None, client=None) -> list[Result]:
    """Every visual test's results, in report order. With ``client`` (Dask) each step is a task
    on a worker; the results are the same (each step renders from its own seeds)."""
    cfg = cfg or Config.ci()
    cache: dict = {}
    steps = _steps(cfg, cache)
    if client is not None:
        from ..distributed import JobProgress, run_in_order

        line = JobProgress(client, "verify --visual", len(steps), "tests",
                           enabled=progress is not None)
        try:
            return [r for res in run_in_order(client, ((step_task, (k, cfg)) for k in range(len(steps))),
                                              progress=line, key_prefix="crystalbox-visual")
                    for r in res]
        finally:
            line.end()
    out = []
    t0 = time.perf_counter()
    total = sum(STEP_WEIGHTS)
    for k, (label, fn) in enumerate(steps):
        if progress:
            done = sum(STEP_WEIGHTS[:k])
            el = time.perf_counter() - t0
            eta = f", ETA {el / done * (total - done):.0f} s" if done and el > 0 else ""
            progress(f"visual [{k + 1}/{len(steps)}] {label} ... ({el:.0f} s so far{eta})")
        t1 = time.perf_counter()
        res = fn()
        out.extend(res)
        if progress:
            for r in res:
                progress(f"  {r.id}: {r.verdict}")
            progress(f"  ({time.perf_counter() - t1:.1f} s)")
    return out


#: relative cost of the steps of :func:`run` (seconds at the CI size on a shared 2-core machine): the ETA
STEP_WEIGHTS = (38, 97, 163, 67, 42, 14, 63)
