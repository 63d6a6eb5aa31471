"""The site's computed images: reference renders, the Mitsuba export, the isotropic twin, photos.

A reference render is ``crystalbox render`` run as a user runs it (a subprocess), so the page's
command line is exactly what made the image. Each image is cached in the site folder with the
key of what made it (scene hash, settings, crystalbox version): a rebuild reuses it, and a
render that was refused is cached with its reason, shown on the page.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..errors import UserError
from .store import machine, utc_now

#: reference-render settings by camera kind: (quick, default)
SIZES = {"box": ({"resolution": "96x87", "spp": 8}, {"resolution": "240x218", "spp": 64}),
         "screen": ({"resolution": "48x48", "spp": 4}, {"resolution": "128x128", "spp": 64}),
         "conoscope": ({"resolution": "96x96"}, {"resolution": "256x256"})}


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def _camera_kind(scene) -> str:
    kind = getattr(scene.camera, "kind", "")
    return kind if kind in SIZES else "box"


def _last_error(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if "error:" in ln]
    return (lines[-1] if lines else stderr.strip()[-600:]).split("error:", 1)[-1].strip()


def reference_render(scene, scene_file: Path, out_dir: Path, *, quick: bool, stem: str | None = None,
                     progress=None) -> dict:
    """``crystalbox render`` of ``scene`` into ``out_dir``/``stem``.exr (cached; ``stem`` defaults to the
    scene's name): a record of the files, the command, the settings, the time and machine, or of the
    reason it was not rendered."""
    from .. import __version__

    stem = stem or scene.name

    out_dir.mkdir(parents=True, exist_ok=True)
    size = SIZES[_camera_kind(scene)][0 if quick else 1]
    args = [f"--{k}={v}" for k, v in size.items()]
    key = _key(scene.sha256, args, __version__)
    sidecar = out_dir / f"{stem}.site.json"
    exr = out_dir / f"{stem}.exr"
    if sidecar.is_file():
        rec = json.loads(sidecar.read_text())
        if rec.get("key") == key and (rec.get("refused") or exr.is_file()):
            rec["cached"] = True
            return rec
    from ..scenes.loader import resolve_scene_path

    # a bundled scene by its name, so the command runs as shown anywhere
    shown = scene.name if resolve_scene_path(scene.name).resolve() == scene_file.resolve() else scene_file.name
    cmd = ["crystalbox", "render", shown, "-o", exr.name, *args, "--quiet"]
    if progress:
        progress(f"rendering {scene.name} ({' '.join(args)})")
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "crystalbox", "render", str(scene_file), "-o", str(exr), *args,
                        "--quiet"], capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    rec = {"key": key, "command": " ".join(cmd), "settings": size, "computed_utc": utc_now(), "machine": machine(),
           "seconds": round(seconds, 2), "crystalbox_version": __version__, "scene_sha256": scene.sha256}
    if p.returncode != 0 or not exr.is_file():
        rec["refused"] = _last_error(p.stderr) or f"exit status {p.returncode}"
    else:
        rec.update({"exr": exr.name, "png": exr.with_suffix(".png").name, "json": exr.with_suffix(".json").name,
                    "stdout": p.stdout.strip()})
    sidecar.write_text(json.dumps(rec, indent=1))
    return rec


def mitsuba_export(scene, out_dir: Path) -> dict:
    """The scene as Mitsuba 3 XML (``crystalbox export-mitsuba``): files and warnings, or why not."""
    from ..scenes.mitsuba_export import to_mitsuba_xml

    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    xml = out_dir / f"{scene.name}.xml"
    try:
        warnings = to_mitsuba_xml(scene, xml)
    except UserError as exc:
        shutil.rmtree(out_dir)
        return {"refused": str(exc)}
    files = sorted(str(p.relative_to(out_dir)) for p in out_dir.rglob("*") if p.is_file())
    return {"xml": xml.name, "files": files, "warnings": list(warnings)}


def twin_comparison(out_dir: Path, *, quick: bool, compute: bool = True, progress=None) -> dict | None:
    """crystalbox's tracer and Mitsuba's own ``path`` integrator on the isotropic twin (cached).

    Mitsuba's dielectric has one index, so both render the twin at n(589.3 nm) with continuous
    wavelengths (dispersion off), as tests/renderer/test_parity_mitsuba.py does. The figure is
    the relative difference of the mean luminance; both are unbiased estimates of the same
    image, so it is within noise of 0 (the renderer test's global gate: 2 %). With ``compute`` False
    only a cached comparison is returned (None without one)."""
    from dataclasses import replace

    from .. import __version__
    from ..renderer import output
    from ..scenes.loader import load_scene

    res, spp = ((96, 87), 8) if quick else ((240, 218), 64)
    scene = load_scene("calcite_box_glass")
    key = _key(scene.sha256, res, spp, __version__)
    sidecar = out_dir / "twin.site.json"
    if sidecar.is_file():
        rec = json.loads(sidecar.read_text())
        if rec.get("key") == key and all((out_dir / rec[k]).is_file() for k in ("ours_png", "mitsuba_png")):
            rec["cached"] = True
            return rec
    if not compute:
        return None
    if progress:
        progress(f"the isotropic twin: crystalbox and Mitsuba path, {res[0]}x{res[1]}, {spp} spp")
    import drjit as dr

    from ..jit import mitsuba
    from ..renderer import spectral as sp
    from ..renderer.render import render
    from ..renderer.settings import settings_from_scene
    from ..renderer.world import build_mitsuba

    variant = "llvm_ad_spectral_polarized"
    mi = mitsuba(variant)
    # the scene's own settings at this resolution (settings_from_scene reads only what it is given)
    rs, settings, _, _ = settings_from_scene(scene, SimpleNamespace(resolution=res))
    settings = replace(settings, dispersion=False, spectral=sp.SpectralSettings(mode="continuous"), max_depth=12)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    ours, _meta = render(rs, settings, spp=spp, seed=3)
    t1 = time.perf_counter()
    msc, info = build_mitsuba(mi, rs, twin_path=True)
    sensor = mi.load_dict(rs.camera.mitsuba_sensor(mi, spp=spp))
    integ = mi.load_dict({"type": "path", "max_depth": settings.max_depth + 1, "rr_depth": 1000})
    ref = np.asarray(mi.render(msc, sensor=sensor, integrator=integ, seed=11, spp=spp), np.float64)
    dr.sync_thread()
    del info
    t2 = time.perf_counter()
    Y = np.array([0.2126, 0.7152, 0.0722])
    a, b = ours[..., :3] @ Y, ref[..., :3] @ Y
    rel_mean = float(a.mean() / b.mean() - 1)
    rel_rmse = float(np.sqrt(np.mean((a - b) ** 2)) / b.mean())
    output.write_png(out_dir / "twin_crystalbox.png", ours[..., :3])
    output.write_png(out_dir / "twin_mitsuba_path.png", ref[..., :3])
    output.write_exr(out_dir / "twin_mitsuba_path.exr", ref[..., :3].astype(np.float32), ("R", "G", "B"),
                     {"integrator": "path", "variant": variant, "spp": spp})
    rec = {"key": key, "resolution": list(res), "spp": spp, "variant": variant, "mitsuba_version": mi.__version__,
           "computed_utc": utc_now(), "machine": machine(), "seconds_crystalbox": round(t1 - t0, 2),
           "seconds_mitsuba": round(t2 - t1, 2), "relative_mean_luminance_difference": rel_mean,
           "relative_rmse_luminance": rel_rmse, "tolerance": 0.02, "passed": abs(rel_mean) <= 0.02,
           "ours_png": "twin_crystalbox.png", "mitsuba_png": "twin_mitsuba_path.png",
           "mitsuba_exr": "twin_mitsuba_path.exr", "scene_sha256": scene.sha256,
           "settings": "dispersion off (one index at 589.3 nm), continuous wavelengths, depth 12"}
    sidecar.write_text(json.dumps(rec, indent=1))
    return rec


def photo_previews(photos_dir: Path, out_dir: Path) -> list[dict]:
    """PNG previews of the RAW shots in ``photos_dir`` (a ``crystalbox demo`` folder or its ``photos/``,
    or ``simulate-photo`` output); a folder with ``truth.json`` holds *simulated* shots."""
    from ..calibrate.photo import read_linear
    from ..colour import srgb_encode_8bit

    if (photos_dir / "photos").is_dir():
        photos_dir = photos_dir / "photos"
    if not photos_dir.is_dir():
        raise UserError("the photos folder does not exist", file=str(photos_dir), field="--photos")
    shots = sorted(photos_dir.glob("*.dng"))
    if not shots:
        raise UserError("no RAW photos (*.dng) in this folder (give a 'crystalbox demo' output folder or "
                        "'crystalbox simulate-photo' output)", file=str(photos_dir), field="--photos")
    simulated = (photos_dir / "truth.json").is_file()
    out_dir.mkdir(parents=True, exist_ok=True)
    from PIL import Image

    out = []
    for shot in shots:
        ph = read_linear(shot, decode="superpixel")
        rgb = ph.rgb / max(float(np.percentile(ph.rgb, 99.5)), 1e-6)
        png = out_dir / f"{shot.stem}.png"
        Image.fromarray(srgb_encode_8bit(np.clip(rgb, 0, 1))).save(png)
        out.append({"name": shot.stem, "png": png.name, "simulated": simulated, "sha256": ph.sha256,
                    "size": list(ph.full_size)})
    return out
