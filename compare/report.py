"""The comparison's images and its self-contained HTML report.

Images (PNG, sRGB-encoded): ``photo.png`` (registered, exposure-matched), ``render.png``,
``delta_e_2000.png`` (0-``DE_MAX`` on viridis), ``ssim.png`` (SSIM 0-1 on viridis,
reversed: dark = dissimilar), ``flip.png`` (0-1 on magma), ``difference.png`` (signed
luminance difference on a diverging map, +-``DIFF_MAX``), ``regions.png``.
``report.html`` holds them all as data URIs (no network), a slider and a flicker view
(a few lines of inline JavaScript), the colour bars, the per-region table and the
settings and provenance.
"""
from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from ..colour import srgb_encode_8bit

DE_MAX = 20.0
DIFF_MAX = 0.2


def _cmap(name: str, x: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    return (colormaps[name](np.clip(x, 0.0, 1.0))[..., :3] * 255 + 0.5).astype(np.uint8)


def _png_bytes(rgb8: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb8[..., ::-1]))
    assert ok
    return buf.tobytes()


def _uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode()


def _colorbar(name: str, lo: float, hi: float, unit: str) -> str:
    bar = _cmap(name, np.tile(np.linspace(0, 1, 256)[None], (14, 1)))
    return (f'<div class="cbar"><span>{lo:g}</span><img alt="colour bar {html.escape(unit)}" '
            f'src="{_uri(_png_bytes(bar))}"><span>{hi:g} {html.escape(unit)}</span></div>')


