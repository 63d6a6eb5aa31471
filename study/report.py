"""The study's outputs: study.csv, study.json, error_vs_time.png, pareto.png, index.html.

Everything is written to temporary names first and renamed at the end, so a failed run
leaves no half-written table next to an old one.
"""
from __future__ import annotations

import base64
import csv
import html
import io
import json
from pathlib import Path

KNOB_STYLE = {  # marker, colour
    "baseline": ("*", "black"), "spp": ("o", "tab:blue"), "spectral": ("s", "tab:orange"),
    "depth": ("^", "tab:green"), "precision": ("D", "tab:purple"), "effect": ("X", "tab:red"),
    "variance": ("P", "tab:brown"),
    "grid spp x spectral": (".", "tab:olive"), "grid spp x depth": (".", "tab:cyan"),
}
ERRORS = (("rel_rmse", "relative RMSE"), ("delta_e_2000", "mean CIEDE2000"),
          ("flip", "mean FLIP"))


def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return ";".join(map(str, v))
    return str(v)


def _csv_text(doc) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    cols = doc["columns"]
    w.writerow(cols)
    for row in doc["points"]:
        w.writerow([_fmt(row[c]) for c in cols])
    return buf.getvalue()


def _measured(doc):
    return [r for r in doc["points"] if r["status"] == "measured" and r["time_s"]]


def plot_error_vs_time(doc):
    """Figure: each error measure against trace time, every point labelled by its knob."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _measured(doc)
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2))
    for ax, (key, name) in zip(axes, ERRORS):
        for knob, (marker, colour) in KNOB_STYLE.items():
            sel = [r for r in rows if r["knob"] == knob and r[key] is not None]
            if not sel:
                continue
            ax.scatter([r["time_s"] for r in sel], [r[key] for r in sel], marker=marker,
                       color=colour, s=70 if knob == "baseline" else 30, label=knob,
                       zorder=3)
            if not knob.startswith("grid"):
                for r in sel:
                    ax.annotate(r["label"], (r["time_s"], r[key]), fontsize=6.5,
                                xytext=(3, 2), textcoords="offset points", color=colour)
        _log_axes(ax)
        ax.set_xlabel("trace time (s, warm kernels)")
        ax.set_ylabel(name + " vs reference")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    W, H = doc["resolution"]
    fig.suptitle(f"{doc['scene']} at {W}x{H}: error against time "
                 f"(reference {doc['reference']['spp']} spp, continuous, depth "
                 f"{doc['reference']['settings']['max_depth']})")
    fig.tight_layout()
    return fig


def plot_pareto(doc):
    """Figure: relative RMSE against time with the Pareto front (no point faster and more
    accurate) drawn and each front point labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _measured(doc)
    fig, ax = plt.subplots(figsize=(8, 6))
    for knob, (marker, colour) in KNOB_STYLE.items():
        sel = [r for r in rows if r["knob"] == knob]
        if sel:
            ax.scatter([r["time_s"] for r in sel], [r["rel_rmse"] for r in sel], marker=marker,
                       color=colour, alpha=0.45, s=28, label=knob)
    front = sorted([r for r in rows if r["pareto"]], key=lambda r: r["time_s"])
    if front:
        ax.step([r["time_s"] for r in front], [r["rel_rmse"] for r in front], where="post",
                color="k", lw=1.2, label="Pareto front")
        for r in front:
            ax.annotate(f"{r['knob']}: {r['value']}", (r["time_s"], r["rel_rmse"]),
                        fontsize=7, xytext=(4, 3), textcoords="offset points")
    _log_axes(ax)
    ax.set_xlabel("trace time (s, warm kernels)")
    ax.set_ylabel("relative RMSE vs reference")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"{doc['scene']}: the Pareto front of accuracy against time")
    fig.tight_layout()
    return fig


def _log_axes(ax):
    from matplotlib.ticker import NullFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())


