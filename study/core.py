"""The accuracy/time study: what each increment of accuracy costs.

``run_study(scene, out_dir, ...)`` renders the scene at a reduced resolution while it
varies, one at a time around the scene's own settings (the *baseline*) and on small grids,

* ``spp``: samples per pixel (powers of two),
* ``spectral``: the fixed wavelength set of K samples over the scene's range (the paper's
  trapezoid rule, K = 3 ... 41) and continuous (importance-sampled, unbiased) wavelengths,
* ``depth``: the trace depth (crystal interface events per path, 1 ... 15),
* ``precision``: the local model's float32 / float64,
* ``effect``: each effect of the scene switched off (an approximation),
* ``variance``: the tracer's variance reduction off, each technique alone, all combined
  (:func:`crystalbox.study.variants.variance_knobs`; unbiased, so only noise and time move),

and measures for every point the wall time of the trace (after a warm-up render that pays
for the kernel compilation, reported apart) and its error against a *converged
reference*: relative RMSE, mean CIEDE2000 and mean FLIP (:mod:`crystalbox.study.metrics`).

The reference is a high-spp render at the most accurate settings the renderer has
(continuous wavelengths, depth ``REFERENCE_DEPTH``, every effect on, its own seed so its
noise is independent of the points'); it is cached in ``out_dir`` (``reference.npz`` with
a key over the scene, resolution, settings, seed and version) so reruns reuse it.

Errors are deterministic for a fixed seed (the renderer's random numbers depend only on
seed, pass and lane); times are measurements and vary with the machine's load.

The paper's own point (Debelov & Kozlov: 480 x 435 pixels, depth 15, 21 wavelengths,
14.5 h on 8 cores) is put on the table for scale, with our time extrapolated to that
resolution from the measured time per path.
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
import platform
import time
from dataclasses import asdict, dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import UserError
from . import metrics

#: the reference traces this many interface events per path (the depth knob stops at 15)
REFERENCE_DEPTH = 25

#: the paper's reported render (Debelov & Kozlov, section 4.3, Fig. 17)
PAPER = {"resolution": [480, 435], "depth": 15, "spectral_samples": 21,
         "time_s": 14.5 * 3600.0, "cores": 8,
         "source": "Debelov & Kozlov, section 4.3, Fig. 17: 480 x 435, depth 15, 21 spectral "
                   "samples, backward tracing, 14.5 h on 8 cores of an Intel Xeon X7350 "
                   "(2.93 GHz)"}


@dataclass
class Plan:
    """What a study varies. ``full()`` for the real study, ``quick()`` for tests."""

    resolution: tuple = (96, 87)
    baseline_spp: int = 256
    reference_spp: int = 32768
    spp_values: tuple = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048)
    spectral_counts: tuple = (3, 5, 7, 11, 21, 31, 41)
    depths: tuple = (1, 2, 3, 4, 5, 6, 8, 10, 12, 15)
    precisions: tuple = ("float32", "float64")
    grid_spp: tuple = (16, 64, 256, 1024)
    grid_spectral: tuple = (3, 11, 21, "continuous")
    grid_depths: tuple = (3, 8, 15)
    effects_off: bool = True
    variance_reduction: bool = True  # the knob of study.variants.variance_knobs
    precision_lanes: int = 1 << 18
    timing_repeats: int = 3       # best of this many runs (the machine may be shared)

    @classmethod
    def full(cls, resolution=(96, 87)):
        return cls(resolution=tuple(resolution))

    @classmethod
    def quick(cls, resolution=(24, 22)):
        return cls(resolution=tuple(resolution), baseline_spp=16, reference_spp=1024,
                   spp_values=(1, 4, 16, 64), spectral_counts=(3, 21),
                   depths=(1, 3, 15), precisions=("float32", "float64"), grid_spp=(4, 16),
                   grid_spectral=(3, "continuous"), grid_depths=(3, 15),
                   precision_lanes=1 << 14, timing_repeats=1)

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


@dataclass
class Point:
    """One row of the study's table."""

    knob: str                 # spp | spectral | depth | precision | effect | variance | grid | baseline | paper
    value: str                # the knob's value, as text
    label: str                # what the plots print next to the point
    spp: int | None = None
    spectral: str | None = None
    depth: int | None = None
    precision: str | None = None
    effects_off: tuple = ()
    status: str = "measured"  # measured | unavailable | not present | reference | extrapolated
    note: str = ""
    time_s: float | None = None          # trace wall time (warm kernels)
    compile_s: float | None = None       # the warm-up render (compilation, cache lookups)
    paths_per_s: float | None = None
    rel_rmse: float | None = None
    delta_e_2000: float | None = None
    flip: float | None = None
    noise: float | None = None           # its own relative RMS noise (from two halves)
    bias: float | None = None            # sqrt(rel_rmse^2 - noise^2 - reference noise^2)
    bias_z: float | None = None          # z score of the squared bias (|z| > 3: significant)
    approximations: tuple = ()
    pareto: bool = False

    def row(self) -> dict:
        d = asdict(self)
        d["effects_off"] = list(self.effects_off)
        d["approximations"] = list(self.approximations)
        return d


