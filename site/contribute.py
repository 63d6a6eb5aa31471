"""Contributions to the store: an algorithm's results (``site add``) and new tests (``site add-test``).

A contributed visual test is a scene file, checked by the scene format's own schema and loader
(:func:`crystalbox.scenes.loader.load_scene`), with its expected figures; a contributed numerical
test is a case set of interface-protocol requests (JSON lines), each checked by the bundled
protocol server's request parser (the same checks a model's requests get), with the invariants
its answers must satisfy. Both are checked whole before the store is written.
"""
from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from ..errors import UserError
from . import catalogue as C
from .records import parse_record, read_json
from .store import Store, insert_run, utc_now

ID_PATTERN = r"^[a-z0-9][a-z0-9_.-]*$"

#: the invariants a contributed numerical test may state (docs/scene-format.md, numerical tests)
NUMERICAL_CHECKS = ("power_sum", "coplanar", "reflection_law", "snell", "tir", "wave_power",
                    "degree_of_polarization", "linear", "polarized_along", "right_angle", "walk_off_deg",
                    "parallel_exit")

_FIGURE = {"type": "object", "required": ["figure", "expected", "tolerance"], "additionalProperties": False,
           "properties": {"figure": {"type": "string", "minLength": 1},
                          "expected": {"type": ["number", "null"]},
                          "tolerance": {"type": "string", "minLength": 1},
                          "unit": {"type": "string"}}}
_EXPECT = {"type": "object", "required": ["check"],
           "properties": {"check": {"enum": list(NUMERICAL_CHECKS)}, "tolerance": {"type": "number", "minimum": 0}}}
_COMMON = {"id": {"type": "string", "pattern": ID_PATTERN}, "section": {"type": "string", "minLength": 1},
           "statement": {"type": "string", "minLength": 1}, "effect": {"type": "string", "minLength": 1},
           "source": {"type": "string"}}
EXPECTED_VISUAL = {"type": "object", "required": ["id", "section", "statement", "figures"],
                   "additionalProperties": False,
                   "properties": {**_COMMON, "figures": {"type": "array", "minItems": 1, "items": _FIGURE}}}
EXPECTED_NUMERICAL = {"type": "object", "required": ["id", "section", "statement", "expect"],
                      "additionalProperties": False,
                      "properties": {**_COMMON, "expect": {"type": "array", "minItems": 1, "items": _EXPECT}}}


def add_results(store: Store, path: Path, algorithm: str, version: str) -> dict:
    """Record ``path`` (a verify --json or verify --visual record) under ``algorithm`` ``version``."""
    for name, value in (("--algorithm", algorithm), ("--version", version)):
        if not value or not value.strip() or len(value) > 100:
            raise UserError("expected a non-empty name of at most 100 characters", field=name)
    contributed = {t["id"]: t for t in store.contributed_tests()}
    rec = parse_record(path, contributed)
    store.write(lambda con: insert_run(
        con, algorithm=algorithm, version=version, kind=rec["kind"], doc=rec["doc"], rows=rec["rows"],
        source_file=str(path), source_sha256=rec["source_sha256"], suite_sha256=rec["suite_sha256"],
        case_set_sha256=rec["case_set_sha256"]))
    return rec


def _schema_check(doc, schema, file: str) -> None:
    import jsonschema

    errors = sorted(jsonschema.Draft202012Validator(schema).iter_errors(doc), key=lambda er: list(er.path))
    if errors:
        er = errors[0]
        where = ".".join(str(p) for p in er.path) or "(top level)"
        raise UserError(f"{er.message}", file=file, field=where)


def _check_requests(path: Path) -> tuple[list[dict], str]:
    from ..verify.server import RequestError, solve_request

    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read the case set: {exc}", file=str(path)) from None
    reqs, ids = [], set()
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            req = json.loads(line)
        except json.JSONDecodeError as exc:
            raise UserError(f"line {n} is not valid JSON: {exc.msg}", file=str(path), line=n) from None
        if not isinstance(req, dict) or not isinstance(req.get("id"), str):
            raise UserError(f"line {n}: a request is an object with a string 'id' (docs/interface-protocol.md)",
                            file=str(path), line=n, field="id")
        if req["id"] in ids:
            raise UserError(f"line {n}: request id {req['id']!r} is used twice", file=str(path), line=n, field="id")
        ids.add(req["id"])
        try:
            solve_request(req)
        except RequestError as exc:
            raise UserError(f"line {n}: not a valid protocol request: {exc.message}", file=str(path), line=n) \
                from None
        reqs.append(req)
    if not reqs:
        raise UserError("the case set has no requests", file=str(path))
    return reqs, text


def add_test(store: Store, source: Path, expected: Path) -> dict:
    """Check and record a contributed test: a scene (.toml) or a case set (.jsonl) with its expectations."""
    if source.suffix.lower() not in (".toml", ".jsonl"):
        raise UserError("expected a scene file (.toml) or a numerical case set (.jsonl)", file=str(source))
    kind = "visual" if source.suffix.lower() == ".toml" else "numerical"
    exp, _raw = read_json(expected, "expected")
    _schema_check(exp, EXPECTED_VISUAL if kind == "visual" else EXPECTED_NUMERICAL, str(expected))
    if kind == "visual":
        from ..scenes.loader import load_scene

        scene = load_scene(source)
        text = scene.path.read_text(encoding="utf-8")
        effect = exp.get("effect") or "contributed scene"
        name = scene.name
    else:
        _reqs, text = _check_requests(source)
        effect = exp.get("effect") or "contributed case set"
        name = source.name
    tid = exp["id"]
    if tid in C.known_ids() or not re.match(ID_PATTERN, tid):
        raise UserError(f"test id {tid!r} is a bundled test's: choose another", file=str(expected), field="id")
    sha = hashlib.sha256(text.encode("utf-8") + json.dumps(exp, sort_keys=True).encode()).hexdigest()

    def apply(con):
        if con.execute("SELECT 1 FROM tests WHERE id = ?", (tid,)).fetchone():
            raise UserError(f"the store already holds a test {tid!r}", file=str(expected), field="id")
        con.execute("INSERT INTO tests (id, kind, section, statement, effect, source_name, source_text, expected, "
                    "sha256, added_utc) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (tid, kind, exp["section"], exp["statement"], effect, name, text, json.dumps(exp), sha,
                     utc_now()))

    store.write(apply)
    return {"id": tid, "kind": kind, "sha256": sha}
