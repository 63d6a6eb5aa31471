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
from .visual_figures import overlay_png


def _png_bytes(img: np.ndarray) -> bytes:
    from PIL import Image

    a = np.asarray(img, float)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    buf = io.BytesIO()
    Image.fromarray(srgb_encode_8bit(a)).save(buf, format="PNG")
    return buf.getvalue()


def fmt(x) -> str:
    """A number for people: 5 significant digits, scientific notation only when tiny or huge."""
    if x is None:
        return "—"
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if not np.isfinite(x):
            return str(x)
        if x == 0:
            return "0"
        if abs(x) < 1e-3 or abs(x) >= 1e6:
            return f"{x:.3e}"
        return f"{x:.5g}"
    if isinstance(x, (list, tuple)):
        return "(" + ", ".join(fmt(v) for v in x) + ")"
    return str(x)


def _rounded(x):
    """``x`` with every float at 6 significant digits (the report's JSON view; report.json keeps all)."""
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    if isinstance(x, float):
        return float(f"{x:.6g}")
    return x


def verdict_line(tests: list[dict]) -> str:
    """The report's first line: all pass, or which failed (and which were blocked)."""
    failed = [t["id"] for t in tests if t["verdict"] == "FAIL"]
    blocked = [t["id"] for t in tests if t["verdict"] == "blocked"]
    n = len(tests)
    if failed:
        line = f"FAIL: {len(failed)} of {n} visual tests fail: {', '.join(failed)}"
    else:
        line = f"all {n - len(blocked)} visual tests pass" if not blocked else \
            f"{n - len(blocked)} of {n} visual tests pass"
    if blocked:
        line += f"; blocked (not run): {', '.join(blocked)}"
    return line


def summary_rows(t: dict) -> list[dict]:
    """A test's figures (one row each), or one row of its verdict when it recorded none."""
    if t.get("figures"):
        return t["figures"]
    simple = all(not isinstance(v, (dict, list)) for v in (t["measured"], t["expected"]))
    return [{"figure": t["statement"], "measured": t["measured"] if simple else None,
             "expected": t["expected"] if simple else None, "tolerance": t["tolerance"], "unit": "",
             "verdict": t["verdict"]}]


