"""Files, read and written the one way the project does: text with errors naming the file, TOML
read with the line of a syntax error, TOML written by write-then-rename, and the one converter
to TOML-writable values (``toml_safe``).

Imports tomllib and tomli_w only (no mujoco, textual or torch)."""

from __future__ import annotations

import datetime as _dt
import os
import re
import tomllib
from pathlib import Path

import numpy as np
import tomli_w

from teachtool.errors import FileFormatError


def fsync_dir(path: Path) -> None:
    """fsync a folder (so a rename in it survives a power cut); a no-op where unsupported."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def read_text(path: Path) -> str:
    """A file's text, or a FileFormatError naming it (missing, unreadable, not UTF-8 with the
    line of the first bad byte)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FileFormatError(path, "file not found") from None
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {e.strerror}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FileFormatError(path, "not a text file (invalid UTF-8)",
                              line=raw[: e.start].count(b"\n") + 1) from None


def toml_safe(obj):
    """The one converter to TOML-writable values (rig info, judge details, UI state, metadata):
    numpy scalars and arrays to Python, paths to strings, None dropped (TOML has no null),
    dates kept, anything else unknown as its string."""
    if isinstance(obj, dict):
        return {str(k): toml_safe(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [toml_safe(v) for v in obj if v is not None]
    if isinstance(obj, np.ndarray):
        return toml_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (str, int, float, bool, _dt.date, _dt.time)):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def write_toml_atomic(path, data: dict) -> None:
    """Write ``data`` as TOML by write-then-rename: a temp file in the same folder, fsync,
    ``os.replace``, fsync of the folder. None values are left out (TOML has no null)."""
    path = Path(path)
    text = tomli_w.dumps(toml_safe(data))
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    fsync_dir(path.parent)


_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def read_toml(path) -> dict:
    """The one TOML reader: a file's tables, or FileFormatError naming the file (missing,
    unreadable, not UTF-8, or a syntax error with its line and column)."""
    path = Path(path)
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = _TOML_POS.search(msg)
        line = int(m.group(1)) if m else None
        detail = _TOML_POS.sub("", msg).strip()
        if m:
            detail += f" (column {m.group(2)})"
        raise FileFormatError(path, f"TOML syntax error: {detail}", line=line)


def toml_line(path: Path, key: str) -> int | None:
    """Line where a top-level ``key =`` appears, for error messages."""
    try:
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.match(rf"^\s*{re.escape(key)}\s*=", line):
                return i
    except OSError:
        pass
    return None
