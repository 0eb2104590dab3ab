"""Errors a user can cause. The CLI prints their message on one line (no traceback) and exits 2;
the UI shows it as a notification.

Exit codes of ``teachtool``: 0 done; 2 a usage mistake (a bad option, number, spec or file:
``UserError`` and argparse's own errors, before any work starts where it can be known then); 3 a
rig fault (``teachtool.rig.base.RigError``: protective stop, lost link, unreachable controller);
130 interrupted. A malformed rig spec is a ``SpecError`` (2), not a rig fault: nothing was
asked of the hardware yet. Out-of-range numbers raise ``teachtool.ranges.RangeError``."""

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
