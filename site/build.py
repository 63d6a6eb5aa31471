"""``crystalbox site build``: the test collection as a static site (docs/site.md).

The site lists every test (the numerical suite, the visual tests, the box scenes, the store's
contributed tests) with its inputs and expectations, and every algorithm's results from the
results store in one matrix. The bundled model's results are read from the store, or computed
(``crystalbox verify`` and ``verify --visual`` as subprocesses) and recorded there, so a rebuild
reads them. Reference images are cached in the site folder (see :mod:`.renders`).
"""
from __future__ import annotations

import fnmatch
import hashlib
import inspect
import json
import math
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import UserError
from . import catalogue as C
from . import pages as P
from . import renders as R
from .contribute import add_results
from .records import case_set_lines
from .store import Store, machine, utc_now

BUNDLED = "crystalbox"
#: the file that marks a folder as a site ``site build`` wrote (and may write again)
MARKER = ".crystalbox-site.json"
QUICK_CASES = 200
_DOCS = Path(__file__).resolve().parent.parent / "docs"


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", s)


def _doc_text(name: str) -> str | None:
    p = _DOCS / name
    return p.read_text(encoding="utf-8") if p.is_file() else None


def _run(cmd: list[str], what: str, progress) -> subprocess.CompletedProcess:
    if progress:
        progress(f"computing {what}: crystalbox {' '.join(cmd)}")
    p = subprocess.run([sys.executable, "-m", "crystalbox", *cmd], capture_output=True, text=True)
    if p.returncode not in (0, 1):
        raise UserError(f"computing {what} failed (exit status {p.returncode}): "
                        f"{R._last_error(p.stderr)}", field="site build")
    return p


#: other implementations served over the protocol (verify/adapters, docs/verify.md): name, module,
#: the precision tier they are judged at (Mitsuba's Python variants are single precision)
ADAPTERS = {"mitsuba-fresnel": ("crystalbox.verify.adapters.mitsuba_fresnel", "float32"),
            "pyelli": ("crystalbox.verify.adapters.pyelli", "float64")}


def bundled_results(store: Store, out: Path, *, quick: bool, run: bool, adapters=(), progress=None) -> None:
    """Make sure the store holds the bundled model's numerical and visual results of this version, and
    the adapters' numerical results (under the name and version each reports)."""
    from .. import __version__

    work = out / "_work"
    cases = str(QUICK_CASES if quick else 5000)
    for name in adapters:
        if not run or store.has_algorithm(name):
            continue
        module, precision = ADAPTERS[name]
        work.mkdir(parents=True, exist_ok=True)
        rec = work / f"{name}.json"
        _run(["verify", "--model", f"{shlex.quote(sys.executable)} -m {module}", "--precision", precision, "--cases", cases,
              "--json", str(rec), "--quiet"], f"the numerical suite through the {name} adapter", progress)
        info = json.loads(rec.read_text()).get("model_info") or {}
        add_results(store, rec, name, str(info.get("version") or "unknown"))
    if not store.has_run(BUNDLED, __version__, "numerical") and run:
        work.mkdir(parents=True, exist_ok=True)
        rec = work / "numerical.json"
        _run(["verify", "--cases", cases, "--json", str(rec), "--quiet"],
             "the numerical suite", progress)
        add_results(store, rec, BUNDLED, __version__)
    if not store.has_run(BUNDLED, __version__, "visual") and run:
        vis = out / "visual-report"
        _run(["verify", "--visual", *(["--quick"] if quick else []), "-o", str(vis), "--quiet"],
             "the visual tests", progress)
        add_results(store, vis / "report.json", BUNDLED, __version__)
    shutil.rmtree(work, ignore_errors=True)


# ----------------------------------------------------------------------------- numerical inputs

def _medium(m) -> str:
    if not isinstance(m, dict):
        return "?"
    t = m.get("type")
    if t == "isotropic":
        return f"isotropic n={m.get('n'):g}"
    if t == "uniaxial":
        return f"uniaxial n_o={m.get('n_o'):g} n_e={m.get('n_e'):g}"
    if t == "biaxial":
        return "biaxial n=(" + ", ".join(f"{x:g}" for x in m.get("n", [])) + ")"
    return str(t)


