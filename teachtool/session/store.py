"""``Session``: a session folder (its metadata, demonstration, template and trials) and
``list_sessions``."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Sequence

from teachtool.errors import FileFormatError, UserError
from teachtool.files import read_toml, toml_safe, write_toml_atomic
from teachtool.session.reader import read_samples_csv
from teachtool.session.recording import (
    DEMO_FILE, Recording, SCHEMA_VERSION, SESSION_FILE, TEMPLATE_FILE, TRIALS_DIR, TRIAL_FILE,
    TRIAL_SAMPLES,
)
from teachtool.session.lock import LOCK_FILE, session_lock, stale_note, writer_alive, writer_info
from teachtool.session.trials import Trial, TrialWriter, read_as_stale
from teachtool.session.validation import (
    check_outcome_code, convert_labels, now_iso, validate_name, validate_session_meta,
    validate_trial_meta,
)
from teachtool.session.writer import SampleWriter
from teachtool.types import CHANNEL_MAP


class Session:
    """A session folder. ``meta`` is the contents of session.toml; call ``save_meta`` after
    changing it. ``warnings`` collects what readers tolerated (broken trials, torn lines)."""

    def __init__(self, path, meta: dict) -> None:
        self.path = Path(path)
        self.meta = meta
        # The folder name is the session's name (a copied or renamed folder is its own
        # session); meta["name"] keeps the name it was recorded under.
        self.name = self.path.name or str(meta.get("name", ""))
        self.warnings: list[str] = []

    @property
    def schema_version(self) -> int:
        """The schema this session's files were written with (1 if unsaid)."""
        v = self.meta.get("schema_version", 1)
        return v if isinstance(v, int) and not isinstance(v, bool) else 1

    # -- creating and opening --

    @classmethod
    def create(cls, root, name: str, meta: dict | None = None) -> "Session":
        """Make ``root/name`` with a session.toml. Refuses a folder that exists and is not
        empty (UserError), so nothing recorded is ever overwritten."""
        validate_name(name)
        root = Path(root)
        path = root / name
        if path.exists():
            if not path.is_dir():
                raise UserError(f"{path}: exists and is not a session folder")
            if any(path.iterdir()):
                raise UserError(f"session {name!r} already exists at {path}; choose another "
                                "name or remove it")
        from teachtool.files import storage_errors

        with storage_errors(root, "cannot create the sessions folder"):
            root.mkdir(parents=True, exist_ok=True)
        made = not path.exists()
        with storage_errors(path, "cannot create the session folder"):
            path.mkdir(exist_ok=True)
        full = {
            "schema_version": SCHEMA_VERSION,
            "name": name,
            "created": now_iso(),
            "rig": "",
            "object": "",
            "rate_hz": 10.0,
            "channels": list(CHANNEL_MAP),
            "seed": 0,
            "notes": "",
            "source": "",
            "samples": 0,
            "duration_s": 0.0,
            "dropped_frames": 0,
        }
        full.update({k: v for k, v in (meta or {}).items() if v is not None})
        full["schema_version"] = SCHEMA_VERSION
        full["name"] = name
        s = cls(path, full)
        try:
            validate_session_meta(path / SESSION_FILE, toml_safe(full))
            s.save_meta()
        except BaseException:
            if made:
                # A disk that refuses session.toml leaves no half-made session folder.
                _remove_quietly(path / LOCK_FILE)
                _rmdir_quietly(path)
            raise
        return s

    @classmethod
    def open(cls, path) -> "Session":
        """Open a session folder, validating session.toml (FileFormatError naming the field)."""
        path = Path(path)
        if not path.is_dir():
            raise UserError(f"{path}: " + ("is a file, not a session folder" if path.exists()
                                           else "no such session folder"))
        f = path / SESSION_FILE
        if not f.exists():
            raise FileFormatError(f, "missing: not a session folder (no session.toml)")
        meta = read_toml(f)
        validate_session_meta(f, meta)
        if isinstance(meta.get("created"), _dt.datetime):
            meta["created"] = meta["created"].isoformat()
        s = cls(path, meta)
        if meta.get("status") == "recording" and not writer_alive(s.demo_path,
                                                                  meta.get("writer")):
            # The recorder is gone without its final metadata (killed, or a full disk refused
            # it): read as aborted, never as a recording in progress.
            meta["status"] = "aborted"
            meta.setdefault("abort_reason", stale_note(meta.get("writer")))
            s.stale_marker = True
        return s

    #: True when session.toml said "recording" but its recorder is gone (read as aborted).
    stale_marker = False

    def locked(self):
        """The session's metadata lock (``lock.session_lock``): hold it from reading a file of
        the session to writing it back, so a concurrent change is not lost."""
        return session_lock(self.path)

    def save_meta(self) -> None:
        with self.locked():
            write_toml_atomic(self.path / SESSION_FILE, self.meta)

    def mark_recording(self) -> None:
        """Say in session.toml that the demonstration is being recorded, and by whom (the
        demo writer must be open: its flock is what readers check)."""
        self.meta["status"] = "recording"
        self.meta["writer"] = writer_info()
        self.save_meta()

    # -- the demonstration --

    @property
    def demo_path(self) -> Path:
        return self.path / DEMO_FILE

    def has_demo(self) -> bool:
        return self.demo_path.exists()

    def demo_writer(self) -> SampleWriter:
        return SampleWriter(self.demo_path)

    def load_demo(self) -> Recording:
        if not self.demo_path.exists():
            raise UserError(f"session {self.name!r} has no demonstration ({self.demo_path} "
                            "missing): record one first")
        rec = read_samples_csv(self.demo_path, extra_columns=[])
        self.warnings.extend(rec.warnings)
        return rec

    @property
    def phase_boundaries(self) -> dict[str, int]:
        return dict(self.meta.get("phase_boundaries", {}))

    # -- the template --

    @property
    def template_path(self) -> Path:
        return self.path / TEMPLATE_FILE

    def load_template(self) -> dict | None:
        if not self.template_path.exists():
            return None
        return read_toml(self.template_path)

    def template_stamp(self) -> str | None:
        """A fingerprint of template.toml as it is on disk now (None: no template), to tell
        later whether someone else changed it."""
        import hashlib

        try:
            return hashlib.sha1(self.template_path.read_bytes()).hexdigest()
        except FileNotFoundError:
            return None

    def save_template(self, data: dict, expect_stamp: object = ...) -> None:
        """Write template.toml. A read-modify-write that reads and writes at once (``tag``)
        holds ``locked()`` around both; one that keeps the template for a while (the UI)
        passes the ``template_stamp()`` it read as ``expect_stamp``, and a template changed
        since is refused (UserError) instead of overwritten."""
        with self.locked():
            if expect_stamp is not ... and self.template_stamp() != expect_stamp:
                raise UserError(f"{self.template_path}: changed by another program since it "
                                "was opened (e.g. 'teachtool tag'); not overwritten: open the "
                                "session again to see the change")
            write_toml_atomic(self.template_path, data)

    # -- trials --

    @property
    def trials_path(self) -> Path:
        return self.path / TRIALS_DIR

    def trial_indices(self) -> list[int]:
        if not self.trials_path.is_dir():
            return []
        return sorted(int(p.name) for p in self.trials_path.iterdir()
                      if p.is_dir() and p.name.isdigit())

    def new_trial(self, meta: dict, extra_columns: Sequence[str] = ()) -> TrialWriter:
        """Start trial ``trials/<n>/`` at the next free n (0-based); trial.toml says
        status="running" until the writer finishes or aborts."""
        from teachtool.files import storage_errors

        with self.locked():
            with storage_errors(self.trials_path, "cannot create the trials folder"):
                self.trials_path.mkdir(exist_ok=True)
            idx = (max(self.trial_indices()) + 1) if self.trial_indices() else 0
            while True:
                p = self.trials_path / str(idx)
                # Under the lock no other teachtool numbers a trial; the exclusive mkdir also
                # keeps out a writer that does not lock (an older version).
                with storage_errors(p, "cannot create the trial folder"):
                    try:
                        p.mkdir()
                        break
                    except FileExistsError:
                        idx += 1
            try:
                return TrialWriter(p, idx, meta, extra_columns,
                                   label_schema=self.schema_version)
            except BaseException:
                _rmdir_quietly(p)  # a trial the disk refused leaves no empty folder
                raise

    def trial_path(self, index: int) -> Path:
        return self.trials_path / str(int(index))

    def load_trial_meta(self, index: int) -> dict:
        p = self.trial_path(index)
        if not p.is_dir():
            raise UserError(f"session {self.name!r} has no trial {index}")
        f = p / TRIAL_FILE
        meta = read_toml(f)
        validate_trial_meta(f, meta, index)
        meta = read_as_stale(meta, p / TRIAL_SAMPLES)
        return convert_labels(meta, self.schema_version, SCHEMA_VERSION)

    def load_trial(self, index: int) -> Trial:
        meta = self.load_trial_meta(index)
        p = self.trial_path(index)
        extras = meta.get("extra_columns")
        rec = read_samples_csv(p / TRIAL_SAMPLES,
                               extra_columns=list(extras) if isinstance(extras, list) else None)
        return Trial(index, meta, rec, p)

    def trials(self) -> list[Trial]:
        """Every readable trial in order; a broken one is skipped and reported in
        ``self.warnings``."""
        out = []
        for i in self.trial_indices():
            try:
                tr = self.load_trial(i)
            except UserError as e:
                self.warnings.append(f"trial {i} skipped: {e}")
                continue
            self.warnings.extend(tr.recording.warnings)
            out.append(tr)
        return out

    def set_trial_label(self, index: int, code: str, source: str = "operator") -> None:
        """Label trial ``index`` with an outcome code: one of ``outcome_codes`` (the built-ins
        and the session's ``[outcomes]`` table), else UserError. The previous label, if any,
        is kept in ``label_history``."""
        code = check_outcome_code(code, self.meta)
        if source not in ("auto", "operator"):
            raise UserError(f"bad label source {source!r}: 'auto' or 'operator'")
        with self.locked():
            meta = self.load_trial_meta(index)
            if meta.get("status") == "running":
                raise UserError(f"{self.trial_path(index) / TRIAL_FILE}: trial {index} is still "
                                "being run; label it when it has ended")
            meta.pop("stale_marker", None)
            hist = list(meta.get("label_history", []))
            if meta.get("label") is not None:
                hist.append({"label": meta["label"],
                             "label_source": meta.get("label_source", ""),
                             "replaced": now_iso()})
            meta["label_history"] = hist
            meta["label"] = code
            meta["label_source"] = source
            write_toml_atomic(self.trial_path(index) / TRIAL_FILE,
                              convert_labels(meta, SCHEMA_VERSION, self.schema_version))

    def discard_if_empty(self) -> bool:
        """Remove this session's folder if nothing was recorded into it (no demo rows, no
        template, no trials): what a recording the disk refused at its start leaves. Returns
        whether it was removed; anything recorded is never touched."""
        if self.template_path.exists() or self.trials_path.exists():
            return False
        if self.demo_path.exists():
            try:
                with open(self.demo_path, "rb") as f:
                    if f.read().count(b"\n") > 1:  # more than the header
                        return False
            except OSError:
                return False
            _remove_quietly(self.demo_path)
        for name in (SESSION_FILE, LOCK_FILE):
            _remove_quietly(self.path / name)
        _rmdir_quietly(self.path)
        return not self.path.exists()

    def restore_trial_meta(self, index: int, meta: dict) -> None:
        """Write back trial metadata read earlier with ``load_trial_meta`` (an undo), in this
        session's own label schema, under the session's lock."""
        meta = {k: v for k, v in meta.items() if k != "stale_marker"}
        with self.locked():
            write_toml_atomic(self.trial_path(index) / TRIAL_FILE,
                              convert_labels(meta, SCHEMA_VERSION, self.schema_version))

    # -- summary --

    def summary(self) -> dict:
        trials = labelled = 0
        for i in self.trial_indices():
            trials += 1
            try:
                if self.load_trial_meta(i).get("label"):
                    labelled += 1
            except UserError as e:
                self.warnings.append(f"trial {i}: {e}")
        m = self.meta
        samples = m.get("samples", 0)
        # a recorder that never wrote its final metadata (read as aborted), or one a full disk
        # stopped
        incomplete = m.get("status") in ("recording", "aborted")
        if incomplete and self.demo_path.exists():
            # the recorder never wrote its final metadata (killed): count the rows on disk
            with open(self.demo_path, "rb") as f:
                data = f.read()
            samples = max(0, data.count(b"\n") - 1)
        return {
            "name": self.name,
            "created": m.get("created"),
            "rig": m.get("rig", ""),
            "object": m.get("object", ""),
            "duration_s": m.get("duration_s", 0.0),
            "samples": samples,
            "incomplete": incomplete,
            "trials": trials,
            "labelled": labelled,
            "status": m.get("status", ""),
            "has_template": self.template_path.exists(),
            "path": str(self.path),
        }


def _remove_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _rmdir_quietly(path: Path) -> None:
    try:
        path.rmdir()  # only an empty folder: never removes anything recorded
    except OSError:
        pass


def list_sessions(root) -> list[dict]:
    """One summary per session folder under ``root`` (sorted by name). A broken session is
    listed with an ``error`` field instead of stopping the listing."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        # not "no sessions": a mistyped --sessions-dir would look like an empty lab
        raise UserError(f"{root}: is a file, not a sessions folder (--sessions-dir or "
                        "TEACHTOOL_SESSIONS)")
    if not root.is_dir():
        return []
    out = []
    for p in sorted(root.iterdir()):
        if not p.is_dir() or p.name.startswith("."):
            continue
        if not (p / SESSION_FILE).exists():
            if (p / DEMO_FILE).exists() or (p / TRIALS_DIR).exists():
                out.append({"name": p.name, "path": str(p),
                            "error": f"{p / SESSION_FILE}: missing"})
            continue
        try:
            s = Session.open(p)
            summ = s.summary()
            if s.warnings:
                summ["warnings"] = list(s.warnings)
            out.append(summ)
        except UserError as e:
            out.append({"name": p.name, "path": str(p), "error": str(e)})
    return out
