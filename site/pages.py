"""The site's HTML: one layout for every page, the index with its matrix, and the test pages.

Every page is a flat file in the site's root, so links are plain file names and the site opens
from disk (``file://``). The style sheet and the script are the site's own files
(``assets/``); nothing is fetched from a network.
"""
from __future__ import annotations

import base64
import html
import json

e = html.escape

STATUS_CLASS = {"pass": "pass", "fail": "fail", "unsupported": "unsupported", "blocked": "blocked",
                "not run": "notrun"}


def section_group(section: str) -> str:
    """The paper section a test's section string starts with ("3.2 st.1" -> "3.2"): the index's filter."""
    import re

    m = re.match(r"\d+(\.\d+)?", section)
    return m.group(0) if m else section


def page_name(kind: str, test_id: str) -> str:
    return f"{'n' if kind == 'numerical' else 'v'}-{test_id}.html"


def layout(title: str, body: str, provenance: list[str], site: dict) -> str:
    prov = "".join(f"<li>{p}</li>" for p in provenance + site["provenance"])
    return ("<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            "<link rel='icon' href='data:,'>"
            f"<title>{e(title)} · crystalbox tests</title><link rel='stylesheet' href='assets/site.css'>"
            "<script src='assets/site.js'></script></head><body>"
            "<header><nav><a href='index.html'>all tests</a><a href='format.html'>scene format</a>"
            "<a href='errata.html'>errata</a><a href='contributing.html'>contributing</a></nav></header>"
            f"<h1>{e(title)}</h1>{body}<footer><h3>Provenance</h3><ul>{prov}</ul></footer></body></html>\n")


def status_cell(cell: dict | None) -> str:
    if cell is None:
        return "<td class='notrun'>—</td>"
    cls = STATUS_CLASS.get(cell["status"], "notrun")
    return (f"<td class='{cls}'><a href='{e(cell['href'])}'>{e(cell['status'])}</a>"
            f"<br><span class='num'>{e(cell['figure_text'])}</span></td>")


def index_page(site: dict) -> str:
    tests, algos = site["tests"], site["algorithms"]
    sections = sorted({section_group(t["section"]) for t in tests}, key=lambda s: [(0, int(x), "") if x.isdigit() else (1, 0, x)
                                                                      for x in s.split(".")])
    effects = sorted({t["effect"] for t in tests})
    statuses = ["pass", "fail", "unsupported", "blocked", "not run"]

    def select(id_, label, values):
        opts = "".join(f"<option value='{e(v)}'>{e(v)}</option>" for v in values)
        return f"<label>{label} <select id='{id_}'><option value=''>all</option>{opts}</select></label>"

    head = "".join(f"<th>{e(a['label'])}</th>" for a in algos)
    rows = []
    for t in tests:
        cells = [site["cells"].get((a["key"], t["id"])) for a in algos]
        st = "|".join(sorted({c["status"] for c in cells if c} or {"not run"}))
        rows.append(f"<tr class='test' data-section='{e(section_group(t['section']))}' data-effect='{e(t['effect'])}' "
                    f"data-statuses='{e(st)}' id='row-{e(t['id'])}'>"
                    f"<td><a href='{e(t['page'])}'>{e(t['id'])}</a></td><td>{e(t['kind'])}</td>"
                    f"<td>§{e(t['section'])}</td><td>{e(t['effect'])}</td><td>{e(t['summary'])}</td>"
                    + "".join(status_cell(c) for c in cells) + "</tr>")
    algo_notes = "".join(f"<li><b>{e(a['label'])}</b>: {e(a['note'])}"
                         + (f" (<a href='{e(a['href'])}'>full record</a>)" if a.get("href") else "") + "</li>"
                         for a in algos)
    body = (f"<p>{e(site['intro'])}</p>"
            "<h2>Results: algorithm × test</h2><ul>" + algo_notes + "</ul>"
            "<p class='filters'>" + select("f-section", "section", sections) + select("f-effect", "effect", effects)
            + select("f-status", "status", statuses) + " <span id='shown'></span></p>"
            "<table id='matrix'><tr><th>test</th><th>kind</th><th>section</th><th>effect</th><th>what it checks</th>"
            + head + "</tr>" + "".join(rows) + "</table>"
            "<p class='note'>Each cell: the status (pass, fail, unsupported: the algorithm cannot answer the "
            "test's inputs; blocked: a renderer feature it needs is missing) and its figure (numerical: the "
            "worst error against the tolerance; visual: the first judged figure, measured vs expected). "
            "A cell links to its full record.</p>")
    return layout("crystalbox: the test collection", body, [], site)


def _table(rows: list[tuple]) -> str:
    return "<table>" + "".join("<tr><th>" + e(str(k)) + "</th><td>" + str(v) + "</td></tr>" for k, v in rows) \
        + "</table>"