def inputs_summary(lines: list[str]) -> str:
    reqs = [json.loads(s) for s in lines]
    pairs, wls, angles = {}, set(), []
    for r in reqs:
        media = r.get("media") or {}
        key = f"{_medium(media.get('incident'))} → {_medium(media.get('transmitted'))}"
        pairs[key] = pairs.get(key, 0) + 1
        if isinstance(r.get("wavelength_nm"), (int, float)):
            wls.add(float(r["wavelength_nm"]))
        k, n = (r.get("incident") or {}).get("wave_normal"), r.get("normal")
        if k is not None and n is not None:
            k, n = np.asarray(k, float), np.asarray(n, float)
            c = abs(float(k @ n)) / (np.linalg.norm(k) * np.linalg.norm(n))
            angles.append(math.degrees(math.acos(min(1.0, c))))
    top = sorted(pairs.items(), key=lambda kv: -kv[1])
    media = "".join(f"<li>{P.e(k)}: {v}</li>" for k, v in top[:10])
    if len(top) > 10:
        media += f"<li>and {len(top) - 10} other media pairs</li>"
    wl = ", ".join(f"{w:g}" for w in sorted(wls)[:8]) + (" ..." if len(wls) > 8 else "")
    ang = f"{min(angles):.4g}° to {max(angles):.4g}°" if angles else "—"
    return (f"<p>{len(reqs)} requests (plane waves on one interface, docs/interface-protocol.md). "
            f"Wavelengths (nm): {P.e(wl)}. Angles of incidence: {ang}.</p><p>Media (incident → transmitted):</p>"
            f"<ul>{media}</ul>")


def errata_rows() -> list[dict]:
    text = _doc_text("errata.md") or ""
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0] not in ("Paper", "---") and not cells[0].startswith("-"):
            rows.append({"where": cells[0], "printed": cells[1], "physics": cells[2],
                         "tests": re.findall(r"`([a-z0-9_.*]+)`", cells[3])})
    return rows


def _expectations(check) -> str:
    mod = sys.modules.get(check.measure.__module__)
    doc = inspect.getdoc(mod) or ""
    fn = inspect.getdoc(check.measure) or ""
    return doc + ("\n\nThis check: " + fn if fn else "")


def write_case_sets(out: Path, cases: int, seed: int) -> dict:
    from ..verify import numerical
    from .records import case_set_hashes

    suite_hash = case_set_hashes(cases, seed)

    d = out / "cases"
    d.mkdir(parents=True, exist_ok=True)
    sets = {}
    for k, cs in enumerate(numerical.CASE_SETS):
        lines = list(case_set_lines(k, cases, seed))
        text = "\n".join(lines) + "\n"
        (d / f"{cs.name}.jsonl").write_text(text)
        sha = hashlib.sha256(text.encode()).hexdigest()
        note = (" Its second stage (the exit through the parallel face) is built from the model's first "
                "answers, so only the first stage is in the file." if cs.follow_up else "")
        sets[cs.name] = {
            "inputs_html": inputs_summary(lines),
            "links_html": (f"<a href='cases/{cs.name}.jsonl' download>cases/{cs.name}.jsonl</a>: the suite's own "
                           f"requests of case set <code>{cs.name}</code>, one JSON line each, as "
                           f"<code>crystalbox verify</code> sends them (seed {seed}, {cases} random energy "
                           f"cases).{note} Serve them to your model: <code>your_model &lt; cases/{cs.name}.jsonl"
                           "</code>."),
            "provenance": [f"case set <code>{cs.name}</code>: case_set_sha256 {suite_hash[cs.name]} (as "
                           f"<code>crystalbox verify --json</code> records it), file sha256 {sha[:16]} "
                           f"({len(lines)} requests, seed {seed})"],
            "sha256": suite_hash[cs.name]}
    return sets


# ----------------------------------------------------------------------------- the build

