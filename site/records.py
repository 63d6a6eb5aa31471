"""Reading a ``crystalbox verify --json`` or ``verify --visual`` record into the store's rows.

A record is checked whole before anything is written: valid JSON, one of the two documents,
every test known, no test twice, and the hashes of the suite (and for a visual record the
scenes) equal to this crystalbox's, so that results recorded side by side answer the same
requests and render the same scenes. A per-test ``status`` (``pass``, ``fail``, ``unsupported``,
``blocked``, ``not run``) is used where the record has one; without it the status follows the
test's ``verdict``.
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from ..errors import UserError
from . import catalogue as C
from .store import STATUSES


def read_json(path: Path, what: str):
    """The JSON document in ``path`` (a UserError naming the file, the line and column otherwise)."""
    if not path.is_file():
        raise UserError(f"the {what} file does not exist", file=str(path))
    raw = path.read_bytes()
    try:
        return json.loads(raw.decode("utf-8")), raw
    except UnicodeDecodeError:
        raise UserError(f"the {what} is not UTF-8 text", file=str(path)) from None
    except json.JSONDecodeError as exc:
        ends_early = exc.pos >= len(raw.rstrip()) or exc.msg.startswith("Unterminated")
        end = "; the file ends before the document does: truncated?" if ends_early else ""
        raise UserError(f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno}){end}",
                        file=str(path)) from None


def kind_of(doc, file: str) -> str:
    if not isinstance(doc, dict) or not isinstance(doc.get("tests"), list):
        raise UserError("expected the output of 'crystalbox verify --json' or 'crystalbox verify --visual' "
                        "(an object with a 'tests' list)", file=file, field="tests")
    if "scenes_sha256" in doc:
        return "visual"
    if "suite_sha256" in doc:
        return "numerical"
    return "contributed"


def status_of(t: dict, file: str, i: int) -> str:
    s = t.get("status")
    if s is not None:
        if _status_word(s) not in STATUSES:
            raise UserError(f"status {s!r} is not one of {', '.join(STATUSES)}", file=file,
                            field=f"tests[{i}].status")
        return _status_word(s)
    v = t.get("verdict")
    if v is None and isinstance(t.get("passed"), bool):
        v = "pass" if t["passed"] else "fail"
    if not isinstance(v, str) or v.lower() not in STATUSES:
        raise UserError(f"expected a 'status' or a 'verdict' ({', '.join(STATUSES)}), found {v!r}", file=file,
                        field=f"tests[{i}].verdict")
    v = v.lower()
    if v == "fail" and t.get("message") == "not run":
        return "not run"
    return v


def _status_word(s) -> str | None:
    """A status as the store spells it (``verify --json`` writes ``not_run``)."""
    return s.lower().replace("_", " ") if isinstance(s, str) else None


def _num(x):
    if isinstance(x, bool) or x is None:
        return None
    if isinstance(x, (int, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, str) and x in ("inf", "nan", "-inf"):
        return None
    return None


def figure_of(t: dict, kind: str) -> tuple[float | None, str]:
    """The one number a matrix cell shows, and its words."""
    if kind == "numerical" or "worst_error" in t:
        w = t.get("worst_error")
        tol = t.get("tolerance")
        unit = f" {t['unit']}" if t.get("unit") else ""
        val = _num(w)
        txt = f"worst {val:.2e}" if val is not None else f"worst {w}"
        if isinstance(tol, (int, float)):
            txt += f" (tol {tol:g}{unit})"
        return val, txt
    for f in t.get("figures") or []:
        if isinstance(f, dict) and f.get("verdict") is not None:
            m, e = _num(f.get("measured")), _num(f.get("expected"))
            unit = f.get("unit") or ""
            if m is None:
                return None, str(f.get("figure", ""))
            return m, (f"{m:.5g}" + (f" vs {e:.5g}" if e is not None else "") + (f" {unit}" if unit else ""))
    m = _num(t.get("measured"))
    return m, (f"{m:.5g}" if m is not None else "")


def check_hashes(doc: dict, kind: str, file: str) -> str:
    """The record's suite hash, when it is this crystalbox's (a UserError otherwise)."""
    from ..verify.hashes import numerical_suite_sha256, visual_suite_sha256

    here = numerical_suite_sha256() if kind == "numerical" else visual_suite_sha256()
    got = doc.get("suite_sha256")
    if got != here:
        raise UserError(f"suite_sha256 {got!r} is not this crystalbox's {kind} suite ({here}): the record "
                        "answers other requests or measures otherwise; rerun it with this version",
                        file=file, field="suite_sha256")
    if kind == "visual":
        from ..scenes.loader import load_scene

        scenes = doc.get("scenes_sha256")
        if not isinstance(scenes, dict):
            raise UserError("expected an object of scene name -> sha256", file=file, field="scenes_sha256")
        for name, sha in scenes.items():
            try:
                ours = load_scene(name).sha256
            except UserError:
                raise UserError(f"scene {name!r} is not a bundled scene", file=file,
                                field=f"scenes_sha256.{name}") from None
            if sha != ours:
                raise UserError(f"scene {name!r} has sha256 {str(sha)[:16]}..., the bundled one {ours[:16]}...: "
                                "the record rendered another scene", file=file, field=f"scenes_sha256.{name}")
    return here


def parse_record(path: Path, contributed: dict[str, dict]) -> dict:
    """Everything ``site add`` records from ``path``: kind, document, hashes and per-test rows."""
    file = str(path)
    doc, raw = read_json(path, "results")
    kind = kind_of(doc, file)
    suite = check_hashes(doc, kind, file) if kind != "contributed" else None
    known = C.numerical_ids() if kind == "numerical" else C.VISUAL_IDS if kind == "visual" else set()
    rows, seen = [], {}
    for i, t in enumerate(doc["tests"]):
        if not isinstance(t, dict) or not isinstance(t.get("id"), str):
            raise UserError("expected a test object with a string 'id'", file=file, field=f"tests[{i}].id")
        tid = t["id"]
        if tid in seen:
            raise UserError(f"test {tid!r} appears twice (also tests[{seen[tid]}])", file=file,
                            field=f"tests[{i}].id")
        seen[tid] = i
        if tid in contributed:
            if t.get("sha256") != contributed[tid]["sha256"]:
                raise UserError(f"a result of the contributed test {tid!r} must carry its sha256 "
                                f"{contributed[tid]['sha256'][:16]}... (found {t.get('sha256')!r})", file=file,
                                field=f"tests[{i}].sha256")
        elif kind == "contributed" and tid in C.numerical_ids() | C.VISUAL_IDS:
            raise UserError(f"test {tid!r} is a bundled test, but the record has no suite_sha256 (numerical) or "
                            "scenes_sha256 (visual): add the file crystalbox verify wrote, which names the "
                            "suite it ran", file=file, field="suite_sha256")
        elif tid not in known:
            raise UserError(f"unknown test {tid!r}: not a {kind if kind != 'contributed' else 'contributed'} "
                            "test of this crystalbox (see 'crystalbox verify --list' and docs/site.md)",
                            file=file, field=f"tests[{i}].id")
        status = status_of(t, file, i)
        fig, txt = figure_of(t, kind)
        rows.append({"index": i, "test_id": tid, "status": status, "figure": fig, "figure_text": txt, "record": t})
    if not rows:
        raise UserError("the record has no tests", file=file, field="tests")
    case_set = None
    if kind == "numerical":
        settings = doc.get("settings") or {}
        try:
            hashes = case_set_hashes(int(settings.get("cases", 5000)), int(settings.get("seed", 20260114)))
        except (TypeError, ValueError):
            raise UserError("expected whole numbers of cases and a seed", file=file, field="settings") from None
        case_set = hashes["all"]
        for r in rows:
            t = r["record"]
            got, name = t.get("case_set_sha256"), t.get("case_set")
            if (name == "all" and settings.get("only")) or doc.get("stopped") or doc.get("model_failures"):
                continue  # a run of some sets, or one cut short: its hashes cover what it sent
            if got is not None and name in hashes and got != hashes[name]:
                raise UserError(f"case_set_sha256 {got!r} of case set {name!r} is not the suite's for the record's "
                                f"settings (cases {settings.get('cases')}, seed {settings.get('seed')}): "
                                f"{hashes[name]}", file=file, field=f"tests[{r['index']}].case_set_sha256")
    return {"kind": kind, "doc": doc, "rows": rows, "suite_sha256": suite, "case_set_sha256": case_set,
            "source_sha256": hashlib.sha256(raw).hexdigest()}


def case_set_lines(n_set: int, cases: int, seed: int):
    """The JSON lines of case set ``n_set``'s requests as the suite sends them (first stage), each as
    the suite hashes it (:func:`~crystalbox.verify.numerical.suite.requests_sha256`)."""
    from ..verify import numerical

    cfg = numerical.Config(cases=cases, seed=seed)
    for reqs, _data in numerical.case_set_requests(n_set, cfg):
        for r in reqs:
            yield json.dumps(r, sort_keys=True, separators=(",", ":"))


def case_set_hashes(cases: int, seed: int) -> dict[str, str]:
    """Each case set's hash by set name, and under ``all`` the whole run's (the ``all.*`` laws see
    every set), as ``crystalbox verify`` records them (:func:`~crystalbox.verify.numerical.suite.set_sha256`)."""
    from ..verify import numerical
    from ..verify.numerical.suite import requests_sha256, set_sha256

    cfg = numerical.Config(cases=cases, seed=seed)
    out = {cs.name: set_sha256([requests_sha256(reqs).hexdigest() for reqs, _d in numerical.case_set_requests(k, cfg)])
           for k, cs in enumerate(numerical.CASE_SETS)}
    out["all"] = hashlib.sha256("".join(out.values()).encode()).hexdigest()[:16]
    return out
