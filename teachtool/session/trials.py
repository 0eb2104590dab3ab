"""Trials of a session: ``Trial`` (one read back) and ``TrialWriter`` (one being written)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

from teachtool.files import write_toml_atomic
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


class TrialWriter:
    """Writes one trial: samples appended crash-safely to samples.csv, trial.toml rewritten
    atomically on ``finish`` (status "done") or ``abort`` (status "aborted"). Leaving the
    context manager with an exception aborts the trial with the exception as the reason."""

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
        write_toml_atomic(path / TRIAL_FILE, self.meta)
        self._writer = SampleWriter(path / TRIAL_SAMPLES, extra_columns)
        self._done = False

    @property
    def rows(self) -> int:
        return self._writer.rows

    def append(self, sample: Sample, extra: Mapping[str, float] | None = None) -> None:
        self._writer.append(sample, extra)

    def _end(self, status: str, updates: dict) -> None:
        if self._done:
            return
        self._writer.close()
        self.meta.update(updates)
        self.meta["status"] = status
        self.meta["index"] = self.index
        self.meta["samples"] = self._writer.rows
        self.meta["finished"] = now_iso()
        if "label" in self.meta and self.meta["label"] is not None:
            self.meta["label"] = validate_label(self.meta["label"])
        write_toml_atomic(self.path / TRIAL_FILE,
                          convert_labels(self.meta, SCHEMA_VERSION, self._label_schema))
        self._done = True

    def finish(self, meta_updates: dict | None = None) -> None:
        self._end("done", dict(meta_updates or {}))

    def abort(self, reason: str) -> None:
        self._end("aborted", {"abort_reason": str(reason)})

    def __enter__(self) -> "TrialWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort(f"{exc_type.__name__}: {exc}" if exc else exc_type.__name__)
        elif not self._done:
            self.abort("trial writer closed without finish()")
