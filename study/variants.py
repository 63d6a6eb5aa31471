"""Scene variants that keep the optics and change the kernel (or drop one effect).

Used by the effects-on-demand tests and ``benchmarks/effects.py``: each pair (a scene and a
variant) has the same image when the scene lacks the effect, so the difference in time is
what the reduced kernel saves.
"""
from __future__ import annotations

import copy
from dataclasses import replace


def with_material(rs, material):
    """A copy of the RenderScene ``rs`` whose crystals are all of ``material`` (same axes)."""
    from ..optics import Medium

    out = copy.copy(rs)
    out.crystals = [replace(c, medium=Medium(material, c.medium.axes)) for c in rs.crystals]
    return out


def as_degenerate_uniaxial(material):
    """An isotropic ``material`` as a *uniaxial* one with n_o = n_e = its index formula: the
    same optics, but the tracer takes the local model's anisotropic branch (two eigenwaves
    per wave normal, mode bookkeeping) instead of the isotropic (Fresnel) one."""
    from ..optics import Material

    if material.kind != "isotropic":
        raise ValueError(f"expected an isotropic material, got {material.kind} {material.name}")
    f = material.indices[0]
    return Material(name=material.name + " (as uniaxial, n_o = n_e)", kind="uniaxial",
                    indices=(f, f), source=material.source, valid_nm=material.valid_nm)


def constant_index(material, wl_nm: float = 589.3):
    """``material`` with every index formula frozen at its value at ``wl_nm``: no dispersion."""
    from ..optics import IndexFormula, Material

    return Material(name=f"{material.name} (n at {wl_nm} nm)", kind=material.kind,
                    indices=tuple(IndexFormula(n=float(f(wl_nm))) for f in material.indices),
                    source=material.source)


def zero_absorption(material):
    """``material`` with an absorption table of zeros: lossless optics, but the tracer does
    the Beer-Lambert work on every segment inside it."""
    from ..optics import Absorption

    rows = tuple((0.0, 0.0) for _ in material.indices)
    return replace(material, name=material.name + " (absorption table of zeros)",
                   absorption=Absorption((360.0, 830.0), rows))


#: the variance-reduction knob of ``crystalbox study``: the tracer's estimator with none of
#: its variance reduction, each technique alone on top of that, and all of them (the
#: TraceSettings defaults). Every entry is unbiased, so the table shows what each buys in
#: noise per second.
VARIANCE_OFF = {"all_wavelengths": False, "spectral_split": 1, "split_depth": 0,
                "split_threshold": 0.0, "sampler": "independent"}


def variance_knobs(defaults):
    """(label, TraceSettings overrides) of the knob; ``defaults`` the TraceSettings whose
    variance-reduction fields are the combination."""
    combined = defaults.variance_reduction()
    out = [("none", dict(VARIANCE_OFF))]
    alone = {"all_wavelengths": True, "spectral_split": combined["spectral_split"],
             "split_depth": combined["split_depth"], "sampler": "stratified"}
    for k, v in alone.items():
        if v != VARIANCE_OFF[k]:
            out.append((f"{k} {v}" if not isinstance(v, bool) else k, dict(VARIANCE_OFF, **{k: v})))
    out.append(("combined", dict(combined)))
    return out
