"""Which optical effects a scene needs, and why (``crystalbox scene info``).

:func:`analyze` deduces, from what is in the scene, whether each effect of
:data:`EFFECTS` can change the image, and says why in words. The renderer compiles only
what is on. A user may force an effect on or off (``[effects] force = {...}``
in the scene, or ``--force EFFECT=on|off``; the command line wins); an effect forced off
that the scene has is marked ``approximation = True`` and the reason says so.

The rules (each effect is on when the condition holds):

``dispersion``
    Some solid's index depends on wavelength (a Sellmeier formula) **and** the render
    uses more than one wavelength. Constant-index media and a single wavelength need no
    per-wavelength paths.
``birefringence``
    Some solid is uniaxial or biaxial (double refraction, two eigenwaves per wave normal).
``conical_refraction``
    Some biaxial medium is traced as a solid (a crystal, or a plate that is not a thin
    coherent plate): a wave normal along a binormal spreads into a cone of rays, and the
    solver must handle that degeneracy. The reason says whether a face is cut within 1°
    of perpendicular to a binormal (where light meets it at normal incidence, §4.1). In a
    thin coherent plate the binormal shows as a melatope but the plate is far thinner
    than a pixel's footprint, so no ray cone is resolved: off there.
``interference``
    Some plate is marked ``coherent`` (thin plate, §4.2): its eigenwaves (or the
    multiply reflected waves of an isotropic film) recombine with their phase difference.
    The reason gives the retardation ``d (n_slow - n_fast)`` of anisotropic layers at
    normal incidence.
``absorption``
    Some solid's material has an absorption table; pleochroism (dichroism) when the
    per-axis coefficients of an anisotropic medium differ.
``total_internal_reflection``
    Light can meet an interface from the denser side beyond the critical angle: any
    crystal denser than the surrounding medium (its faces are inclined to each other, so
    internal reflections reach steep angles). A plate with ``edges = "black"`` does not
    need it: light entering through one face keeps its tangential wave vector and can
    always leave through the parallel face into the same surrounding medium.
``polarization``
    Something can **change** the polarization of light *and* something after it can
    **reveal** that change to a polarization-blind sensor. Changers: polarizers,
    polarized lamps, anisotropic media, and Fresnel reflection/refraction at any
    dielectric interface. Revealers: polarizers/analyzers, anisotropic media, and any
    further dielectric interface (its Fresnel coefficients differ for s and p). A closed
    dielectric solid has at least two interfaces on every transmitted path, so any solid
    whose index differs from its surroundings turns polarization on; for isotropic
    solids without polarizers the reason says the effect is weak (second order in the
    Fresnel s/p difference). Only a scene without index contrast and without polarizing
    elements needs no Stokes algebra.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import UserError
from .model import Scene
from .schema import EFFECT_NAMES

EFFECTS = EFFECT_NAMES


@dataclass(frozen=True)
class Effect:
    """One effect's verdict: ``on``, the reason in words, and how it was decided.

    ``present``: what the scene itself needs (before overrides). ``forced``: None, or
    "scene"/"command line" when a user override decided ``on``. ``approximation``: the
    effect is present but forced off.
    """

    name: str
    on: bool
    reason: str
    present: bool
    forced: str | None = None
    approximation: bool = False

    def to_dict(self) -> dict:
        return {"on": self.on, "reason": self.reason, "present": self.present,
                "forced": self.forced, "approximation": self.approximation}


@dataclass(frozen=True)
class EffectSet:
    """The effects of a scene, in the order of :data:`EFFECTS`."""

    effects: tuple[Effect, ...] = field(default_factory=tuple)

    def __getitem__(self, name: str) -> Effect:
        for e in self.effects:
            if e.name == name:
                return e
        raise KeyError(name)

    def __iter__(self):
        return iter(self.effects)

    def is_on(self, name: str) -> bool:
        return self[name].on

    @property
    def enabled(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.effects if e.on)

    @property
    def approximations(self) -> tuple[Effect, ...]:
        return tuple(e for e in self.effects if e.approximation)

    def to_dict(self) -> dict:
        return {e.name: e.to_dict() for e in self.effects}


def _n(material, wl):
    return [float(x) for x in material.principal_indices(wl)]


def _ambient_n(scene: Scene, wl: float) -> float:
    return float(scene.ambient.principal_indices(wl)[0])


def _solids(scene: Scene):
    """(label, material, medium, kind, owner) for every optical solid."""
    out = []
    for c in scene.crystals:
        out.append((f"crystal '{c.name}'", c.material, c.medium, "crystal", c))
    for p in scene.plates:
        for layer in p.layers:
            out.append((f"plate '{p.name}' layer '{layer.name}'", layer.material, layer.medium,
                        "coherent plate" if p.coherent else "plate", p))
    return out


def _describe_material(m) -> str:
    disp = "dispersive (Sellmeier)" if m.dispersive else "non-dispersive (constant index)"
    return f"{m.name} is {m.kind} and {disp}"


def _dispersion(scene, solids, wl):
    spec = scene.render.spectral
    disp = [(label, m) for label, m, *_ in solids if m.dispersive]
    if not disp:
        if not solids:
            return False, "no refracting solids in the scene"
        names = sorted({m.name for _, m, *_ in solids})
        return False, f"every medium has a constant index ({', '.join(names)})"
    label, m = disp[0]
    if spec.monochromatic:
        return False, (f"{_describe_material(m)}, but the render uses one wavelength "
                       f"({spec.wavelengths_nm[0]:g} nm)")
    lo, hi = spec.span_nm()
    n_lo, n_hi = _n(m, lo)[0], _n(m, hi)[0]
    more = f" (and {len(disp) - 1} more solids)" if len(disp) > 1 else ""
    return True, (f"{_describe_material(m)}: n = {n_lo:.4f} at {lo:g} nm to {n_hi:.4f} at "
                  f"{hi:g} nm, {label}{more}")


def _birefringence(scene, solids, wl):
    aniso = [(label, m) for label, m, *_ in solids if m.anisotropic]
    if not aniso:
        return False, "every solid is isotropic" if solids else "no solids in the scene"
    label, m = aniso[0]
    n = _n(m, wl)
    dn = max(n) - min(n)
    more = f" (and {len(aniso) - 1} more)" if len(aniso) > 1 else ""
    return True, f"{label}: {m.name} is {m.kind}, birefringence {dn:.4f} at {wl:g} nm{more}"


def _face_normals(owner):
    """World unit normals of the faces of a crystal or a plate."""
    if hasattr(owner, "planes") and callable(owner.planes):
        pl = owner.planes()
        if pl is not None:
            return pl[0]
        V, F, _ = owner.mesh()
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        return n / np.linalg.norm(n, axis=1)[:, None]
    return owner.polyhedron.normals


def _conical(scene, solids, wl):
    biax = [(label, m, med, kind, owner) for label, m, med, kind, owner in solids
            if m.kind == "biaxial"]
    if not biax:
        return False, "no biaxial medium"
    traced = [b for b in biax if b[3] != "coherent plate"]
    if not traced:
        return False, (f"{biax[0][0]}: {biax[0][1].name} is biaxial but lies in a thin coherent "
                       "plate (melatopes, no resolved ray cone)")
    label, m, med, kind, owner = traced[0]
    na, nb, ng = _n(m, wl)
    from ..optics import conical_refraction_angle

    chi = math.degrees(conical_refraction_angle(na, nb, ng))
    binormals = med.optic_axes(wl)
    normals = _face_normals(owner)
    best = min((math.degrees(math.acos(min(1.0, abs(float(n @ b))))), k)
               for b in binormals for k, n in enumerate(normals))
    cut = (f"a face is perpendicular to a binormal within {best[0]:.2g} deg"
           if best[0] <= 1.0 else
           f"no face is within 1 deg of perpendicular to a binormal (closest {best[0]:.1f} deg)")
    return True, f"{label}: {m.name} is biaxial, cone apex angle chi = {chi:.2f} deg; {cut}"


def _interference(scene, solids, wl):
    coh = [p for p in scene.plates if p.coherent]
    if not coh:
        return False, ("no thin coherent plate (thick solids average the phase out over "
                       "the spectrum and the pixel)")
    p = coh[0]
    parts = []
    for layer in p.layers:
        if layer.anisotropic:
            n = _n(layer.material, wl)
            gamma_nm = layer.thickness_mm * 1e6 * (max(n) - min(n))
            parts.append(f"layer '{layer.name}' ({layer.material.name}, "
                         f"{layer.thickness_mm * 1e3:g} um) retards up to {gamma_nm:.0f} nm "
                         f"at {wl:g} nm")
    what = "; ".join(parts) if parts else "isotropic thin-film interference"
    return True, f"plate '{p.name}' is a thin coherent plate: {what}"


def _absorption(scene, solids, wl):
    absorbing = [(label, m) for label, m, *_ in solids if m.absorbing]
    if not absorbing:
        return False, "no medium has absorption data (all lossless)"
    label, m = absorbing[0]
    a = m.absorption(wl)
    pleo = m.anisotropic and float(np.ptp(a)) > 0
    kind = "pleochroic (per-axis coefficients differ)" if pleo else "absorbing"
    return True, f"{label}: {m.name} is {kind}, {np.round(a, 4).tolist()} 1/mm at {wl:g} nm"


def _tir(scene, solids, wl):
    n_out = _ambient_n(scene, wl)
    for c in scene.crystals:
        n_in = min(_n(c.material, wl))
        if n_in > n_out:
            crit = math.degrees(math.asin(n_out / n_in))
            return True, (f"crystal '{c.name}': {c.material.name} (n >= {n_in:.4f}) is denser "
                          f"than the surrounding {scene.ambient.name} (n = {n_out:g}): critical "
                          f"angle {crit:.1f} deg at {wl:g} nm")
    for p in scene.plates:
        if p.edges == "polished":
            n_in = max(max(_n(layer.material, wl)) for layer in p.layers)
            if n_in > n_out:
                return True, (f"plate '{p.name}' has polished edges: light trapped between its "
                              "faces reaches them beyond the critical angle")
    if scene.plates:
        return False, ("plates only (black edges): light entering a face leaves through the "
                       "parallel face (tangential wave vector conserved)")
    return False, "no solid denser than its surroundings"


def _polarization(scene, solids, wl):
    # candidates as (label, changes, reveals), in order of preference for the reason
    cands = []
    aniso = [label for label, m, *_ in solids if m.anisotropic]
    if aniso:
        cands.append((f"anisotropic {aniso[0]}", True, True))
    for lamp in scene.lamps:
        if lamp.polarization != "unpolarized":
            cands.append((f"polarized lamp '{lamp.name}'", True, False))
    for p in sorted(scene.polarizers, key=lambda p: p.role != "analyzer"):
        cands.append((f"{p.role} '{p.name}'", True, True))
    n_out = _ambient_n(scene, wl)
    contrast = [label for label, m, *_ in solids if abs(max(_n(m, wl)) - n_out) > 1e-9]
    if contrast:
        cands.append((f"Fresnel refraction at {contrast[0]}", True, False))
        cands.append((f"the next interface of {contrast[0]}", False, True))
    changers = [c[0] for c in cands if c[1]]
    revealers = [c[0] for c in cands if c[2]]
    if changers and revealers:
        changer = changers[0]
        revealer = next((r for r in revealers if r != changer), revealers[0])
        why = f"changed by {changer}, revealed by {revealer}"
        if not (aniso or scene.polarizers or any(l.polarization != "unpolarized"
                                                 for l in scene.lamps)):
            why += (" (weak: second order in the Fresnel s/p difference; an unpolarized "
                    "renderer such as Mitsuba's rgb variants neglects it)")
        return True, why
    if changers:
        return False, f"{changers[0]} polarizes light but nothing after it responds to polarization"
    return False, "nothing in the scene changes or reveals polarization"


_RULES = {
    "dispersion": _dispersion,
    "polarization": _polarization,
    "birefringence": _birefringence,
    "conical_refraction": _conical,
    "interference": _interference,
    "absorption": _absorption,
    "total_internal_reflection": _tir,
}


def parse_force(items) -> dict[str, bool]:
    """``["dispersion=off", "polarization=on"]`` -> ``{"dispersion": False, ...}``."""
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        name = name.strip().replace("-", "_")
        if not sep or name not in EFFECTS or value.strip().lower() not in (
                "on", "off", "true", "false", "1", "0"):
            raise UserError(f"--force expects EFFECT=on|off with EFFECT one of "
                            f"{', '.join(EFFECTS)}; got {item!r}", field="--force")
        out[name] = value.strip().lower() in ("on", "true", "1")
    return out


def analyze(scene: Scene, force: dict[str, bool] | None = None) -> EffectSet:
    """The scene's :class:`EffectSet`: each effect on/off with its reason.

    ``force`` (e.g. from :func:`parse_force`) overrides the scene's own
    ``[effects] force`` table, which overrides the analysis.
    """
    wl = 589.3
    if scene.render.spectral.mode == "fixed" and len(scene.render.spectral.wavelengths_nm) == 1:
        wl = scene.render.spectral.wavelengths_nm[0]
    solids = _solids(scene)
    out = []
    for name in EFFECTS:
        present, reason = _RULES[name](scene, solids, wl)
        eff = Effect(name, present, reason, present)
        for source, table in (("scene", scene.effects_force), ("command line", force or {})):
            if name in table:
                want = bool(table[name])
                if want and not present:
                    eff = replace(eff, on=True, forced=source,
                                  reason=f"forced on ({source}); the scene does not need it: {reason}",
                                  approximation=False)
                elif not want and present:
                    eff = replace(eff, on=False, forced=source, approximation=True,
                                  reason=f"APPROXIMATION: forced off ({source}) although {reason}")
                else:
                    eff = replace(eff, on=present, forced=source, approximation=False,
                                  reason=reason + f" (also forced {'on' if want else 'off'} by "
                                                  f"the {source})")
        out.append(eff)
    return EffectSet(tuple(out))