def region_image(labels: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The labels over a dimmed copy of ``base`` (uint8 RGB)."""
    rng = np.random.default_rng(7)
    pal = rng.integers(60, 255, size=(int(labels.max()) + 2, 3)).astype(float)
    pal[1] = (40, 200, 90)
    out = base.astype(float) * 0.35
    m = labels > 0
    out[m] = out[m] * 0.4 + pal[labels[m]] * 0.6
    return out.astype(np.uint8)


def write_report(out: Path, record: dict, *, photo, render, maps, labels, regions, valid,
                 title: str = "crystalbox compare") -> None:
    lum = np.array([0.2126, 0.7152, 0.0722])
    dim = lambda im: np.where(valid[..., None], im, (im * 0.25).astype(np.uint8))  # noqa: E731
    images = {
        "photo": srgb_encode_8bit(photo),
        "render": srgb_encode_8bit(render),
        "delta_e_2000": dim(_cmap("viridis", maps["delta_e_2000"] / DE_MAX)),
        "ssim": dim(_cmap("viridis", maps["ssim"])),
        "flip": dim(_cmap("magma", maps["flip"])),
        "difference": dim(_cmap("RdBu_r", 0.5 + (maps["signed_difference"] @ lum) / (2 * DIFF_MAX))),
        "regions": region_image(labels, srgb_encode_8bit(render)),
    }
    blobs = {}
    for k, im in images.items():
        blobs[k] = _png_bytes(im)
        (out / f"{k}.png").write_bytes(blobs[k])
    uri = {k: _uri(b) for k, b in blobs.items()}
    H, W = photo.shape[:2]

    rows = []
    for name, st in record["regions"].items():
        de = st["delta_e_2000"]
        rows.append(f"<tr><td>{html.escape(name)}</td><td>{st['pixels']}</td>"
                    f"<td>{de['median']:.2f}</td><td>{de['mean']:.2f}</td><td>{de['p95']:.2f}</td>"
                    f"<td>{st['ssim_mean']:.3f}</td><td>{st['flip_mean']:.3f}</td></tr>")
    gates_html = "".join(
        f"<tr><td>{html.escape(g['gate'])}</td><td>{html.escape(str(g['value']))}</td>"
        f"<td>{html.escape(g['threshold'])}</td><td>{html.escape(g['unit'])}</td>"
        f"<td>{'pass' if g['passed'] else '<b>FAIL</b>'}</td></tr>"
        for g in record.get("gates", []))
    prov = {k: record[k] for k in ("crystalbox_version", "inputs", "settings", "effects",
                                    "registration", "exposure", "timings_s") if k in record}
    maps_html = "".join(
        f'<figure><img alt="{a}" src="{uri[k]}" width="{W}" height="{H}">'
        f"<figcaption>{c}</figcaption>{bar}</figure>"
        for k, a, c, bar in (
            ("delta_e_2000", "CIEDE2000 map", "CIEDE2000 per pixel", _colorbar("viridis", 0, DE_MAX, "\u0394E")),
            ("ssim", "SSIM map", "SSIM (1 = same structure)", _colorbar("viridis", 0, 1, "SSIM")),
            ("flip", "FLIP map", "FLIP (LDR, 67 ppd)", _colorbar("magma", 0, 1, "FLIP")),
            ("difference", "signed difference", "photo \u2212 render, luminance (linear)",
             _colorbar("RdBu_r", -DIFF_MAX, DIFF_MAX, "\u0394Y")),
            ("regions", "regions", "regions from the scene geometry through the pose", "")))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>
body{{font-family:sans-serif;margin:1em;background:#fafafa;color:#222}}
.pair,.maps{{display:flex;flex-wrap:wrap;gap:1em}}
figure{{margin:0}} img{{max-width:100%;height:auto;image-rendering:pixelated}}
#slider{{position:relative;display:inline-block;width:{W}px;max-width:100%}}
#slider img{{display:block;width:100%}}
#top{{position:absolute;left:0;top:0;overflow:hidden;height:100%;width:50%}}
#top img{{width:{W}px;max-width:none}}
.cbar{{display:flex;align-items:center;gap:.4em;font-size:.8em}} .cbar img{{width:200px;height:14px}}
table{{border-collapse:collapse}} td,th{{border:1px solid #bbb;padding:.2em .6em;text-align:right}}
td:first-child{{text-align:left}}
#verdict{{font-size:1.3em;font-weight:bold;padding:.3em .6em}} #verdict.pass{{background:#d8f0d8}}
#verdict.fail{{background:#f6d0d0}} pre{{background:#eee;padding:.5em;overflow:auto;max-height:30em}}
</style></head><body>
<p id="verdict" class="{'pass' if record.get('verdict', '').startswith('PASS') else 'fail'}">{html.escape(record.get("verdict", ""))}</p>
<h1>{html.escape(title)}</h1>
<table id="gates"><tr><th>quality gate</th><th>value</th><th>needs</th><th>unit</th><th>result</th></tr>
{gates_html}</table>
<p id="summary">{html.escape(record.get("summary", ""))}</p>
<h2>Photo and render</h2>
<div class="pair">
<figure><img id="photo" alt="photo (registered, exposure matched)" src="{uri['photo']}" width="{W}" height="{H}"><figcaption>photo (undistorted, registered, exposure matched)</figcaption></figure>
<figure><img id="render" alt="render" src="{uri['render']}" width="{W}" height="{H}"><figcaption>render</figcaption></figure>
</div>
<h2>Slider and flicker</h2>
<div id="slider"><img alt="render under the slider" src="{uri['render']}"><div id="top"><img alt="photo over the slider" src="{uri['photo']}"></div></div>
<p><input id="pos" type="range" min="0" max="100" value="50" aria-label="slider position">
<button id="flick" type="button">flicker</button> <span id="which">left: photo, right: render</span></p>
<h2>Difference maps</h2>
<div class="maps">{maps_html}</div>
<h2>Per region</h2>
<table><tr><th>region</th><th>pixels</th><th>\u0394E00 median</th><th>mean</th><th>95 %</th><th>SSIM</th><th>FLIP</th></tr>
{''.join(rows)}</table>
<h2>Settings and provenance</h2>
<pre>{html.escape(json.dumps(prov, indent=1, default=str))}</pre>
<script>
(function () {{
  var top = document.getElementById("top"), pos = document.getElementById("pos");
  var flickImg = top.querySelector("img"), which = document.getElementById("which");
  var srcs = [flickImg.src, document.getElementById("render").src], timer = null, k = 0;
  pos.addEventListener("input", function () {{ top.style.width = pos.value + "%"; }});
  document.getElementById("flick").addEventListener("click", function () {{
    if (timer) {{ clearInterval(timer); timer = null; flickImg.src = srcs[0]; top.style.width = pos.value + "%";
      which.textContent = "left: photo, right: render"; return; }}
    top.style.width = "100%";
    timer = setInterval(function () {{ k = 1 - k; flickImg.src = srcs[k];
      which.textContent = k ? "render" : "photo"; }}, 700);
  }});
}})();
</script>
</body></html>
"""
    (out / "report.html").write_text(page, encoding="utf-8")
