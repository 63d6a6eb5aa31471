"""``crystalbox verify --visual``: run the visual suite and write its report (JSON, HTML, PNG)."""
from __future__ import annotations

import base64
import html
import io
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ..colour import srgb_encode_8bit
from ..errors import UserError


def _png_bytes(img: np.ndarray) -> bytes:
    from PIL import Image

    a = np.asarray(img, float)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    buf = io.BytesIO()
    Image.fromarray(srgb_encode_8bit(a)).save(buf, format="PNG")
    return buf.getvalue()


def _html(doc: dict, pngs: dict) -> str:
    rows = []
    for t in doc["tests"]:
        cls = {"pass": "pass", "FAIL": "fail"}.get(t["verdict"], "blocked")
        imgs = "".join(f'<figure><img src="data:image/png;base64,{base64.b64encode(pngs[n]).decode()}" '
                       f'alt="{html.escape(n)}"><figcaption>{html.escape(n)}</figcaption></figure>'
                       for n in t["images"])
        reason = t["details"].get("reason") if isinstance(t["details"], dict) else None
        rows.append(
            f'<tr class="{cls}"><td>{html.escape(t["id"])}</td><td>{html.escape(t["statement"])}</td>'
            f'<td><pre>{html.escape(json.dumps(t["measured"], indent=1)[:1500])}</pre></td>'
            f'<td><pre>{html.escape(json.dumps(t["expected"], indent=1)[:1500])}</pre></td>'
            f'<td>{html.escape(t["tolerance"])}</td><td><b>{html.escape(t["verdict"])}</b>'
            f'{"<br>" + html.escape(reason) if reason else ""}</td></tr>'
            + (f'<tr><td></td><td colspan="5">{imgs}</td></tr>' if imgs else ""))
    return ("<!doctype html><html><head><meta charset='utf-8'><title>crystalbox visual tests</title>"
            "<style>body{font-family:sans-serif;margin:1em}table{border-collapse:collapse}"
            "td{border:1px solid #ccc;padding:4px;vertical-align:top;font-size:13px}pre{margin:0;"
            "max-width:28em;white-space:pre-wrap}.pass td:last-child{background:#dfd}.fail td:last-child"
            "{background:#fdd}.blocked td:last-child{background:#eee}figure{display:inline-block;margin:4px}"
            "img{image-rendering:pixelated;max-width:256px}</style></head><body>"
            f"<h1>crystalbox visual tests</h1><p>crystalbox {html.escape(doc['crystalbox_version'])}, "
            f"{html.escape(doc['size'])} size, {doc['elapsed_s']:.1f} s: {doc['summary']}</p>"
            "<table><tr><th>test</th><th>statement</th><th>measured</th><th>expected</th><th>tolerance</th>"
            "<th>verdict</th></tr>" + "".join(rows) + "</table></body></html>\n")


def write_report(results, out_dir: Path, *, size: str, elapsed: float) -> dict:
    from .. import __version__

    out_dir.mkdir(parents=True, exist_ok=True)
    pngs = {}
    for r in results:
        for name, img in r.images.items():
            pngs[name] = _png_bytes(img)
    n_pass = sum(r.verdict == "pass" for r in results)
    n_fail = sum(r.verdict == "FAIL" for r in results)
    n_blk = sum(r.verdict == "blocked" for r in results)
    src = Path(__file__).resolve().parent
    from .. import colour
    from ..paths import sha256_files

    suite_sha = sha256_files(src / "visual.py", src / "visual_measure.py",
                             src / "../renderer/thinplate.py", Path(colour.__file__))
    from ..scenes.loader import load_scene

    scenes = {n: load_scene(n).sha256 for n in (
        "conoscopy_calcite", "conoscopy_biaxial", "conoscopy_biaxial_30", "conoscopy_calcite_tilted",
        "conoscopy_calcite_tilted_30", "conical_refraction", "conical_refraction_30")}
    doc = {"crystalbox_version": __version__, "suite_sha256": suite_sha[:16], "scenes_sha256": scenes,
           "size": size, "python": platform.python_version(), "elapsed_s": round(elapsed, 2),
           "passed": n_fail == 0, "complete": n_blk == 0,
           "summary": f"{n_pass} pass, {n_fail} fail, {n_blk} blocked",
           "tests": [r.as_dict() for r in results]}
    for name, data in pngs.items():
        _atomic_write(out_dir / f"{name}.png", data)
    _atomic_write(out_dir / "report.json", (json.dumps(doc, indent=2) + "\n").encode())
    _atomic_write(out_dir / "report.html", _html(doc, pngs).encode())
    return doc


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write the report: {exc.strerror}", file=str(path), field="--output") from None


def run_visual(args) -> int:
    from . import visual

    full = bool(getattr(args, "full", False))
    cfg = visual.Config.full() if full else visual.Config.ci()
    out_dir = Path(args.output or "visual-report")
    t0 = time.perf_counter()
    quiet = getattr(args, "quiet", False)
    results = visual.run(cfg, progress=None if quiet else (lambda m: print("  " + m, file=sys.stderr)))
    elapsed = time.perf_counter() - t0
    doc = write_report(results, out_dir, size="full" if full else "CI", elapsed=elapsed)
    w = max(len(r.id) for r in results)
    for r in results:
        extra = ""
        if r.verdict == "blocked":
            extra = "  (" + r.details.get("reason", "")[:110] + ")"
        print(f"{r.id.ljust(w)}  {r.verdict:7s}  {r.tolerance}{extra}")
    print(f"\n{doc['summary']} in {elapsed:.1f} s; report: {out_dir / 'report.html'}")
    return 1 if not doc["passed"] else 0
