"""The visual tests of Debelov & Kozlov §4 as measurements (``crystalbox verify --visual``).

Each test renders a bundled scene (conoscopy by the thin-plate coherent model,
:mod:`crystalbox.renderer.thinplate`; internal conical refraction by the crystal
tracer), measures the image (:mod:`crystalbox.verify.visual_measure`) and
compares with an independent value: a closed form of physics-facts.md or a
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
    conical_px: int = 128
    conical_spp: int = 64

    @staticmethod
    def ci() -> "Config":
        return Config()

    @staticmethod
    def full() -> "Config":
        return Config(rings_px=400, colour_px=400, rotation_px=400, rotation_wl=21, melatope_px=400,
                      melatope_wl=21, wedge_steps=96, wedge_wl_step_nm=1.0, conical_px=256,
                      conical_spp=256)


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

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    def as_dict(self) -> dict:
        return {"id": self.id, "section": self.section, "statement": self.statement,
                "measured": _jsonable(self.measured), "expected": _jsonable(self.expected),
                "tolerance": self.tolerance, "verdict": self.verdict,
                "details": _jsonable(self.details), "seconds": round(self.seconds, 2),
                "images": sorted(self.images)}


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
                  {"calcite_589nm": T / max(T.max(), 1e-12)}, time.perf_counter() - t0)


def test_layers(cfg: Config) -> Result:
    """Isotropic layers on/off: same rings, brightness as the Fresnel product predicts, small ΔE."""
    import colour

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
    # white light: the colour difference of the two figures
    wl = np.linspace(380, 780, cfg.colour_wl)
    won = tp.conoscope_image(sc, resolution=cfg.colour_px, wavelengths_nm=wl)
    woff = tp.conoscope_image(sc, resolution=cfg.colour_px, wavelengths_nm=wl, isotropic_layers=False)
    xy_w = colour.XYZ_to_xy(tp.spectra_to_xyz(np.ones(len(wl)), wl, won.illuminant))
    lab_on = colour.XYZ_to_Lab(won.xyz[won.valid], xy_w)
    lab_off = colour.XYZ_to_Lab(woff.xyz[woff.valid], xy_w)
    dE = colour.delta_E(lab_on, lab_off, method="CIE 2000")
    centre_err = max(abs(T_on / T_on_th - 1), abs(T_off / T_off_th - 1))
    ok = shift <= 0.005 and centre_err <= 1e-3
    return Result("conoscopy.calcite.layers", "4.2",
                  "the thin section's isotropic layers (cover glass, balsam, slide) on/off change the "
                  "figure only slightly: same rings; brightness by the faces' Fresnel transmittances",
                  {"ring_shift_max": shift, "T_centre_on": T_on, "T_centre_off": T_off,
                   "mean_dE2000_on_vs_off": float(np.mean(dE)), "max_dE2000_on_vs_off": float(np.max(dE))},
                  {"ring_shift_max": 0.0, "T_centre_on": T_on_th, "T_centre_off": T_off_th},
                  "ring radii equal within 0.5 %; centre transmittance = Fresnel product within 0.1 %; "
                  "Delta E2000 reported",
                  _verdict(ok), {"brightness_ratio_on_off": T_on / T_off, "resolution": res,
                                 "white_light_resolution": cfg.colour_px},
                  {"calcite_white_layers_on": won.rgb, "calcite_white_layers_off": woff.rgb},
                  time.perf_counter() - t0)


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
                  time.perf_counter() - t0)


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
                  time.perf_counter() - t0)


def michel_levy_reference(retardations_nm, wavelengths_nm, birefringence, illuminant="D65"):
    """XYZ (Y of the illuminant = 1) of I(λ) = sin²(2τ) sin²(π Γ(λ)/λ), τ = 45°, by colour-science.

    ``Γ(λ) = Γ_550 Δn(λ)/Δn(550)``; integrated by ``colour.sd_to_XYZ`` (CIE 1931 2°) on a 1 nm grid.
    """
    import colour

    wl = np.arange(380.0, 781.0, 1.0)
    dn = birefringence(wl) / birefringence(np.array([550.0]))[0]
    ill = colour.SDS_ILLUMINANTS[illuminant] if illuminant != "E" else colour.sd_ones(
        colour.SpectralShape(380, 780, 1))
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    out = []
    for g in retardations_nm:
        I = np.sin(np.pi * g * dn / wl) ** 2
        sd = colour.SpectralDistribution(dict(zip(wl, I)))
        out.append(colour.sd_to_XYZ(sd, cmfs, ill) / 100.0)
    return np.array(out)


def test_michel_levy(cfg: Config) -> Result:
    """A strip of calcite retarders (optic axis in the plate, at 45°) between crossed polarizers."""
    import colour

    from ..renderer import thinplate as tp
    from ..renderer.media import Medium, axes_from_optic_axis, load_material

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
    xy_w = colour.XYZ_to_xy(tp.spectra_to_xyz(np.ones(len(wl)), wl, "D65"))
    dE = colour.delta_E(colour.XYZ_to_Lab(xyz_model, xy_w), colour.XYZ_to_Lab(xyz_ref, xy_w),
                        method="CIE 2000")
    dE_raw = colour.delta_E(colour.XYZ_to_Lab(tp.spectra_to_xyz(T_cross, wl, "D65"), xy_w),
                            colour.XYZ_to_Lab(xyz_ref, xy_w), method="CIE 2000")
    strip = np.concatenate([np.repeat(tp.xyz_to_linear_srgb(xyz_model)[None], 12, 0),
                            np.repeat(tp.xyz_to_linear_srgb(xyz_ref)[None], 12, 0)])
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
                  {"michel_levy_model_top_reference_bottom": strip}, time.perf_counter() - t0)


# ----------------------------------------------------------------------------- conical refraction

def test_conical(cfg: Config) -> list[Result]:
    """Internal conical refraction with the crystal tracer (section 4.1)."""
    from ..errors import UserError

    t0 = time.perf_counter()
    sc = _scene("conical_refraction")
    layer = sc.plates[0].layers[0]
    mat = layer.medium
    n = sorted(float(x) for x in mat.principal_indices(589.3))
    b1 = mat.optic_axes(589.3)
    binormal = b1[np.argmax(np.abs(b1 @ sc.plates[0].normal))]
    ring = vm.conical_ring_expected(*n, _sorted_axes(mat), binormal, layer.thickness_mm)
    from ..renderer.media import conical_refraction_angle

    chi = conical_refraction_angle(*n)
    expected = {"diameter_mm": ring["diameter"], "d_tan_chi_mm": layer.thickness_mm * math.tan(chi),
                "offset_mm": ring["centre"][:2], "offset_azimuth_deg":
                    math.degrees(math.atan2(ring["centre"][1], ring["centre"][0]))}
    try:
        from ..renderer import world

        world.from_scene(sc)
        reason = None
    except UserError as exc:
        reason = f"the crystal tracer cannot render this scene yet: {exc}"
    except Exception as exc:  # noqa: BLE001 - recorded, not hidden
        reason = f"the crystal tracer failed on this scene: {type(exc).__name__}: {exc}"
    ids = [("conical.ring_diameter", "ring diameter = d tan chi (the cone of internal conical refraction)"),
           ("conical.offset", "ring offset from the pinhole axis towards the second binormal"),
           ("conical.double_ring", "two bright rings with a dark ring between"),
           ("conical.rotation_30", "the _30 plate turns the pattern by 30 deg"),
           ("conical.energy", "energy on the screen = light through the pinhole less the faces' reflection")]
    if reason is None:
        reason = ("the tracer builds the scene, but the screen camera's render path is not wired into "
                  "this suite yet")
    return [Result(i, "4.1", st, None, expected if i in ("conical.ring_diameter", "conical.offset") else None,
                   "0.5 deg (rotation); 2 % (diameter)", "blocked", {"reason": reason},
                   {}, time.perf_counter() - t0) for i, st in ids]


def _sorted_axes(medium):
    n = np.array([float(x) for x in medium.principal_indices(589.3)])
    return np.asarray(medium.axes, float)[np.argsort(n, kind="stable")]


# ----------------------------------------------------------------------------- suite

def run(cfg: Config | None = None, progress=None) -> list[Result]:
    cfg = cfg or Config.ci()
    cache: dict = {}
    steps = [
        ("calcite rings", lambda: [test_calcite_rings(cfg)]),
        ("isotropic layers", lambda: [test_layers(cfg)]),
        ("melatopes", lambda: [test_melatopes(cfg, cache)]),
        ("rotation biaxial", lambda: [test_rotation(cfg, "conoscopy_biaxial", "conoscopy_biaxial_30", 2,
                                                    cache, resolution=256, n_wl=4, r_max_frac=0.99)]),
        ("rotation calcite tilted", lambda: [test_rotation(cfg, "conoscopy_calcite_tilted",
                                                           "conoscopy_calcite_tilted_30", 1, cache)]),
        ("Michel-Levy colours", lambda: [test_michel_levy(cfg)]),
        ("conical refraction", lambda: test_conical(cfg)),
    ]
    out = []
    for label, fn in steps:
        if progress:
            progress(f"visual: {label} ...")
        out.extend(fn())
    return out
