"""Reading the photo to align, and its focal length from EXIF where the file has one.

Formats: RAW/DNG through rawpy (LibRaw's linear decode, :func:`crystalbox.calibrate.rawio.libraw_linear`:
full resolution, so pixel coordinates are the sensor's), TIFF (16-bit linear, or 8-bit sRGB-encoded), PNG/JPEG (sRGB-encoded, decoded by
the IEC 61966-2-1 curve) and OpenEXR (linear).  Alignment only needs the geometry, but the
photometric refinement compares radiance, hence the linear decode.

Focal length in pixels, first of:

1. ``FocalLength`` (mm) with ``FocalPlaneXResolution`` / ``FocalPlaneResolutionUnit``
   (EXIF 2.3 tags 37386, 41486, 41488): ``f_px = f_mm x resolution / unit_mm``;
2. ``FocalLengthIn35mmFilm`` (tag 41989), the focal length giving the same field of view
   on a 36 x 24 mm frame (diagonal 43.27 mm): ``f_px = f35 x diag_px / 43.27``;
3. nothing: the caller starts from a guess (the plane homography, else a 50 deg field)
   and the refinement frees it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..calibrate.rawio import libraw_linear, sha256_file  # noqa: F401  (sha256_file re-exported)
from ..colour import srgb_decode
from ..errors import UserError

RAW_SUFFIXES = (".dng", ".cr2", ".cr3", ".nef", ".arw", ".raf", ".orf", ".rw2", ".pef", ".srw")
DIAG_35MM = float(np.hypot(36.0, 24.0))


@dataclass
class Photo:
    rgb: np.ndarray  # (H, W, 3) float32 linear
    path: str
    sha256: str
    kind: str
    exif: dict = field(default_factory=dict)
    focal_px: float | None = None
    focal_source: str = "none"


def _tiff_exif(path) -> dict:
    """EXIF focal tags from a TIFF/DNG (IFD0 and the EXIF sub-IFD); {} when none."""
    out = {}
    try:
        import tifffile
        with tifffile.TiffFile(str(path)) as tf:
            tags = tf.pages[0].tags
            pool = {t.code: t.value for t in tags.values()}
            exif = pool.get(34665)
            if isinstance(exif, dict):
                for k, v in exif.items():
                    pool[{"FocalLength": 37386, "FocalPlaneXResolution": 41486,
                          "FocalPlaneResolutionUnit": 41488,
                          "FocalLengthIn35mmFilm": 41989}.get(k, k)] = v
    except Exception:  # noqa: BLE001 -- not a TIFF container (CR3, RAF, PNG...)
        return out

    def num(v):
        if isinstance(v, (tuple, list)) and len(v) == 2:
            return float(v[0]) / float(v[1]) if v[1] else None
        try:
            return float(np.asarray(v, float).ravel()[0])
        except (TypeError, ValueError, IndexError):
            return None
    for code, name in ((37386, "focal_length_mm"), (41486, "focal_plane_x_resolution"),
                       (41488, "focal_plane_resolution_unit"), (41989, "focal_length_35mm")):
        if code in pool:
            v = num(pool[code])
            if v is not None and np.isfinite(v) and v > 0:
                out[name] = v
    return out


def _pil_exif(path) -> dict:
    out = {}
    try:
        from PIL import Image
        with Image.open(str(path)) as im:
            ex = im.getexif()
            sub = ex.get_ifd(0x8769) if hasattr(ex, "get_ifd") else {}
            pool = dict(ex)
            pool.update(sub)
    except Exception:  # noqa: BLE001
        return out
    for code, name in ((37386, "focal_length_mm"), (41486, "focal_plane_x_resolution"),
                       (41488, "focal_plane_resolution_unit"), (41989, "focal_length_35mm")):
        if code in pool:
            try:
                v = float(pool[code])
            except (TypeError, ValueError):
                continue
            if np.isfinite(v) and v > 0:
                out[name] = v
    return out


def focal_px_from_exif(exif: dict, width: int, height: int,
                       sensor_width_px: int | None = None) -> tuple[float | None, str]:
    """Focal length in pixels from EXIF tags (see the module docstring) and how."""
    f = exif.get("focal_length_mm")
    res = exif.get("focal_plane_x_resolution")
    unit = exif.get("focal_plane_resolution_unit")
    unit_mm = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}.get(int(unit) if unit else 2)
    if f and res and unit_mm:
        scale = width / sensor_width_px if sensor_width_px else 1.0
        return f * res / unit_mm * scale, "EXIF FocalLength x FocalPlaneXResolution"
    f35 = exif.get("focal_length_35mm")
    if f35:
        return f35 * float(np.hypot(width, height)) / DIAG_35MM, "EXIF FocalLengthIn35mmFilm"
    return None, "none"


def load_photo(path) -> Photo:
    """Read ``path`` (see the module docstring); UserError for a missing or unreadable file."""
    path = Path(path)
    if not path.is_file():
        raise UserError("the photo file does not exist", file=str(path))
    digest = sha256_file(path)
    suf = path.suffix.lower()
    exif: dict = {}
    if suf in RAW_SUFFIXES:
        import rawpy
        try:
            with rawpy.imread(str(path)) as raw:
                rgb = libraw_linear(raw)
                try:
                    fl = float(raw.other.focal_length)
                    if fl > 0:
                        exif["focal_length_mm"] = fl
                except Exception:  # noqa: BLE001 -- older rawpy without .other
                    pass
        except rawpy.LibRawFileUnsupportedError:
            raise UserError("not a RAW file LibRaw can read", file=str(path)) from None
        except rawpy.LibRawError as exc:
            raise UserError(f"the RAW file is damaged or truncated ({exc})", file=str(path)) from None
        exif.update({k: v for k, v in _tiff_exif(path).items() if k not in exif})
        kind = "raw"
    elif suf == ".exr":
        try:
            import OpenEXR
            with OpenEXR.File(str(path)) as f:
                ch = f.channels()
                if "RGB" in ch:
                    rgb = np.asarray(ch["RGB"].pixels, np.float32)[..., :3]
                elif all(k in ch for k in "RGB"):
                    rgb = np.stack([np.asarray(ch[k].pixels, np.float32) for k in "RGB"], -1)
                elif "Y" in ch:
                    rgb = np.repeat(np.asarray(ch["Y"].pixels, np.float32)[..., None], 3, -1)
                else:
                    raise ValueError(f"no R, G, B or Y channels (has {sorted(ch)})")
        except Exception as exc:  # noqa: BLE001
            raise UserError(f"cannot read the EXR photo ({exc})", file=str(path)) from None
        kind = "exr"
    elif suf in (".tif", ".tiff", ".png", ".jpg", ".jpeg"):
        import cv2
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED | cv2.IMREAD_ANYDEPTH)
        if img is None:
            raise UserError("not an image OpenCV can read", file=str(path))
        if img.ndim == 2:
            img = np.repeat(img[..., None], 3, axis=2)
        img = img[..., :3][..., ::-1]
        if img.dtype == np.uint16 and suf in (".tif", ".tiff"):
            rgb = img.astype(np.float32) / 65535.0  # 16-bit TIFF: linear (as calibrate writes)
        elif img.dtype in (np.float32, np.float64):
            rgb = img.astype(np.float32)
        else:
            scale = 65535.0 if img.dtype == np.uint16 else 255.0
            rgb = srgb_decode(img.astype(np.float32) / scale).astype(np.float32)
        exif = _tiff_exif(path) if suf in (".tif", ".tiff") else _pil_exif(path)
        kind = suf.lstrip(".")
    else:
        raise UserError(f"unknown photo type {suf!r}; expected a RAW/DNG, TIFF, PNG, JPEG or "
                        "EXR file", file=str(path))
    rgb = np.ascontiguousarray(rgb)
    if rgb.ndim != 3 or min(rgb.shape[:2]) < 16 or not np.isfinite(rgb).all():
        raise UserError(f"the photo has an unusable image of shape {rgb.shape}", file=str(path))
    H, W = rgb.shape[:2]
    f_px, src = focal_px_from_exif(exif, W, H)
    return Photo(rgb=rgb, path=str(path), sha256=digest, kind=kind, exif=exif, focal_px=f_px,
                 focal_source=src)