COLUMNS = tuple(Point.__dataclass_fields__)


# ----------------------------------------------------------------------------- scene setup

class _Args:
    """The subset of ``crystalbox render``'s arguments that settings_from_scene reads."""

    def __init__(self, resolution):
        self.resolution = tuple(resolution)
        self.spectral = None
        self.observer = "cie1931"
        self.depth = None
        self.no_polarization = False
        self.spp = None
        self.seed = None
        self.force = None


def prepare(scene, resolution):
    """(scene, RenderScene, baseline TraceSettings, seed, EffectSet) at ``resolution``."""
    from ..renderer.settings import settings_from_scene
    from ..scenes.effects import analyze
    from ..scenes.loader import load_scene

    if isinstance(scene, (str, Path)):
        scene = load_scene(scene)
    rs, settings, _, seed = settings_from_scene(scene, _Args(resolution))
    return scene, rs, settings, seed, analyze(scene)


def spectral_settings(base, value):
    """The baseline's SpectralSettings with ``value`` (an int K or ``"continuous"``)."""
    from ..renderer.spectral import SpectralSettings

    if value == "continuous":
        return SpectralSettings(mode="continuous", observer=base.observer)
    return SpectralSettings(mode="fixed", count=int(value), lo_nm=base.lo_nm, hi_nm=base.hi_nm,
                            observer=base.observer)


def spectral_label(s) -> str:
    if s.mode == "continuous":
        return "continuous"
    return f"{s.count} fixed {s.lo_nm:g}-{s.hi_nm:g} nm"


def without_birefringence(rs):
    """A copy of ``rs`` whose anisotropic crystals are isotropic with their ordinary (or
    alpha) index formula: double refraction switched off, dispersion kept.

    The renderer has no birefringence switch (it traces what the media are), so the study
    makes the approximation in the scene: one index per crystal, the first principal
    index formula of the material (n_o for uniaxial, n_alpha for biaxial).
    """
    from ..optics import Material, Medium

    out = copy.copy(rs)
    out.crystals = []
    for c in rs.crystals:
        mat = c.medium.material
        if mat.anisotropic:
            iso = Material(name=f"{mat.name} (isotropic, n = its first principal index)",
                           kind="isotropic", indices=(mat.indices[0],), source=mat.source,
                           valid_nm=mat.valid_nm)
            c = replace(c, medium=Medium(iso, c.medium.axes))
        out.crystals.append(c)
    return out


