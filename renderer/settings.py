"""How a loaded scene becomes the tracer's input: the render settings a scene's ``[render]``
table, its effect set and a user's overrides call for.

Every caller that renders a scene (``crystalbox render``, compare, study, the benchmarks) goes
through :func:`settings_from_scene`, so one set of overrides means the same everywhere.
"""
from __future__ import annotations

import argparse

from ..errors import UserError


def parse_resolution(text: str) -> tuple[int, int]:
    """``"WxH"`` -> (W, H), for argparse (``type=``): a bad value is an ArgumentTypeError."""
    try:
        w, h = text.lower().split("x")
        w, h = int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH (e.g. 480x435), got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError("width and height must be >= 1")
    return w, h


def int_at_least(lo: int):
    """A parser of integers >= ``lo``, for argparse (``type=``): a bad value is an
    ArgumentTypeError."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {lo}, got {text!r}") from None
        if n < lo:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {lo}, got {n}")
        return n
    return parse


positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)


def unit_fraction(text: str) -> float:
    """A number in [0, 1), for argparse (``type=``): a bad value is an ArgumentTypeError."""
    x = _number(text, "a number in [0, 1)")
    if not (0.0 <= x < 1.0):
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}")
    return x


def _number(text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def positive_float(text: str) -> float:
    """A finite number > 0, for argparse (``type=``): a bad value is an ArgumentTypeError."""
    x = _number(text, "a number > 0")
    if not (x > 0 and x != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return x


def settings_from_scene(scene, args=None):
    """(RenderScene, TraceSettings, spp, seed) from a loaded scene.

    ``args`` holds the overrides under the names of ``crystalbox render``'s options (an
    :class:`argparse.Namespace` or any object with those attributes; a missing one means "the
    scene's"): spectral, observer, depth, force, no_polarization, precision, resolution, spp,
    seed, and the variance-reduction settings (:data:`VARIANCE_REDUCTION`)."""
    from . import spectral as sp
    from .tracer import TraceSettings
    from .world import from_scene

    rs = from_scene(scene)
    r = scene.render
    spec = r.spectral
    mode = getattr(args, "spectral", None) or spec.mode
    if mode == "fixed":
        wl = spec.wavelengths_nm if spec.mode == "fixed" else ()
        ss = sp.SpectralSettings(mode="fixed", wavelengths_nm=tuple(wl),
                                 observer=getattr(args, "observer", "cie1931") or "cie1931") if wl else \
            sp.SpectralSettings(mode="fixed", observer=getattr(args, "observer", "cie1931"))
    else:
        ss = sp.SpectralSettings(mode="continuous", observer=getattr(args, "observer", "cie1931"))
    depth = getattr(args, "depth", None) or r.depth
    effects = effect_set(scene, args)
    polarization = not getattr(args, "no_polarization", False)
    polarization = polarization and effects.is_on("polarization")
    dispersion = effects.is_on("dispersion")
    absorption = effects.is_on("absorption") or not effects["absorption"].present
    for e in effects.approximations:
        if e.name not in ("polarization", "dispersion", "absorption",
                          "total_internal_reflection"):
            raise UserError(f"the crystal tracer cannot switch {e.name} off (it honours "
                            "polarization, dispersion and absorption = off)", field="--force")
        if e.name == "total_internal_reflection":
            raise UserError("total internal reflection follows from the indices and "
                            "cannot be switched off", field="--force")
    settings = TraceSettings(max_depth=depth, spectral=ss, polarization=polarization,
                             dispersion=dispersion, absorption=absorption,
                             precision=getattr(args, "precision", None) or "float32",
                             **variance_reduction(scene, args))
    res = getattr(args, "resolution", None)
    if res:
        rs.camera = rs.camera.resized(*res)
    spp = getattr(args, "spp", None) or r.spp
    seed = getattr(args, "seed", None)
    seed = r.seed if seed is None else seed
    return rs, settings, spp, seed


#: the variance-reduction fields of a scene's [render] table (the TraceSettings field names)
VARIANCE_REDUCTION = ("all_wavelengths", "spectral_split", "split_depth", "split_threshold",
                      "sampler")


def variance_reduction(scene, args=None) -> dict:
    """The variance-reduction settings: the scene's ``[render]`` fields, overridden by the
    options of the same names in ``args`` (None: the scene's); absent from both, the
    TraceSettings defaults."""
    doc = (getattr(scene, "document", None) or {}).get("render", {})
    out = {k: doc[k] for k in VARIANCE_REDUCTION if k in doc}
    for k in VARIANCE_REDUCTION:
        v = getattr(args, k, None)
        if v is not None:
            out[k] = v
    if "split_threshold" in out:
        out["split_threshold"] = float(out["split_threshold"])
    return out


def effect_set(scene, args=None):
    """The scene's :class:`~crystalbox.scenes.effects.EffectSet` with the overrides' ``force``
    (``EFFECT=on|off`` strings) and ``no_polarization`` applied."""
    from ..scenes.effects import analyze, parse_force

    force = parse_force(getattr(args, "force", None) or [])
    if getattr(args, "no_polarization", False):
        force["polarization"] = False
    return analyze(scene, force)


def effects_record(scene, args=None) -> dict:
    """The effect set as recorded in a render's JSON: each effect's state, and the names of
    those forced off (``approximations``)."""
    eff = effect_set(scene, args)
    d = eff.to_dict()
    d["approximations"] = [e.name for e in eff.approximations]
    return d
