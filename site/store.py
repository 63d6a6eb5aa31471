"""The results store: one SQLite file (stdlib ``sqlite3``) of runs, per-test results and contributed tests.

The schema (docs/site.md) is :data:`SCHEMA`. Every write is one transaction, and a record is
checked whole before the store is opened for writing, so a refused record leaves the file as
it was (byte for byte; a store that did not exist is not created).
"""
from __future__ import annotations

import json
import platform
import sqlite3
import time
from pathlib import Path

from ..errors import UserError

SCHEMA_VERSION = 1
DEFAULT_STORE = "crystalbox-results.sqlite"

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY,
    algorithm TEXT NOT NULL,
    version TEXT NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('numerical', 'visual', 'contributed')),
    suite_sha256 TEXT,
    case_set_sha256 TEXT,
    crystalbox_version TEXT,
    source_file TEXT NOT NULL,
    source_sha256 TEXT NOT NULL,
    added_utc TEXT NOT NULL,
    added_on TEXT NOT NULL,
    document TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS results (
    run_id INTEGER NOT NULL REFERENCES runs (id),
    algorithm TEXT NOT NULL,
    version TEXT NOT NULL,
    test_id TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('pass', 'fail', 'unsupported', 'blocked', 'not run')),
    figure REAL,
    figure_text TEXT NOT NULL,
    record TEXT NOT NULL,
    UNIQUE (algorithm, version, test_id)
);
CREATE TABLE IF NOT EXISTS tests (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL CHECK (kind IN ('visual', 'numerical')),
    section TEXT NOT NULL,
    statement TEXT NOT NULL,
    effect TEXT NOT NULL,
    source_name TEXT NOT NULL,
    source_text TEXT NOT NULL,
    expected TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    added_utc TEXT NOT NULL
);
"""

STATUSES = ("pass", "fail", "unsupported", "blocked", "not run")


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def machine() -> str:
    """Where something was computed, in words (host, system, processor count)."""
    import os

    return f"{platform.node() or 'unknown host'} ({platform.system()} {platform.machine()}, " \
           f"{os.cpu_count()} CPUs, Python {platform.python_version()})"


class Store:
    """A results store at ``path`` (read with :meth:`read`, written with :meth:`write`)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def _check_file(self):
        if self.path.is_dir():
            raise UserError("is a folder, not a results store (an SQLite file)", file=str(self.path),
                            field="--store")

    def read(self) -> sqlite3.Connection | None:
        """A read-only connection, or None when the store does not exist yet."""
        self._check_file()
        if not self.path.exists():
            return None
        try:
            con = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True)
            con.row_factory = sqlite3.Row
            self._check_schema(con)
        except sqlite3.DatabaseError as exc:
            raise UserError(f"not a crystalbox results store: {exc}", file=str(self.path), field="--store") \
                from None
        return con

    def _check_schema(self, con):
        try:
            row = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        except sqlite3.DatabaseError:
            row = None
        if row is None or row[0] != str(SCHEMA_VERSION):
            raise UserError(f"not a crystalbox results store of schema version {SCHEMA_VERSION} "
                            f"(found {row[0] if row else 'no meta table'})", file=str(self.path), field="--store")

    def write(self, apply) -> None:
        """Run ``apply(connection)`` in one transaction (creating the store when new)."""
        self._check_file()
        if not self.path.parent.is_dir():
            raise UserError("the store's folder does not exist", file=str(self.path.parent), field="--store")
        new = not self.path.exists()
        try:
            con = sqlite3.connect(self.path, isolation_level=None)
        except sqlite3.Error as exc:
            raise UserError(f"cannot open the results store: {exc}", file=str(self.path), field="--store") from None
        con.row_factory = sqlite3.Row
        try:
            con.execute("BEGIN IMMEDIATE")
            if new:
                for statement in SCHEMA.split(";"):
                    if statement.strip():
                        con.execute(statement)
                con.execute("INSERT INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
            else:
                self._check_schema(con)
            apply(con)
            con.execute("COMMIT")
        except BaseException:
            if con.in_transaction:
                con.execute("ROLLBACK")
            con.close()
            if new:
                self.path.unlink(missing_ok=True)
            raise
        con.close()

    # ------------------------------------------------------------------ queries
    def _rows(self, sql, args=()):
        con = self.read()
        if con is None:
            return []
        try:
            return [dict(r) for r in con.execute(sql, args)]
        finally:
            con.close()

    def runs(self) -> list[dict]:
        return self._rows("SELECT * FROM runs ORDER BY id")

    def results(self) -> list[dict]:
        return self._rows("SELECT * FROM results ORDER BY run_id, rowid")

    def contributed_tests(self) -> list[dict]:
        return self._rows("SELECT * FROM tests ORDER BY id")

    def has_algorithm(self, algorithm: str) -> bool:
        return bool(self._rows("SELECT id FROM runs WHERE algorithm = ?", (algorithm,)))

    def has_run(self, algorithm: str, version: str, kind: str) -> bool:
        return bool(self._rows("SELECT id FROM runs WHERE algorithm = ? AND version = ? AND kind = ?",
                               (algorithm, version, kind)))


def insert_run(con, *, algorithm, version, kind, doc, rows, source_file, source_sha256,
               suite_sha256=None, case_set_sha256=None) -> int:
    """Insert one run and its per-test rows; a duplicate (algorithm, version, test) is refused."""
    for r in rows:
        dup = con.execute("SELECT run_id FROM results WHERE algorithm = ? AND version = ? AND test_id = ?",
                          (algorithm, version, r["test_id"])).fetchone()
        if dup is not None:
            raise UserError(f"the store already holds a result of {r['test_id']!r} for algorithm {algorithm!r} "
                            f"version {version!r} (run {dup[0]}): give another --version, or use another "
                            "--store", file=source_file, field=f"tests[{r['index']}].id")
    cur = con.execute(
        "INSERT INTO runs (algorithm, version, kind, suite_sha256, case_set_sha256, crystalbox_version, "
        "source_file, source_sha256, added_utc, added_on, document) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        (algorithm, version, kind, suite_sha256, case_set_sha256, doc.get("crystalbox_version"),
         str(source_file), source_sha256, utc_now(), machine(), json.dumps(doc)))
    run_id = cur.lastrowid
    con.executemany(
        "INSERT INTO results (run_id, algorithm, version, test_id, status, figure, figure_text, record) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        [(run_id, algorithm, version, r["test_id"], r["status"], r["figure"], r["figure_text"],
          json.dumps(r["record"])) for r in rows])
    return run_id
