"""RAW in and out: write Bayer DNGs (pidng, uncompressed), read RAW/TIFF as linear camera RGB.

Reading (:func:`read_linear`)
-----------------------------
* any RAW LibRaw reads (DNG, CR2, NEF, ...) through rawpy. Two decodes:

  - ``"superpixel"`` (default): ``raw_image_visible`` minus the per-channel black level,
    divided by ``white - black``; each 2x2 CFA quad becomes one pixel (R, mean of the two
    G, B). Exactly linear, no interpolation; half the resolution, centre of output pixel
    ``(i, j)`` at full-resolution ``(2i + 0.5, 2j + 0.5)``.
  - ``"libraw"``: ``postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
    use_camera_wb=False, user_wb=[1, 1, 1, 1], output_color=ColorSpace.raw, user_flip=0)``
    -- linear camera RGB at full resolution (LibRaw's AHD demosaic). Without an explicit
    white balance LibRaw silently applies its daylight multipliers; here it does not.
* linear 16-bit TIFF (RGB, already demosaiced, black level 0, white 65535), via tifffile.

The DNG colour metadata (``ColorMatrix1/2``, ``CalibrationIlluminant1/2``,
``AsShotNeutral``) is read from the TIFF tags with tifffile, because LibRaw does not
expose both matrices.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError

CFA_CODES = {"RGGB": (0, 1, 1, 2), "BGGR": (2, 1, 1, 0), "GRBG": (1, 0, 2, 1),
             "GBRG": (1, 2, 0, 1)}


def sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _rational(x: float, den: int = 1_000_000) -> list[int]:
    return [int(round(float(x) * den)), den]


def write_dng(path, mosaic: np.ndarray, *, cfa: str = "RGGB", black_level: int,
              white_level: int, color_matrices: list[tuple[int, np.ndarray]],
              as_shot_neutral, make: str = "crystalbox", model: str = "photo simulator",
              bits: int = 16, exposure_time_s: float | None = None) -> None:
    """Write a single-IFD Bayer DNG 1.4 with pidng (uncompressed, 16-bit samples).

    ``color_matrices``: up to two ``(EXIF LightSource code, XYZ->camera 3x3)``.
    """
    from pidng.core import RAW2DNG
    from pidng.defs import DNGVersion, Orientation, PhotometricInterpretation
    from pidng.dng import DNGTags, Tag

    mosaic = np.ascontiguousarray(mosaic, dtype=np.uint16)
    H, W = mosaic.shape
    t = DNGTags()
    t.set(Tag.ImageWidth, W)
    t.set(Tag.ImageLength, H)
    t.set(Tag.TileWidth, W)
    t.set(Tag.TileLength, H)
    t.set(Tag.Orientation, Orientation.Horizontal)
    t.set(Tag.PhotometricInterpretation, PhotometricInterpretation.Color_Filter_Array)
    t.set(Tag.SamplesPerPixel, 1)
    t.set(Tag.BitsPerSample, bits)
    t.set(Tag.CFARepeatPatternDim, [2, 2])
    t.set(Tag.CFAPattern, list(CFA_CODES[cfa]))
    t.set(Tag.BlackLevel, [int(black_level)])
    t.set(Tag.WhiteLevel, [int(white_level)])
    for k, (illum, cm) in enumerate(color_matrices[:2]):
        vals = [_rational(v, 10000) for v in np.asarray(cm, dtype=float).ravel()]
        t.set(Tag.ColorMatrix1 if k == 0 else Tag.ColorMatrix2, vals)
        t.set(Tag.CalibrationIlluminant1 if k == 0 else Tag.CalibrationIlluminant2, int(illum))
    n = np.asarray(as_shot_neutral, dtype=float)
    t.set(Tag.AsShotNeutral, [_rational(v) for v in n / n.max()])
    t.set(Tag.BaselineExposure, [[0, 100]])
    t.set(Tag.Make, make)
    t.set(Tag.Model, model)
    t.set(Tag.UniqueCameraModel, f"{make} {model}")
    t.set(Tag.DNGVersion, DNGVersion.V1_4)
    if exposure_time_s is not None:
        t.set(Tag.ExposureTime, [_rational(exposure_time_s)])
    path = Path(path)
    d = RAW2DNG()
    d.options(t, path=str(path.parent), compress=False)
    d.convert(mosaic, filename=path.stem)
    written = path.parent / (path.stem + ".dng")
    if written != path:
        written.replace(path)


@dataclass
class LinearImage:
    """A decoded photo: linear camera RGB in [0, ~1] (1 = the white level) and metadata."""

    rgb: np.ndarray                 # (H, W, 3) float32, black subtracted, / (white - black)
    path: str
    kind: str                       # "raw" or "tiff"
    decode: str                     # "superpixel", "libraw" or "tiff"
    scale: float                    # output pixel -> full-resolution pixel factor
    offset: float                   # full-res coordinate of output pixel 0's centre
    clipped: np.ndarray             # (H, W) bool: a sample at the white level
    color_matrices: list = field(default_factory=list)  # [(light source, XYZ->cam 3x3)]
    as_shot_neutral: np.ndarray | None = None
    black_level: list | None = None
    white_level: float | None = None
    camera: str = ""
    sha256: str = ""
    exposure_time_s: float | None = None

    def metadata(self) -> dict:
        return {
            "path": self.path, "sha256": self.sha256, "kind": self.kind, "decode": self.decode,
            "camera": self.camera, "black_level": self.black_level,
            "white_level": self.white_level, "exposure_time_s": self.exposure_time_s,
            "as_shot_neutral": None if self.as_shot_neutral is None
            else self.as_shot_neutral.tolist(),
            "color_matrices": [{"calibration_illuminant": int(i), "matrix": np.asarray(m).tolist()}
                               for i, m in self.color_matrices],
            "size": list(self.rgb.shape[:2]),
        }


def _dng_tags(path) -> dict:
    """Colour tags of a TIFF/DNG's first IFD (empty dict when there are none)."""
    import tifffile

    out = {}
    try:
        with tifffile.TiffFile(str(path)) as tf:
            tags = tf.pages[0].tags

            def rat(code):
                if code not in tags:
                    return None
                v = np.asarray(tags[code].value, dtype=float)
                return v[0::2] / v[1::2]

            for k, (cm, il) in enumerate([(50721, 50778), (50722, 50779)]):
                m = rat(cm)
                if m is not None and m.size == 9:
                    illum = int(tags[il].value) if il in tags else 21
                    out.setdefault("color_matrices", []).append((illum, m.reshape(3, 3)))
            n = rat(50728)
            if n is not None and n.size == 3:
                out["as_shot_neutral"] = n
            e = rat(33434)
            if e is not None and e.size == 1:
                out["exposure_time_s"] = float(e[0])
    except Exception:  # noqa: BLE001 -- a non-TIFF RAW (CR2 is TIFF, CR3/RAF are not)
        pass
    return out


