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
from .branching import PATH_UNIT
from .tracer import CHANNELS, TraceSettings, Tracer

#: lanes (paths) per pass: bounds memory (about 1.5 kB per lane while a bounce runs)
MAX_LANES_PER_PASS = 1 << 20


def _key_doc(rs, settings: TraceSettings, seed: int, pass_spp: int, resolution) -> dict:
    """What a checkpoint must share with a render to be resumed by it."""
    return {"scene": rs.digest(), "settings": settings.to_dict(), "seed": seed,
            "pass_spp": pass_spp, "resolution": list(resolution), "version": __version__}


def _key(doc: dict) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def relative_rmse_estimate(total_Y, pass_lum_sq, passes: int, spp_done: int, pass_spp: int):
    """Relative RMSE of the mean luminance image, from the spread of the passes."""
    if passes < 2:
        return math.inf
    mean = total_Y / spp_done  # per-pixel mean
    s2 = np.maximum(pass_lum_sq - passes * mean**2, 0.0) / (passes - 1)
    m = float(np.mean(np.abs(mean)))
    return float(np.sqrt(np.mean(s2 / passes)) / m) if m > 0 else math.inf


def format_error(err) -> str:
    """An estimated relative RMSE for people: three significant digits, "n/a" before it exists
    (fewer than two passes)."""
    return f"{err:.3g}" if err is not None and math.isfinite(err) else "n/a"


def format_duration(seconds: float) -> str:
    """``4.2 s``, ``37 s``, ``3 min 05 s``, ``1 h 20 min``."""
    if seconds < 9.95:
        return f"{max(seconds, 0.0):.1f} s"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def eta_s(*, passes_done: int, n_passes: int, pass_spp: int, spp_done: int, s_per_pass: float,
          elapsed: float, err: float, target_error=None, time_budget_s=None):
    """Seconds until the first stopping rule that gives an estimate stops the render, or None.

    The spp limit: the passes left times the mean time of a pass. The time budget: what is left
    of it. The target error: the RMSE falls as 1/sqrt(spp), so ``spp (err / target)^2`` samples
    reach it."""
    left = [(n_passes - passes_done) * s_per_pass]
    if time_budget_s is not None:
        left.append(time_budget_s - elapsed)
    if target_error is not None and math.isfinite(err) and pass_spp > 0:
        need = spp_done * (err / target_error) ** 2
        left.append(max(0.0, math.ceil(need / pass_spp) - passes_done) * s_per_pass)
    return max(0.0, min(left))


