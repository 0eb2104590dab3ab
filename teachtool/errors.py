"""Errors a user can cause. The CLI prints their message on one line (no traceback) and exits 2;
the UI shows it as a notification."""

from __future__ import annotations


class UserError(Exception):
    """Something the user can fix: a bad argument, a missing or malformed file."""


class FileFormatError(UserError):
    """A file that does not parse or validate. The message names the file, and the line and
    column/field where known: ``path:line: column 'x': what is wrong``."""

    def __init__(self, path, message: str, line: int | None = None, column: str | None = None):
        self.path = str(path)
        self.line = line
        self.column = column
        self.detail = message
        where = self.path + (f":{line}" if line is not None else "")
        col = f" column {column!r}:" if column is not None else ""
        super().__init__(f"{where}:{col} {message}")


class SpecError(UserError, ValueError):
    """A malformed spec string on the command line (object, rig, keypoint list)."""