#: how the study switches each effect off (None: not possible, with the reason)
def effect_switch(name: str, rs, settings):
    """(RenderScene, TraceSettings, note) with ``name`` off, or (None, None, why not)."""
    if name == "polarization":
        return rs, replace(settings, polarization=False), \
            "scalar powers, no Stokes/Mueller algebra (renderer switch)"
    if name == "dispersion":
        return rs, replace(settings, dispersion=False), \
            "indices at 589.3 nm for every wavelength (renderer switch)"
    if name == "birefringence":
        return without_birefringence(rs), settings, \
            "anisotropic media made isotropic with their first index formula (n_o) by the study"
    if name == "total_internal_reflection":
        return None, None, "follows from the indices; cannot be switched off"
    return None, None, "the renderer has no switch for this effect"


# ----------------------------------------------------------------------------- rendering

#: the second half of every measurement uses this seed offset (independent random numbers)
HALF_SEED_OFFSET = 500_009


def _timed_render(rs, settings, spp, seed, effects=None, repeats: int = 1, client=None):
    """(image, metadata list, trace seconds, warm-up seconds, noise image or None).

    A 1-spp warm-up render first (kernel compilation and cache lookups, its time
    reported apart); then two independent renders of ``spp/2`` each (seeds ``seed`` and
    ``seed + HALF_SEED_OFFSET``) whose mean is the image: an estimator of the same
    distribution as one ``spp`` render, whose two halves give its noise,
    ``var(mean) = (a - b)^2 / 4`` per pixel and channel. ``spp = 1`` is one render
    (noise None). With ``repeats > 1`` the same renders are run again for the clock only
    and the best (least disturbed) time is returned; the image is the first run's.
    """
    from ..renderer.render import render

    t = time.perf_counter()
    render(rs, settings, spp=1, seed=seed + 7919, client=client)
    warm = time.perf_counter() - t
    def once():
        if spp < 2:
            image, meta = render(rs, settings, spp=spp, seed=seed, effects=effects, client=client)
            return image, [meta], float(meta["timings_s"]["elapsed_total"]), None
        h1 = spp // 2
        a, ma = render(rs, settings, spp=h1, seed=seed, effects=effects, client=client)
        b, mb = render(rs, settings, spp=spp - h1, seed=seed + HALF_SEED_OFFSET,
                       effects=effects, client=client)
        w = h1 / spp
        # E (a - b)^2 = s^2 (1/h1 + 1/h2) and var(image) = s^2 / spp, so
        # var(image) = (a - b)^2 h1 h2 / spp^2 (one degree of freedom per pixel and channel)
        var = (a - b) ** 2 * (h1 * (spp - h1)) / spp**2
        t_s = float(ma["timings_s"]["elapsed_total"] + mb["timings_s"]["elapsed_total"])
        return w * a + (1 - w) * b, [ma, mb], t_s, var

    image, metas, t_s, var = once()
    for _ in range(max(0, repeats - 1)):
        t_s = min(t_s, once()[2])
    return image, metas, t_s, warm, var


def _effects_meta(effect_set, off=()):
    """The effects dict for the metadata, with the forced-off ones as approximations."""
    d = effect_set.to_dict() if effect_set is not None else {}
    approx = []
    for name in off:
        if name in d:
            d[name] = dict(d[name], on=False, forced="study",
                           approximation=bool(d[name]["present"]))
            if d[name]["present"]:
                approx.append(name)
    d["approximations"] = approx
    return d


def reference_key(rs, settings, spp, seed, resolution) -> str:
    doc = {"scene": rs.digest(), "settings": settings.to_dict(), "spp": spp, "seed": seed,
           "resolution": list(resolution), "version": __version__}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def reference_settings(settings):
    from ..renderer.spectral import SpectralSettings

    return replace(settings, max_depth=REFERENCE_DEPTH, polarization=True, dispersion=None,
                   precision="float32",
                   spectral=SpectralSettings(mode="continuous",
                                             observer=settings.spectral.observer))


