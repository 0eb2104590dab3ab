"""Who may change a session, and whether the writer of a file is still there.

``session_lock(folder)``: the one lock of a session's metadata. Every read-modify-write of a
session's files (``tag``, ``label``, ``keypoints``, the UI's saves, a trial's numbering and its
final trial.toml) holds it from the read to the write, so two processes changing a session at
once never lose one of the changes. It is an ``fcntl.flock`` on ``<session>/.lock`` (the file
stays; it holds nothing). The kernel drops the lock when its holder dies, so a killed process
never leaves a session locked. Re-entrant within a process (a ``label`` inside another locked
section does not wait for itself), and threads of one process exclude each other too.

``writer_alive(path)``: a sample writer holds an exclusive ``flock`` on the file it appends to
(demo.csv, a trial's samples.csv) for as long as it writes. A ``recording`` / ``running`` marker
whose file nobody holds was left by a writer that is gone (killed, or its final write failed on a
full disk) and is read as aborted.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import threading
import time
from pathlib import Path
from typing import Iterator

from teachtool.errors import UserError
# The writer-liveness primitives live with the other file helpers (SpaceReserve uses them too);
# the session modules take them from here.
from teachtool.files import hold_writer_lock, storage_errors, writer_alive  # noqa: F401

#: The lock file in a session folder.
LOCK_FILE = ".lock"
#: How long ``session_lock`` waits for another process before giving up (seconds). Locked
#: sections are short (a TOML read and write), so a wait this long means a stuck process.
LOCK_WAIT_S = 30.0

# path -> [threading.RLock, fd or None, depth]; guarded by _registry_lock.
_held: dict[str, list] = {}
_registry_lock = threading.Lock()


def _entry(key: str) -> list:
    with _registry_lock:
        e = _held.get(key)
        if e is None:
            e = _held[key] = [threading.RLock(), None, 0]
        return e


def _forget_in_child() -> None:
    # A forked child inherits the parent's lock descriptors: it does not hold the parent's
    # sections, so it forgets them (closing its copy leaves the parent's lock in place).
    global _registry_lock
    for e in _held.values():
        if e[1] is not None:
            try:
                os.close(e[1])
            except OSError:
                pass
    _held.clear()
    _registry_lock = threading.Lock()


os.register_at_fork(after_in_child=_forget_in_child)


def _flock_with_wait(fd: int, path: Path, wait_s: float) -> None:
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() >= deadline:
                raise UserError(f"{path}: another teachtool has held this session's lock for "
                                f"{wait_s:g} s; try again when it has finished") from None
            # Sections under the lock take milliseconds; poll rather than block so a stuck
            # holder gives a message instead of a hang.
            time.sleep(0.01)


def _open_lock_file(path: Path) -> int:
    try:
        return os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as first:
        # A read-only disk with the lock file already there: flock works on a read-only
        # descriptor, and the write the lock protects then names its own file.
        try:
            return os.open(path, os.O_RDONLY | os.O_CLOEXEC)
        except OSError:
            with storage_errors(path):
                raise first from None


@contextlib.contextmanager
def session_lock(folder, wait_s: float = LOCK_WAIT_S) -> Iterator[None]:
    """Hold the lock of the session in ``folder`` for the block (see the module docstring).
    StorageError when the lock file cannot be created (a read-only or full disk: the write
    the lock protects would fail too); UserError after ``wait_s`` seconds of waiting."""
    path = Path(folder) / LOCK_FILE
    key = os.path.realpath(path)
    entry = _entry(key)
    rlock = entry[0]
    rlock.acquire()
    try:
        if entry[2] == 0:
            fd = _open_lock_file(path)
            try:
                _flock_with_wait(fd, path, wait_s)
            except BaseException:
                os.close(fd)
                raise
            entry[1] = fd
        entry[2] += 1
        try:
            yield
        finally:
            entry[2] -= 1
            if entry[2] == 0:
                fd, entry[1] = entry[1], None
                os.close(fd)  # closing the only descriptor releases the flock
    finally:
        rlock.release()


def writer_info() -> dict:
    """What a ``running`` / ``recording`` marker records about its writer: PID, host and start
    time (for a person reading the file, and for ``writer_alive`` where flock is missing)."""
    import socket

    from teachtool.session.validation import now_iso

    return {"pid": os.getpid(), "host": socket.gethostname(), "started": now_iso()}


def stale_note(writer: dict | None) -> str:
    """The abort reason a reader gives a marker whose writer is gone."""
    who = ""
    if isinstance(writer, dict) and "pid" in writer:
        who = f" (pid {writer.get('pid')} on {writer.get('host', '?')}, started " \
              f"{writer.get('started', '?')})"
    return f"the writer{who} is gone: killed, or its last write failed"