def summary_text(tests: list[dict]) -> str:
    """The summary table as plain text (what the CLI prints)."""
    rows = [("test", "figure", "measured", "expected", "tolerance", "unit", "verdict")]
    for t in tests:
        for f in summary_rows(t):
            rows.append((t["id"], f["figure"], fmt(f["measured"]), fmt(f["expected"]), str(f["tolerance"]),
                         f["unit"], f["verdict"] or "reported"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _img_tag(data: bytes, alt: str, cls: str = "") -> str:
    return (f'<img class="{cls}" src="data:image/png;base64,{base64.b64encode(data).decode()}" '
            f'alt="{html.escape(alt)}">')


def _html(doc: dict, pngs: dict, overlays: dict) -> str:
    e = html.escape
    tests = doc["tests"]
    ok = doc["passed"]
    head = [f'<p class="verdict {"pass" if ok else "fail"}">{e(doc["verdict"])}</p>',
            "<h1>crystalbox visual tests</h1>",
            f"<p>crystalbox {e(doc['crystalbox_version'])}, {e(doc['size'])} size, {doc['elapsed_s']:.1f} s: "
            f"{e(doc['summary'])}. Solid lines: what the test measured; dashed: the expected value.</p>"]
    rows = []
    for t in tests:
        figs = summary_rows(t)
        for k, f in enumerate(figs):
            v = f["verdict"] or "reported"
            cls = {"pass": "pass", "FAIL": "fail"}.get(v, "blocked" if t["verdict"] == "blocked" else "note")
            first = (f'<td rowspan="{len(figs)}"><a href="#{e(t["id"])}">{e(t["id"])}</a></td>' if k == 0 else "")
            rows.append(f'<tr>{first}<td>{e(f["figure"])}</td><td class="num">{e(fmt(f["measured"]))}</td>'
                        f'<td class="num">{e(fmt(f["expected"]))}</td><td>{e(str(f["tolerance"]))}</td>'
                        f'<td>{e(f["unit"])}</td><td class="{cls}">{e(v)}</td></tr>')
    table = ("<table><tr><th>test</th><th>figure</th><th>measured</th><th>expected</th><th>tolerance</th>"
             "<th>unit</th><th>verdict</th></tr>" + "".join(rows) + "</table>")
    sections = []
    for t in tests:
        reason = t["details"].get("reason") if isinstance(t["details"], dict) else None
        ov = overlays.get(t["id"])
        imgs = "".join(f'<figure>{_img_tag(pngs[n], n, "raw")}<figcaption>{e(n)}</figcaption></figure>'
                       for n in t["images"])
        raw = json.dumps(_rounded({"measured": t["measured"], "expected": t["expected"],
                                   "details": t["details"]}), indent=1)
        sections.append(
            f'<section id="{e(t["id"])}"><h2>{e(t["id"])} <span class="{ "pass" if t["verdict"] == "pass" else "fail"}">'
            f'{e(t["verdict"])}</span></h2><p>{e(t["statement"])} (paper §{e(t["section"])}; tolerance: '
            f'{e(t["tolerance"])}; {t["seconds"]:.1f} s)</p>'
            + (f"<p><b>{e(reason)}</b></p>" if reason else "")
            + (f'<figure>{_img_tag(ov, t["id"] + " overlay", "overlay")}</figure>' if ov else "")
            + (f"<div>{imgs}</div>" if imgs else "")
            + f"<details><summary>all recorded numbers</summary><pre>{e(raw[:20000])}</pre></details></section>")
    style = ("body{font-family:sans-serif;margin:1em;max-width:1100px}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:3px 6px;vertical-align:top;font-size:13px}"
             "td.num{text-align:right;font-family:monospace}.pass{background:#dfd}.fail{background:#fdd}"
             ".blocked,.note{background:#eee}.verdict{font-size:1.3em;font-weight:bold;padding:6px}"
             "figure{display:inline-block;margin:4px}img.raw{image-rendering:pixelated;width:192px}"
             "img.overlay{max-width:100%}pre{white-space:pre-wrap;font-size:11px}")
    return ("<!doctype html><html><head><meta charset='utf-8'><title>crystalbox visual tests</title>"
            f"<style>{style}</style></head><body>" + "".join(head) + table + "".join(sections)
            + "</body></html>\n")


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
    from .hashes import visual_suite_sha256

    from ..scenes.loader import load_scene

    scenes = {n: load_scene(n).sha256 for n in (
        "conoscopy_calcite", "conoscopy_biaxial", "conoscopy_biaxial_30", "conoscopy_calcite_tilted",
        "conoscopy_calcite_tilted_30", "conical_refraction", "conical_refraction_30")}
    tests = [r.as_dict() for r in results]
    doc = {"verdict": verdict_line(tests), "crystalbox_version": __version__, "suite_sha256": visual_suite_sha256(),
           "scenes_sha256": scenes, "size": size, "python": platform.python_version(),
           "elapsed_s": round(elapsed, 2), "passed": n_fail == 0, "complete": n_blk == 0,
           "summary": f"{n_pass} pass, {n_fail} fail, {n_blk} blocked", "tests": tests}
    images = {name: img for r in results for name, img in r.images.items()}
    overlays = {}
    for t in tests:
        try:
            png = overlay_png(t, images, tests)
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            # a drawing that cannot be made must not cost the measured report
            print(f"  report: no overlay for {t['id']}: {type(exc).__name__}: {exc}", file=sys.stderr)
            png = None
        if png is not None:
            overlays[t["id"]] = png
            t["overlay"] = f"{t['id']}.overlay.png"
    for name, data in pngs.items():
        _atomic_write(out_dir / f"{name}.png", data)
    for tid, data in overlays.items():
        _atomic_write(out_dir / f"{tid}.overlay.png", data)
    _atomic_write(out_dir / "report.json", (json.dumps(doc, indent=2) + "\n").encode())
    _atomic_write(out_dir / "report.html", _html(doc, pngs, overlays).encode())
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
    quick = bool(getattr(args, "quick", False))
    if full and quick:
        raise UserError("choose one size: --quick or --full", field="--quick")
    cfg = visual.Config.full() if full else visual.Config.quick() if quick else visual.Config.ci()
    size = "full" if full else "quick" if quick else "CI"
    out_dir = Path(args.output or "visual-report")
    t0 = time.perf_counter()
    quiet = getattr(args, "quiet", False)
    from ..distributed import optional as dask_client

    with dask_client(getattr(args, "dask", None)) as client:
        results = visual.run(cfg, progress=None if quiet else (lambda m: print("  " + m, file=sys.stderr,
                                                                                 flush=True)),
                             client=client)
    elapsed = time.perf_counter() - t0
    doc = write_report(results, out_dir, size=size, elapsed=elapsed)
    print(doc["verdict"])
    print(summary_text(doc["tests"]))
    for t in doc["tests"]:
        if t["verdict"] == "blocked":
            print(f"  {t['id']} blocked: {t['details'].get('reason', '')[:110]}")
    print(f"\n{doc['summary']} in {elapsed:.1f} s ({size} size); report: {out_dir / 'report.html'}")
    return 1 if not doc["passed"] else 0
