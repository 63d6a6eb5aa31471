"""The local model's precision knob: float32 against float64 on the scene's own media.

The renderer's kernels run in float32 (Mitsuba's variant); ``precision = "float64"`` runs
only the local model (:func:`crystalbox.renderer.localmodel.solve`, generic over precision)
in float64 inside them, so the study's float64 point shows what the local model's rounding
does to the image. This module measures that rounding itself. For every crystal of the scene it solves the same random interface events in
float32 and float64 -- air into the crystal (unpolarized incidence) and the crystal into air
(a random eigenwave) with the crystal's own indices at 589.3 nm and its own axes, random
surface normals and random incident wave normals -- and reports

* the largest and the RMS difference of the four outgoing waves' powers (float32 minus
  float64; powers are fractions of the incident power, so this bounds the relative error one
  interface event adds to a path's weight),
* the fraction of events whose float32 powers are not finite where float64's are,
* the time per solve in each precision (warm kernels, best of ``repeats``).
"""
from __future__ import annotations

import time

import numpy as np

WAVELENGTH_NM = 589.3


def _random_unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _sorted(medium):
    n = np.array([float(x) for x in medium.principal_indices(WAVELENGTH_NM)])
    perm = np.argsort(n, kind="stable")
    return tuple(float(x) for x in n[perm]), np.asarray(medium.axes, float)[perm]


def _solve_powers(P, n_in, ax_in, iso_in, n_out, ax_out, iso_out, normal, wave_normal, mode):
    """The four outgoing powers (n, 4) and the validity mask, solved in precision ``P``."""
    import drjit as dr

    from ..renderer import localmodel as itf

    F = P.Float
    tup = lambda a: tuple(tuple(float(x) for x in row) for row in a)  # noqa: E731
    A = itf.medium(P, n_in, None if iso_in else tup(ax_in), isotropic=iso_in)
    B = itf.medium(P, n_out, None if iso_out else tup(ax_out), isotropic=iso_out)
    N = tuple(F(normal[:, i]) for i in range(3))
    k = tuple(F(wave_normal[:, i]) for i in range(3))
    if iso_in:
        sol = itf.solve(P, A, B, N, k)
        stokes = (F(1.0), F(0.0), F(0.0), F(0.0))
    else:
        sol = itf.solve(P, A, B, N, k, mode=P.Int(mode.astype(np.int32)))
        stokes = None
    powers = [itf.power(sol, w, stokes) for w in sol.waves]
    valid = sol.valid
    dr.eval(*powers, valid)
    dr.sync_thread()
    return np.stack([np.asarray(p, float) for p in powers], axis=-1), np.asarray(valid, bool)


def _timed(fn, repeats):
    fn()  # compile / load from the kernel cache
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def local_model_precision(rs, *, lanes: int = 1 << 16, repeats: int = 5, seed: int = 0):
    """One record per (crystal, direction) of the scene: see the module docstring."""
    from ..jit import precision

    P32, P64 = precision("float32"), precision("float64")
    rng = np.random.default_rng(seed)
    amb_n, amb_ax = _sorted(rs.ambient)
    out = []
    for c in rs.crystals:
        cn, cax = _sorted(c.medium)
        iso_c = c.medium.material.kind == "isotropic"
        normal = _random_unit(rng, lanes)
        k = _random_unit(rng, lanes)
        # towards the interface: the normal points into the incident medium
        k = k * -np.sign(np.sum(k * normal, axis=1, keepdims=True))
        mode = rng.integers(0, 2, lanes) * 2 - 1
        for direction, args in (("into the crystal", (amb_n, amb_ax, True, cn, cax, iso_c)),
                                ("out of the crystal", (cn, cax, iso_c, amb_n, amb_ax, True))):
            def run(P, args=args):
                return _solve_powers(P, *args, normal, k, mode)

            t32, (p32, v32) = _timed(lambda: run(P32), repeats)
            t64, (p64, v64) = _timed(lambda: run(P64), repeats)
            ok64 = v64 & np.all(np.isfinite(p64), axis=1)
            fin32 = np.all(np.isfinite(p32), axis=1)
            both = ok64 & v32 & fin32
            d = np.abs(p32[both] - p64[both])
            out.append({
                "crystal": c.name, "material": c.medium.material.name, "direction": direction,
                "lanes": int(lanes), "valid_float64": int(ok64.sum()),
                "max_abs_power_error": float(d.max()) if d.size else None,
                "rms_power_error": float(np.sqrt(np.mean(d * d))) if d.size else None,
                "nonfinite_float32_fraction": float(np.mean(~fin32[ok64])) if ok64.any() else None,
                "validity_disagreement_fraction": float(np.mean(v32 != v64)),
                "seconds_per_solve_float32": t32 / lanes, "seconds_per_solve_float64": t64 / lanes,
                "float64_over_float32_time": t64 / t32 if t32 > 0 else None,
            })
    return out