def converged_reference(rs, settings, spp, seed, out_dir: Path, *, progress=None, client=None):
    """The reference image and its record, from ``out_dir/reference.npz`` when its key
    matches, else rendered and cached there (written to a temporary name, then renamed)."""
    ref_settings = reference_settings(settings)
    ref_seed = seed + 1_000_003  # its noise independent of every point's
    W, H = rs.camera.width, rs.camera.height
    key = reference_key(rs, ref_settings, spp, ref_seed, (W, H))
    path = out_dir / "reference.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["key"]) == key:
                    info = json.loads(str(z["info"]))
                    info["reused"] = True
                    return np.array(z["image"]), np.array(z["var"]), info
        except (OSError, KeyError, ValueError):
            pass  # unreadable or stale: render again
    if progress:
        progress(f"reference: {spp} spp, continuous wavelengths, depth {REFERENCE_DEPTH} ...")
    t = time.perf_counter()
    # with a client its passes are tasks (the image is the serial one bit for bit)
    image, metas, _, _, var = _timed_render(rs, ref_settings, spp, ref_seed, client=client)
    info = {"key": key, "spp": spp, "seed": ref_seed, "settings": ref_settings.to_dict(),
            "seconds": time.perf_counter() - t,
            "relative_noise": metrics.relative_noise(var, image),
            "paths_truncated_at_max_depth": sum(m["paths_truncated_at_max_depth"] for m in metas),
            "paths_lost": sum(m["paths_lost"] for m in metas), "reused": False}
    tmp = out_dir / "reference.tmp.npz"
    np.savez_compressed(tmp, image=image, var=var, key=np.array(key),
                        info=np.array(json.dumps(info)))
    tmp.replace(path)
    return image, var, info


# ----------------------------------------------------------------------------- the study

def _measure(point, rs, settings, spp, seed, reference, ref_var, ref_noise, effects=None,
             repeats: int = 1):
    W, H = rs.camera.width, rs.camera.height
    image, _, t, warm, var = _timed_render(rs, settings, spp, seed, effects, repeats)
    err = metrics.all_errors(image, reference)
    point.time_s, point.compile_s = t, warm
    point.paths_per_s = W * H * spp / t if t > 0 else None
    point.rel_rmse, point.delta_e_2000, point.flip = err["rel_rmse"], err["delta_e_2000"], err["flip"]
    if var is not None:
        point.noise = metrics.relative_noise(var, reference)
        point.bias = metrics.relative_bias(point.rel_rmse, point.noise, ref_noise)
        point.bias_z = metrics.bias_z(image, var, reference, ref_var)
    point.approximations = tuple((effects or {}).get("approximations", ()))
    point.spp, point.depth = spp, settings.max_depth
    point.spectral = spectral_label(settings.spectral)
    point.precision = settings.precision
    return point


def _copy_measurement(pt, src):
    """Fill ``pt`` from an earlier point with the same scene, settings and spp."""
    for k in ("spp", "spectral", "depth", "precision", "time_s", "compile_s", "paths_per_s",
              "rel_rmse", "delta_e_2000", "flip", "noise", "bias", "bias_z", "approximations"):
        setattr(pt, k, getattr(src, k))
    pt.note = (pt.note + "; " if pt.note else "") + \
        f"same render as {src.knob} {src.value} (measured once)"


def _precision_note(records) -> str:
    parts = []
    for r in records:
        parts.append(f"local model on {r['material']} {r['direction']}: float32 powers differ "
                     f"from float64 by <= {r['max_abs_power_error']:.2g} (RMS "
                     f"{r['rms_power_error']:.2g}), float64 takes "
                     f"{r['float64_over_float32_time']:.2f}x the time per solve")
    return "; ".join(parts)


def pareto_front(points) -> list:
    """Indices of the measured points not dominated in (time, rel_rmse): no other point is
    at least as fast and at least as accurate, and strictly better in one."""
    idx = [i for i, p in enumerate(points) if p.status == "measured" and p.time_s and
           p.rel_rmse is not None]
    front = []
    for i in idx:
        a = points[i]
        dominated = any(points[j].time_s <= a.time_s and points[j].rel_rmse <= a.rel_rmse and
                        (points[j].time_s < a.time_s or points[j].rel_rmse < a.rel_rmse)
                        for j in idx if j != i)
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: points[i].time_s)


