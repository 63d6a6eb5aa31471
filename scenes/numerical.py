"""The paper's section-3 numerical tests as data (``data/scenes/numerical_tests.toml``).

Each test has an ``id``, the paper ``section`` and ``statement`` it checks, one or more
``requests`` in the interface protocol's terms (docs/interface-protocol.md:
``wavelength_nm``, ``normal``, ``media``, ``incident``), and ``expect``: a list of
invariants, each ``{check, tolerance, ...}`` with the expected values computed here from
closed forms (Fresnel, Snell, the uniaxial walk-off formula; Born & Wolf ch. 1 and 15):

``power_sum``            the powers of all outgoing waves sum to ``value``
``coplanar``             incident, outgoing wave normals and the normal are coplanar
``reflection_law``       reflected wave normal = mirror image of the incident one
``snell``                ``n1 sin a1 = n2 sin a2`` for the wave (``mode``) named
``tir``                  ``total_internal_reflection`` equals ``value``
``wave_power``           the wave (``kind``, ``mode``) has power ``value``
``degree_of_polarization`` of the wave (``kind``, ``mode``) equals ``value``
``linear``               the wave (``kind``) is linearly polarized (``value`` true/false:
                          false means elliptical, i.e. S3 != 0)
``polarized_along``      the wave's field lies along ``direction`` (|e . d|^2 = 1)
``right_angle``          reflected and transmitted wave normals are perpendicular
``walk_off_deg``         angle between ray and wave normal of the wave is ``value``
``parallel_exit``        (chained tests) the exit wave normal equals the incident one

A *chained* test (``steps``) feeds a transmitted wave of step 0 (``from`` = ``{step,
kind, mode}``) as the incident wave of step 1 at a parallel face; the consumer fills in
its wave normal and mode.

:func:`build` makes the table; the committed TOML file is its output (a test checks
they agree), so the numbers are reproducible.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

from ..errors import UserError
from ..paths import data_path

FORMAT = "crystalbox-numerical-tests/1"
CALCITE_589 = {"n_o": 1.65834, "n_e": 1.48613}  # Ghosh 1999 (Opt. Commun. 163, 95-102)


def fresnel_rs_rp(n1: float, n2: float, a1_deg: float) -> tuple[float, float]:
    """Power reflectances (R_s, R_p) of an isotropic interface (Born & Wolf §1.5.3)."""
    a1 = math.radians(a1_deg)
    s2 = n1 * math.sin(a1) / n2
    if s2 >= 1:
        return 1.0, 1.0
    a2 = math.asin(s2)
    c1, c2 = math.cos(a1), math.cos(a2)
    rs = (n1 * c1 - n2 * c2) / (n1 * c1 + n2 * c2)
    rp = (n2 * c1 - n1 * c2) / (n2 * c1 + n1 * c2)
    return rs * rs, rp * rp


def walk_off_deg(n_o: float, n_e: float, theta_wave_deg: float) -> float:
    """Uniaxial e-wave walk-off: tan theta_ray = (n_o/n_e)^2 tan theta_wave (angles from
    the optic axis)."""
    t = math.radians(theta_wave_deg)
    return math.degrees(math.atan((n_o / n_e) ** 2 * math.tan(t)) - t)


def _wave(a_deg):
    a = math.radians(a_deg)
    return [round(math.sin(a), 15), 0.0, round(-math.cos(a), 15)]


def _iso(n):
    return {"type": "isotropic", "n": n}


def _req(id_, n1, media2, a_deg, stokes, wl=589.3, media1=None):
    return {"id": id_, "wavelength_nm": wl, "normal": [0.0, 0.0, 1.0],
            "media": {"incident": media1 or _iso(n1), "transmitted": media2},
            "incident": {"wave_normal": _wave(a_deg), "stokes": stokes, "e1": [0.0, 1.0, 0.0]}}


UNPOL, S_POL, P_POL, D45 = [1.0, 0, 0, 0], [1.0, 1.0, 0, 0], [1.0, -1.0, 0, 0], [1.0, 0, 1.0, 0]


def build() -> dict:
    """The numerical tests table (see module doc)."""
    tests = []
    # 3.1 Snell's law and the reflection law, air -> glass n = 1.5
    for a in (0.0, 30.0, 45.0, 60.0, 85.0):
        rs, rp = fresnel_rs_rp(1.0, 1.5, a)
        exp = [{"check": "power_sum", "value": 1.0, "tolerance": 1e-12},
               {"check": "coplanar", "tolerance": 1e-12},
               {"check": "reflection_law", "tolerance": 1e-12},
               {"check": "snell", "kind": "transmitted", "mode": "iso", "tolerance": 1e-12},
               {"check": "tir", "value": False},
               {"check": "wave_power", "kind": "reflected", "mode": "iso",
                "value": (rs + rp) / 2, "tolerance": 1e-12}]
        tests.append({"id": f"snell-air-glass-{a:g}", "section": "3.1",
                      "statement": "incident, reflected and refracted waves and the normal are "
                                   "coplanar; angle of reflection = angle of incidence; "
                                   "n1 sin a1 = n2 sin a2",
                      "requests": [_req(f"snell-{a:g}", 1.0, _iso(1.5), a, UNPOL)],
                      "expect": exp})
    rs45, rp45 = fresnel_rs_rp(1.0, 1.5, 45.0)
    tests.append({"id": "fresnel-glass-45", "section": "3.1",
                  "statement": "glass n = 1.5 from air at 45 deg: R_s = 0.092013, R_p = 0.008466",
                  "requests": [_req("fresnel-45-s", 1.0, _iso(1.5), 45.0, S_POL),
                               _req("fresnel-45-p", 1.0, _iso(1.5), 45.0, P_POL)],
                  "expect": [{"check": "wave_power", "request": 0, "kind": "reflected",
                              "mode": "iso", "value": rs45, "tolerance": 1e-12},
                             {"check": "wave_power", "request": 1, "kind": "reflected",
                              "mode": "iso", "value": rp45, "tolerance": 1e-12}]})
    # 3.1 total internal reflection, glass 1.5 -> air; critical angle 41.81 deg
    crit = math.degrees(math.asin(1 / 1.5))
    for a in (45.0, 60.0, 80.0):
        tests.append({"id": f"tir-glass-air-{a:g}", "section": "3.1",
                      "statement": "beyond the critical angle (n1 > n2, a1 > arcsin(n2/n1); the "
                                   "paper's condition (2) swaps n1 and n2) there is no refracted "
                                   "wave, the reflected power equals the incident one, and the "
                                   "reflected wave is elliptical only if the incident one has "
                                   "both s and p components",
                      "critical_angle_deg": crit,
                      "requests": [_req(f"tir-{a:g}-mixed", 1.5, _iso(1.0), a, D45),
                                   _req(f"tir-{a:g}-s", 1.5, _iso(1.0), a, S_POL),
                                   _req(f"tir-{a:g}-p", 1.5, _iso(1.0), a, P_POL)],
                      "expect": [{"check": "tir", "value": True},
                                 {"check": "wave_power", "kind": "reflected", "mode": "iso",
                                  "value": 1.0, "tolerance": 1e-12},
                                 {"check": "linear", "request": 0, "kind": "reflected",
                                  "value": False, "tolerance": 1e-9},
                                 {"check": "linear", "request": 1, "kind": "reflected",
                                  "value": True, "tolerance": 1e-9},
                                 {"check": "linear", "request": 2, "kind": "reflected",
                                  "value": True, "tolerance": 1e-9}]})
    # 3.2 Brewster's angle, air -> glass 1.5
    tb = math.degrees(math.atan(1.5))
    rs_b, _ = fresnel_rs_rp(1.0, 1.5, tb)
    tests.append({"id": "brewster-air-glass", "section": "3.2",
                  "statement": "at theta_B = arctan(n2/n1) unpolarized light reflects fully "
                               "s-polarized at right angles to the refracted wave (statement 1); "
                               "p-polarized light is not reflected (statement 2); s-polarized "
                               "light is partly reflected, R_s = 0.1479, and mostly transmitted "
                               "(the paper's statement 3 is false)",
                  "brewster_angle_deg": tb,
                  "requests": [_req("brewster-unpolarized", 1.0, _iso(1.5), tb, UNPOL),
                               _req("brewster-p", 1.0, _iso(1.5), tb, P_POL),
                               _req("brewster-s", 1.0, _iso(1.5), tb, S_POL)],
                  "expect": [{"check": "degree_of_polarization", "request": 0,
                              "kind": "reflected", "mode": "iso", "value": 1.0,
                              "tolerance": 1e-9},
                             {"check": "polarized_along", "request": 0, "kind": "reflected",
                              "mode": "iso", "direction": [0.0, 1.0, 0.0], "tolerance": 1e-9},
                             {"check": "right_angle", "request": 0, "tolerance": 1e-9},
                             {"check": "wave_power", "request": 1, "kind": "reflected",
                              "mode": "iso", "value": 0.0, "tolerance": 1e-12},
                             {"check": "wave_power", "request": 2, "kind": "reflected",
                              "mode": "iso", "value": rs_b, "tolerance": 1e-12},
                             {"check": "power_sum", "value": 1.0, "tolerance": 1e-12}]})
    # 3.3 birefringence at normal incidence, optic axis at 45 deg in the xz plane
    c45 = math.sqrt(0.5)
    calcite = {"type": "uniaxial", **CALCITE_589, "optic_axis": [c45, 0.0, c45]}
    tests.append({"id": "birefringence-normal", "section": "3.3",
                  "statement": "normal incidence of unpolarized light on calcite (optic axis 45 "
                               "deg from the normal): o and e waves both along the normal, rays "
                               "in the principal plane, the o wave polarized perpendicular to it, "
                               "the e wave in it; e-ray walk-off 6.232 deg",
                  "requests": [_req("biref-normal", 1.0, calcite, 0.0, UNPOL)],
                  "expect": [{"check": "power_sum", "value": 1.0, "tolerance": 1e-12},
                             {"check": "coplanar", "tolerance": 1e-12},
                             {"check": "polarized_along", "kind": "transmitted", "mode": "o",
                              "direction": [0.0, 1.0, 0.0], "tolerance": 1e-9},
                             {"check": "walk_off_deg", "kind": "transmitted", "mode": "e",
                              "value": walk_off_deg(**CALCITE_589, theta_wave_deg=45.0),
                              "tolerance": 1e-9},
                             {"check": "walk_off_deg", "kind": "transmitted", "mode": "o",
                              "value": 0.0, "tolerance": 1e-12}]})
    # 3.3 oblique incidence and parallel exit through a second parallel face
    for a in (20.0, 50.0):
        tests.append({"id": f"birefringence-oblique-{a:g}", "section": "3.3",
                      "statement": "for any angle of incidence the o wave obeys Snell's law with "
                                   "n_o; after the second, parallel face both waves leave "
                                   "parallel to the incident wave, e polarized in the principal "
                                   "plane and o perpendicular to it",
                      "steps": [
                          {"request": _req(f"oblique-{a:g}-in", 1.0, calcite, a, UNPOL)},
                          {"request": {"id": f"oblique-{a:g}-out-o", "wavelength_nm": 589.3,
                                       "normal": [0.0, 0.0, 1.0],
                                       "media": {"incident": calcite, "transmitted": _iso(1.0)},
                                       "incident": {"wave_normal": "from step 0",
                                                    "power": 1.0, "mode": "o"}},
                           "from": {"step": 0, "kind": "transmitted", "mode": "o"},
                           "note": "the wave travels on to the lower face, whose normal "
                                   "pointing into the incident medium (the crystal) is +z"},
                          {"request": {"id": f"oblique-{a:g}-out-e", "wavelength_nm": 589.3,
                                       "normal": [0.0, 0.0, 1.0],
                                       "media": {"incident": calcite, "transmitted": _iso(1.0)},
                                       "incident": {"wave_normal": "from step 0",
                                                    "power": 1.0, "mode": "e"}},
                           "from": {"step": 0, "kind": "transmitted", "mode": "e"}}],
                      "expect": [{"check": "snell", "step": 0, "kind": "transmitted",
                                  "mode": "o", "tolerance": 1e-12},
                                 {"check": "parallel_exit", "step": 1, "tolerance": 1e-12},
                                 {"check": "parallel_exit", "step": 2, "tolerance": 1e-12},
                                 {"check": "polarized_along", "step": 1, "kind": "transmitted",
                                  "mode": "iso", "direction": [0.0, 1.0, 0.0],
                                  "tolerance": 1e-9}]})
    return {"format": FORMAT,
            "description": "The numerical tests of Debelov & Kozlov, section 3, as interface-"
                           "protocol requests and the invariants their answers must satisfy "
                           "(generated by crystalbox.scenes.numerical.build)",
            "source": "Debelov & Kozlov, section 3; closed forms: Born & Wolf ch. 1 and 15",
            "tests": tests}


def default_path() -> Path:
    return data_path("scenes", "numerical_tests.toml")


def load_numerical_tests(path: str | Path | None = None) -> list[dict]:
    """Read the tests table; checks its format tag and that every test has an id, a
    section, a statement, requests (or steps) and expectations."""
    p = Path(path) if path is not None else default_path()
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError("numerical tests file not found", file=str(p)) from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"invalid TOML: {exc}", file=str(p)) from None
    if doc.get("format") != FORMAT:
        raise UserError(f"expected format = \"{FORMAT}\"", file=str(p), field="format")
    for i, t in enumerate(doc.get("tests", [])):
        for k in ("id", "section", "statement", "expect"):
            if k not in t:
                raise UserError(f"missing {k}", file=str(p), field=f"tests[{i}].{k}")
        if "requests" not in t and "steps" not in t:
            raise UserError("needs requests or steps", file=str(p), field=f"tests[{i}]")
    return doc["tests"]


def write(path: str | Path | None = None) -> Path:
    """Regenerate the TOML file from :func:`build`."""
    import tomli_w

    p = Path(path) if path is not None else default_path()
    header = ("# Generated by `python -m crystalbox.scenes.numerical` from "
              "scenes/numerical.py;\n# edit the generator, not this file. Format: "
              "see the module docstring and docs/scene-format.md.\n")
    p.write_text(header + tomli_w.dumps(build()), encoding="utf-8")
    return p


if __name__ == "__main__":  # pragma: no cover
    print(write())