def _algorithms(store: Store):
    runs = store.runs()
    by_key: dict = {}
    for r in runs:
        key = f"{r['algorithm']}@{r['version']}"
        a = by_key.setdefault(key, {"key": key, "label": f"{r['algorithm']} {r['version']}", "runs": [],
                                    "href": f"run-{_slug(key)}.html"})
        a["runs"].append(r)
    for a in by_key.values():
        kinds = ", ".join(sorted({r["kind"] for r in a["runs"]}))
        docs = [json.loads(r["document"]) for r in a["runs"]]
        models = sorted({d.get("model") or "" for d in docs} - {""})
        tiers = sorted({(d.get("settings") or {}).get("precision") or "" for d in docs} - {""})
        a["note"] = f"{kinds} results" + (f", model {', '.join(models)}" if models else "") + \
            (f", judged at the {', '.join(tiers)} precision tier" if tiers else "") + \
            f"; added {a['runs'][0]['added_utc']} on {a['runs'][0]['added_on']}"
    cells = {}
    for row in store.results():
        key = f"{row['algorithm']}@{row['version']}"
        cells[(key, row["test_id"])] = {"status": row["status"], "figure_text": row["figure_text"],
                                        "record": json.loads(row["record"]),
                                        "href": f"run-{_slug(key)}.html#{row['test_id']}"}
    return list(by_key.values()), cells


def _run_page(a: dict, site: dict, out: Path) -> None:
    parts = []
    for r in a["runs"]:
        doc = json.loads(r["document"])
        # one file per run: a second run of the same kind (other tests) carries its run id
        first = next(x for x in a["runs"] if x["kind"] == r["kind"])
        rec_name = f"records/{_slug(a['key'])}-{r['kind']}" + ("" if first is r else f"-{r['id']}") + ".json"
        (out / rec_name).write_text(json.dumps(doc, indent=1))
        meta = {k: v for k, v in doc.items() if k != "tests"}
        parts.append(f"<h2>{P.e(r['kind'])} run</h2>" + P._table([
            ("added", f"{P.e(r['added_utc'])} on {P.e(r['added_on'])}"), ("from file", P.e(r["source_file"])),
            ("file sha256", P.e(r["source_sha256"][:16])), ("suite sha256", P.e(r["suite_sha256"] or "—")),
            ("case set sha256", P.e(r["case_set_sha256"] or "—")),
            ("crystalbox version of the run", P.e(str(r["crystalbox_version"]))),
            ("record", f"<a href='{rec_name}' download>{rec_name}</a>")])
            + f"<pre>{P.e(json.dumps(meta, indent=1)[:6000])}</pre>")
        for t in doc["tests"]:
            c = site["cells"].get((a["key"], t["id"]))
            st = c["status"] if c else "?"
            parts.append(f"<h3 id='{P.e(t['id'])}'>{P.e(t['id'])}: <span class='{P.STATUS_CLASS.get(st, '')}'>"
                         f"{P.e(st)}</span></h3><pre>{P.e(json.dumps(t, indent=1)[:6000])}</pre>")
    page = P.layout(f"results of {a['label']}", "".join(parts), [], site)
    (out / a["href"]).write_text(page)


