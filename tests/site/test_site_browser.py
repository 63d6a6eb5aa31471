"""The built site in a real headless chromium (selenium + chromedriver): pages, links, filter, drop, screenshots."""
from __future__ import annotations

import base64
import io
import re
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest
from PIL import Image

from site_fixtures import CONTRIB_CASES_ID, CONTRIB_SCENE_ID, FAILED, UNSUPPORTED


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        for k in ("href", "src"):
            if a.get(k):
                self.links.append((tag, a[k]))


def _parse(path: Path) -> _Links:
    p = _Links()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def test_every_link_and_download_resolves_in_the_site(built_site):
    out = built_site["out"]
    pages = sorted(out.glob("*.html")) + sorted(out.glob("visual-report/*.html"))
    assert len(pages) > 60
    checked = 0
    for page in pages:
        text = page.read_text(encoding="utf-8")
        assert not re.search(r"(src|href)=['\"](https?:)?//", text), f"{page.name} loads from a network"
        parsed = _parse(page)
        for tag, link in parsed.links:
            if link.startswith("data:"):
                continue
            url = urlparse(link)
            assert not url.scheme, (page.name, link)
            target = page if not url.path else (page.parent / unquote(url.path)).resolve()
            assert target.is_file(), (page.name, link)
            assert out.resolve() in target.parents, (page.name, link)
            if url.fragment and target.suffix == ".html":
                assert url.fragment in _parse(target).ids, (page.name, link)
            checked += 1
    assert checked > 500


def test_pages_hold_what_the_brief_lists(built_site):
    out = built_site["out"]
    # the rebuild read the store and the cache: nothing computed again
    assert "rendering" not in built_site["stderr"] and "computing" not in built_site["stderr"]
    # a numerical page: its case set, the suite's own requests as JSON lines
    page = (out / "n-brewster.p_no_reflection.html").read_text()
    assert "cases/brewster.jsonl" in page and "arctan(n1/n2)" in page  # the erratum as printed
    from crystalbox.verify import numerical
    from crystalbox.verify.numerical import Config

    lines = (out / "cases" / "brewster.jsonl").read_text().splitlines()
    k = [cs.name for cs in numerical.CASE_SETS].index("brewster")
    reqs = [r for chunk, _ in numerical.case_set_requests(k, Config(cases=200)) for r in chunk]
    assert [__import__("json").loads(s)["id"] for s in lines] == [r["id"] for r in reqs]
    # the box scene: TOML, Mitsuba XML, EXR + PNG reference, simulated photos labelled as such
    box = (out / "v-box.calcite.html").read_text()
    for f in ("scenes/calcite_box/calcite_box.toml", "scenes/calcite_box/mitsuba/calcite_box.xml",
              "renders/calcite_box.exr", "renders/calcite_box.png", "photos/crystal.png"):
        assert f in box and (out / f).is_file(), f
    assert box.count("SIMULATED") == 3
    # a conoscope page says why it has no Mitsuba sensor / reference (or shows one)
    cono = (out / "v-conoscopy.calcite.rings.html").read_text()
    assert "Reference image" in cono and "sha256" in cono
    # the twin: Mitsuba's path as a second algorithm, with its figure
    twin = (out / "v-box.glass_twin.html").read_text()
    assert "renders/twin_mitsuba_path.png" in twin and "mean luminance" in twin
    # contributed tests appear
    assert (out / f"v-{CONTRIB_SCENE_ID}.html").is_file() and (out / f"n-{CONTRIB_CASES_ID}.html").is_file()
    # provenance on every page
    for p in out.glob("*.html"):
        assert "crystalbox 0.1.0; site built" in p.read_text(), p.name


def _browser_errors(driver):
    return [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]


def test_every_page_loads_without_console_errors(built_site, browser):
    out = built_site["out"]
    browser.get_log("browser")
    pages = sorted(out.glob("*.html"))
    for page in pages:
        browser.get(page.as_uri())
        assert browser.execute_script("return document.readyState") == "complete"
        assert browser.find_element("tag name", "h1").text
        assert _browser_errors(browser) == [], page.name
    assert len(pages) > 60


def _visible_rows(driver):
    return [r.get_attribute("id")[4:] for r in driver.find_elements("css selector", "tr.test") if r.is_displayed()]


def test_matrix_filter(built_site, browser):
    from selenium.webdriver.support.ui import Select

    from crystalbox.verify import numerical

    browser.get((built_site["out"] / "index.html").as_uri())
    all_rows = _visible_rows(browser)
    # two algorithms' columns plus Mitsuba's; every numerical test of the suite is a row
    suite = [ch.id for _, ch in numerical.catalogue()]
    assert set(suite) <= set(all_rows)
    import sqlite3

    con = sqlite3.connect(built_site["store"])
    unsupported = {t for (t,) in con.execute("SELECT DISTINCT test_id FROM results WHERE status = 'unsupported'")}
    assert set(UNSUPPORTED) <= unsupported
    Select(browser.find_element("id", "f-status")).select_by_value("unsupported")
    assert sorted(_visible_rows(browser)) == sorted(unsupported)
    Select(browser.find_element("id", "f-status")).select_by_value("fail")
    assert FAILED in _visible_rows(browser)
    # no algorithm has a result of the conoscope tests in this store (its visual record is the Michel-Levy one)
    Select(browser.find_element("id", "f-status")).select_by_value("not run")
    shown = _visible_rows(browser)
    assert "conoscopy.calcite.rings" in shown and CONTRIB_SCENE_ID in shown
    assert not set(suite) & set(shown) and "colours.michel_levy" not in shown
    Select(browser.find_element("id", "f-status")).select_by_value("")
    Select(browser.find_element("id", "f-section")).select_by_value("3.2")
    brewster = [ch.id for _, ch in numerical.catalogue() if re.match(r"3\.2\b", ch.section)]
    assert len(brewster) >= 4 and sorted(_visible_rows(browser)) == sorted(brewster)
    Select(browser.find_element("id", "f-section")).select_by_value("")
    Select(browser.find_element("id", "f-effect")).select_by_value("isotropic twin")
    assert _visible_rows(browser) == ["box.glass_twin"]
    assert browser.find_element("id", "shown").text == f"1 of {len(all_rows)} tests shown"
    # each cell links to its full record
    Select(browser.find_element("id", "f-effect")).select_by_value("")
    cells = browser.find_elements("css selector", f"tr[id='row-{UNSUPPORTED[0]}'] td.unsupported a")
    assert any(c.get_attribute("href").endswith(f"run-partial_1.html#{UNSUPPORTED[0]}") for c in cells)


