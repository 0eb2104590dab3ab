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


def os_error_text(err: OSError) -> str:
    """The meaning of an OSError's errno in words, with its symbolic name: "No space left on
    device (ENOSPC)"."""
    import errno as _errno
    import os as _os

    code = getattr(err, "errno", None)
    if code is None:
        return str(err) or type(err).__name__
    name = _errno.errorcode.get(code)
    text = err.strerror or _os.strerror(code)
    return f"{text} ({name})" if name else text


class StorageError(UserError, OSError):
    """A file or folder that could not be written or created: a full disk, a read-only file
    system, no permission. Something the user can fix (free space, remount, fix permissions),
    so the CLI prints it on one line and exits 2. Still an OSError, so code that handles the
    OSError it replaces keeps doing so.

    ``path`` the file or folder; ``errno`` the OSError's number (``errno.ENOSPC`` ...);
    ``reason`` its meaning in words ("No space left on device (ENOSPC)")."""

    def __init__(self, path, err: OSError, action: str = "cannot write") -> None:
        self.reason = os_error_text(err)
        Exception.__init__(self, f"{path}: {action}: {self.reason}")
        self.path = str(path)
        self.errno = getattr(err, "errno", None)
        self.strerror = getattr(err, "strerror", None)
        self.filename = str(path)

    def __str__(self) -> str:  # OSError's own would print "[Errno 28] ..." when it has one
        return str(self.args[0])