def _scene_section(name: str, scene, scene_file: Path, out: Path, *, quick: bool, render: bool, progress) -> dict:
    d = out / "scenes" / name
    d.mkdir(parents=True, exist_ok=True)
    toml = d / f"{name}.toml"
    text = scene_file.read_text(encoding="utf-8")
    toml.write_text(text)
    xml = R.mitsuba_export(scene, d / "mitsuba")
    if xml.get("refused"):
        xml_html = f"<p>This scene cannot be exported to Mitsuba 3: {P.e(xml['refused'])}</p>"
    else:
        files = "".join(f"<li><a href='scenes/{name}/mitsuba/{P.e(f)}' download>{P.e(f)}</a></li>" for f in xml["files"])
        warn = "".join(f"<li>{P.e(w)}</li>" for w in xml["warnings"])
        xml_html = (f"<p><a href='scenes/{name}/mitsuba/{xml['xml']}'>{xml['xml']}</a> "
                    "(<code>crystalbox export-mitsuba</code>; the XML names its meshes and textures relative to "
                    f"itself: keep the folder together)</p><ul>{files}</ul>"
                    + (f"<p>What the export approximates:</p><ul>{warn}</ul>" if warn else ""))
    ref_png = None
    if render:
        rec = R.reference_render(scene, scene_file, out / "renders", quick=quick, stem=name, progress=progress)
    else:
        rec = {"refused": "not rendered in this build (excluded by --only)"}
    if rec.get("refused"):
        img_html = f"<p>No reference image: {P.e(rec['refused'])}</p>"
        prov = [f"scene <code>{name}</code> sha256 {scene.sha256[:16]}"]
    else:
        ref_png = (out / "renders" / rec["png"]).read_bytes()
        img_html = (f"<figure><img src='renders/{rec['png']}' alt='reference render of {name}'>"
                    f"<figcaption>{name}: reference render</figcaption></figure>"
                    f"<p>Files: <a href='renders/{rec['exr']}' download>{rec['exr']}</a> (linear OpenEXR: R, G, B and "
                    f"the Stokes channels), <a href='renders/{rec['png']}' download>{rec['png']}</a> (sRGB preview), "
                    f"<a href='renders/{rec['json']}' download>{rec['json']}</a> (the render's record).</p>"
                    f"<p>Made by <code>{P.e(rec['command'])}</code> in {rec['seconds']:.1f} s on "
                    f"{P.e(rec['machine'])} at {P.e(rec['computed_utc'])}"
                    + (" (reduced size: --quick)" if quick else "") + ".</p>")
        prov = [f"scene <code>{name}</code> sha256 {scene.sha256[:16]}; reference image computed "
                f"{P.e(rec['computed_utc'])} on {P.e(rec['machine'])} by <code>{P.e(rec['command'])}</code> "
                f"({rec['seconds']:.1f} s)"]
    html = (f"<h2>Scene <code>{P.e(scene.name)}</code></h2><p>{P.e(scene.description)}</p>"
            f"<p><a href='scenes/{name}/{name}.toml' download>{name}.toml</a> (sha256 {scene.sha256[:16]}; the "
            "format: <a href='format.html'>scene format reference</a>)</p>"
            f"<details><summary>the scene file</summary><pre>{P.e(text)}</pre></details>"
            f"<h3>Mitsuba 3 export</h3>{xml_html}<h3>Reference image</h3>{img_html}")
    return {"html": html, "provenance": prov, "ref_png": ref_png}