def _canvas_rgb(driver, cid):
    data = driver.execute_script(
        f"const c = document.getElementById('{cid}'); const d = c.getContext('2d').getImageData(0, 0, c.width, "
        "c.height).data; let s = ''; for (let i = 0; i < d.length; i++) s += String.fromCharCode(d[i]); "
        "return [c.width, c.height, btoa(s)];")
    w, h, b = data
    return np.frombuffer(base64.b64decode(b), np.uint8).reshape(h, w, 4)[..., :3]


def _wait_diff(driver, n):
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(driver, 20).until(lambda d: d.execute_script("return document.body.dataset.diffDone") == str(n))


def test_dropped_png_gives_a_difference_map(built_site, browser, tmp_path):
    page = built_site["out"] / "v-box.calcite.html"
    browser.get(page.as_uri())
    src = browser.find_element("id", "ref").get_attribute("src")
    ref = np.asarray(Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))).convert("RGB"))
    # the reference is the page's reference render, as the site wrote it
    assert np.array_equal(ref, np.asarray(Image.open(built_site["out"] / "renders" / "calcite_box.png").convert("RGB")))
    same, other = tmp_path / "same.png", tmp_path / "other.png"
    Image.fromarray(ref).save(same)
    changed = ref.copy()
    changed[10:20, 30:45] = 255 - changed[10:20, 30:45]  # every channel moves (255 - 2x is never 0 for ints)
    Image.fromarray(changed).save(other)
    mask = np.zeros(ref.shape[:2], bool)
    mask[10:20, 30:45] = True
    inp = browser.find_element("id", "file")
    inp.send_keys(str(same))
    _wait_diff(browser, 1)
    d = _canvas_rgb(browser, "diff")
    assert d.shape == ref.shape and d.max() == 0
    inp.send_keys(str(other))
    _wait_diff(browser, 2)
    d = _canvas_rgb(browser, "diff")
    assert (d[mask].max(axis=1) > 0).all() and d[~mask].max() == 0
    assert np.array_equal(_canvas_rgb(browser, "yours"), changed)
    # drag and drop: a drop event carrying the file, as a browser makes it
    b64 = base64.b64encode(other.read_bytes()).decode()
    browser.execute_script(
        "const bin = atob(arguments[0]); const u = new Uint8Array(bin.length);"
        "for (let i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);"
        "const dt = new DataTransfer(); dt.items.add(new File([u], 'mine.png', {type: 'image/png'}));"
        "document.getElementById('drop').dispatchEvent(new DragEvent('drop', {dataTransfer: dt, bubbles: true,"
        " cancelable: true}));", b64)
    _wait_diff(browser, 3)
    d = _canvas_rgb(browser, "diff")
    assert (d[mask].max(axis=1) > 0).all() and d[~mask].max() == 0
    assert "% of pixels differ" in browser.find_element("id", "diff-stats").text
    assert _browser_errors(browser) == []


@pytest.mark.parametrize("page", ["index.html", "v-box.glass_twin.html"])
def test_screenshot_is_not_blank(built_site, browser, page):
    browser.get((built_site["out"] / page).as_uri())
    im = np.asarray(Image.open(io.BytesIO(browser.get_screenshot_as_png())).convert("RGB")).astype(float)
    assert im.shape[0] > 500 and im.shape[1] > 800
    # text and tables: many pixels far from the background, in more than one colour
    bg = np.median(im.reshape(-1, 3), axis=0)
    ink = np.abs(im - bg).max(axis=2) > 60
    assert ink.mean() > 0.01
    assert len(np.unique(im[ink].astype(int) // 32, axis=0)) > 3


def test_mitsuba_fresnel_is_unsupported_not_failed_on_anisotropic_tests(built_site):
    """The adapter of Mitsuba's own Fresnel answers isotropic interfaces only: its column passes the
    isotropic sections (3.1, 3.2) and says "unsupported", never "fail", on the birefringence tests."""
    import sqlite3

    from crystalbox.verify import numerical

    con = sqlite3.connect(built_site["store"])
    st = dict(con.execute("SELECT test_id, status FROM results WHERE algorithm = 'mitsuba-fresnel'"))
    isotropic = [ch.id for cs, ch in numerical.catalogue() if cs is not None and cs.name in ("snell", "tir", "brewster")]
    assert isotropic and all(st[t] == "pass" for t in isotropic), {t: st[t] for t in isotropic}
    biref = [t for t in st if t.startswith("biref.")]
    assert biref and all(st[t] == "unsupported" for t in biref)
    index = (built_site["out"] / "index.html").read_text()
    row = re.search(r"<tr class='test'[^>]*id='row-biref.walkoff'>(.*?)</tr>", index).group(1)
    assert "<td class='unsupported'><a href='run-mitsuba-fresnel_" in row
