"""Render outputs: linear OpenEXR (colour + Stokes S0-S3), PNG preview, metadata, checkpoints.

Files are written to a temporary name in the same folder and renamed, so an
interrupted write never leaves a half-written image. The metadata (JSON) is
stored twice: in the EXR header attribute ``crystalbox`` and as ``OUT.json``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..colour import srgb_encode_8bit
from ..errors import UserError


def _atomic(path: Path, write) -> None:
    """``write(tmp)`` then rename onto ``path``; a failure is a :class:`UserError` naming
    ``path`` (OpenEXR reports I/O failures as RuntimeError, the rest as OSError)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        raise UserError(f"cannot write: {why}", file=str(path)) from None
    finally:
        try:
            if tmp.exists():
                tmp.unlink()
        except OSError:
            pass


def write_exr(path, image: np.ndarray, channels, metadata: dict) -> None:
    """Write ``image`` (H, W, C) float as a linear half/float EXR with named channels."""
    import OpenEXR

    if image.shape[-1] != len(channels):
        raise ValueError("channel count mismatch")
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "crystalbox": json.dumps(metadata, sort_keys=True)}
    data = {name: np.ascontiguousarray(image[..., i], np.float32) for i, name in enumerate(channels)}

    def w(tmp):
        OpenEXR.File(header, data).write(str(tmp))

    _atomic(Path(path), w)


def read_exr(path):
    """(image (H, W, C), channel names, metadata dict) of an EXR written by :func:`write_exr`."""
    import OpenEXR

    f = OpenEXR.File(str(path))
    ch = {}
    for name, c in f.channels().items():
        px = np.asarray(c.pixels)
        if px.ndim == 3:  # OpenEXR groups R, G, B (and A) into one entry
            for i, sub in enumerate(name if len(name) == px.shape[2] else range(px.shape[2])):
                ch[str(sub)] = px[..., i]
        else:
            ch[name] = px
    names = list(ch.keys())
    from .tracer import CHANNELS

    order = [c for c in CHANNELS if c in names] + [c for c in names if c not in CHANNELS]
    img = np.stack([np.asarray(ch[c], np.float32) for c in order], axis=-1)
    meta = json.loads(f.header().get("crystalbox", "{}"))
    return img, order, meta


def write_png(path, rgb_linear: np.ndarray, exposure: float = 1.0) -> None:
    from PIL import Image

    img = srgb_encode_8bit(rgb_linear * exposure)
    _atomic(Path(path), lambda tmp: Image.fromarray(img).save(tmp, format="PNG"))


def write_json(path, metadata: dict) -> None:
    def w(tmp):
        Path(tmp).write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")

    _atomic(Path(path), w)


# ----------------------------------------------------------------------------- checkpoints

#: what a checkpoint holds besides its key; one that lacks any of these cannot be resumed
_CKPT_FIELDS = ("passes_done", "spp_done", "total", "pass_lum_sq", "elapsed_s", "lost_paths",
                "truncated_paths")


def save_checkpoint(path, key: str, settings_doc: dict, state: dict) -> None:
    """Write the render's running state (every name in ``_CKPT_FIELDS``) under ``key``; the
    settings the key was made from go along, so a mismatch can say what differs."""
    def w(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, key=np.array(key), settings=np.array(json.dumps(settings_doc)),
                     **{k: state[k] for k in _CKPT_FIELDS})

    _atomic(Path(path), w)


def load_checkpoint(path, key: str, settings_doc: dict):
    """``(state, moved, note)``: the saved state (or None), where a checkpoint that could not
    be resumed went (or None) and a sentence for the user saying so (or None).

    A checkpoint that cannot be read, or that another render (other settings) left, is never
    deleted: it is renamed beside ``path`` (:func:`set_aside`) and ``note`` says where it went
    and why, so the samples it holds can still be recovered by renaming it back."""
    p = Path(path)
    if not p.is_file():
        return None, None, None
    try:
        with np.load(p) as z:
            found = str(z["key"])
            if found == key:
                state = {k: z[k].copy() if z[k].ndim else z[k].item() for k in _CKPT_FIELDS}
                return state, None, None
            try:
                theirs = json.loads(str(z["settings"]))
            except (KeyError, ValueError):
                theirs = {}
            spp = int(z["spp_done"]) if "spp_done" in z.files else None
    except Exception as exc:  # a truncated or foreign file: zipfile, pickle and numpy errors
        moved = set_aside(p, "unreadable")
        return None, moved, (f"the checkpoint {p} cannot be read ({type(exc).__name__}: "
                             f"{exc}); moved it to {moved.name} and started afresh")
    differ = sorted(k for k in settings_doc if k in theirs and theirs[k] != settings_doc[k])
    what = f" ({', '.join(differ)} differ)" if differ else ""
    moved = set_aside(p, found[:12])
    held = f"{spp} spp of " if spp is not None else ""
    return None, moved, (f"the checkpoint {p} holds {held}a render with other settings{what}; "
                         f"moved it to {moved.name} and started afresh")


def set_aside(path, tag: str) -> Path:
    """Rename ``NAME.ckpt.npz`` to ``NAME.ckpt.TAG.npz`` (``TAG-2``, ``TAG-3``... when taken)."""
    p = Path(path)
    stem = p.name[:-len(".npz")] if p.name.endswith(".npz") else p.name
    n = 1
    while True:
        target = p.with_name(f"{stem}.{tag}{'' if n == 1 else f'-{n}'}.npz")
        if not target.exists():
            try:
                os.replace(p, target)
            except OSError as exc:
                raise UserError(f"cannot rename the checkpoint aside to {target.name} "
                                f"({exc.strerror}); move it away by hand", file=str(p)) from None
            return target
        n += 1
