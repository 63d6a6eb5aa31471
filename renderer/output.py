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
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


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

    try:
        _atomic(Path(path), w)
    except OSError as exc:
        raise UserError(f"cannot write the image: {exc.strerror or exc}", file=str(path)) from None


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

def save_checkpoint(path, key: str, passes_done: int, spp_done: int, total: np.ndarray,
                    pass_lum_sq: np.ndarray, elapsed_s: float) -> None:
    def w(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, key=np.array(key), passes_done=passes_done, spp_done=spp_done,
                     total=total, pass_lum_sq=pass_lum_sq, elapsed_s=elapsed_s)

    _atomic(Path(path), w)


def load_checkpoint(path, key: str):
    """The saved state, or None when there is none or it belongs to another render."""
    p = Path(path)
    if not p.is_file():
        return None
    try:
        with np.load(p) as z:
            if str(z["key"]) != key:
                return None
            return {"passes_done": int(z["passes_done"]), "spp_done": int(z["spp_done"]),
                    "total": z["total"].copy(), "pass_lum_sq": z["pass_lum_sq"].copy(),
                    "elapsed_s": float(z["elapsed_s"])}
    except (OSError, ValueError, KeyError):
        return None