class _Progress:
    """One progress line per pass: rewritten in place (``\\r``) on a terminal; in a log (a pipe, a
    file) each line ends with a newline, so the log stays readable line by line."""

    def __init__(self, stream, enabled: bool):
        self.stream, self.enabled = stream, enabled
        self.tty = enabled and bool(getattr(stream, "isatty", lambda: False)())
        self._width = 0

    def line(self, text: str) -> None:
        if not self.enabled:
            return
        if self.tty:
            pad = " " * max(0, self._width - len(text))
            self._width = len(text)
            print(f"\r{text}{pad}", end="", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)

    def say(self, text: str) -> None:
        if self.enabled:
            self.end()
            print(text, file=self.stream, flush=True)

    def note(self, text: str) -> None:
        """A sentence that must be seen even with progress off (a checkpoint moved aside)."""
        self.end()
        print(f"warning: {text}", file=self.stream, flush=True)

    def end(self) -> None:
        if self.tty and self._width:
            print(file=self.stream, flush=True)
        self._width = 0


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
           max_passes: int | None = None, client=None, on_pass=None):
    """Render ``rs``; returns ``(image (H, W, 7) per-sample mean, metadata)``.

    With ``out`` set, writes ``out`` (EXR), ``out`` with ``.png`` and ``.json``, and a
    checkpoint after every pass (resumed when ``resume``; one that cannot be read or belongs to
    other settings is renamed aside, never deleted). ``spp`` is the limit; ``time_budget_s`` and
    ``target_error`` may stop the render sooner. ``max_passes`` stops early after that many
    passes in this call (for tests of the resume logic), keeping the checkpoint.

    ``client`` (a :class:`distributed.Client`, see :mod:`crystalbox.distributed`) traces the
    passes as tasks on its workers (:mod:`.distributed`); they are merged here in pass order,
    so the image is the same as without it, bit for bit. ``on_pass(passes_done)`` is called
    after each pass is merged and checkpointed.
    """
    if spp < 1:
        raise UserError(f"expected spp >= 1, got {spp}", field="render.spp")
    cam = rs.camera
    W, H = cam.width, cam.height
    if pass_spp is None:
        pass_spp = max(1, min(spp, MAX_LANES_PER_PASS // (W * H)))
    n_passes = math.ceil(spp / pass_spp)
    doc = _key_doc(rs, settings, seed, pass_spp, (W, H))
    key = _key(doc)
    ckpt = Path(str(out) + ".ckpt.npz") if out is not None else None
    show = _Progress(sys.stderr, progress)
    if client is None:
        source = SerialPasses(rs, settings)
    else:
        from .distributed import DistributedPasses

        source = DistributedPasses(client, rs, settings)
    total = np.zeros((H, W, len(CHANNELS)))
    pass_lum_sq = np.zeros((H, W))
    passes_done = spp_done = 0
    elapsed_before = 0.0
    # path counts of the passes before this call (from the checkpoint); counts_run adds this call's
    counts_before = {"lost_paths": 0, "truncated_paths": 0}
    resumed = False
    set_aside = None
    if ckpt is not None and not resume and ckpt.is_file():
        set_aside = output.set_aside(ckpt, "set-aside-" + time.strftime("%Y%m%d-%H%M%S"))
        show.note(f"--no-resume: moved the checkpoint {ckpt} to {set_aside.name}")
    if ckpt is not None and resume:
        state, set_aside, note = output.load_checkpoint(ckpt, key, doc)
        if note:
            show.note(note)
        if state is not None and state["total"].shape == total.shape:
            total, pass_lum_sq = state["total"], state["pass_lum_sq"]
            passes_done, spp_done = state["passes_done"], state["spp_done"]
            elapsed_before = state["elapsed_s"]
            counts_before = {k: state[k] for k in counts_before}
            resumed = True
            show.say(f"resuming from {ckpt.name}: {spp_done} spp done")
    ckpt_ok = ckpt is not None  # the checkpoint on disk holds every pass done so far

    counts_run = dict.fromkeys(counts_before, 0)

    def counts():
        return {k: counts_before[k] + counts_run[k] for k in counts_before}

    def save():
        nonlocal ckpt_ok
        if ckpt is None:
            return
        try:
            output.save_checkpoint(ckpt, key, doc, {
                "passes_done": passes_done, "spp_done": spp_done, "total": total,
                "pass_lum_sq": pass_lum_sq, "elapsed_s": elapsed, **counts()})
        except UserError as exc:
            if ckpt_ok:
                show.note(f"{exc}; rendering on without a checkpoint (an interruption now "
                          "loses the passes since)")
            ckpt_ok = False
        else:
            ckpt_ok = True

    stop_reason = "spp"
    t0 = time.perf_counter()
    trace_s = 0.0
    this_call = 0
    err = relative_rmse_estimate(total[..., 3], pass_lum_sq, passes_done, spp_done, pass_spp)
    interrupted = False
    lost = None
    todo = source.passes((i, min(pass_spp, spp - i * pass_spp), seed, i * pass_spp)
                         for i in range(passes_done, n_passes))
    with _Interrupt():
        try:
            while True:
                elapsed = elapsed_before + time.perf_counter() - t0
                if target_error is not None and err <= target_error:
                    stop_reason = "target_error"
                    break
                if time_budget_s is not None and elapsed >= time_budget_s:
                    stop_reason = "time_budget"
                    break
                if passes_done >= n_passes:
                    break
                if max_passes is not None and this_call >= max_passes:
                    stop_reason = "max_passes"
                    break
                k = min(pass_spp, spp - passes_done * pass_spp)
                img, pass_trace_s, pass_counts = next(todo)
                trace_s += pass_trace_s
                for name in counts_run:
                    counts_run[name] += pass_counts[name]
                total += img
                pass_lum_sq += (img[..., 3] / k) ** 2
                passes_done += 1
                spp_done += k
                this_call += 1
                elapsed = elapsed_before + time.perf_counter() - t0
                save()
                err = relative_rmse_estimate(total[..., 3], pass_lum_sq, passes_done, spp_done,
                                             pass_spp)
                if progress:
                    rate = spp_done * W * H / max(elapsed, 1e-9) / 1e6
                    eta = eta_s(passes_done=passes_done, n_passes=n_passes, pass_spp=pass_spp,
                                spp_done=spp_done, elapsed=elapsed, err=err,
                                s_per_pass=(time.perf_counter() - t0) / this_call,
                                target_error=target_error, time_budget_s=time_budget_s)
                    show.line(f"pass {passes_done}/{n_passes}  {spp_done} spp  {format_duration(elapsed)}  "
                              f"{rate:.3g} M paths/s  est. rel. RMSE {format_error(err)}  "
                              f"ETA {format_duration(eta)}{source.status()}")
                if on_pass is not None:
                    on_pass(passes_done)
        except KeyboardInterrupt:
            interrupted = True
        except UserError as exc:
            if not getattr(exc, "lost_source", False):
                raise
            lost = exc
        finally:
            todo.close()
    show.end()
    if lost is not None:
        where = (f"the checkpoint {ckpt} holds them: run the same command again (with --dask at "
                 "a running scheduler, or without --dask) to resume"
                 if ckpt_ok and spp_done else "no checkpoint holds them")
        raise UserError(f"{lost.detail} after {passes_done} of {n_passes} passes ({spp_done} spp) "
                        f"were merged; {where}", field=lost.field)
    if interrupted:
        where = (f"; run the same command again to resume from {ckpt}" if ckpt_ok and spp_done
                 else "")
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
        "target_error": target_error, "time_budget_s": time_budget_s,
        "estimated_relative_rmse": err if math.isfinite(err) else None,
        "timings_s": {"setup": source.setup_s, "trace_this_run": trace_s, "elapsed_total": elapsed},
        "resumed": resumed, "paths_lost": counts()["lost_paths"] / PATH_UNIT,
        "paths_truncated_at_max_depth": counts()["truncated_paths"] / PATH_UNIT,
    }
    if set_aside is not None:
        meta["checkpoint_set_aside"] = str(set_aside)
    meta.update(source.metadata())
    if extra_metadata:
        meta.update(extra_metadata)
    if out is not None and stop_reason != "max_passes":
        _write_outputs(Path(out), image, meta, ckpt if ckpt_ok else None, spp_done)
    return image, meta


class SerialPasses:
    """Passes traced in this process, one after the other, by one :class:`Tracer`."""

    def __init__(self, rs, settings: TraceSettings):
        t = time.perf_counter()
        self.tracer = Tracer(rs, settings)
        self.setup_s = time.perf_counter() - t

    def passes(self, plan):
        """For each ``(pass index, spp, seed, sample offset)`` of ``plan``, in order:
        ``(sums (H, W, 7), trace seconds, path counts of the pass)``; traced when asked for."""
        tr = self.tracer
        for index, k, seed, offset in plan:
            before = dict(tr.stats)
            img = tr.render_pass(index, k, seed, sample_offset=offset)
            yield img, tr.last_trace_s, {n: tr.stats[n] - before[n] for n in before}

    def status(self) -> str:
        return ""

    def metadata(self) -> dict:
        return {}


def _write_outputs(out: Path, image, meta, ckpt: Path | None, spp_done: int) -> None:
    """EXR, PNG and JSON; the checkpoint goes only when all three are written. When one cannot
    be written the error names it and says whether the samples survive in the checkpoint."""
    try:
        output.write_exr(out, image, CHANNELS, meta)
        output.write_png(out.with_suffix(".png"), image[..., :3])
        output.write_json(out.with_suffix(".json"), meta)
    except UserError as exc:
        if ckpt is not None:
            keep = (f"; the {spp_done} spp are kept in {ckpt}: run the same command again once "
                    "it can be written and it writes them without tracing again")
        else:
            keep = "; no checkpoint could be written either, so the render is lost"
        raise UserError(exc.detail + keep, file=exc.file, field=exc.field) from None
    if ckpt is not None and ckpt.is_file():
        ckpt.unlink()
