"""``site add`` and ``site add-test``: what the store records, and the refusals that leave it byte for byte."""
from __future__ import annotations

import hashlib
import json
import sqlite3

import pytest

from site_fixtures import CONTRIB_CASES_ID, CONTRIB_SCENE_ID, FAILED, UNSUPPORTED, crystalbox


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture
def store_copy(built_site, tmp_path):
    st = tmp_path / "store.sqlite"
    st.write_bytes(built_site["store"].read_bytes())
    rec = built_site["out"] / "records" / "crystalbox_0.1.0-numerical.json"
    return st, json.loads(rec.read_text()), rec


def test_the_store_holds_the_runs_with_their_statuses(built_site):
    con = sqlite3.connect(built_site["store"])
    rows = dict(con.execute("SELECT test_id, status FROM results WHERE algorithm = 'partial'"))
    from crystalbox.verify import numerical

    assert set(rows) == {ch.id for _, ch in numerical.catalogue()}
    assert {t for t, s in rows.items() if s == "unsupported"} == set(UNSUPPORTED)
    assert rows[FAILED] == "fail"
    # the bundled run: status from the verdict (no 'status' field in verify --json's rows)
    bundled = dict(con.execute("SELECT test_id, status FROM results WHERE algorithm = 'crystalbox'"))
    assert bundled["colours.michel_levy"] == "pass" and bundled["snell.refraction"] == "pass"
    tests = dict(con.execute("SELECT id, kind FROM tests"))
    assert tests == {CONTRIB_SCENE_ID: "visual", CONTRIB_CASES_ID: "numerical"}
    suite, cases = con.execute("SELECT suite_sha256, case_set_sha256 FROM runs WHERE algorithm = 'partial'").fetchone()
    from crystalbox.verify.hashes import numerical_suite_sha256

    assert suite == numerical_suite_sha256() and len(cases) == 16


