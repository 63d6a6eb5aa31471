"""`crystalbox render` of a conoscope scene: the thin-plate coherent model to EXR + PNG + JSON.

The colour must be the figure `verify --visual` measures (the same function); the Stokes channels
of the light before the analyzer are checked against closed forms at normal incidence (a plate
with its optic axis along the normal passes the polarizer's light unchanged, scaled by the faces'
Fresnel transmittances; a tilted axis makes a linear retarder of phase k0 d (n_o - n_e')), a pure
state at one wavelength, and the analyzer's law Y = (S0 + cos 2psi S1 + sin 2psi S2) / 2 against
the model's own transmitted output. Every bundled scene renders at a tiny size."""
import hashlib
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import crystalbox  # noqa: F401

SIDE = 33  # odd: the centre pixel is the axis direction (normal incidence)


def _scene(name):
    from crystalbox.scenes.loader import load_scene

    return load_scene(name)


def _right(scene):
    cam = scene.camera
    return np.cross(-np.asarray(cam.axis, float), np.asarray(cam.up, float))


def _fresnel_normal(scene, wl):
    """Product over the faces of the normal-incidence power transmittance 4 n1 n2 / (n1 + n2)^2
    (both waves see n_o in a plate cut perpendicular to the axis)."""
    amb = float(scene.ambient.principal_indices(wl)[0])
    ns = [amb] + [float(lay.medium.principal_indices(wl)[0]) for lay in scene.plates[0].layers] + [amb]
    return float(np.prod([4 * a * b / (a + b) ** 2 for a, b in zip(ns[:-1], ns[1:])]))


def _y_weights(wl, illuminant):
    """Trapezoid weights x illuminant x CIE 1931 ybar, straight from colour-science's tables."""
    import colour

    cmf = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    ybar = np.interp(wl, cmf.wavelengths, cmf.values[:, 1])
    sd = colour.SDS_ILLUMINANTS[illuminant]
    spd = np.interp(wl, sd.wavelengths, sd.values)
    w = np.gradient(wl) if len(wl) > 1 else np.ones(1)
    w[0], w[-1] = (wl[1] - wl[0]) / 2, (wl[-1] - wl[-2]) / 2
    return w * spd * ybar


@pytest.fixture(scope="module")
def calcite_render(tmp_path_factory):
    from crystalbox.cli import main

    out = tmp_path_factory.mktemp("cono") / "c.exr"
    assert main(["render", "conoscopy_calcite", "-o", str(out), "--resolution",
                 f"{SIDE}x{SIDE}", "--quiet"]) == 0
    return out


