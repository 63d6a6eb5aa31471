"""Render a scene in passes: bounded memory, checkpoints, progress, stopping rules.

Each pass traces ``pass_spp`` samples per pixel with random numbers that depend
only on ``(seed, pass index)``, so a render interrupted after pass ``k`` and
resumed from its checkpoint gives exactly the image of an uninterrupted one,
and the same seed gives the same image. The checkpoint (``OUT.exr.ckpt.npz``)
is written after every pass and removed when the render completes.

Stopping rules: ``spp`` (always), ``time_budget_s`` and
``target_error`` (relative RMSE of the luminance, estimated from the spread of
the independent passes: ``var(mean) = s^2 / P`` per pixel, RMS over pixels,
divided by the mean luminance). The metadata says which rule stopped it.
"""
from __future__ import annotations

import hashlib
import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import UserError
from . import output
from .tracer import CHANNELS, TraceSettings, Tracer

#: lanes (paths) per pass: bounds memory (about 1.5 kB per lane while a bounce runs)
MAX_LANES_PER_PASS = 1 << 20


def _key(rs, settings: TraceSettings, seed: int, pass_spp: int, resolution) -> str:
    doc = {"scene": rs.digest(), "settings": settings.to_dict(), "seed": seed,
           "pass_spp": pass_spp, "resolution": list(resolution), "version": __version__}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def relative_rmse_estimate(total_Y, pass_lum_sq, passes: int, spp_done: int, pass_spp: int):
    """Relative RMSE of the mean luminance image, from the spread of the passes."""
    if passes < 2:
        return math.inf
    mean = total_Y / spp_done  # per-pixel mean
    s2 = np.maximum(pass_lum_sq - passes * mean**2, 0.0) / (passes - 1)
    m = float(np.mean(np.abs(mean)))
    return float(np.sqrt(np.mean(s2 / passes)) / m) if m > 0 else math.inf


class _Interrupt:
    """Turn SIGTERM into KeyboardInterrupt while rendering (Ctrl-C already is one)."""

    def __enter__(self):
        self._old = None
        try:
            self._old = signal.signal(signal.SIGTERM, self._handler)
        except ValueError:  # not the main thread
            pass
        return self

    @staticmethod
    def _handler(signum, frame):
        raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False


