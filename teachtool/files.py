"""Files, read and written the one way the project does: text with errors naming the file, TOML
read with the line of a syntax error, files written by write-then-rename (``atomic_file``,
``write_toml_atomic``), write errors turned into one-line ``StorageError``s naming the path
(``storage_errors``), the probe of a folder before long work (``check_writable``), and the one
converter to TOML-writable values (``toml_safe``).

Imports tomllib and tomli_w only (no mujoco, textual or torch)."""

from __future__ import annotations

import contextlib
import datetime as _dt
import os
import re
import tomllib
from pathlib import Path
from typing import IO, Iterator

import numpy as np
import tomli_w

from teachtool.errors import FileFormatError, StorageError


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


@contextlib.contextmanager
def storage_errors(path, action: str = "cannot write") -> Iterator[None]:
    """Turn an OSError inside the block into a StorageError naming ``path`` and the errno's
    meaning: a write to a full or read-only disk raises OSError without a file name (from
    ``write``, ``flush``, ``fsync``), so the writer, which knows the path, says it."""
    try:
        yield
    except StorageError:
        raise
    except OSError as e:
        raise StorageError(path, e, action) from None


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


@contextlib.contextmanager
def atomic_file(path, mode: str = "w", newline: str | None = "\n") -> Iterator[IO]:
    """Write ``path`` by write-then-rename: yields a file open on a temp file in the same
    folder; when the block ends without error the temp file is fsynced and ``os.replace``d onto
    ``path`` (and the folder fsynced), so ``path`` is always the old or the new version. On any
    error the temp file is removed (a full disk leaves no ``.tmp`` behind) and an OSError is
    raised as a StorageError naming ``path``. ``mode`` "w" (UTF-8 text) or "wb"."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with storage_errors(path):
            if "b" in mode:
                f = open(tmp, mode)
            else:
                f = open(tmp, mode, encoding="utf-8", newline=newline)
            with f:
                yield f
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise
    fsync_dir(path.parent)


def write_toml_atomic(path, data: dict) -> None:
    """Write ``data`` as TOML by write-then-rename (``atomic_file``). None values are left out
    (TOML has no null)."""
    text = tomli_w.dumps(toml_safe(data))
    with atomic_file(path) as f:
        f.write(text)


#: Bytes the writability probe writes: one page, so a file system with no free block fails.
PROBE_BYTES = 4096


def check_writable(folder, what: str = "") -> Path:
    """Fail now, not after an hour of work, when ``folder`` cannot take new files: create it
    if needed, write, fsync and remove a probe temp file in it. StorageError naming the folder
    and the errno's meaning (full disk, read-only file system, no permission); returns the
    folder. ``what`` says what the folder is for, in the message ("sessions folder")."""
    folder = Path(folder)
    label = f"{folder} ({what})" if what else str(folder)
    with storage_errors(label, "cannot create the folder"):
        folder.mkdir(parents=True, exist_ok=True)
    probe = folder / f".teachtool-probe.{os.getpid()}.tmp"
    try:
        with storage_errors(label, "not writable"):
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            try:
                os.write(fd, b"\0" * PROBE_BYTES)
                os.fsync(fd)
            finally:
                os.close(fd)
    finally:
        _unlink_quietly(probe)
    return folder


#: Bytes a writer keeps in reserve for its final metadata (two pages: the temp file of a
#: write-then-rename needs new blocks before the old ones are freed).
RESERVE_BYTES = 8192


RESERVE_PREFIX = ".teachtool-reserve."


def hold_writer_lock(fd: int) -> None:
    """Mark the file open on ``fd`` as being written by this process (see ``writer_alive``).
    Where the file system has no flock the mark is skipped: readers then fall back to the PID
    recorded in the marker (or in the file's name)."""
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pass


def writer_alive(path, writer: dict | None = None) -> bool:
    """Whether a process still writes ``path``: its exclusive flock is held. A missing file has
    no writer. Where flock cannot tell, ``writer`` (the marker's {pid, host}) is checked: a
    process with that PID on this host."""
    import fcntl

    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return False
    except OSError:
        return _pid_alive(writer)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return _pid_alive(writer)
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _pid_alive(writer: dict | None) -> bool:
    import socket

    if not isinstance(writer, dict) or not isinstance(writer.get("pid"), int):
        return False
    if writer.get("host") != socket.gethostname():
        return True  # another machine's process: cannot tell, so do not call it dead
    try:
        os.kill(writer["pid"], 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def remove_stale_reserves(folder) -> list[Path]:
    """Remove the ``.teachtool-reserve.PID`` files in ``folder`` that a killed writer left:
    its PID is not a running process here and no process holds the file's lock (another
    machine's writer on a shared folder does). This process's own and every live process's
    reserves are kept, and so is a file whose name does not end in a PID. Returns the paths
    removed; best effort (a file that cannot be removed stays)."""
    import socket

    removed = []
    try:
        candidates = list(Path(folder).glob(RESERVE_PREFIX + "*"))
    except OSError:
        return removed
    for p in candidates:
        pid_text = p.name[len(RESERVE_PREFIX):]
        if not pid_text.isdigit() or int(pid_text) in (0, os.getpid()):
            continue
        # Kept if its lock is held or its PID runs here (a reserve made without a lock, e.g.
        # by an older teachtool, is still a live process's).
        if writer_alive(p) or _pid_alive({"pid": int(pid_text), "host": socket.gethostname()}):
            continue
        try:
            p.unlink()
        except OSError:
            continue
        removed.append(p)
    return removed


class SpaceReserve:
    """Room kept on the disk for a writer's last word. A writer that may be stopped by a full
    disk (a trial, a recording) makes one when it starts and ``release``s it just before its
    final metadata write, so that write finds free blocks even when the samples filled the
    disk, and the marker says "aborted" instead of staying "running". Best effort: where the
    reserve itself cannot be made, there is none (the readers' stale-marker check remains).

    A killed writer leaves its reserve behind; making a reserve first removes such leftovers
    in the same folder (``remove_stale_reserves``). A live reserve holds an flock on its file
    until released, so a writer on another machine sharing the folder can tell it is live."""

    def __init__(self, folder) -> None:
        remove_stale_reserves(folder)
        self.path: Path | None = Path(folder) / f"{RESERVE_PREFIX}{os.getpid()}"
        self._fd: int | None = None
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o600)
            try:
                os.write(fd, b"\0" * RESERVE_BYTES)
            except OSError:
                os.close(fd)
                raise
            self._fd = fd
            hold_writer_lock(fd)  # no flock here: the PID in the name is what tells
        except OSError:
            self.release()

    def release(self) -> None:
        if self.path is not None:
            _unlink_quietly(self.path)
            self.path = None
        if self._fd is not None:
            try:
                os.close(self._fd)
            except OSError:
                pass
            self._fd = None

    def __del__(self) -> None:  # a writer that never got to its end: no descriptor leaks
        fd, self._fd = getattr(self, "_fd", None), None
        if fd is not None:
            with contextlib.suppress(OSError, TypeError, AttributeError):  # also at exit
                os.close(fd)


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