def _png_bytes(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def html_page(doc, pngs: dict) -> str:
    """A self-contained page: what was measured, the two figures (inline) and the table."""
    e = html.escape
    W, H = doc["resolution"]
    ref = doc["reference"]
    cols = ("knob", "value", "status", "spp", "spectral", "depth", "precision", "time_s",
            "compile_s", "rel_rmse", "noise", "bias", "bias_z", "delta_e_2000", "flip", "pareto", "note")
    head = "".join(f"<th>{e(c)}</th>" for c in cols)
    body = []
    for r in doc["points"]:
        cls = ' class="front"' if r["pareto"] else ""
        body.append(f"<tr{cls}>" + "".join(f"<td>{e(_fmt(r[c]))}</td>" for c in cols) + "</tr>")
    imgs = "".join(f'<figure><img alt="{e(n)}" src="data:image/png;base64,'
                   f'{base64.b64encode(b).decode()}"><figcaption>{e(n)}</figcaption></figure>'
                   for n, b in pngs.items())
    gates = "".join(f"<tr><td>{e(g['gate'])}</td><td>{e(str(g['value']))}</td>"
                    f"<td>{e(g['threshold'])}</td><td>{'pass' if g['passed'] else '<b>FAIL</b>'}"
                    "</td></tr>" for g in doc.get("gates", []))
    eff = "".join(f"<li><b>{e(k)}</b>: {'on' if v['on'] else 'off'} &mdash; {e(v['reason'])}</li>"
                  for k, v in doc["effects"].items())
    return f"""<!doctype html><html><head><meta charset="utf-8">
<title>crystalbox study: {e(doc['scene'])}</title>
<style>body{{font-family:sans-serif;margin:1.5em;max-width:1400px}}
table{{border-collapse:collapse;font-size:12px}}td,th{{border:1px solid #ccc;padding:2px 5px}}
tr.front{{background:#eef7ee}}img{{max-width:100%}}</style></head><body>
<p id="verdict" style="font-size:1.3em;font-weight:bold;padding:.3em .6em;background:{'#d8f0d8' if doc.get('verdict', '').startswith('PASS') else '#f6d0d0'}">{e(doc.get('verdict', ''))}</p>
<h1>What accuracy costs in time: {e(doc['scene'])}</h1>
<table id="gates"><tr><th>quality gate</th><th>value</th><th>needs</th><th>result</th></tr>
{gates}</table>
<p>{W}&times;{H} pixels, seed {doc['seed']}, crystalbox {e(doc['crystalbox_version'])},
{e(doc['created'])}. Each point varies one setting of the baseline (the scene's own settings at
{doc['baseline']['spp']} spp), or two on a grid, and is compared with a converged reference
({ref['spp']} spp, continuous wavelengths, depth {ref['settings']['max_depth']}, every effect on;
its own relative noise {_fmt(ref.get('relative_noise'))}).
Errors: {e(doc['metrics']['rel_rmse'])}; {e(doc['metrics']['delta_e_2000'])};
{e(doc['metrics']['flip'])}. {e(doc['timing'])}. Errors are deterministic for the seed,
times are not. Green rows: the Pareto front (nothing faster is more accurate).
<b>noise</b>: the point's own relative RMS noise, from the difference of its two
independent half-renders; <b>bias</b>: the signed square root of rel_rmse&sup2; &minus; noise&sup2;
&minus; reference noise&sup2;, the error that noise does not explain (near zero, of either sign,
when the setting is unbiased); <b>bias_z</b>: the z score of the squared bias over the
pixels (|z| &gt; 3: a significant bias, smaller: none detectable at this spp).</p>
<p>Scale: {e(doc['paper']['source'])}.</p>
<h2>Effects of the scene</h2><ul>{eff}</ul>
{imgs}
<h2>Table</h2><table><tr>{head}</tr>{''.join(body)}</table>
<p>Study wall time {doc['study_seconds']:.0f} s (reference
{'reused from the cache' if ref.get('reused') else f"rendered in {ref['seconds']:.0f} s"}).</p>
</body></html>
"""


def write_outputs(doc, out_dir: Path) -> None:
    out_dir = Path(out_dir)
    pngs = {"error_vs_time.png": _png_bytes(plot_error_vs_time(doc)),
            "pareto.png": _png_bytes(plot_pareto(doc))}
    files = {"study.csv": _csv_text(doc).encode(),
             "study.json": json.dumps(doc, indent=1, default=str).encode(),
             **pngs, "index.html": html_page(doc, pngs).encode()}
    tmp = {}
    for name, data in files.items():
        p = out_dir / (name + ".tmp")
        p.write_bytes(data)
        tmp[name] = p
    for name, p in tmp.items():
        p.replace(out_dir / name)