def libraw_linear(raw) -> np.ndarray:
    """LibRaw's full-resolution decode of an open ``rawpy`` image as linear camera RGB (H, W, 3),
    float32 in 0..1: gamma 1, no auto-brightening, unit white balance (without an explicit one LibRaw
    silently applies its daylight multipliers), the raw colour space, no flip. The one place these
    settings live (calibration and alignment both decode through it)."""
    import rawpy

    img = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16, use_camera_wb=False,
                          user_wb=[1, 1, 1, 1], output_color=rawpy.ColorSpace.raw, user_flip=0)
    return img.astype(np.float32) / 65535.0


def read_linear(path, *, decode: str = "superpixel", what: str = "photo") -> LinearImage:
    """Decode a RAW file or a linear 16-bit TIFF to linear camera RGB (see module doc).

    ``what`` names the photo in error messages ("white sheet", "bare texture", ...).
    Raises :class:`UserError` for a missing, non-RAW or truncated file.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"the {what} file does not exist", file=str(path))
    digest = sha256_file(path)
    if path.suffix.lower() in (".tif", ".tiff"):
        return _read_tiff(path, digest, what)
    import rawpy

    try:
        raw = rawpy.imread(str(path))
    except rawpy.LibRawFileUnsupportedError:
        raise UserError(f"the {what} is not a RAW file LibRaw can read (nor a linear TIFF)",
                        file=str(path)) from None
    except (rawpy.LibRawIOError, rawpy.LibRawDataError, rawpy.LibRawError) as exc:
        with open(path, "rb") as f:
            head = f.read(16)
        raw_magic = (b"II*\0", b"MM\0*", b"IIRO", b"IIRS", b"IIU\0", b"FUJIFILM")
        if not (head.startswith(raw_magic) or head[4:8] == b"ftyp"):
            raise UserError(f"the {what} is not a RAW file LibRaw can read (nor a linear "
                            "TIFF): it does not start like one", file=str(path)) from None
        raise UserError(f"the {what} RAW file is damaged or truncated ({exc})",
                        file=str(path)) from None
    tags = _dng_tags(path)
    with raw:
        try:
            mosaic = raw.raw_image_visible.astype(np.float32)
            pattern = np.asarray(raw.raw_pattern)
            desc = raw.color_desc.decode("ascii", "replace")
            black = np.asarray(raw.black_level_per_channel, dtype=np.float32)
            white = float(raw.white_level)
            if decode == "libraw":
                img = libraw_linear(raw)
        except (rawpy.LibRawError, ValueError) as exc:
            raise UserError(f"the {what} RAW file is damaged or truncated ({exc})",
                            file=str(path)) from None
    H, W = mosaic.shape
    if pattern.shape != (2, 2) or set(desc[:3]) != {"R", "G", "B"}:
        raise UserError(f"the {what} has a {desc!r} {pattern.shape} colour filter array; only "
                        "2x2 RGB Bayer sensors are supported", file=str(path))
    # channel of every CFA position (0 R, 1 G, 2 B); LibRaw indexes colour_desc
    chan = np.array([["RGB".index(desc[pattern[i, j]]) for j in range(2)] for i in range(2)])
    blk = np.array([[black[pattern[i, j]] for j in range(2)] for i in range(2)])
    rng = white - blk
    if np.any(rng <= 0):
        raise UserError(f"the {what} has white level {white} <= black level {black.tolist()}",
                        file=str(path))
    clipped_full = mosaic >= white - 0.5
    if decode == "superpixel":
        H2, W2 = H // 2, W // 2
        q = mosaic[: 2 * H2, : 2 * W2].reshape(H2, 2, W2, 2)
        rgb = np.zeros((H2, W2, 3), dtype=np.float32)
        count = np.zeros(3)
        for i in range(2):
            for j in range(2):
                c = chan[i, j]
                rgb[..., c] += (q[:, i, :, j] - blk[i, j]) / rng[i, j]
                count[c] += 1
        rgb /= count.astype(np.float32)
        clipped = clipped_full[: 2 * H2, : 2 * W2].reshape(H2, 2, W2, 2).any(axis=(1, 3))
        scale, offset = 2.0, 0.5
    elif decode == "libraw":
        rgb = img
        clipped = clipped_full
        scale, offset = 1.0, 0.0
    else:
        raise ValueError(f"decode must be 'superpixel' or 'libraw', got {decode!r}")
    return LinearImage(rgb=rgb, path=str(Path(path).resolve()), kind="raw", decode=decode, scale=scale,
                       offset=offset, clipped=clipped,
                       color_matrices=tags.get("color_matrices", []),
                       as_shot_neutral=tags.get("as_shot_neutral"),
                       black_level=black.tolist(), white_level=white,
                       camera=f"{desc}", sha256=digest,
                       exposure_time_s=tags.get("exposure_time_s"))


def _read_tiff(path: Path, digest: str, what: str) -> LinearImage:
    import tifffile

    try:
        img = tifffile.imread(str(path))
    except Exception as exc:  # noqa: BLE001
        raise UserError(f"the {what} is not a readable TIFF ({exc})", file=str(path)) from None
    if img.ndim != 3 or img.shape[-1] < 3:
        raise UserError(f"the {what} TIFF has shape {img.shape}; expected a linear RGB image "
                        "(H x W x 3)", file=str(path))
    if img.dtype != np.uint16:
        raise UserError(f"the {what} TIFF has samples of type {img.dtype}; expected linear "
                        "16-bit (uint16)", file=str(path))
    rgb = img[..., :3].astype(np.float32) / 65535.0
    tags = _dng_tags(path)
    return LinearImage(rgb=rgb, path=str(Path(path).resolve()), kind="tiff", decode="tiff", scale=1.0,
                       offset=0.0, clipped=(img[..., :3] >= 65535).any(axis=-1),
                       color_matrices=tags.get("color_matrices", []),
                       as_shot_neutral=tags.get("as_shot_neutral"), black_level=[0, 0, 0],
                       white_level=65535.0, camera="linear TIFF", sha256=digest)


def write_linear_tiff(path, rgb: np.ndarray) -> None:
    """Write linear camera RGB in [0, 1] as a 16-bit TIFF (what :func:`read_linear` reads)."""
    import tifffile

    data = np.clip(np.round(np.asarray(rgb) * 65535.0), 0, 65535).astype(np.uint16)
    tifffile.imwrite(str(path), data, photometric="rgb")
