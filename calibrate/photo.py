"""Photo files: the one reader of calibrate, align and compare, and the simulator's writers.

Reading (:func:`read_linear`)
-----------------------------
Every photo becomes a :class:`Photo`: linear camera RGB, ``(sample - black) / (white - black)``
(1 = the white level), that states its own geometry and photometry. By suffix:

* **RAW** (DNG, CR2, NEF, ...) through rawpy (LibRaw), two decodes:

  Black and white levels follow the DNG specification (chapter 5): LibRaw applies a
  ``LinearizationTable`` to ``raw_image_visible``; the black level of every pixel is
  ``BlackLevel`` repeated over ``BlackLevelRepeatDim`` plus ``BlackLevelDeltaH[column]`` and
  ``BlackLevelDeltaV[row]`` (from the tags; for a RAW without them, LibRaw's
  ``black_level_per_channel``), subtracted here -- LibRaw's own subtraction keeps only the
  deltas' mean and reports a 2 x 2 pattern only; the scale is ``1 / (WhiteLevel - the
  largest black level)``. :attr:`Photo.levels` records which.

  - ``decode="superpixel"``: ``(raw_image_visible - black) * scale``; each 2x2 CFA quad
    becomes one pixel (R, mean of the two G, B). Exactly linear, no interpolation; half the
    resolution.
  - ``decode="full"``: the black-subtracted mosaic, handed back to LibRaw, through
    ``postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16, use_camera_wb=False,
    user_wb=[1, 1, 1, 1], output_color=ColorSpace.raw, user_flip=0, user_black=0,
    user_cblack=[0, 0, 0, 0], user_sat=65535, adjust_maximum_thr=0)``: linear camera RGB at
    full resolution (LibRaw's AHD demosaic). Without an explicit white balance LibRaw
    silently applies its daylight multipliers, and by default it lowers the white level to
    the data's maximum; here it does neither.
* **TIFF** through tifffile: 16-bit samples are linear (what :func:`write_linear_tiff` and
  raw converters write), 8-bit ones sRGB-encoded, floating-point ones linear.
* **OpenEXR**: linear (:func:`crystalbox.renderer.output.read_exr`).
* **PNG, JPEG** through Pillow: sRGB-encoded, decoded by the IEC 61966-2-1 curve
  (:func:`crystalbox.colour.srgb_decode`).

The files other than RAW are demosaiced already: ``decode`` leaves them at full resolution.

Geometry. Pixel coordinates follow OpenCV (the centre of the top-left pixel at ``(0, 0)``);
image pixel ``(x, y)`` lies at full-resolution pixel ``(scale x + offset, scale y + offset)``:
``scale = 1, offset = 0`` for a full decode, ``scale = 2, offset = 0.5`` for superpixels (a quad's
centre). A camera matrix of the full-resolution photo becomes the image's by
:meth:`Photo.K_full_to_image`, the one place where decodes are converted.

Metadata: EXIF (make, model, exposure, focal length, ...) and the DNG colour tags
(``ColorMatrix1/2``, ``CalibrationIlluminant1/2``, ``ForwardMatrix1/2``,
``CameraCalibration1/2`` -- ignored when ``ProfileCalibrationSignature`` names another
calibration, as the spec says --, ``AnalogBalance``, ``AsShotNeutral``, ``AsShotWhiteXY``)
into :attr:`Photo.dng_color` (:class:`crystalbox.calibrate.colorimetry.DngColor`; LibRaw
does not expose both matrices), through tifffile for TIFF-based files (TIFF, DNG, CR2,
NEF, ARW, ...: colour tags from the first IFD, level tags from the raw image's IFD) and
Pillow's ``getexif`` for JPEG and PNG; other RAW containers (CR3, RAF) give none. A RAW
without DNG colour tags gets LibRaw's matrix for its camera model (rawpy
``rgb_xyz_matrix``, D65; ``dng_color.source == "LibRaw"``), when LibRaw knows one.

Focal length in pixels (:attr:`Photo.focal_px`), first of:

1. ``FocalLength`` (mm) with ``FocalPlaneXResolution`` / ``FocalPlaneResolutionUnit``
   (EXIF 2.3 tags 37386, 41486, 41488): ``f_px = f_mm x resolution / unit_mm``;
2. ``FocalLengthIn35mmFilm`` (tag 41989), the focal length giving the same field of view on a
   36 x 24 mm frame (diagonal 43.27 mm): ``f_px = f35 x diag_px / 43.27``;
3. nothing (``None``);

in full-resolution pixels, divided by ``scale`` for the image's.

Writing: :func:`write_dng` (the photo simulator's Bayer DNGs, pidng, uncompressed) and
:func:`write_linear_tiff` (linear 16-bit RGB).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..paths import sha256_file
from .colorimetry import DngColor

RAW_SUFFIXES = (".dng", ".cr2", ".cr3", ".nef", ".arw", ".raf", ".orf", ".rw2", ".pef", ".srw")
TIFF_SUFFIXES = (".tif", ".tiff")
PIL_SUFFIXES = {".png": "png", ".jpg": "jpeg", ".jpeg": "jpeg"}
DECODES = ("full", "superpixel")
DIAG_35MM = float(np.hypot(36.0, 24.0))
CFA_CODES = {"RGGB": (0, 1, 1, 2), "BGGR": (2, 1, 1, 0), "GRBG": (1, 0, 2, 1),
             "GBRG": (1, 2, 0, 1)}

#: EXIF tags read as numbers (tag name -> key of Photo.exif)
_EXIF_NUMBERS = {"FocalLength": "focal_length_mm", "FocalPlaneXResolution": "focal_plane_x_resolution",
                 "FocalPlaneResolutionUnit": "focal_plane_resolution_unit",
                 "FocalLengthIn35mmFilm": "focal_length_35mm", "ExposureTime": "exposure_time_s",
                 "FNumber": "f_number", "ISOSpeedRatings": "iso"}
_EXIF_TEXT = {"Make": "make", "Model": "model"}


@dataclass
class Photo:
    """A decoded photo: linear camera RGB, where its pixels lie on the sensor, what was applied."""

    rgb: np.ndarray                 # (H, W, 3) float32: (sample - black) / (white - black)
    path: str                       # absolute
    sha256: str
    kind: str                       # "raw", "tiff", "exr", "png" or "jpeg"
    decode: str                     # "full" or "superpixel"
    full_size: tuple                # (width, height) of the full-resolution image
    scale: float                    # image pixel -> full-resolution pixel factor
    offset: float                   # full-resolution coordinate of image pixel 0's centre
    clipped: np.ndarray             # (H, W) bool: a sample at the white level
    black_level: list               # in file samples, per channel (RAW: mean per LibRaw colour)
    white_level: float
    encoding: str = "linear"        # the transfer function decoded: "linear" or "sRGB"
    exif: dict = field(default_factory=dict)
    dng_color: DngColor | None = None   # the camera's colour description (module doc)
    levels: dict = field(default_factory=dict)  # RAW: where black, white, linearization came from

    @property
    def as_shot_neutral(self) -> np.ndarray | None:
        """The camera's as-shot white in camera RGB: ``AsShotNeutral``, else the neutral of
        ``AsShotWhiteXY``, else None (:meth:`DngColor.as_shot_camera_neutral`)."""
        return None if self.dng_color is None else self.dng_color.as_shot_camera_neutral()

    @property
    def camera(self) -> str:
        return " ".join(str(self.exif[k]) for k in ("make", "model") if k in self.exif)

    @property
    def exposure_time_s(self) -> float | None:
        return self.exif.get("exposure_time_s")

    def to_full(self, x, y):
        """Full-resolution pixel coordinates of image pixel coordinates (module doc)."""
        return (self.scale * np.asarray(x, float) + self.offset,
                self.scale * np.asarray(y, float) + self.offset)

    def K_full_to_image(self, K) -> np.ndarray:
        """The camera matrix in this image's pixels of ``K`` in full-resolution pixels."""
        K2 = np.asarray(K, float).copy()
        K2[0, 0] /= self.scale
        K2[1, 1] /= self.scale
        K2[0, 2] = (K2[0, 2] - self.offset) / self.scale
        K2[1, 2] = (K2[1, 2] - self.offset) / self.scale
        return K2

    @property
    def focal_px(self) -> float | None:
        """The focal length from EXIF in this image's pixels (module doc), or None."""
        f, _ = focal_px_from_exif(self.exif, *self.full_size)
        return None if f is None else f / self.scale

    @property
    def focal_source(self) -> str:
        return focal_px_from_exif(self.exif, *self.full_size)[1]

    def metadata(self) -> dict:
        return {
            "path": self.path, "sha256": self.sha256, "kind": self.kind, "decode": self.decode,
            "camera": self.camera, "black_level": self.black_level,
            "white_level": self.white_level, "encoding": self.encoding,
            "exposure_time_s": self.exposure_time_s, "exif": self.exif,
            "as_shot_neutral": None if self.as_shot_neutral is None
            else self.as_shot_neutral.tolist(),
            "dng_color": None if self.dng_color is None else self.dng_color.to_dict(),
            "levels": self.levels,
            "size": list(self.rgb.shape[:2]), "full_size": list(self.full_size),
            "scale": self.scale, "offset": self.offset,
        }