def test_outputs_and_record(calcite_render):
    from PIL import Image

    from crystalbox.paths import data_path
    from crystalbox.renderer.output import read_exr

    out = calcite_render
    img, channels, header = read_exr(out)
    assert channels == ["R", "G", "B", "S0", "S1", "S2", "S3"] and img.shape == (SIDE, SIDE, 7)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert header == meta
    assert Image.open(out.with_suffix(".png")).size == (SIDE, SIDE)
    text = (data_path("scenes") / "conoscopy_calcite.toml").read_text(encoding="utf-8")
    assert meta["scene"] == "conoscopy_calcite"
    assert meta["scene_hash"] == hashlib.sha256(text.encode("utf-8")).hexdigest()
    assert meta["model"] == "thin-plate coherent model"
    assert meta["resolution"] == [SIDE, SIDE]
    assert meta["wavelengths_nm"] == pytest.approx(np.linspace(380, 780, 21).tolist())
    assert meta["crystalbox_version"] == crystalbox.__version__
    assert meta["precision"] == "float64" and meta["colour_space"] == "linear sRGB (BT.709, D65)"
    assert meta["timings_s"]["elapsed_total"] >= meta["timings_s"]["model"] > 0
    # outside the conoscope's field every channel is 0
    assert np.all(img[0, 0] == 0) and np.all(img[SIDE // 2, 0, 3:] != 0)


def test_colour_is_what_verify_measures(calcite_render):
    from crystalbox.renderer import thinplate as tp
    from crystalbox.renderer.output import read_exr

    img, _, meta = read_exr(calcite_render)
    im = tp.conoscope_image(_scene("conoscopy_calcite"), resolution=SIDE,
                            wavelengths_nm=meta["wavelengths_nm"])
    np.testing.assert_allclose(img[..., :3], im.rgb, rtol=1e-6, atol=1e-7)
    assert im.rgb.max() > 0.05  # a figure, not a black frame


def test_centre_passes_the_polarizer_light_unchanged(calcite_render):
    """Optic axis along the normal, normal incidence: S = polarizer's Stokes x Fresnel product;
    crossed analyzer: black."""
    from crystalbox.renderer.output import read_exr

    img, _, meta = read_exr(calcite_render)
    sc = _scene("conoscopy_calcite")
    wl = np.asarray(meta["wavelengths_nm"])
    w = _y_weights(wl, "D65")
    T = np.array([_fresnel_normal(sc, x) for x in wl])
    S0 = float((w * T).sum() / w.sum())
    pol = [p for p in sc.polarizers if p.role == "polarizer"][0].transmission_axis
    e1 = _right(sc)
    e2 = np.cross(np.asarray(sc.camera.axis, float), e1)  # k x e1, k = the axis at the centre
    psi = math.atan2(pol @ e2, pol @ e1)
    c = img[SIDE // 2, SIDE // 2]
    np.testing.assert_allclose(c[3:], S0 * np.array([1, math.cos(2 * psi), math.sin(2 * psi), 0]),
                               rtol=0, atol=2e-6)
    assert 0.85 < S0 < 0.95
    assert np.all(np.abs(c[:3]) < 1e-6)


def _retarder_scene(tmp_path):
    """conoscopy_calcite_tilted with the polarizer at 45 deg to the tilt: both waves lit."""
    from crystalbox.paths import data_path

    text = (data_path("scenes") / "conoscopy_calcite_tilted.toml").read_text()
    doc = tomllib.loads(text)
    assert [p["angle_deg"] for p in doc["polarizers"] if p["role"] == "polarizer"] == [0.0]
    text = text.replace('role = "polarizer"\nangle_deg = 0.0', 'role = "polarizer"\nangle_deg = 45.0')
    p = tmp_path / "tilted45.toml"
    p.write_text(text)
    return _scene(str(p)), doc


def test_tilted_axis_is_a_linear_retarder(tmp_path):
    """Normal incidence on a plate whose optic axis is 5 deg from the normal: the e-wave (field
    along the axis' projection, x) leads the o-wave (y) by k0 d (n_o - n_e'), with
    1/n_e'^2 = cos^2 t / n_o^2 + sin^2 t / n_e^2; the isotropic layers add the same phase to both."""
    from crystalbox.renderer.conoscope_render import render_conoscope

    sc, doc = _retarder_scene(tmp_path)
    wl = 589.3
    img, meta = render_conoscope(sc, resolution=(SIDE, SIDE), wavelengths_nm=[wl])
    crystal = [lay for lay in doc["plates"][0]["layers"] if lay["name"] == "crystal"][0]
    axis = np.asarray(crystal["orientation"]["optic_axis"], float)
    t = math.acos(axis[2] / np.linalg.norm(axis))
    n_o, _, n_e = (float(x) for x in sc.plates[0].layers[2].medium.principal_indices(wl))
    n_eff = 1 / math.sqrt(math.cos(t) ** 2 / n_o**2 + math.sin(t) ** 2 / n_e**2)
    delta = 2 * math.pi * crystal["thickness_mm"] * 1e6 * (n_o - n_eff) / wl
    S = img[SIDE // 2, SIDE // 2, 3:].astype(float)
    # e1 = image right = -x, e2 = y: S2 + i S3 = 2 E1* E2 = -2 Ex* Ey
    phase = math.atan2(-S[3], -S[2])
    assert 0.3 < delta < 3.0  # neither trivial nor wrapped
    assert abs(math.remainder(phase - delta, 2 * math.pi)) < 2e-4
    assert S[0] ** 2 == pytest.approx(S[1] ** 2 + S[2] ** 2 + S[3] ** 2, rel=1e-5)


@pytest.mark.parametrize("name", ["conoscopy_calcite_tilted", "conoscopy_biaxial"])
def test_analyzer_law_and_pure_states(name):
    """Ideal analyzer at psi from e1: Y = (S0 + cos 2psi S1 + sin 2psi S2) / 2, against the model's
    own transmitted colour; one wavelength: fully polarized (S0^2 = S1^2 + S2^2 + S3^2)."""
    from crystalbox.renderer import thinplate as tp

    sc = _scene(name)
    ana = [p for p in sc.polarizers if p.role == "analyzer"][0].transmission_axis
    for wl in ([550.0], np.linspace(400, 700, 7)):
        im = tp.conoscope_image(sc, resolution=SIDE, wavelengths_nm=wl, stokes=True)
        d = im.directions[im.valid]  # k: the light's direction, specimen -> observer
        a = tp.transverse(ana, d, sc.plates[0].normal)  # the analyzer's field direction per ray
        e1 = _right(sc) - (d @ _right(sc))[:, None] * d
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(d, e1)
        psi = np.arctan2((a * e2).sum(1), (a * e1).sum(1))
        S = im.stokes[im.valid]
        Y = (S[:, 0] + np.cos(2 * psi) * S[:, 1] + np.sin(2 * psi) * S[:, 2]) / 2
        np.testing.assert_allclose(Y, im.xyz[im.valid][:, 1], rtol=0, atol=1e-12)
        assert np.abs(S[:, 3]).max() > 0.05 and np.abs(S[:, 2]).max() > 0.05
        pol = np.sqrt((S[:, 1:] ** 2).sum(1))
        if len(wl) == 1:
            np.testing.assert_allclose(pol, S[:, 0], rtol=1e-9)
        else:
            assert np.all(pol <= S[:, 0] * (1 + 1e-12)) and np.any(pol < 0.99 * S[:, 0])


def test_existing_outputs_unchanged_by_stokes():
    """Asking for the Stokes channels leaves the figure verify measures as it was."""
    from crystalbox.renderer import thinplate as tp

    sc = _scene("conoscopy_biaxial")
    a = tp.conoscope_image(sc, resolution=17, wavelengths_nm=[500.0, 600.0])
    b = tp.conoscope_image(sc, resolution=17, wavelengths_nm=[500.0, 600.0], stokes=True)
    assert a.stokes is None and b.stokes.shape == (17, 17, 4)
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.rgb, b.rgb)


def test_resolution_quiet_and_precision(tmp_path, capsys):
    from crystalbox.cli import main
    from crystalbox.renderer.output import read_exr

    out = tmp_path / "b.exr"
    assert main(["render", "conoscopy_biaxial", "-o", str(out), "--resolution", "24x16",
                 "--precision", "float32"]) == 0
    err = capsys.readouterr()
    assert "thin-plate model: 24x16 directions x 21 wavelengths (float32)" in err.err
    assert "wrote" in err.out and "thin-plate coherent model" in err.out
    img, _, meta = read_exr(out)
    assert img.shape == (16, 24, 7) and meta["precision"] == "float32"
    # r_max = 8 px about (12, 8): column 1 is outside the field, column 5 inside
    assert np.all(img[8, 1] == 0) and img[8, 5, 3] > 0
    assert main(["render", "conoscopy_biaxial", "-o", str(out), "--resolution", "8x8",
                 "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_parser_defaults_pass_and_each_refusal_names_its_option():
    from crystalbox.cli import build_parser
    from crystalbox.errors import UserError
    from crystalbox.renderer.conoscope_render import REFUSED, check_options

    base = ["render", "conoscopy_calcite", "-o", "x.exr"]
    check_options(build_parser().parse_args(base))  # the defaults refuse nothing
    extra = {"--spp": ["3"], "--max-spp": ["3"], "--pass-spp": ["3"], "--target-error": ["0.1"],
             "--time-budget": ["5"], "--seed": ["1"], "--no-resume": [], "--depth": ["3"],
             "--spectral": ["continuous"], "--observer": ["camera:Nikon 5100 (NPL)"],
             "--no-polarization": [], "--force": ["dispersion=off"], "--all-wavelengths": [],
             "--spectral-split": ["4"], "--split-depth": ["2"], "--split-threshold": ["0.5"],
             "--sampler": ["independent"], "--dask": ["local:1"]}
    assert set(extra) == {opt for _, opt, _, _ in REFUSED}
    for opt, vals in extra.items():
        with pytest.raises(UserError, match=opt.replace("-", r"\-")):
            check_options(build_parser().parse_args(base + [opt, *vals]))
    check_options(build_parser().parse_args(base + ["--spectral", "fixed", "--observer", "cie1931"]))


def test_a_continuous_spectrum_scene_is_refused_by_name(tmp_path, capsys):
    from crystalbox.cli import main
    from crystalbox.paths import data_path

    text = (data_path("scenes") / "conoscopy_calcite.toml").read_text()
    old = 'spectral = { mode = "fixed", count = 21, range_nm = [380.0, 780.0] }'
    assert old in text
    scene = tmp_path / "cont.toml"
    scene.write_text(text.replace(old, 'spectral = { mode = "continuous" }'))
    assert main(["render", str(scene), "-o", str(tmp_path / "x.exr")]) == 2
    err = capsys.readouterr().err
    assert "render.spectral.mode" in err and "fixed set of wavelengths" in err
    assert not any(tmp_path.glob("x.*"))


def _bundled_scenes():
    from crystalbox.paths import data_path

    found = {}
    for p in sorted(data_path("scenes").glob("*.toml")):
        fmt = tomllib.loads(p.read_text(encoding="utf-8")).get("format", "")
        found[p.stem] = fmt
    return found


def test_the_bundled_files_are_scenes_or_the_numerical_case_set():
    fmts = _bundled_scenes()
    assert {k for k, v in fmts.items() if v != "crystalbox-scene/1"} == {"numerical_tests"}
    assert len(fmts) >= 10


@pytest.mark.parametrize("name", [k for k, v in _bundled_scenes().items()
                                  if v == "crystalbox-scene/1"])
def test_every_bundled_scene_renders(tmp_path, name):
    from crystalbox.cli import main
    from crystalbox.renderer.output import read_exr

    sc = _scene(name)
    kind = sc.camera.kind
    out = tmp_path / f"{name}.exr"
    if kind == "conoscope" and sc.plates:
        argv = ["--resolution", "32x32"]
    elif kind == "screen":
        argv = ["--resolution", "16x16", "--spp", "1"]
    else:
        argv = ["--resolution", "12x10", "--spp", "1"]
    assert main(["render", name, "-o", str(out), "--quiet", *argv]) == 0
    img, channels, meta = read_exr(out)
    assert channels == ["R", "G", "B", "S0", "S1", "S2", "S3"]
    assert np.all(np.isfinite(img)) and img[..., 0].max() > 0
    assert Path(out.with_suffix(".png")).is_file() and meta == json.loads(
        out.with_suffix(".json").read_text())
