"""The crash-safe sample writer: rows appended and flushed to the OS as they are taken, fsynced
at most once a second (``FSYNC_INTERVAL_S``). While it writes it holds an exclusive flock on its
file, so readers can tell a live writer from one that is gone (``lock.writer_alive``); a write
the disk refuses is a ``StorageError`` naming the file."""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path
from typing import IO, Mapping, Sequence

import numpy as np

from teachtool.errors import UserError
from teachtool.files import fsync_dir, storage_errors
from teachtool.session.lock import hold_writer_lock
from teachtool.session.recording import COUNT_MAX, COUNT_MIN, DEMO_COLUMNS, POSE_ABS_MAX, skin_row
from teachtool.types import N_CHANNELS, Sample


#: fsync a sample file at most this often (seconds); rows are flushed to the OS on every append.
FSYNC_INTERVAL_S = 1.0


def _fmt(v: float) -> str:
    """Shortest text that reads back to the same float; integral counts without '.0'."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"cannot write non-finite value {v!r}")
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


class SampleWriter:
    """Crash-safe CSV writer: header ``DEMO_COLUMNS + extra_columns``, one row per ``append``,
    flushed to the OS at once and fsynced at most every ``FSYNC_INTERVAL_S`` seconds.

    Refuses to overwrite an existing file (UserError). Skin of None or NaN writes empty skin
    fields (no reading for that tick). ``rows`` is the number of rows written."""

    def __init__(self, path, extra_columns: Sequence[str] = ()) -> None:
        self.path = Path(path)
        self.extra_columns = list(extra_columns)
        for c in self.extra_columns:
            if c in DEMO_COLUMNS or not re.match(r"^[A-Za-z_][A-Za-z0-9_.]*$", c):
                raise ValueError(f"bad extra column name {c!r}")
        if len(set(self.extra_columns)) != len(self.extra_columns):
            raise ValueError("duplicate extra column names")
        with storage_errors(self.path):
            try:
                self._f: IO[str] | None = open(self.path, "x", encoding="ascii", newline="")
            except FileExistsError:
                raise UserError(f"{self.path}: already exists; refusing to overwrite recorded "
                                "data") from None
        hold_writer_lock(self._f.fileno())
        self.rows = 0
        self._last_n: int | None = None
        self._last_t: float | None = None
        try:
            with storage_errors(self.path):
                self._f.write(",".join(DEMO_COLUMNS + self.extra_columns) + "\n")
                self._f.flush()
                os.fsync(self._f.fileno())
        except BaseException:
            # Nothing recorded yet: a header-only file from a full disk is not kept.
            self.close_quietly()
            try:
                self.path.unlink()
            except OSError:
                pass
            raise
        fsync_dir(self.path.parent)
        self._last_sync = time.monotonic()

    def append(self, sample: Sample, extra: Mapping[str, float] | None = None) -> None:
        if self._f is None:
            raise ValueError(f"{self.path}: writer is closed")
        pose = np.asarray(sample.pose, dtype=float).reshape(-1)
        if pose.size != 6:
            raise ValueError(f"pose has {pose.size} values, expected 6")
        skin = skin_row(sample.skin)
        # The same rules the reader enforces, so a file this writes always reads back.
        if self._last_n is not None and int(sample.n) <= self._last_n:
            raise ValueError(f"sample n={sample.n} does not follow n={self._last_n}")
        if self._last_t is not None and not float(sample.t_s) > self._last_t:
            raise ValueError(f"sample t={sample.t_s} s does not follow t={self._last_t} s")
        if np.any(np.abs(pose) > POSE_ABS_MAX):
            raise ValueError(f"pose {pose.tolist()} is out of range (|value| <= {POSE_ABS_MAX})")
        fin = skin[~np.isnan(skin)]
        if fin.size and (fin.min() < COUNT_MIN or fin.max() > COUNT_MAX):
            raise ValueError("skin counts outside the ADC range 0..65535")
        fields = [str(int(sample.n)), _fmt(sample.t_s), *(_fmt(v) for v in pose)]
        if np.isnan(skin).any():
            fields += [""] * N_CHANNELS
        else:
            fields += [_fmt(v) for v in skin]
        extra = extra or {}
        unknown = set(extra) - set(self.extra_columns)
        if unknown:
            raise ValueError(f"unknown extra columns {sorted(unknown)}")
        for c in self.extra_columns:
            v = extra.get(c)
            fields.append("" if v is None or (isinstance(v, float) and math.isnan(v))
                          else _fmt(v))
        with storage_errors(self.path):
            self._f.write(",".join(fields) + "\n")
            self._f.flush()
        self.rows += 1
        self._last_n = int(sample.n)
        self._last_t = float(sample.t_s)
        now = time.monotonic()
        if now - self._last_sync >= FSYNC_INTERVAL_S:
            with storage_errors(self.path):
                os.fsync(self._f.fileno())
            self._last_sync = now

    def close(self) -> None:
        """Flush, fsync and close (which releases the writer's flock); StorageError when the
        disk refuses the last rows (the file is closed all the same)."""
        if self._f is None:
            return
        f, self._f = self._f, None
        with storage_errors(self.path):
            try:
                f.flush()
                os.fsync(f.fileno())
            finally:
                try:
                    f.close()
                except OSError:
                    # close() flushes again; the rows the disk refused are lost either way,
                    # and the descriptor is closed regardless.
                    pass

    def close_quietly(self) -> None:
        """Close on the way out of an error: whatever the disk says, the file is closed and
        its flock released (the error being handled is the one to report)."""
        try:
            self.close()
        except (OSError, UserError):
            pass

    @property
    def closed(self) -> bool:
        return self._f is None

    def __enter__(self) -> "SampleWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