def render(rs, settings: TraceSettings, *, spp: int, seed: int = 0, out: str | Path | None = None,
           pass_spp: int | None = None, resume: bool = True, progress: bool = False,
           time_budget_s: float | None = None, target_error: float | None = None,
           effects: dict | None = None, extra_metadata: dict | None = None,
           max_passes: int | None = None):
    """Render ``rs``; returns ``(image (H, W, 7) per-sample mean, metadata)``.

    With ``out`` set, writes ``out`` (EXR), ``out`` with ``.png`` and ``.json``, and a
    checkpoint after every pass (resumed when ``resume``). ``max_passes`` stops early
    after that many passes in this call (for tests of the resume logic), keeping the
    checkpoint.
    """
    if spp < 1:
        raise UserError(f"expected spp >= 1, got {spp}", field="render.spp")
    cam = rs.camera
    W, H = cam.width, cam.height
    if pass_spp is None:
        pass_spp = max(1, min(spp, MAX_LANES_PER_PASS // (W * H)))
    n_passes = math.ceil(spp / pass_spp)
    key = _key(rs, settings, seed, pass_spp, (W, H))
    ckpt = Path(str(out) + ".ckpt.npz") if out is not None else None
    t_setup = time.perf_counter()
    tracer = Tracer(rs, settings)
    setup_s = time.perf_counter() - t_setup
    total = np.zeros((H, W, len(CHANNELS)))
    pass_lum_sq = np.zeros((H, W))
    passes_done = spp_done = 0
    elapsed_before = 0.0
    resumed = False
    if ckpt is not None and resume:
        state = output.load_checkpoint(ckpt, key)
        if state is not None and state["total"].shape == total.shape:
            total, pass_lum_sq = state["total"], state["pass_lum_sq"]
            passes_done, spp_done = state["passes_done"], state["spp_done"]
            elapsed_before = state["elapsed_s"]
            resumed = True
            if progress:
                print(f"resuming from {ckpt.name}: {spp_done} spp done", file=sys.stderr)
    stop_reason = "spp"
    t0 = time.perf_counter()
    trace_s = 0.0
    this_call = 0
    err = math.inf
    interrupted = False
    with _Interrupt():
        try:
            while passes_done < n_passes:
                k = min(pass_spp, spp - passes_done * pass_spp)
                img = tracer.render_pass(passes_done, k, seed, sample_offset=passes_done * pass_spp)
                trace_s += tracer.last_trace_s
                total += img
                pass_lum_sq += (img[..., 3] / k) ** 2
                passes_done += 1
                spp_done += k
                this_call += 1
                elapsed = elapsed_before + time.perf_counter() - t0
                if ckpt is not None and passes_done < n_passes:
                    output.save_checkpoint(ckpt, key, passes_done, spp_done, total, pass_lum_sq,
                                           elapsed)
                err = relative_rmse_estimate(total[..., 3], pass_lum_sq, passes_done, spp_done,
                                             pass_spp)
                if progress:
                    rate = spp_done * W * H / max(elapsed, 1e-9) / 1e6
                    print(f"\rpass {passes_done}/{n_passes}  {spp_done} spp  {elapsed:7.1f} s  "
                          f"{rate:5.2f} M paths/s  est. rel. RMSE {err:.4f}", end="",
                          file=sys.stderr, flush=True)
                if target_error is not None and err <= target_error:
                    stop_reason = "target_error"
                    break
                if time_budget_s is not None and elapsed >= time_budget_s:
                    stop_reason = "time_budget"
                    break
                if max_passes is not None and this_call >= max_passes and passes_done < n_passes:
                    stop_reason = "max_passes"
                    break
        except KeyboardInterrupt:
            interrupted = True
    if progress:
        print(file=sys.stderr)
    if interrupted:
        where = f"; run the same command again to resume from {ckpt}" if ckpt else ""
        raise KeyboardInterrupt(f"interrupted after {spp_done} spp{where}")
    image = total / max(spp_done, 1)
    elapsed = elapsed_before + time.perf_counter() - t0
    meta = {
        "crystalbox_version": __version__,
        "scene": rs.name, "scene_hash": rs.digest(),
        "settings": settings.to_dict(), "seed": seed, "spp": spp_done, "spp_requested": spp,
        "pass_spp": pass_spp, "passes": passes_done, "resolution": [W, H],
        "camera": cam.to_dict(), "channels": list(CHANNELS),
        "colour_space": settings.spectral.colour_space(),
        "stokes_basis": "e1 = image right (made transverse to the ray), e2 = k x e1 with k the "
                        "direction of the light into the camera (image up at the centre); "
                        "S0-S3 weighted by the CIE 1931 ybar (S0 = luminance Y)",
        "effects": effects or {}, "stop_reason": stop_reason,
        "estimated_relative_rmse": err if math.isfinite(err) else None,
        "timings_s": {"setup": setup_s, "trace_this_run": trace_s, "elapsed_total": elapsed},
        "resumed": resumed, "paths_lost": tracer.stats["lost_paths"],
        "paths_truncated_at_max_depth": tracer.stats["truncated_paths"],
    }
    if extra_metadata:
        meta.update(extra_metadata)
    if out is not None and stop_reason != "max_passes":
        out = Path(out)
        output.write_exr(out, image, CHANNELS, meta)
        output.write_png(out.with_suffix(".png"), image[..., :3])
        output.write_json(out.with_suffix(".json"), meta)
        if ckpt is not None and ckpt.exists():
            ckpt.unlink()
    return image, meta