def plan_points(plan: Plan, settings, effect_set):
    """The list of (Point, how) the study will measure; ``how`` = (kind, value(s))."""
    base_spec = settings.spectral
    todo = []
    todo.append((Point("baseline", "scene settings", "baseline"), ("baseline", None)))
    for s in plan.spp_values:
        todo.append((Point("spp", str(s), f"{s} spp"), ("spp", s)))
    for k in plan.spectral_counts:
        todo.append((Point("spectral", str(k), f"{k} wl"), ("spectral", k)))
    todo.append((Point("spectral", "continuous", "cont."), ("spectral", "continuous")))
    for d in plan.depths:
        todo.append((Point("depth", str(d), f"depth {d}"), ("depth", d)))
    for p in plan.precisions:
        todo.append((Point("precision", p, p), ("precision", p)))
    if plan.effects_off and effect_set is not None:
        for e in effect_set:
            todo.append((Point("effect", f"{e.name} off", f"no {e.name}", effects_off=(e.name,)),
                         ("effect", e)))
    if plan.variance_reduction:
        from .variants import variance_knobs

        for lab, over in variance_knobs(settings):
            todo.append((Point("variance", lab, f"vr {lab}"), ("variance", over)))
    for s in plan.grid_spp:
        for k in plan.grid_spectral:
            lab = "cont." if k == "continuous" else f"{k} wl"
            todo.append((Point("grid spp x spectral", f"{s} spp, {lab}", f"{s}/{lab}"),
                         ("grid_spectral", (s, k))))
    for s in plan.grid_spp:
        for d in plan.grid_depths:
            todo.append((Point("grid spp x depth", f"{s} spp, depth {d}", f"{s}/d{d}"),
                         ("grid_depth", (s, d))))
    del base_spec
    return todo


def _measure_point(pt, kind, the_rs, st, spp, seed, reference, ref_var, ref_noise, eff, repeats,
                   local_precision):
    """One point measured (in this process or as a task on a worker); a setting the renderer
    refuses makes the point "unavailable" with the renderer's words."""
    try:
        _measure(pt, the_rs, st, spp, seed, reference, ref_var, ref_noise, eff, repeats)
    except UserError as exc:
        pt.status, pt.note = "unavailable", f"renderer: {exc}"
        pt.spp, pt.depth, pt.precision = spp, st.max_depth, st.precision
        pt.spectral = spectral_label(st.spectral)
        if kind == "precision" and local_precision:
            pt.note += "; " + _precision_note(local_precision)
    return pt, _where()


def _where() -> str:
    """The Dask worker running this, or "here"."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "here"


def _measure_all(jobs, client, progress):
    """The measured points of ``jobs`` (argument tuples of :func:`_measure_point`) in order,
    with where each ran: in this process, or as tasks on ``client``'s workers."""
    if client is None:
        for n, job in enumerate(jobs):
            if progress:
                progress(f"[{n + 1}/{len(jobs)}] {job[0].knob}: {job[0].value}")
            yield _measure_point(*job)
        return
    from ..distributed import JobProgress, run_in_order

    # the reference and its variance travel to each worker once, not with every point
    shared = client.scatter([jobs[0][6], jobs[0][7]], broadcast=True, hash=False) if jobs else []
    line = JobProgress(client, "study", len(jobs), "points", enabled=progress is not None)
    tasks = ((_measure_point, (*job[:6], *shared, *job[8:])) for job in jobs)
    try:
        yield from run_in_order(client, tasks, progress=line, key_prefix="crystalbox-point")
    finally:
        line.end()


