"""Effect analysis of the bundled scenes, and overrides."""
import pytest

import crystalbox  # noqa: F401
from crystalbox.errors import UserError
from crystalbox.scenes import EFFECTS, analyze, load_scene, parse_force

EXPECTED = {
    # scene: effects that must be on (all others off)
    "calcite_box": {"dispersion", "polarization", "birefringence", "total_internal_reflection"},
    "calcite_box_glass": {"dispersion", "polarization", "total_internal_reflection"},
    "conical_refraction": {"polarization", "birefringence", "conical_refraction"},
    "conical_refraction_30": {"polarization", "birefringence", "conical_refraction"},
    "conoscopy_calcite": {"dispersion", "polarization", "birefringence", "interference"},
    "conoscopy_calcite_tilted": {"dispersion", "polarization", "birefringence", "interference"},
    "conoscopy_biaxial": {"polarization", "birefringence", "interference"},
    "conoscopy_biaxial_30": {"polarization", "birefringence", "interference"},
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bundled_effects(name):
    eff = analyze(load_scene(name))
    assert set(eff.enabled) == EXPECTED[name]
    assert [e.name for e in eff] == list(EFFECTS)
    assert all(e.reason for e in eff) and not eff.approximations


def test_reasons_name_the_physics():
    eff = analyze(load_scene("calcite_box"))
    assert "uniaxial" in eff["birefringence"].reason
    assert "Sellmeier" in eff["dispersion"].reason
    # critical angle from n_e (the smallest index): arcsin(1/1.48613) = 42.29 deg
    assert "42.3 deg" in eff["total_internal_reflection"].reason
    glass = analyze(load_scene("calcite_box_glass"))
    assert "weak" in glass["polarization"].reason
    cr = analyze(load_scene("conical_refraction"))
    assert "8.17 deg" in cr["conical_refraction"].reason
    assert "perpendicular to a binormal" in cr["conical_refraction"].reason
    cono = analyze(load_scene("conoscopy_calcite"))
    assert "analyzer" in cono["polarization"].reason
    # 60 um x (n_o - n_e)(589.3 nm) = 60e3 nm x 0.17221 = 10333 nm
    assert "10333 nm" in cono["interference"].reason


def test_monochromatic_render_has_no_dispersion(tmp_path):
    from crystalbox.paths import data_path
    from crystalbox.scenes import loads_scene

    text = data_path("scenes", "calcite_box.toml").read_text().replace(
        'spectral = { mode = "fixed", count = 21, range_nm = [380.0, 780.0] }',
        'spectral = { mode = "fixed", wavelengths_nm = [589.3] }')
    eff = analyze(loads_scene(text, tmp_path / "mono.toml"))
    assert not eff["dispersion"].on and "one wavelength" in eff["dispersion"].reason


def test_overrides_and_approximations(tmp_path):
    from crystalbox.paths import data_path
    from crystalbox.scenes import loads_scene

    text = data_path("scenes", "calcite_box.toml").read_text() + \
        "\n[effects]\nforce = { dispersion = false, interference = true }\n"
    s = loads_scene(text, tmp_path / "forced.toml")
    eff = analyze(s)
    assert not eff["dispersion"].on and eff["dispersion"].approximation
    assert eff["dispersion"].forced == "scene"
    assert eff["interference"].on and not eff["interference"].approximation
    # the command line wins over the scene
    eff2 = analyze(s, parse_force(["dispersion=on", "birefringence=off"]))
    assert eff2["dispersion"].on and not eff2["dispersion"].approximation
    assert eff2["birefringence"].approximation and "APPROXIMATION" in eff2["birefringence"].reason
    with pytest.raises(UserError, match="EFFECT=on|off"):
        parse_force(["dispersion"])
    with pytest.raises(UserError):
        parse_force(["colour=on"])