def _refused(store, path, fragment, algorithm="other", version="1"):
    before = _sha(store)
    p = crystalbox("site", "add", path, "--algorithm", algorithm, "--version", version, "--store", store, check=False)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    errors = [ln for ln in p.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1 and fragment in errors[0] and str(path.name) in errors[0], p.stderr
    assert _sha(store) == before
    return errors[0]


def test_truncated_json_is_refused_and_the_store_unchanged(store_copy, tmp_path):
    store, doc, rec = store_copy
    bad = tmp_path / "truncated.json"
    bad.write_bytes(rec.read_bytes()[: len(rec.read_bytes()) // 2])
    assert "truncated" in _refused(store, bad, "not valid JSON")


def test_unknown_test_is_refused(store_copy, tmp_path):
    store, doc, _ = store_copy
    doc["tests"][5]["id"] = "snell.no_such_test"
    bad = tmp_path / "unknown.json"
    bad.write_text(json.dumps(doc))
    assert "tests[5].id" in _refused(store, bad, "unknown test 'snell.no_such_test'")


def test_duplicate_is_refused(store_copy):
    store, _doc, rec = store_copy
    _refused(store, rec, "already holds a result of 'snell.coplanarity'", algorithm="partial", version="1")


def test_other_suite_hash_is_refused(store_copy, tmp_path):
    store, doc, _ = store_copy
    doc["suite_sha256"] = "0" * 16
    bad = tmp_path / "other_suite.json"
    bad.write_text(json.dumps(doc))
    _refused(store, bad, "suite_sha256")


def test_other_scene_hash_is_refused(built_site, store_copy, tmp_path):
    store, _doc, _ = store_copy
    vis = json.loads((built_site["out"] / "records" / "crystalbox_0.1.0-visual.json").read_text())
    vis["scenes_sha256"]["conoscopy_calcite"] = "f" * 64
    bad = tmp_path / "other_scene.json"
    bad.write_text(json.dumps(vis))
    _refused(store, bad, "scenes_sha256.conoscopy_calcite")


def test_a_refused_first_record_creates_no_store(tmp_path, store_copy):
    _store, doc, _ = store_copy
    doc["tests"][0]["id"] = "nope"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    p = crystalbox("site", "add", bad, "--algorithm", "a", "--version", "1", "--store", tmp_path / "new.sqlite",
                   check=False)
    assert p.returncode == 2 and not (tmp_path / "new.sqlite").exists()


def test_records_with_status_and_without_verdict_are_accepted(store_copy, tmp_path):
    """The per-test 'status' (the protocol's "unsupported") without a verdict, and model fields."""
    store, doc, _ = store_copy
    for t in doc["tests"]:
        t.pop("verdict")
        t["status"] = "unsupported" if t["section"] == "3.3" else "pass"
    doc["model_name"], doc["model_version"] = "some-model", "3"
    good = tmp_path / "status.json"
    good.write_text(json.dumps(doc))
    crystalbox("site", "add", good, "--algorithm", "some-model", "--version", "3", "--store", store)
    con = sqlite3.connect(store)
    n = con.execute("SELECT COUNT(*) FROM results WHERE algorithm = 'some-model' AND status = 'unsupported'").fetchone()
    assert n[0] == sum(t["section"] == "3.3" for t in doc["tests"]) > 0


def test_contributed_tests_are_checked_by_the_bundled_schemas(built_site, store_copy, tmp_path):
    store, _doc, _ = store_copy
    tmp = built_site["tmp"]
    before = _sha(store)
    # a scene with a field the format does not have
    bad_scene = tmp_path / "bad.toml"
    bad_scene.write_text((tmp / "conical_copy.toml").read_text().replace("[camera]\n", "[camera]\nfocus_colour = 1\n"))
    exp = json.loads((tmp / "scene.expected.json").read_text())
    exp["id"] = "contrib.other"
    (tmp_path / "e.json").write_text(json.dumps(exp))
    p = crystalbox("site", "add-test", bad_scene, "--expected", tmp_path / "e.json", "--store", store, check=False)
    assert p.returncode == 2 and "bad.toml" in p.stderr and "focus_colour" in p.stderr and "Traceback" not in p.stderr
    # a request the protocol refuses (no normal)
    req = json.loads((tmp / "cases.jsonl").read_text().splitlines()[0])
    del req["normal"]
    (tmp_path / "c.jsonl").write_text(json.dumps(req) + "\n")
    exp = json.loads((tmp / "cases.expected.json").read_text())
    exp["id"] = "contrib.other2"
    (tmp_path / "ce.json").write_text(json.dumps(exp))
    p = crystalbox("site", "add-test", tmp_path / "c.jsonl", "--expected", tmp_path / "ce.json", "--store", store,
                   check=False)
    assert p.returncode == 2 and "line 1" in p.stderr and "normal" in p.stderr
    # expected figures missing their field, and a second test of the same id
    exp2 = {k: v for k, v in exp.items() if k != "expect"}
    (tmp_path / "ce2.json").write_text(json.dumps(exp2))
    p = crystalbox("site", "add-test", tmp / "cases.jsonl", "--expected", tmp_path / "ce2.json", "--store", store,
                   check=False)
    assert p.returncode == 2 and "'expect' is a required property" in p.stderr
    p = crystalbox("site", "add-test", tmp / "cases.jsonl", "--expected", tmp / "cases.expected.json", "--store",
                   store, check=False)
    assert p.returncode == 2 and f"already holds a test '{CONTRIB_CASES_ID}'" in p.stderr
    assert _sha(store) == before


def test_results_of_a_contributed_test_carry_its_hash(store_copy, tmp_path):
    store, _doc, _ = store_copy
    sha = sqlite3.connect(store).execute("SELECT sha256 FROM tests WHERE id = ?", (CONTRIB_CASES_ID,)).fetchone()[0]
    row = {"id": CONTRIB_CASES_ID, "status": "pass", "worst_error": 1e-16, "tolerance": 1e-12}
    bad = tmp_path / "contrib_nohash.json"
    bad.write_text(json.dumps({"tests": [row]}))
    _refused(store, bad, "must carry its sha256")
    # a bundled test in a record that names no suite
    bundled = tmp_path / "no_suite.json"
    bundled.write_text(json.dumps({"tests": [{"id": "snell.refraction", "verdict": "pass"}]}))
    _refused(store, bundled, "no suite_sha256")
    good = tmp_path / "contrib.json"
    good.write_text(json.dumps({"tests": [{**row, "sha256": sha}]}))
    crystalbox("site", "add", good, "--algorithm", "mine", "--version", "1", "--store", store)
    st = sqlite3.connect(store).execute("SELECT status, figure FROM results WHERE algorithm = 'mine'").fetchall()
    assert st == [("pass", 1e-16)]