def run_study(scene, out_dir, *, plan: Plan | None = None, seed: int | None = None,
              progress=None, client=None) -> dict:
    """Run the study and write ``out_dir``/{study.csv, study.json, *.png, index.html}.

    Returns the JSON document (``points``: the table's rows). With ``client`` (Dask, see
    :mod:`crystalbox.distributed`) the reference is rendered as distributed passes and the
    points are tasks; the table is the serial one but for the times, which are each
    measured on the worker named in ``distributed.point_workers``.
    """
    from ..compare.verdict import verdict
    from .report import write_outputs

    plan = plan or Plan.full()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scene, rs, settings, scene_seed, effect_set = prepare(scene, plan.resolution)
    seed = scene_seed if seed is None else int(seed)
    W, H = rs.camera.width, rs.camera.height
    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    reference, ref_var, ref_info = converged_reference(rs, settings, plan.reference_spp, seed, out_dir,
                                                       progress=progress, client=client)
    points = []
    measured = {}  # identical settings are rendered once (errors are deterministic)
    local_precision = None
    if any(p != "float32" for p in plan.precisions):
        from .precision import local_model_precision

        if progress:
            progress("local model: float32 vs float64 on the scene's media ...")
        local_precision = local_model_precision(rs, lanes=plan.precision_lanes, seed=seed)
    base_effects = _effects_meta(effect_set)
    todo = plan_points(plan, settings, effect_set)
    jobs = []  # the points to measure, in table order
    copies = []  # (point, the key of the point it repeats)
    for n, (pt, (kind, val)) in enumerate(todo):
        st, the_rs, spp, eff = settings, rs, plan.baseline_spp, base_effects
        if kind == "spp":
            spp = val
        elif kind == "spectral":
            st = replace(settings, spectral=spectral_settings(settings.spectral, val))
        elif kind == "depth":
            st = replace(settings, max_depth=val)
        elif kind == "precision":
            st = replace(settings, precision=val)
        elif kind == "effect":
            e = val
            if not e.present:
                pt.status, pt.note = "not present", f"the scene lacks it: {e.reason}"
                points.append(pt)
                continue
            the_rs, st, note = effect_switch(e.name, rs, settings)
            pt.note = note
            if the_rs is None:
                pt.status = "unavailable"
                points.append(pt)
                continue
            eff = _effects_meta(effect_set, (e.name,))
        elif kind == "variance":
            st = replace(settings, **val)
        elif kind == "grid_spectral":
            spp = val[0]
            st = replace(settings, spectral=spectral_settings(settings.spectral, val[1]))
        elif kind == "grid_depth":
            spp = val[0]
            st = replace(settings, max_depth=val[1])
        key = json.dumps([the_rs.digest(), st.to_dict(), spp, eff.get("approximations")],
                         sort_keys=True)
        points.append(pt)
        if key in measured:
            copies.append((len(points) - 1, key))
            continue
        measured[key] = len(points) - 1
        jobs.append((pt, kind, the_rs, st, spp, seed, reference, ref_var,
                     ref_info['relative_noise'], eff, plan.timing_repeats, local_precision))
    # a measured point comes back from a worker as a copy: put it in its place in the table
    slots = list(measured.values())
    point_workers = {}
    for i, (pt, where) in zip(slots, _measure_all(jobs, client, progress)):
        points[i] = pt
        point_workers[i] = where
    for i, key in copies:
        src = points[measured[key]]
        if src.status == "measured":
            _copy_measurement(points[i], src)
        else:  # the renderer refused the setting: so it does for this point too
            points[i] = replace(src, knob=points[i].knob, value=points[i].value,
                                label=points[i].label)
    for i in pareto_front(points):
        points[i].pareto = True
    points.extend(scale_points(points, (W, H)))
    doc = {
        "crystalbox_version": __version__,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "scene": scene.name if hasattr(scene, "name") else rs.name,
        "scene_hash": rs.digest(), "scene_file_sha256": getattr(scene, "sha256", None),
        "resolution": [W, H], "seed": seed, "plan": plan.to_dict(),
        "baseline": {"settings": settings.to_dict(), "spp": plan.baseline_spp},
        "effects": effect_set.to_dict() if effect_set is not None else {},
        "reference": ref_info,
        "metrics": {"rel_rmse": "sqrt(mean (x - r)^2) / mean(r), linear sRGB",
                    "delta_e_2000": "mean CIEDE2000, exposure: reference's 99th-percentile Y = 1",
                    "flip": "mean FLIP (LDR, 67 ppd), same exposure"},
        "timing": f"time_s: trace wall time with warm kernels, best of {plan.timing_repeats} "
                  "(a 1-spp warm-up render first, its time in compile_s); machine: "
                  f"{_machine()}; load average {load0:.2f} at the start, "
                  f"{os.getloadavg()[0]:.2f} at the end",
        "paper": PAPER,
        "precision_local_model": local_precision,
        "study_seconds": time.perf_counter() - t_start,
        "load_average": [load0, os.getloadavg()[0]],
        "columns": list(COLUMNS),
        "points": [p.row() for p in points],
    }
    if client is not None:
        doc["distributed"] = {"scheduler": client.scheduler.address,
                              "point_workers": {str(i): w for i, w in point_workers.items()}}
    doc["gates"] = study_gates(doc)
    doc["verdict"] = verdict(doc["gates"])
    write_outputs(doc, out_dir)
    return doc


