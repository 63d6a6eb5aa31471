"""One small site, built once for the module's tests (tiny sizes: about a minute on 2 busy cores).

What goes in: the bundled model's numerical results and the Mitsuba Fresnel adapter's, computed
by ``site build --quick`` itself,
a visual record made by the real visual suite at a tiny size (the Michel-Lévy strip, the
quickest test) and added with ``site add``, a second algorithm's record, simulated photos, and
two contributed tests (a scene and a case set) added with ``site add-test``.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest


def crystalbox(*args, cwd=None, check=True):
    p = subprocess.run([sys.executable, "-m", "crystalbox", *map(str, args)], capture_output=True, text=True,
                       cwd=cwd, timeout=600)
    if check:
        assert p.returncode == 0, p.stderr
    return p


#: the tests the second algorithm ("partial") says it cannot answer, and the one it fails
UNSUPPORTED = ("biref.walkoff", "biref.oblique.e_wave")
FAILED = "snell.refraction"
CONTRIB_SCENE_ID = "contrib.conical_copy"
CONTRIB_CASES_ID = "contrib.air_glass_normal"


def _visual_record(folder: Path) -> Path:
    from crystalbox.verify import visual
    from crystalbox.verify.visual_report import write_report

    t0 = time.perf_counter()
    res = [visual.test_michel_levy(visual.Config(wedge_steps=8, wedge_wl_step_nm=20.0))]
    write_report(res, folder, size="test", elapsed=time.perf_counter() - t0)
    return folder / "report.json"


def _contributed(tmp: Path, store: Path) -> None:
    from crystalbox.paths import data_path

    src = Path(data_path("scenes")) / "conical_refraction.toml"
    text = src.read_text().replace('name = "conical_refraction"', 'name = "conical_copy"', 1)
    scene = tmp / "conical_copy.toml"
    scene.write_text(text)
    (tmp / "scene.expected.json").write_text(json.dumps({
        "id": CONTRIB_SCENE_ID, "section": "4.1", "statement": "the conical ring of a copy of the bench",
        "effect": "conical refraction",
        "figures": [{"figure": "ring diameter", "expected": 2.87, "tolerance": "±2 %", "unit": "mm"}]}))
    crystalbox("site", "add-test", scene, "--expected", tmp / "scene.expected.json", "--store", store)
    req = {"wavelength_nm": 589.3, "normal": [0, 0, 1],
           "media": {"incident": {"type": "isotropic", "n": 1.0}, "transmitted": {"type": "isotropic", "n": 1.5}},
           "incident": {"wave_normal": [0, 0, -1], "stokes": [1, 0, 0, 0], "e1": [1, 0, 0]}}
    lines = [json.dumps({"id": f"c{k}", **req}) for k in range(2)]
    (tmp / "cases.jsonl").write_text("\n".join(lines) + "\n")
    (tmp / "cases.expected.json").write_text(json.dumps({
        "id": CONTRIB_CASES_ID, "section": "3.1", "statement": "normal incidence air to glass: R = 0.04",
        "expect": [{"check": "wave_power", "kind": "reflected", "mode": "iso", "value": 0.04, "tolerance": 1e-12}]}))
    crystalbox("site", "add-test", tmp / "cases.jsonl", "--expected", tmp / "cases.expected.json", "--store", store)


@pytest.fixture(scope="session")
def built_site(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("site")
    store = tmp / "results.sqlite"
    crystalbox("site", "add", _visual_record(tmp / "visual"), "--algorithm", "crystalbox", "--version",
               __import__("crystalbox").__version__, "--store", store)
    _contributed(tmp, store)
    crystalbox("simulate-photo", "calcite_box", "-o", tmp / "photos", "--size", "120x80", "--crystal-spp", "1")
    out = tmp / "site"
    crystalbox("site", "build", "-o", out, "--store", store, "--quick", "--only", "box.*", "--photos", tmp / "photos",
               "--adapters", "mitsuba-fresnel")
    # a second algorithm: the bundled record re-labelled, with 'status' fields (unsupported, fail)
    doc = json.loads((out / "records" / "crystalbox_0.1.0-numerical.json").read_text())
    for t in doc["tests"]:
        t["status"] = "unsupported" if t["id"] in UNSUPPORTED else "fail" if t["id"] == FAILED else t["verdict"]
    (tmp / "partial.json").write_text(json.dumps(doc))
    crystalbox("site", "add", tmp / "partial.json", "--algorithm", "partial", "--version", "1", "--store", store)
    t0 = time.perf_counter()
    p = crystalbox("site", "build", "-o", out, "--store", store, "--quick", "--only", "box.*",
                   "--photos", tmp / "photos", "--adapters", "mitsuba-fresnel")
    return {"out": out, "store": store, "tmp": tmp, "rebuild_s": time.perf_counter() - t0, "stderr": p.stderr}


def browser_missing() -> str | None:
    if shutil.which("chromium") is None or shutil.which("chromedriver") is None:
        return "needs Debian's chromium and chromium-driver"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "needs selenium"
    return None


@pytest.fixture(scope="session")
def browser(tmp_path_factory):
    why = browser_missing()
    if why:
        pytest.skip(why)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update", "--no-first-run",
              "--window-size=1300,1000", f"--user-data-dir={tmp_path_factory.mktemp('chromium')}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()
