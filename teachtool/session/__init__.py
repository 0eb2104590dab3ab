"""The on-disk session format: a crash-safe sample writer, validating readers, sessions and trials.

Layout::

    sessions/<name>/
      session.toml        metadata (schema_version, name, created, rig, object, rate_hz, channels,
                          seed, notes, source, samples, duration_s, dropped_frames,
                          phase_boundaries for scripted twin demos, ...)
      demo.csv            the demonstration: header n,t,x,y,z,rx,ry,rz,s0..s31, one row per sample
      template.toml       the authored template (written by the template module)
      .lock               the session's lock file (``lock.session_lock``; holds nothing)
      trials/<n>/         one folder per trial, n = 0, 1, ...
        trial.toml        the trial's metadata (status running/done/aborted, seed, label, ...)
        samples.csv       its samples: the demo columns plus extra named columns

Units: t in seconds since the recording started, x, y, z in metres, rx, ry, rz a rotation vector in
radians (robot base frame), s0..s31 raw ADC counts (empty fields where a row has no skin reading).

Crash safety: sample rows are appended and flushed to the OS as they are taken (fsync at most about
once a second), so a killed process leaves every written row readable; a power cut loses at most
the last second. A torn final line (no line end) is dropped with a warning, never a fatal error.
Metadata is written by write-then-rename (temp file, fsync, ``os.replace``), so a TOML file is
always either the old or the new version. Nothing here overwrites an existing data file.

A full or read-only disk: writes raise ``StorageError`` naming the file. A trial or recording it
interrupts is marked aborted where the disk still allows; a ``running`` / ``recording`` marker
whose writer is gone (the writer's flock on its samples file is free) is read as aborted.
Read-modify-writes of a session's files hold its lock (``Session.locked()``).

Imports numpy, tomllib and tomli_w only (no mujoco, textual or torch).

The package, by idea: ``recording`` (the layout's names, ``Recording``), ``writer`` (the crash-safe
sample writer), ``lock`` (the session lock, whether a writer is alive), ``reader`` (the validating
CSV reader), ``validation`` (what the TOML files may hold, names, labels), ``trials`` (``Trial``,
``TrialWriter``), ``store`` (``Session``, ``list_sessions``). TOML reading and writing is
``teachtool.files``; the original lab's format is ``teachtool.legacy``.
"""

from teachtool.session.reader import read_samples_csv
from teachtool.session.recording import (
    COUNT_MAX, COUNT_MIN, DEMO_COLUMNS, DEMO_FILE, POSE_ABS_MAX, SCHEMA_VERSION, SESSION_FILE,
    TEMPLATE_FILE, TRIAL_FILE, TRIAL_SAMPLES, TRIALS_DIR, Recording,
)
from teachtool.session.store import Session, list_sessions
from teachtool.session.trials import Trial, TrialWriter
from teachtool.session.validation import (
    check_outcome_code, outcome_codes, validate_label, validate_name, validate_session_meta,
    validate_trial_meta,
)
from teachtool.session.writer import FSYNC_INTERVAL_S, SampleWriter

__all__ = [
    "COUNT_MAX", "COUNT_MIN", "DEMO_COLUMNS", "DEMO_FILE", "FSYNC_INTERVAL_S", "POSE_ABS_MAX",
    "Recording", "SCHEMA_VERSION", "SESSION_FILE", "SampleWriter", "Session", "TEMPLATE_FILE",
    "TRIALS_DIR", "TRIAL_FILE", "TRIAL_SAMPLES", "Trial", "TrialWriter", "list_sessions",
    "check_outcome_code", "outcome_codes", "read_samples_csv", "validate_label", "validate_name",
    "validate_session_meta", "validate_trial_meta",
]