#: the reference's own noise must be below this share of the smallest error measured, or
#: the errors are partly the reference's
MAX_REFERENCE_NOISE_SHARE = 1 / 3
#: largest rise of the load average during the study before its times are not comparable
MAX_LOAD_RISE = 1.0


def study_gates(doc: dict) -> list[dict]:
    """Whether the study's figures can be trusted: the reference converged well past the
    errors, every setting was measured or its absence explained, and the machine's load held
    (times taken at different loads are not comparable)."""
    from ..compare.verdict import gate

    rows = doc["points"]
    errs = [r["rel_rmse"] for r in rows if r["status"] == "measured" and r.get("rel_rmse")]
    ref_noise = doc["reference"].get("relative_noise")
    least = min(errs) if errs else None
    out = [gate("reference noise / smallest error",
                None if ref_noise is None or not least else round(ref_noise / least, 3),
                f"<= {MAX_REFERENCE_NOISE_SHARE:.2f}", "",
                ref_noise is not None and bool(least)
                and ref_noise <= MAX_REFERENCE_NOISE_SHARE * least)]
    failed = [r for r in rows if r["status"] == "unavailable"
              and str(r.get("note", "")).startswith("renderer:")]
    out.append(gate("settings the renderer failed on", len(failed), "0", "", not failed))
    rise = doc["load_average"][1] - doc["load_average"][0]
    out.append(gate("load average rise during the study", round(rise, 2),
                    f"<= {MAX_LOAD_RISE:g}", "", rise <= MAX_LOAD_RISE))
    return out


def scale_points(points, resolution):
    """The paper's point, and ours extrapolated to the paper's resolution for scale."""
    W, H = resolution
    pw, ph = PAPER["resolution"]
    out = [Point("paper", "Debelov & Kozlov", "paper (14.5 h, 8 cores)", depth=PAPER["depth"],
                 spectral=f"{PAPER['spectral_samples']} fixed", status="reference",
                 time_s=PAPER["time_s"], note=PAPER["source"] + "; spp not stated; "
                 f"{PAPER['time_s'] * PAPER['cores'] / 3600:.0f} core-hours")]
    base = next((p for p in points if p.knob == "baseline" and p.status == "measured"), None)
    if base is not None and base.time_s:
        scale = (pw * ph) / (W * H)
        out.append(Point("paper", "ours, extrapolated", f"ours at {pw}x{ph}",
                         spp=base.spp, spectral=base.spectral, depth=base.depth,
                         precision=base.precision, status="extrapolated",
                         time_s=base.time_s * scale,
                         note=f"the baseline's measured time x {scale:.1f} (pixels), "
                              f"{base.spp} spp on this machine; its error is the baseline's "
                              "at this resolution only roughly"))
    return out


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} logical CPUs, {platform.python_version()}"