def build_site(out: Path, store: Store, *, quick: bool, run: bool = True, photos: Path | None = None,
               only: list[str] | None = None, adapters=tuple(ADAPTERS), progress=None) -> dict:
    from .. import __version__
    from ..scenes.loader import load_scene, resolve_scene_path

    t0 = time.perf_counter()
    if out.exists() and not out.is_dir():
        raise UserError("exists and is not a folder", file=str(out), field="--output")
    marker = out / MARKER
    if out.is_dir() and any(out.iterdir()) and not marker.is_file():
        raise UserError(f"the folder holds files and is not a site crystalbox built (no {MARKER}): give a new or "
                        "empty folder, or one an earlier 'site build' wrote", file=str(out), field="--output")
    if photos is not None and not photos.is_dir():
        raise UserError("the photos folder does not exist", file=str(photos), field="--photos")
    if run and not store.path.parent.is_dir():
        raise UserError("the store's folder does not exist", file=str(store.path.parent), field="--store")
    con = store.read()  # a store that is not one is refused before anything is written
    if con is not None:
        con.close()
    out.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps({"crystalbox_version": __version__, "built_utc": utc_now()}) + "\n")
    for sub in ("assets", "records", "cases"):
        (out / sub).mkdir(exist_ok=True)
    for f in ("site.css", "site.js"):
        shutil.copyfile(Path(__file__).resolve().parent / "static" / f, out / "assets" / f)
    photo_list = R.photo_previews(photos, out / "photos") if photos is not None else []
    bundled_results(store, out, quick=quick, run=run, adapters=adapters, progress=progress)
    algos, cells = _algorithms(store)
    site = {"algorithms": algos, "cells": cells, "tests": [],
            "intro": "The numerical and visual tests of Debelov & Kozlov's paper on verifying crystal rendering, "
                     "with everything needed to reproduce each: inputs, expected values and tolerances, scene "
                     "files and their Mitsuba export, reference images, and the results of every algorithm "
                     "recorded so far.",
            "provenance": [f"crystalbox {P.e(__version__)}; site built {utc_now()} on {P.e(machine())}"
                           + (" at reduced size (--quick)" if quick else "")]}

    # the twin: Mitsuba's own path integrator as a second algorithm
    want = (lambda tid: only is None or any(fnmatch.fnmatchcase(tid, p) for p in only))
    twin = R.twin_comparison(out / "renders", quick=quick, compute=want("box.glass_twin"), progress=progress)
    if twin is not None:
        key = f"mitsuba-path@{twin['mitsuba_version']}"
        site["algorithms"].append({"key": key, "label": f"Mitsuba path {twin['mitsuba_version']}",
                                   "note": "Mitsuba 3's own path integrator on the isotropic twin (dispersion off)",
                                   "href": "v-box.glass_twin.html", "runs": []})
        rel = twin["relative_mean_luminance_difference"]
        cells[(key, "box.glass_twin")] = {"status": "pass" if twin["passed"] else "fail",
                                          "figure_text": f"{100 * rel:+.2f} % mean luminance vs crystalbox",
                                          "record": twin, "href": "v-box.glass_twin.html#twin"}
        (out / "records" / "mitsuba-path-twin.json").write_text(json.dumps(twin, indent=1))

    bundled_num = next((r for r in store.runs() if r["algorithm"] == BUNDLED and r["version"] == __version__
                        and r["kind"] == "numerical"), None)
    settings = json.loads(bundled_num["document"]).get("settings", {}) if bundled_num else {}
    cases, seed = int(settings.get("cases", QUICK_CASES if quick else 5000)), int(settings.get("seed", 20260114))
    sets = write_case_sets(out, cases, seed)
    erratum = errata_rows()
    all_sets_html = ("<p>Checked on every answer of every case set: " + ", ".join(
        f"<a href='cases/{n}.jsonl' download>{n}.jsonl</a>" for n in sets) + ".</p>")

    for ch, set_name, _k in C.numerical_tests():
        cs = sets.get(set_name) or {"inputs_html": "<p>Every answer of every case set.</p>",
                                    "links_html": all_sets_html,
                                    "provenance": ["case sets sha256 " + ", ".join(
                                        f"{n} {s['sha256'][:12]}" for n, s in sets.items())]}
        t = {"id": ch.id, "kind": "numerical", "section": ch.section, "effect": C.CASE_SET_EFFECT.get(set_name, set_name),
             "summary": ch.statement, "page": P.page_name("numerical", ch.id), "check": ch, "case_set": cs,
             "expectations": _expectations(ch),
             "erratum_rows": [r for r in erratum if any(fnmatch.fnmatchcase(ch.id, p) for p in r["tests"])]}
        site["tests"].append(t)

    bundled_vis = {row["test_id"]: json.loads(row["record"]) for row in store.results()
                   if row["algorithm"] == BUNDLED and row["version"] == __version__}
    scene_cache: dict = {}
    for vt in C.VISUAL:
        rec = bundled_vis.get(vt.id) or {}
        scenes = []
        for name in vt.scenes:
            if name not in scene_cache:
                sc = load_scene(name)
                scene_cache[name] = _scene_section(name, sc, resolve_scene_path(name), out, quick=quick,
                                                   render=want(vt.id) or any(want(v.id) for v in C.VISUAL
                                                                             if name in v.scenes),
                                                   progress=progress)
            scenes.append(scene_cache[name])
        t = {"id": vt.id, "kind": "visual", "section": vt.section, "effect": vt.effect, "summary": vt.measured,
             "statement": rec.get("statement", ""), "page": P.page_name("visual", vt.id), "scenes": scenes,
             "provenance": [p for s in scenes for p in s["provenance"]]}
        figs = rec.get("figures") or []
        if figs:
            t["figures_html"] = ("<p>The bundled model (crystalbox " + P.e(__version__) + "), from "
                                 "<code>crystalbox verify --visual</code>:</p>" + P.figures_table(figs))
        imgs = _report_images(out, rec)
        extra = imgs
        ref = next((s["ref_png"] for s in scenes if s["ref_png"]), None)
        ref_name = next((f"{s_name}" for s_name, s in zip(vt.scenes, scenes) if s["ref_png"]), "")
        if vt.id == "box.glass_twin" and twin is not None:
            extra += _twin_html(twin)
            t["figures_html"] = P.figures_table([
                {"figure": "mean luminance, Mitsuba path vs crystalbox (relative)",
                 "measured": twin["relative_mean_luminance_difference"], "expected": 0.0, "tolerance": "±0.02",
                 "unit": "", "verdict": "pass" if twin["passed"] else "FAIL"},
                {"figure": "luminance RMSE / mean (noise of both at this spp)", "measured":
                 twin["relative_rmse_luminance"], "expected": None, "tolerance": "reported", "unit": "",
                 "verdict": None}])
            t["provenance"].append(f"twin images computed {P.e(twin['computed_utc'])} on {P.e(twin['machine'])} "
                                   f"({twin['resolution'][0]}x{twin['resolution'][1]}, {twin['spp']} spp; "
                                   f"Mitsuba {P.e(twin['mitsuba_version'])} {P.e(twin['variant'])})")
            if ref is None:
                ref, ref_name = (out / "renders" / twin["ours_png"]).read_bytes(), "crystalbox twin render"
        if vt.id == "box.calcite":
            extra += _photos_html(photo_list)
        if ref is None and imgs:
            first = next(iter(rec.get("images") or []), None)
            p = out / "visual-report" / f"{first}.png" if first else None
            if p is not None and p.is_file():
                ref, ref_name = p.read_bytes(), f"{first}.png (verify --visual)"
        t["extra_html"] = extra
        t["drop_ref"] = (ref, ref_name) if ref else None
        site["tests"].append(t)

    for ct in store.contributed_tests():
        site["tests"].append(_contributed(ct, out, quick=quick, render=want(ct["id"]), progress=progress))

    # pages
    for t in site["tests"]:
        if "html" in t:
            html = P.layout(f"{t['id']} (contributed {t['kind']} test, §{t['section']})", t["html"], t["provenance"],
                            site)
        else:
            html = P.numerical_page(t, site) if t["kind"] == "numerical" else P.visual_page(t, site)
        (out / t["page"]).write_text(html)
    for a in site["algorithms"]:
        if a["runs"]:
            _run_page(a, site, out)
    (out / "index.html").write_text(P.index_page(site))
    _doc_pages(out, site)
    return {"pages": len(site["tests"]) + 5, "tests": len(site["tests"]), "seconds": time.perf_counter() - t0,
            "algorithms": [a["label"] for a in site["algorithms"]]}