def _results_table(test_id: str, site: dict) -> str:
    out = []
    for a in site["algorithms"]:
        c = site["cells"].get((a["key"], test_id))
        if c is None:
            continue
        out.append(f"<tr><td>{e(a['label'])}</td>{status_cell(c)}<td><pre>{e(json.dumps(c['record'], indent=1)[:4000])}"
                   "</pre></td></tr>")
    if not out:
        return "<p>No algorithm's result is recorded for this test yet.</p>"
    return "<table><tr><th>algorithm</th><th>status, figure</th><th>record</th></tr>" + "".join(out) + "</table>"


def numerical_page(t: dict, site: dict) -> str:
    ch = t["check"]
    err = t.get("erratum_rows") or []
    wording = ("<p>Paper (Debelov &amp; Kozlov) §" + e(ch.section) + ". "
               + (f"As printed: <b>{e(err[0]['printed'])}</b> ({e(err[0]['where'])}). The physics: "
                  f"{e(err[0]['physics'])}. See <a href='errata.html'>the errata</a>.</p>" if err else
                  "The statement above is the paper's as the suite tests it; docs/errata.md lists no "
                  "correction for it.</p>"))
    if ch.erratum:
        wording += f"<p>Erratum noted by the suite: {e(ch.erratum)}.</p>"
    cs = t["case_set"]
    tol = f"{ch.tolerance:g}" + (f" {ch.unit}" if ch.unit else "")
    body = (f"<p><b>Statement.</b> {e(ch.statement)}</p><h2>The paper's wording</h2>{wording}"
            f"<h2>Inputs</h2>{cs['inputs_html']}"
            f"<h2>Expected invariants and tolerance</h2><p>Tolerance: <b>{e(tol)}</b> on every case "
            f"(the worst error over the cases is reported).</p><pre>{e(t['expectations'])}</pre>"
            f"<h2>Case set</h2><p>{cs['links_html']}</p>"
            f"<h2>Results</h2>{_results_table(ch.id, site)}")
    return layout(f"{ch.id} (numerical, §{ch.section})", body, cs["provenance"], site)


def data_uri_png(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode()


def drop_box(ref_png: bytes, ref_name: str) -> str:
    return ("<h2>Compare your render</h2><p>Drop your own PNG render of this scene here (or choose it), "
            f"to see it beside the reference <code>{e(ref_name)}</code> and their difference map, computed in "
            "your browser (nothing is sent anywhere). Your image is scaled to the reference's size.</p>"
            "<div id='drop'><input type='file' id='file' accept='image/png'> or drop a PNG here. "
            "<label>difference gain <select id='gain'><option>1</option><option selected>4</option>"
            "<option>16</option></select></label></div>"
            f"<figure><img id='ref' src='{data_uri_png(ref_png)}' alt='reference {e(ref_name)}'>"
            "<figcaption>reference</figcaption></figure>"
            "<figure><canvas id='yours' class='view' width='1' height='1'></canvas><figcaption>yours</figcaption>"
            "</figure><figure><canvas id='diff' class='view' width='1' height='1'></canvas>"
            "<figcaption>|reference − yours| × gain</figcaption></figure><p id='diff-stats'></p>")


def visual_page(t: dict, site: dict) -> str:
    parts = [f"<p><b>What it checks.</b> {e(t['summary'])}</p>"]
    if t.get("statement"):
        parts.append(f"<p><b>Statement.</b> {e(t['statement'])}</p>")
    for sc in t["scenes"]:
        parts.append(sc["html"])
    if t.get("extra_html"):
        parts.append(t["extra_html"])
    if t.get("figures_html"):
        parts.append("<h2>Measured figures against expected</h2>" + t["figures_html"])
    parts.append("<h2>Results</h2>" + _results_table(t["id"], site))
    if t.get("drop_ref"):
        parts.append(drop_box(*t["drop_ref"]))
    return layout(f"{t['id']} (visual, §{t['section']})", "".join(parts), t["provenance"], site)


def text_page(title: str, text: str, intro: str, site: dict, download: str | None = None) -> str:
    body = f"<p>{intro}</p>" + (f"<p><a href='{e(download)}' download>download</a></p>" if download else "") \
        + f"<pre>{e(text)}</pre>"
    return layout(title, body, [], site)


def figures_table(figs: list[dict]) -> str:
    from ..verify.visual_report import fmt

    rows = "".join(f"<tr><td>{e(str(f.get('figure', '')))}</td><td class='num'>{e(fmt(f.get('measured')))}</td>"
                   f"<td class='num'>{e(fmt(f.get('expected')))}</td><td>{e(str(f.get('tolerance', '')))}</td>"
                   f"<td>{e(str(f.get('unit', '')))}</td>"
                   f"<td class='{STATUS_CLASS.get((f.get('verdict') or '').lower(), 'notrun')}'>"
                   f"{e(f.get('verdict') or 'reported')}</td></tr>" for f in figs)
    return ("<table><tr><th>figure</th><th>measured</th><th>expected</th><th>tolerance</th><th>unit</th>"
            "<th>verdict</th></tr>" + rows + "</table>")