def focal_px_from_exif(exif: dict, width: int, height: int) -> tuple[float | None, str]:
    """Focal length in pixels of a ``width x height`` image from EXIF tags (module doc), and how."""
    f = exif.get("focal_length_mm")
    res = exif.get("focal_plane_x_resolution")
    unit = exif.get("focal_plane_resolution_unit")
    unit_mm = {2: 25.4, 3: 10.0, 4: 1.0, 5: 0.001}.get(int(unit) if unit else 2)
    if f and res and unit_mm:
        return f * res / unit_mm, "EXIF FocalLength x FocalPlaneXResolution"
    f35 = exif.get("focal_length_35mm")
    if f35:
        return f35 * float(np.hypot(width, height)) / DIAG_35MM, "EXIF FocalLengthIn35mmFilm"
    return None, "none"


# ----------------------------------------------------------------------------------
# metadata
# ----------------------------------------------------------------------------------
def _number(v) -> float | None:
    """A tag value as a number: tifffile gives rationals as (numerator, denominator)."""
    if isinstance(v, (tuple, list)) and len(v) == 2:
        return float(v[0]) / float(v[1]) if v[1] else None
    try:
        return float(np.asarray(v, float).ravel()[0])
    except (TypeError, ValueError, IndexError):
        return None


def _exif_from(lookup) -> dict:
    """The EXIF fields of :data:`_EXIF_NUMBERS` and :data:`_EXIF_TEXT`; ``lookup(name)`` gives a
    tag's value or None."""
    out: dict = {}
    for name, key in _EXIF_NUMBERS.items():
        v = lookup(name)
        x = None if v is None else _number(v)
        if x is not None and np.isfinite(x) and x > 0:
            out[key] = x
    for name, key in _EXIF_TEXT.items():
        v = lookup(name)
        if isinstance(v, bytes):
            v = v.decode("ascii", "replace")
        if isinstance(v, str) and v.strip("\0 "):
            out[key] = v.strip("\0 ")
    return out


