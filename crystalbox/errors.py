"""Errors meant for people.

A :class:`UserError` says what is wrong in words a user can act on: the file,
the field (or line) and what was expected. The CLI prints it as one line and
exits with status 2, never with a traceback.
"""
from __future__ import annotations


class UserError(Exception):
    """Bad input from a user: a file, a field, a value, or an impossible request."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None,
                 line: int | None = None):
        self.file = file
        self.field = field
        self.line = line
        self.detail = message
        where = []
        if file:
            where.append(f"{file}" + (f":{line}" if line else ""))
        if field:
            where.append(f"field '{field}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