def _report_images(out: Path, rec: dict) -> str:
    """The images ``verify --visual`` measured (kept in the site's visual-report/ when it ran here)."""
    names = list(rec.get("images") or []) + ([rec["overlay"][:-4]] if rec.get("overlay") else [])
    figs = [f"<figure><img src='visual-report/{P.e(n)}.png' alt='{P.e(n)}'"
            f"{' class=wide' if n.endswith('.overlay') else ''}><figcaption>{P.e(n)}</figcaption></figure>"
            for n in names if (out / "visual-report" / f"{n}.png").is_file()]
    if not figs:
        return ""
    return ("<h2>What the test measured</h2><p>Images of <code>crystalbox verify --visual</code> (its "
            "<a href='visual-report/report.html'>report</a>):</p>" + "".join(figs))


def _twin_html(twin: dict) -> str:
    return (f"<h2 id='twin'>crystalbox and Mitsuba's path integrator</h2><p>Both render the twin "
            f"({P.e(twin['settings'])}) at {twin['resolution'][0]}x{twin['resolution'][1]}, {twin['spp']} spp. "
            "Both estimate the same image without bias, so the mean luminance agrees up to noise.</p>"
            f"<figure><img src='renders/{twin['ours_png']}' alt='crystalbox'><figcaption>crystalbox "
            f"({twin['seconds_crystalbox']:.1f} s)</figcaption></figure><figure><img src='renders/"
            f"{twin['mitsuba_png']}' alt='Mitsuba path'><figcaption>Mitsuba {P.e(twin['mitsuba_version'])} path "
            f"({twin['seconds_mitsuba']:.1f} s)</figcaption></figure><p><a href='renders/{twin['mitsuba_exr']}' "
            f"download>{twin['mitsuba_exr']}</a>, <a href='records/mitsuba-path-twin.json' download>the record</a>.</p>")