def _tag_numbers(tag) -> np.ndarray:
    """A tag's values as floats: (S)RATIONAL pairs divided, integers and floats as they are."""
    v = tag.value
    if isinstance(v, bytes):
        raise TypeError(f"{tag.name} holds bytes")
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    if int(tag.dtype) in (5, 10):  # TIFF RATIONAL, SRATIONAL: numerator, denominator, ...
        num, den = a[0::2], a[1::2]
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(den != 0, num / np.where(den != 0, den, 1), np.nan)
    return a


def _raw_ifd(tf):
    """The IFD of the raw image: DNG puts it in a SubIFD (NewSubfileType 0, a CFA or linear
    raw), the first IFD being a preview; a single-IFD file has it first."""
    first = tf.pages[0]
    try:
        candidates = [first] + (list(first.pages) if first.subifds else [])
    except Exception:  # noqa: BLE001 -- a damaged SubIFD leaves the first IFD
        candidates = [first]
    for page in candidates:
        t = page.tags
        kind = t.get("NewSubfileType")
        photometric = t.get("PhotometricInterpretation")
        if (kind is None or int(kind.value) == 0) and photometric is not None \
                and int(photometric.value) in (32803, 34892):
            return page
    return first


def _tiff_tags(tf, where: str) -> dict:
    """EXIF, DNG colour and DNG level tags of an open :class:`tifffile.TiffFile`: EXIF and
    colour from the first IFD (the DNG spec puts the camera profile there), levels from the
    raw image's IFD."""
    tags = tf.pages[0].tags
    sub = tags.get("ExifTag")
    sub = sub.value if sub is not None and isinstance(sub.value, dict) else {}

    def lookup(name):
        t = tags.get(name)
        return t.value if t is not None else sub.get(name)

    def numbers(name, sizes, tagset=tags):
        t = tagset.get(name)
        if t is None:
            return None
        try:
            a = _tag_numbers(t)
        except (TypeError, ValueError):
            a = np.array([np.nan])
        if (sizes is not None and a.size not in sizes) or not np.isfinite(a).all():
            raise UserError(f"the DNG tag {name} holds {a.size} values {a.tolist()[:12]}; "
                            f"expected {' or '.join(map(str, sizes)) if sizes else 'numbers'}"
                            " finite numbers (a 3-colour camera)", file=where, field=name)
        return a

    out: dict = {"exif": _exif_from(lookup)}
    illums, cms, fms, ccs = [], [], [], []
    for k in (1, 2):
        m = numbers(f"ColorMatrix{k}", (9,))
        if m is None:
            continue
        illum = tags.get(f"CalibrationIlluminant{k}")
        illums.append(int(illum.value) if illum is not None else 0)  # spec default: unknown
        cms.append(m.reshape(3, 3))
        fm = numbers(f"ForwardMatrix{k}", (9,))
        fms.append(None if fm is None else fm.reshape(3, 3))
        cc = numbers(f"CameraCalibration{k}", (9,))
        ccs.append(np.eye(3) if cc is None else cc.reshape(3, 3))

    def text(name):
        t = tags.get(name)
        v = None if t is None else t.value
        return v.strip("\0 ") if isinstance(v, str) else None

    # DNG spec: CameraCalibration applies only to a profile made for the same calibration
    profile_sig = text("ProfileCalibrationSignature")
    if profile_sig and profile_sig != text("CameraCalibrationSignature"):
        ccs = [np.eye(3)] * len(ccs)
    if cms:
        ab = numbers("AnalogBalance", (3,))
        n = numbers("AsShotNeutral", (3,))
        xy = numbers("AsShotWhiteXY", (2,))
        out["dng_color"] = DngColor(
            calibration_illuminants=illums, color_matrices=cms,
            forward_matrices=fms if all(f is not None for f in fms) else [],
            camera_calibrations=ccs if any(np.any(c != np.eye(3)) for c in ccs) else [],
            analog_balance=ab, as_shot_neutral=n, as_shot_white_xy=xy, source="DNG")
    raw = _raw_ifd(tf).tags
    levels: dict = {}
    rep = numbers("BlackLevelRepeatDim", (2,), raw)
    black = numbers("BlackLevel", None, raw)
    if black is not None:
        rr, rc = (1, 1) if rep is None else (int(rep[0]), int(rep[1]))
        if rr < 1 or rc < 1 or black.size != rr * rc:
            raise UserError(f"the DNG tag BlackLevel holds {black.size} values for a "
                            f"BlackLevelRepeatDim of {rr} x {rc}", file=where, field="BlackLevel")
        levels["black_pattern"] = black.reshape(rr, rc)
    for name in ("BlackLevelDeltaH", "BlackLevelDeltaV"):
        d = numbers(name, None, raw)
        if d is not None:
            levels[name] = d
    lin = raw.get("LinearizationTable")
    if lin is not None:
        levels["linearization_table_entries"] = int(np.atleast_1d(lin.value).size)
    out["levels"] = levels
    return out


