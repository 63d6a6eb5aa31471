"""The tests the site lists: the numerical suite, the visual tests, the box scenes and contributed tests.

The numerical tests come from the suite itself (:func:`crystalbox.verify.numerical.catalogue`);
the visual tests are those ``crystalbox verify --visual`` measures, each with the scenes it renders
(the ids are the report's own); the box scenes are the photo comparison of section 5 and its
isotropic twin, the one scene Mitsuba's own ``path`` integrator can render as it stands.
"""
from __future__ import annotations

from dataclasses import dataclass, field

#: the effect a numerical case set exercises (the index's "effect" filter)
CASE_SET_EFFECT = {
    "snell": "reflection and refraction", "tir": "total internal reflection", "brewster": "Brewster angle",
    "biref-normal": "birefringence", "biref-oblique": "birefringence", "parallel-exit": "birefringence",
    "energy-random": "energy conservation", "hard-fig15": "hard cases", "hard-near-axis": "hard cases",
    "hard-grazing": "hard cases", "hard-critical": "hard cases", "protocol": "protocol", "all": "every answer",
}


@dataclass
class VisualTest:
    id: str
    section: str
    scenes: tuple[str, ...]
    effect: str
    measured: str          # what the test measures, for a page without a recorded result
    kind: str = "visual"   # "visual" (verify --visual), "box" (the photo scenes)
    statement: str = ""
    expected_figures: list = field(default_factory=list)  # contributed tests: their expected figures
    scene_toml: dict = field(default_factory=dict)        # contributed tests: scene name -> TOML text


#: the visual tests of ``crystalbox verify --visual`` (docs/visual-tests.md) and the box scenes
VISUAL = [
    VisualTest("conoscopy.calcite.rings", "4.2", ("conoscopy_calcite",), "interference",
               "dark-ring radii at 589.3 nm against Γ(s) = mλ; the Maltese cross"),
    VisualTest("conoscopy.calcite.layers", "4.2", ("conoscopy_calcite",), "interference",
               "the rings with the isotropic layers on and off; centre transmittance against the Fresnel product"),
    VisualTest("conoscopy.biaxial.melatopes", "4.2", ("conoscopy_biaxial",), "interference",
               "melatope separation against Mallard's law D = K sin E"),
    VisualTest("conoscopy.rotation.conoscopy_biaxial", "4.2", ("conoscopy_biaxial", "conoscopy_biaxial_30"),
               "interference", "the turn of the isogyre-free figure against the crystal's turn"),
    VisualTest("conoscopy.rotation.conoscopy_calcite_tilted", "4.2",
               ("conoscopy_calcite_tilted", "conoscopy_calcite_tilted_30"), "interference",
               "the turn of the isogyre-free figure against the crystal's turn"),
    VisualTest("colours.michel_levy", "4.2", (), "interference",
               "interference colours of calcite retarders 0-1800 nm against the Michel-Lévy colours (ΔE2000)"),
    VisualTest("conical.ring_diameter", "4.1", ("conical_refraction", "conical_refraction_30"),
               "conical refraction", "ring diameter against d tan χ"),
    VisualTest("conical.offset", "4.1", ("conical_refraction", "conical_refraction_30"), "conical refraction",
               "ring centre against the closed-form cone's"),
    VisualTest("conical.double_ring", "4.1", ("conical_refraction", "conical_refraction_30"),
               "conical refraction", "two bright rings with a dark ring between, even in azimuth"),
    VisualTest("conical.rotation_30", "4.1", ("conical_refraction", "conical_refraction_30"),
               "conical refraction", "the pattern's turn with the plate's, 30°"),
    VisualTest("conical.energy", "4.1", ("conical_refraction",), "conical refraction",
               "screen power against the pinhole's less the faces' reflection"),
    VisualTest("box.calcite", "5", ("calcite_box",), "birefringence", "the calcite rhomb on the checker "
               "texture in the box, against a photograph (crystalbox compare)", kind="box"),
    VisualTest("box.glass_twin", "5", ("calcite_box_glass",), "isotropic twin",
               "the isotropic twin of the box scene: crystalbox's tracer against Mitsuba's own path "
               "integrator on the same scene (relative difference of the mean luminance)", kind="box"),
]

VISUAL_IDS = {t.id for t in VISUAL}


def numerical_tests():
    """(check, case set name, case set index or None) of every numerical test, in the suite's order."""
    from ..verify import numerical

    index = {cs.name: k for k, cs in enumerate(numerical.CASE_SETS)}
    return [(ch, cs.name if cs else "all", index[cs.name] if cs else None) for cs, ch in numerical.catalogue()]


def numerical_ids() -> set[str]:
    return {ch.id for ch, _, _ in numerical_tests()}


def known_ids(store=None) -> set[str]:
    """Every test a result may name: the suite's, the visual ones and the store's contributed tests."""
    ids = numerical_ids() | VISUAL_IDS
    if store is not None:
        ids |= {t["id"] for t in store.contributed_tests()}
    return ids