def _photos_html(photos: list[dict]) -> str:
    if not photos:
        return ("<h2>Photos</h2><p>No photo in this build. <code>crystalbox demo</code> makes simulated shots of "
                "this scene; build with <code>--photos crystalbox-demo</code> to show them.</p>")
    figs = []
    for p in photos:
        label = ("<span class='simulated'>SIMULATED</span> not a photograph: rendered by crystalbox's photo "
                 "simulator with known truth" if p["simulated"] else "photograph")
        figs.append(f"<figure><img src='photos/{P.e(p['png'])}' alt='{P.e(p['name'])}'><figcaption>{label}: "
                    f"{P.e(p['name'])} (RAW {p['size'][0]}x{p['size'][1]}, sha256 {p['sha256'][:12]})"
                    "</figcaption></figure>")
    return "<h2>Photos</h2>" + "".join(figs)


def _contributed(ct: dict, out: Path, *, quick: bool, render: bool, progress) -> dict:
    exp = json.loads(ct["expected"])
    page = P.page_name(ct["kind"], ct["id"])
    d = out / "contributed"
    d.mkdir(exist_ok=True)
    ext = "toml" if ct["kind"] == "visual" else "jsonl"
    src = d / f"{ct['id']}.{ext}"
    src.write_text(ct["source_text"])
    (d / f"{ct['id']}.expected.json").write_text(json.dumps(exp, indent=1))
    body = (f"<p><b>Statement.</b> {P.e(ct['statement'])}</p><p>Contributed {P.e(ct['added_utc'])}. "
            f"Files: <a href='contributed/{src.name}' download>{src.name}</a>, "
            f"<a href='contributed/{ct['id']}.expected.json' download>{ct['id']}.expected.json</a>.</p>")
    if ct["kind"] == "visual":
        body += "<h2>Expected figures</h2>" + P.figures_table(exp["figures"])
    else:
        body += "<h2>Expected invariants</h2><pre>" + P.e(json.dumps(exp["expect"], indent=1)) + "</pre>"
        body += "<h2>Inputs</h2>" + inputs_summary([s for s in ct["source_text"].splitlines() if s.strip()])
    body += f"<details><summary>the {ext} file</summary><pre>{P.e(ct['source_text'])}</pre></details>"
    prov = [f"contributed test sha256 {ct['sha256'][:16]}"]
    if ct["kind"] == "visual":
        from ..scenes.loader import load_scene

        try:
            scene = load_scene(src)
        except UserError as exc:
            # the scene names files that were not contributed with it
            body += f"<p>The scene does not load on its own here, so it has no export or reference image: {P.e(str(exc))}</p>"
        else:
            sec = _scene_section(ct["id"], scene, src, out, quick=quick, render=render, progress=progress)
            body += sec["html"] + (P.drop_box(sec["ref_png"], scene.name) if sec["ref_png"] else "")
            prov += sec["provenance"]
    return {"id": ct["id"], "kind": ct["kind"], "section": ct["section"], "effect": ct["effect"],
            "summary": ct["statement"], "page": page, "html": body, "provenance": prov}


def _doc_pages(out: Path, site: dict) -> None:
    for page, name, title, intro in (
            ("format.html", "scene-format.md", "The scene format (version 1)",
             "The format of the scene files (TOML), copied from docs/scene-format.md; its schema is "
             "scenes/schema.py."),
            ("errata.html", "errata.md", "Where the paper is wrong", "Copied from docs/errata.md."),
            ("contributing.html", "site.md", "Contributing results and tests",
             "Copied from docs/site.md: how to add your algorithm's results and new tests.")):
        text = _doc_text(name)
        if text is None:
            text = f"docs/{name} is not installed with this copy of crystalbox; read it in the repository."
        else:
            (out / name).write_text(text)
        (out / page).write_text(P.text_page(title, text, P.e(intro), site, download=name if (out / name).is_file()
                                            else None))