def _raw_tags(path: Path) -> dict:
    import tifffile

    try:
        tf = tifffile.TiffFile(str(path))
    except Exception:  # noqa: BLE001 -- metadata only: a RAW container that is not TIFF (CR3, RAF)
        return {}
    with tf:
        try:
            return _tiff_tags(tf, str(path))
        except UserError:
            raise
        except Exception:  # noqa: BLE001 -- a TIFF-like maker format tifffile cannot walk
            return {}


# ----------------------------------------------------------------------------------
# decoders
# ----------------------------------------------------------------------------------
def read_linear(path, *, decode: str, what: str = "photo") -> Photo:
    """Decode a photo file to linear camera RGB (module doc).

    ``decode``: ``"full"`` or ``"superpixel"`` (RAW files; the others are read at full
    resolution either way). ``what`` names the photo in error messages ("white sheet", ...).
    Raises :class:`UserError` naming the file for a missing, unknown, damaged or truncated one.
    """
    if decode not in DECODES:
        raise ValueError(f"decode must be one of {DECODES}, got {decode!r}")
    path = Path(path)
    if not path.is_file():
        raise UserError(f"the {what} file does not exist", file=str(path))
    suf = path.suffix.lower()
    if suf in RAW_SUFFIXES:
        photo = _read_raw(path, decode, what)
    elif suf in TIFF_SUFFIXES:
        photo = _read_tiff(path, what)
    elif suf == ".exr":
        photo = _read_exr(path, what)
    elif suf in PIL_SUFFIXES:
        photo = _read_pil(path, PIL_SUFFIXES[suf], what)
    else:
        raise UserError(f"the {what} is of an unknown type {suf!r}; expected a RAW/DNG, TIFF, "
                        "PNG, JPEG or EXR file", file=str(path))
    rgb = photo.rgb
    if rgb.ndim != 3 or rgb.shape[2] != 3 or min(rgb.shape[:2]) < 16 \
            or not np.isfinite(rgb).all():
        raise UserError(f"the {what} has an unusable image of shape {rgb.shape}", file=str(path))
    photo.sha256 = sha256_file(path)
    return photo


