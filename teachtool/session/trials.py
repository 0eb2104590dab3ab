"""Trials of a session: ``Trial`` (one read back) and ``TrialWriter`` (one being written)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from teachtool.errors import StorageError
from teachtool.files import SpaceReserve, write_toml_atomic
from teachtool.session.lock import session_lock, stale_note, writer_alive, writer_info
from teachtool.session.recording import SCHEMA_VERSION, TRIAL_FILE, TRIAL_SAMPLES, Recording
from teachtool.session.validation import convert_labels, now_iso, validate_label
from teachtool.session.writer import SampleWriter
from teachtool.types import Sample


@dataclass
class Trial:
    """A trial read back: ``index``, ``meta`` (trial.toml), ``recording`` (samples.csv),
    ``path`` (its folder)."""

    index: int
    meta: dict
    recording: Recording
    path: Path

    @property
    def label(self) -> str | None:
        return self.meta.get("label")

    @property
    def status(self) -> str:
        return self.meta.get("status", "running")


def abort_reason(exc: BaseException) -> str:
    """The abort reason a trial (or recording) gets from the error that ended it: for a disk
    that refused a write, the errno's meaning ("disk: No space left on device (ENOSPC)")."""
    if isinstance(exc, StorageError):
        return f"disk: {exc.reason} ({exc.path})"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def read_as_stale(meta: dict, samples_path: Path) -> dict:
    """``meta`` as readers see it: a ``running`` marker whose writer is gone (no process holds
    samples.csv) is an aborted trial, with the reason said. The file itself is not changed
    (a reader does not write)."""
    if meta.get("status") != "running" or writer_alive(samples_path, meta.get("writer")):
        return meta
    out = dict(meta)
    out["status"] = "aborted"
    out.setdefault("abort_reason", stale_note(meta.get("writer")))
    out["stale_marker"] = True
    return out


class TrialWriter:
    """Writes one trial: samples appended crash-safely to samples.csv, trial.toml rewritten
    atomically on ``finish`` (status "done") or ``abort`` (status "aborted"). Leaving the
    context manager with an exception aborts the trial with the exception as the reason.

    samples.csv is opened (and flocked, ``lock.writer_alive``) before trial.toml says
    "running", so a marker always has its writer's lock to check; the marker also records the
    writer (pid, host, start). A trial.toml the disk refuses leaves no folder behind."""

    def __init__(self, path: Path, index: int, meta: dict, extra_columns: Sequence[str],
                 label_schema: int = SCHEMA_VERSION) -> None:
        # Labels are given in this teachtool's meaning and stored in the session's own schema.
        self._label_schema = int(label_schema)
        self.path = path
        self.index = index
        self.meta = dict(meta)
        self.meta["index"] = index
        self.meta["status"] = "running"
        self.meta.setdefault("started", now_iso())
        self.meta["extra_columns"] = list(extra_columns)
        self.meta["writer"] = writer_info()
        self._writer = SampleWriter(path / TRIAL_SAMPLES, extra_columns)
        try:
            write_toml_atomic(path / TRIAL_FILE, self.meta)
        except BaseException:
            # Nothing sampled yet: remove the header-only samples.csv; the caller removes the
            # folder it claimed.
            self._writer.close_quietly()
            try:
                (path / TRIAL_SAMPLES).unlink()
            except OSError:
                pass
            raise
        self._reserve = SpaceReserve(path)  # room for the final trial.toml on a full disk
        self._done = False

    @property
    def rows(self) -> int:
        return self._writer.rows

    def append(self, sample: Sample, extra: Mapping[str, float] | None = None) -> None:
        self._writer.append(sample, extra)

    def _end(self, status: str, updates: dict) -> None:
        if self._done:
            return
        self._done = True
        try:
            self._writer.close()
        except OSError as e:  # StorageError: the last rows did not reach the disk
            if status == "done":
                # The trial is not done. Say so if the disk still takes the marker; the error
                # is the caller's to report.
                self._write_end("aborted", {"abort_reason": abort_reason(e)}, quiet=True)
                raise
            # already aborting: the reason given stands
        self._write_end(status, updates, quiet=status != "done")

    def _write_end(self, status: str, updates: dict, quiet: bool) -> None:
        self._reserve.release()
        self.meta.update(updates)
        self.meta["status"] = status
        self.meta["index"] = self.index
        self.meta["samples"] = self._writer.rows
        self.meta["finished"] = now_iso()
        self.meta.pop("writer", None)
        if "label" in self.meta and self.meta["label"] is not None:
            self.meta["label"] = validate_label(self.meta["label"])
        try:
            # The session's lock: the final trial.toml must not cross a label being set.
            with session_lock(self.path.parent.parent):
                write_toml_atomic(self.path / TRIAL_FILE,
                                  convert_labels(self.meta, SCHEMA_VERSION, self._label_schema))
        except (StorageError, OSError):
            if not quiet:
                raise
            # On the way out of an error the marker may not be writable (a full disk): the
            # writer's lock is released, so readers see the trial as aborted anyway.

    def finish(self, meta_updates: dict | None = None) -> None:
        self._end("done", dict(meta_updates or {}))

    def abort(self, reason: str) -> None:
        """Mark the trial aborted with ``reason``. Never raises for a disk that refuses the
        marker (see ``_write_end``): it is called on the way out of another error."""
        self._end("aborted", {"abort_reason": str(reason)})

    def __enter__(self) -> "TrialWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort(abort_reason(exc) if exc is not None else exc_type.__name__)
        elif not self._done:
            self.abort("trial writer closed without finish()")