def _black_map(levels: dict, chan_black: np.ndarray, shape: tuple, where: str) -> tuple:
    """Per-pixel black level of the visible raw image, and where it came from.

    DNG: ``BlackLevel`` repeated over ``BlackLevelRepeatDim`` from the active area's corner,
    plus ``BlackLevelDeltaH[column]`` and ``BlackLevelDeltaV[row]`` (DNG spec, chapter 5); the
    visible image is LibRaw's, which for a DNG is the ActiveArea. Otherwise LibRaw's black
    level per CFA position (``chan_black``, 2 x 2).
    """
    H, W = shape
    pattern = levels.get("black_pattern")
    if pattern is None:
        return np.tile(chan_black, (H // 2 + 1, W // 2 + 1))[:H, :W], "LibRaw black level per channel"
    rr, rc = pattern.shape
    black = np.tile(pattern, (H // rr + 1, W // rc + 1))[:H, :W]
    how = f"DNG BlackLevel ({rr} x {rc})"
    for name, axis, size in (("BlackLevelDeltaH", 1, W), ("BlackLevelDeltaV", 0, H)):
        d = levels.get(name)
        if d is None:
            continue
        if d.size != size:
            raise UserError(f"the DNG tag {name} has {d.size} values but the raw image is "
                            f"{size} {'columns wide' if axis else 'rows high'}",
                            file=where, field=name)
        black = black + (d[None, :] if axis else d[:, None])
        how += f" + {name}"
    return black, how


def _read_raw(path: Path, decode: str, what: str) -> Photo:
    """A RAW file through rawpy; black levels, white level and scaling as the module doc says.

    LibRaw already applies a DNG's LinearizationTable to ``raw_image_visible`` (the BlackLevel
    and WhiteLevel tags are in linearised units, as the DNG spec has them). Its own black
    subtraction is not used: it keeps only the mean of BlackLevelDeltaH/V, and its
    ``black_level_per_channel`` misses a BlackLevelRepeatDim beyond 2 x 2. So the black is
    subtracted here from the tags, for both decodes; the full decode hands LibRaw the
    black-subtracted mosaic (scaled to fill 16 bits) and demosaics only.
    """
    import rawpy

    try:
        raw = rawpy.imread(str(path))
    except rawpy.LibRawFileUnsupportedError:
        raise UserError(f"the {what} is not a RAW file LibRaw can read", file=str(path)) from None
    except (rawpy.LibRawIOError, rawpy.LibRawDataError, rawpy.LibRawError) as exc:
        with open(path, "rb") as f:
            head = f.read(16)
        raw_magic = (b"II*\0", b"MM\0*", b"IIRO", b"IIRS", b"IIU\0", b"FUJIFILM")
        if not (head.startswith(raw_magic) or head[4:8] == b"ftyp"):
            raise UserError(f"the {what} is not a RAW file LibRaw can read: it does not start "
                            "like one", file=str(path)) from None
        raise UserError(f"the {what} RAW file is damaged or truncated ({exc})",
                        file=str(path)) from None
    tags = _raw_tags(path)
    levels = tags.get("levels", {})
    with raw:
        try:
            visible = raw.raw_image_visible
            mosaic = visible.astype(np.float32)
            pattern = np.asarray(raw.raw_pattern)
            desc = raw.color_desc.decode("ascii", "replace")
            black = np.asarray(raw.black_level_per_channel, dtype=np.float32)
            white = float(raw.white_level)
            libraw_xyz_to_cam = np.asarray(raw.rgb_xyz_matrix, dtype=float)[:3]
            H, W = mosaic.shape
            if pattern.shape != (2, 2) or set(desc[:3]) != {"R", "G", "B"}:
                raise UserError(f"the {what} has a {desc!r} {pattern.shape} colour filter "
                                "array; only 2x2 RGB Bayer sensors are supported",
                                file=str(path))
            blk, black_source = _black_map(
                levels, np.array([[black[pattern[i, j]] for j in range(2)] for i in range(2)]),
                (H, W), str(path))
            blk = blk.astype(np.float32)
            # DNG spec: one scale for all pixels, 1 / (WhiteLevel - the largest black level)
            rng = np.float32(white - float(blk.max()))
            if rng <= 0:
                raise UserError(f"the {what} has white level {white} <= black level "
                                f"{float(blk.max())}", file=str(path))
            if decode == "full":
                # the whole range to 16 bits, truncated, as LibRaw scales it itself: the
                # demosaic (AHD) then sees what it sees for a file LibRaw subtracts itself;
                # other rounding changes its choice of direction at edges
                signal = np.clip(mosaic - blk, 0.0, None)
                gain = 65535.0 / float(rng)
                visible[...] = np.minimum(np.floor(signal * gain), 65535).astype(visible.dtype)
                img = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
                                      use_camera_wb=False, user_wb=[1, 1, 1, 1],
                                      output_color=rawpy.ColorSpace.raw, user_flip=0,
                                      user_black=0, user_cblack=[0, 0, 0, 0], user_sat=65535,
                                      adjust_maximum_thr=0.0)
        except (rawpy.LibRawError, ValueError) as exc:
            raise UserError(f"the {what} RAW file is damaged or truncated ({exc})",
                            file=str(path)) from None
    # channel of every CFA position (0 R, 1 G, 2 B); LibRaw indexes colour_desc
    chan = np.array([["RGB".index(desc[pattern[i, j]]) for j in range(2)] for i in range(2)])
    clipped_full = mosaic >= white - 0.5
    if decode == "superpixel":
        H2, W2 = H // 2, W // 2
        q = mosaic[: 2 * H2, : 2 * W2].reshape(H2, 2, W2, 2)
        qb = blk[: 2 * H2, : 2 * W2].reshape(H2, 2, W2, 2)
        rgb = np.zeros((H2, W2, 3), dtype=np.float32)
        count = np.zeros(3)
        for i in range(2):
            for j in range(2):
                c = chan[i, j]
                rgb[..., c] += (q[:, i, :, j] - qb[:, i, :, j]) / rng
                count[c] += 1
        rgb /= count.astype(np.float32)
        clipped = clipped_full[: 2 * H2, : 2 * W2].reshape(H2, 2, W2, 2).any(axis=(1, 3))
        scale, offset = 2.0, 0.5
    else:
        rgb = (img.astype(np.float32) / np.float32(gain * rng)).astype(np.float32)
        clipped = clipped_full
        scale, offset = 1.0, 0.0
    color = tags.get("dng_color")
    if color is None and np.any(libraw_xyz_to_cam != 0) and np.isfinite(libraw_xyz_to_cam).all():
        color = DngColor(calibration_illuminants=[21], color_matrices=[libraw_xyz_to_cam],
                         source="LibRaw")
    # the mean black at each CFA position, listed per LibRaw colour (R, G, B, G2)
    quad = blk[: 2 * (H // 2), : 2 * (W // 2)].reshape(H // 2, 2, W // 2, 2).mean(axis=(0, 2))
    per_colour = [float(quad[pattern == c].mean()) for c in range(len(desc))
                  if (pattern == c).any()]
    record = {"black": black_source, "white_level": white,
              "scale": "1 / (white level - largest black level)",
              "largest_black_level": float(blk.max()),
              "linearization_table_entries": levels.get("linearization_table_entries")}
    return Photo(rgb=rgb, path=str(path.resolve()), sha256="", kind="raw", decode=decode,
                 full_size=(W, H), scale=scale, offset=offset, clipped=clipped,
                 black_level=per_colour, white_level=white, exif=tags.get("exif", {}),
                 dng_color=color, levels=record)


def _as_rgb(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) of a grey, grey + alpha, RGB or RGBA array."""
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim == 3 and img.shape[2] in (1, 2):
        img = np.repeat(img[..., :1], 3, axis=2)
    return img[..., :3] if img.ndim == 3 else img


def _from_samples(path: Path, img: np.ndarray, kind: str, what: str, tags: dict) -> Photo:
    """A Photo of demosaiced samples: unsigned integers are linear if ``kind`` is a 16-bit TIFF,
    sRGB-encoded otherwise; floating-point ones linear."""
    from ..colour import srgb_decode

    img = _as_rgb(img)
    if img.dtype.kind == "f":
        rgb, white, encoding = img.astype(np.float32), 1.0, "linear"
        clipped = np.zeros(img.shape[:2], bool)
    elif img.dtype in (np.uint8, np.uint16):
        white = float(np.iinfo(img.dtype).max)
        encoding = "linear" if (kind == "tiff" and img.dtype == np.uint16) else "sRGB"
        x = img.astype(np.float32) / np.float32(white)
        rgb = x if encoding == "linear" else srgb_decode(x).astype(np.float32)
        clipped = (img >= white).any(axis=-1)
    else:
        raise UserError(f"the {what} has samples of type {img.dtype}; expected 8- or 16-bit "
                        "integers or floating point", file=str(path))
    H, W = rgb.shape[:2]
    return Photo(rgb=np.ascontiguousarray(rgb), path=str(path.resolve()), sha256="", kind=kind,
                 decode="full", full_size=(W, H), scale=1.0, offset=0.0, clipped=clipped,
                 black_level=[0.0, 0.0, 0.0], white_level=white, encoding=encoding,
                 exif=tags.get("exif", {}), dng_color=tags.get("dng_color"))


def _read_tiff(path: Path, what: str) -> Photo:
    import tifffile

    try:
        with tifffile.TiffFile(str(path)) as tf:
            img = tf.asarray()
            tags = _tiff_tags(tf, str(path))
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 -- tifffile raises many kinds for a damaged file
        raise UserError(f"the {what} is not a readable TIFF ({exc})", file=str(path)) from None
    return _from_samples(path, img, "tiff", what, tags)


def _read_exr(path: Path, what: str) -> Photo:
    from ..renderer.output import read_exr

    try:
        img, names, _ = read_exr(path)
    except Exception as exc:  # noqa: BLE001 -- OpenEXR raises RuntimeError or OSError alike
        raise UserError(f"the {what} is not a readable EXR ({exc})", file=str(path)) from None
    if all(c in names for c in "RGB"):
        img = np.stack([img[..., names.index(c)] for c in "RGB"], -1)
    elif "Y" in names:
        img = img[..., names.index("Y")]
    else:
        raise UserError(f"the {what} EXR has no R, G, B or Y channels (it has {names})",
                        file=str(path))
    return _from_samples(path, img, "exr", what, {})


def _read_pil(path: Path, kind: str, what: str) -> Photo:
    from PIL import Image, UnidentifiedImageError
    from PIL.ExifTags import IFD, Base

    try:
        with Image.open(str(path)) as im:
            deep_rgb = im.mode in ("RGB", "RGBA") and any(
                str(t.args).endswith(";16B") for t in im.tile)
            im.load()
            ex = im.getexif()
            sub = ex.get_ifd(IFD.Exif)
            if im.mode not in ("L", "LA", "RGB", "RGBA", "I;16", "I;16B", "I"):
                im = im.convert("RGB")  # palette, CMYK, bilevel ...: to RGB samples
            if deep_rgb:
                # Pillow keeps only the high byte of a 16-bit-per-channel RGB PNG; OpenCV keeps
                # the samples (the file itself Pillow has just read through, CRCs checked)
                import cv2

                img = cv2.imdecode(np.fromfile(str(path), np.uint8), cv2.IMREAD_UNCHANGED)
                img = img[..., [2, 1, 0, 3][: img.shape[2]]]
            else:
                img = np.asarray(im)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise UserError(f"the {what} is not a readable {kind.upper()} ({exc})",
                        file=str(path)) from None

    def lookup(name):
        code = Base[name].value
        return ex.get(code, sub.get(code))

    if img.dtype == np.int32 or img.dtype == ">u2":  # Pillow's 16-bit grey ("I;16", "I")
        img = img.astype(np.uint16)
    return _from_samples(path, img, kind, what, {"exif": _exif_from(lookup)})


# ----------------------------------------------------------------------------------
# writers
# ----------------------------------------------------------------------------------
def _rational(x: float, den: int = 1_000_000) -> list[int]:
    return [int(round(float(x) * den)), den]


def write_dng(path, mosaic: np.ndarray, *, cfa: str = "RGGB", black_level,
              white_level: int, color_matrices: list[tuple[int, np.ndarray]],
              as_shot_neutral, make: str = "crystalbox", model: str = "photo simulator",
              bits: int = 16, exposure_time_s: float | None = None,
              forward_matrices: list | None = None, camera_calibrations: list | None = None,
              analog_balance=None, black_level_delta_h=None, black_level_delta_v=None,
              linearization_table=None, as_shot_white_xy=None) -> None:
    """Write a single-IFD Bayer DNG 1.4 with pidng (uncompressed, 16-bit samples).

    ``color_matrices``: up to two ``(EXIF LightSource code, XYZ->camera 3x3)``;
    ``forward_matrices`` and ``camera_calibrations``: one 3x3 per colour matrix, in the same
    order; ``analog_balance``: three gains. ``black_level``: one integer, or an ``(r, c)``
    integer array written with ``BlackLevelRepeatDim = (r, c)``; ``black_level_delta_h`` /
    ``_v``: per column / row offsets; ``linearization_table``: the stored-value -> linear
    table (the mosaic holds stored values). ``as_shot_neutral`` None writes
    ``AsShotWhiteXY`` = ``as_shot_white_xy`` instead.
    """
    from pidng.core import RAW2DNG
    from pidng.defs import DNGVersion, Orientation, PhotometricInterpretation
    from pidng.dng import DNGTags, Tag, Type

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
    black = np.asarray(black_level)
    if black.ndim == 2:
        t.set(Tag.BlackLevelRepeatDim, list(black.shape))
    t.set(Tag.BlackLevel, [int(v) for v in black.ravel()])
    for tag, d in (((50715, Type.Srational), black_level_delta_h),
                   ((50716, Type.Srational), black_level_delta_v)):
        if d is not None:
            t.set(tag, [_rational(v, 10000) for v in np.asarray(d, float).ravel()])
    if linearization_table is not None:
        t.set(Tag.LinearizationTable, [int(v) for v in np.asarray(linearization_table).ravel()])
    t.set(Tag.WhiteLevel, [int(white_level)])
    for k, (illum, cm) in enumerate(color_matrices[:2]):
        vals = [_rational(v, 10000) for v in np.asarray(cm, dtype=float).ravel()]
        t.set(Tag.ColorMatrix1 if k == 0 else Tag.ColorMatrix2, vals)
        t.set(Tag.CalibrationIlluminant1 if k == 0 else Tag.CalibrationIlluminant2, int(illum))
    for mats, tags in ((forward_matrices, (Tag.ForwardMatrix1, Tag.ForwardMatrix2)),
                       (camera_calibrations, (Tag.CameraCalibration1, Tag.CameraCalibration2))):
        for tag, m in zip(tags, mats or []):
            t.set(tag, [_rational(v, 10000) for v in np.asarray(m, dtype=float).ravel()])
    if analog_balance is not None:
        t.set(Tag.AnalogBalance, [_rational(v) for v in np.asarray(analog_balance, float)])
    if as_shot_neutral is not None:
        n = np.asarray(as_shot_neutral, dtype=float)
        t.set(Tag.AsShotNeutral, [_rational(v) for v in n / n.max()])
    else:
        t.set((50729, Type.Rational), [_rational(v) for v in as_shot_white_xy])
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


def write_linear_tiff(path, rgb: np.ndarray) -> None:
    """Write linear camera RGB in [0, 1] as a 16-bit TIFF (linear for :func:`read_linear`)."""
    import tifffile

    data = np.clip(np.round(np.asarray(rgb) * 65535.0), 0, 65535).astype(np.uint16)
    tifffile.imwrite(str(path), data, photometric="rgb")
