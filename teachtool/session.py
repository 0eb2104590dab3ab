"""The on-disk session format: a crash-safe sample writer, validating readers, sessions and trials.

Layout::

    sessions/<name>/
      session.toml        metadata (schema_version, name, created, rig, object, rate_hz, channels,
                          seed, notes, source, samples, duration_s, dropped_frames,
                          phase_boundaries for scripted twin demos, ...)
      demo.csv            the demonstration: header n,t,x,y,z,rx,ry,rz,s0..s31, one row per sample
      template.toml       the authored template (written by the template module)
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

Imports numpy, tomllib and tomli_w only (no mujoco, textual or torch).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterator, Mapping, Sequence

import numpy as np
import tomli_w

from teachtool.errors import FileFormatError, UserError
from teachtool.types import CHANNEL_MAP, N_CHANNELS, POSE_FIELDS, Sample, label_for_schema

#: Version of the session layout written here; readers refuse newer ones. 2: outcome labels F3
#: and F4 follow the lab's order (F3 shift, F4 miss); sessions of schema 1 keep their own files
#: and are read and written with the old meaning (``types.label_for_schema``).
SCHEMA_VERSION = 2
#: Columns of demo.csv (and the first columns of a trial's samples.csv).
DEMO_COLUMNS: list[str] = ["n", "t", *POSE_FIELDS, *[f"s{i}" for i in range(N_CHANNELS)]]
SESSION_FILE = "session.toml"
DEMO_FILE = "demo.csv"
TEMPLATE_FILE = "template.toml"
TRIALS_DIR = "trials"
TRIAL_FILE = "trial.toml"
TRIAL_SAMPLES = "samples.csv"

#: Raw ADC counts are 16-bit unsigned.
COUNT_MIN, COUNT_MAX = 0.0, 65535.0
#: Pose sanity bound (metres / radians): a UR5 reaches < 1 m; a rotation vector's norm is <= pi,
#: but some drivers emit equivalent vectors slightly beyond, so allow a generous margin.
POSE_ABS_MAX = 10.0
#: fsync a sample file at most this often (seconds); rows are flushed to the OS on every append.
FSYNC_INTERVAL_S = 1.0

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
_LABEL_RE = re.compile(r"^([SF][0-9]{1,3}|X)$")
_TRIAL_STATUSES = ("running", "done", "aborted")


# --------------------------------------------------------------------------------------------
# Recording: arrays of samples
# --------------------------------------------------------------------------------------------


@dataclass
class Recording:
    """Samples as arrays. ``n`` (N,) int sample index; ``t_s`` (N,) seconds since start;
    ``pose`` (N, 6) x, y, z metres and rx, ry, rz radians; ``skin`` (N, 32) float ADC counts,
    NaN where a row had no skin reading; ``extra`` named (N,) columns (trial files);
    ``warnings`` what the reader tolerated (torn last line, rows without skin)."""

    n: np.ndarray
    t_s: np.ndarray
    pose: np.ndarray
    skin: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.n.shape[0])

    def samples(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield Sample(int(self.n[i]), float(self.t_s[i]), self.pose[i].copy(),
                         self.skin[i].copy())

    @property
    def missing_skin(self) -> np.ndarray:
        """(N,) bool: rows with no skin reading."""
        return np.isnan(self.skin).any(axis=1) if len(self) else np.zeros(0, bool)

    @classmethod
    def empty(cls, extra_columns: Sequence[str] = ()) -> "Recording":
        return cls(np.zeros(0, int), np.zeros(0), np.zeros((0, 6)), np.zeros((0, N_CHANNELS)),
                   {c: np.zeros(0) for c in extra_columns}, [])

    @classmethod
    def from_samples(cls, samples: Sequence[Sample]) -> "Recording":
        if not samples:
            return cls.empty()
        return cls(
            np.array([s.n for s in samples], dtype=int),
            np.array([s.t_s for s in samples], dtype=float),
            np.array([np.asarray(s.pose, float) for s in samples]).reshape(-1, 6),
            np.array([_skin_row(s.skin) for s in samples]).reshape(-1, N_CHANNELS),
        )


def _skin_row(skin) -> np.ndarray:
    if skin is None:
        return np.full(N_CHANNELS, np.nan)
    a = np.asarray(skin, dtype=float).reshape(-1)
    if a.size == 0:
        return np.full(N_CHANNELS, np.nan)
    if a.size != N_CHANNELS:
        raise ValueError(f"skin reading has {a.size} values, expected {N_CHANNELS}")
    return a


# --------------------------------------------------------------------------------------------
# Writing samples
# --------------------------------------------------------------------------------------------


def _fmt(v: float) -> str:
    """Shortest text that reads back to the same float; integral counts without '.0'."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"cannot write non-finite value {v!r}")
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _fsync_dir(path: Path) -> None:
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
        try:
            self._f: IO[str] | None = open(self.path, "x", encoding="ascii", newline="")
        except FileExistsError:
            raise UserError(f"{self.path}: already exists; refusing to overwrite recorded data")
        self.rows = 0
        self._last_n: int | None = None
        self._last_t: float | None = None
        self._f.write(",".join(DEMO_COLUMNS + self.extra_columns) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())
        _fsync_dir(self.path.parent)
        self._last_sync = time.monotonic()

    def append(self, sample: Sample, extra: Mapping[str, float] | None = None) -> None:
        if self._f is None:
            raise ValueError(f"{self.path}: writer is closed")
        pose = np.asarray(sample.pose, dtype=float).reshape(-1)
        if pose.size != 6:
            raise ValueError(f"pose has {pose.size} values, expected 6")
        skin = _skin_row(sample.skin)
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
        self._f.write(",".join(fields) + "\n")
        self._f.flush()
        self.rows += 1
        self._last_n = int(sample.n)
        self._last_t = float(sample.t_s)
        now = time.monotonic()
        if now - self._last_sync >= FSYNC_INTERVAL_S:
            os.fsync(self._f.fileno())
            self._last_sync = now

    def close(self) -> None:
        if self._f is None:
            return
        try:
            self._f.flush()
            os.fsync(self._f.fileno())
        finally:
            self._f.close()
            self._f = None

    @property
    def closed(self) -> bool:
        return self._f is None

    def __enter__(self) -> "SampleWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading samples
# --------------------------------------------------------------------------------------------


def _read_text(path: Path) -> str:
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


def read_samples_csv(path, extra_columns: Sequence[str] | None = None) -> Recording:
    """Read and validate a sample CSV (demo.csv or a trial's samples.csv).

    ``extra_columns``: the exact extra columns expected after s31; None accepts whatever extra
    columns the header names. Raises FileFormatError naming file, line and column for: a wrong
    header, a wrong field count, a non-number, counts outside 0..65535, a partly empty skin
    reading, n or t not strictly increasing. A final line with no line end is a torn write: it is
    dropped with a warning. Rows without skin read as NaN and are counted in ``warnings``."""
    path = Path(path)
    text = _read_text(path)
    warnings: list[str] = []
    lines = text.split("\n")
    torn = lines[-1] != ""
    if torn:
        warnings.append(f"{path}:{len(lines)}: last line has no line end (torn write); "
                        "dropped it")
    lines = lines[:-1]  # the part after the final newline: empty, or a torn line
    if not lines:
        if torn:
            raise FileFormatError(path, "no complete header line", line=1)
        raise FileFormatError(path, "empty file (expected a header line)", line=1)
    header = [h.strip() for h in lines[0].rstrip("\r").split(",")]
    ncore = len(DEMO_COLUMNS)
    if header[:ncore] != DEMO_COLUMNS:
        for i, (got, want) in enumerate(zip(header, DEMO_COLUMNS)):
            if got != want:
                raise FileFormatError(path, f"header field {i + 1} is {got!r}, expected {want!r} "
                                      f"(header must start {','.join(DEMO_COLUMNS[:3])},...,s31)",
                                      line=1)
        raise FileFormatError(path, f"header has {len(header)} fields, expected at least "
                              f"{ncore} ({DEMO_COLUMNS[0]}..{DEMO_COLUMNS[-1]})", line=1)
    extras = header[ncore:]
    if extra_columns is not None and list(extra_columns) != extras:
        raise FileFormatError(path, f"header extra columns {extras} differ from the expected "
                              f"{list(extra_columns)}", line=1)
    if len(set(header)) != len(header):
        raise FileFormatError(path, "header names a column twice", line=1)
    width = len(header)
    rows = len(lines) - 1
    fast = _fast_parse(lines[1:], width, ncore, len(extras))
    if fast is not None:
        n_f, t_f, pose_f, skin_f, extra_f, no_skin_rows = fast
        if no_skin_rows:
            warnings.append(f"{path}: {len(no_skin_rows)} row(s) without a skin reading "
                            f"(lines {_ranges([r + 2 for r in no_skin_rows])})")
        return Recording(n_f, t_f, pose_f, skin_f,
                         {c: extra_f[:, j].copy() for j, c in enumerate(extras)}, warnings)
    n = np.zeros(rows, dtype=np.int64)
    t = np.zeros(rows)
    pose = np.zeros((rows, 6))
    skin = np.full((rows, N_CHANNELS), np.nan)
    extra = np.full((rows, len(extras)), np.nan)
    no_skin: list[int] = []
    k = 0
    for i in range(1, len(lines)):
        lineno = i + 1
        line = lines[i].rstrip("\r")
        if not line.strip():
            raise FileFormatError(path, "empty line", line=lineno)
        parts = line.split(",")
        if len(parts) != width:
            raise FileFormatError(path, f"{len(parts)} fields, expected {width}", line=lineno)
        try:
            nv = int(parts[0])
        except ValueError:
            raise FileFormatError(path, f"not an integer: {parts[0]!r}", line=lineno, column="n")
        vals = [_num(path, lineno, header[j], parts[j]) for j in range(1, 8)]
        if any(v is None for v in vals):
            col = header[1 + vals.index(None)]
            raise FileFormatError(path, "empty value", line=lineno, column=col)
        for j, v in enumerate(vals[1:]):
            if abs(v) > POSE_ABS_MAX:
                raise FileFormatError(path, f"{v!r} is out of range (|value| <= {POSE_ABS_MAX})",
                                      line=lineno, column=POSE_FIELDS[j])
        sk = [_num(path, lineno, header[8 + j], parts[8 + j]) for j in range(N_CHANNELS)]
        present = [v is not None for v in sk]
        if all(present):
            for j, v in enumerate(sk):
                if not (COUNT_MIN <= v <= COUNT_MAX):
                    raise FileFormatError(path, f"{v!r} is outside the ADC range 0..65535 counts",
                                          line=lineno, column=f"s{j}")
            skin[k] = sk
        elif any(present):
            j = present.index(False)
            raise FileFormatError(path, "empty value in a skin reading (either all 32 skin "
                                  "fields or none)", line=lineno, column=f"s{j}")
        else:
            no_skin.append(lineno)
        for j, c in enumerate(extras):
            v = _num(path, lineno, c, parts[ncore + j])
            extra[k, j] = np.nan if v is None else v
        if k and nv <= n[k - 1]:
            raise FileFormatError(path, f"n={nv} does not increase (previous row n={n[k - 1]})",
                                  line=lineno, column="n")
        if k and vals[0] <= t[k - 1]:
            raise FileFormatError(path, f"t={vals[0]!r} does not increase (previous row "
                                  f"t={t[k - 1]!r})", line=lineno, column="t")
        n[k] = nv
        t[k] = vals[0]
        pose[k] = vals[1:]
        k += 1
    if no_skin:
        warnings.append(f"{path}: {len(no_skin)} row(s) without a skin reading "
                        f"(lines {_ranges(no_skin)})")
    return Recording(n, t, pose, skin, {c: extra[:, j].copy() for j, c in enumerate(extras)},
                     warnings)


_EMPTY_FIELD = re.compile(r"(?:(?<=,)|^)(?=,|$)", re.M)


def _fast_parse(body: list[str], width: int, ncore: int, nextra: int):
    """Vectorised parse of well-formed rows; None when anything looks off, so the line-by-line
    reader can name the exact problem. Same acceptance rules as that reader."""
    rows = len(body)
    if rows == 0:
        return None
    text = "\n".join(body).replace("\r", "")
    low = text.lower()
    if "nan" in low or "inf" in low or "\n\n" in text or not text.strip():
        return None
    if any(line.count(",") != width - 1 or not line[:line.find(",")].isdigit()
           for line in body):
        return None
    text = _EMPTY_FIELD.sub("nan", text)
    try:
        a = np.array(text.replace("\n", ",").split(","), dtype=float).reshape(rows, width)
    except ValueError:
        return None
    n = a[:, 0]
    if np.isnan(a[:, :8]).any() or not np.all(n == np.round(n)) or np.abs(n).max() > 2**53:
        return None
    if rows > 1 and (np.any(np.diff(n) <= 0) or np.any(np.diff(a[:, 1]) <= 0)):
        return None
    if np.any(np.abs(a[:, 2:8]) > POSE_ABS_MAX):
        return None
    skin = a[:, 8:ncore]
    miss = np.isnan(skin)
    none = miss.all(axis=1)
    if np.any(miss.any(axis=1) & ~none):
        return None
    ok = skin[~none]
    if ok.size and (ok.min() < COUNT_MIN or ok.max() > COUNT_MAX):
        return None
    return (n.astype(np.int64), a[:, 1].copy(), a[:, 2:8].copy(), skin.copy(),
            a[:, ncore:ncore + nextra].copy(), np.flatnonzero(none).tolist())


def _num(path, lineno: int, column: str, text: str) -> float | None:
    s = text.strip()
    if s == "":
        return None
    try:
        v = float(s)
    except ValueError:
        raise FileFormatError(path, f"not a number: {text!r}", line=lineno, column=column)
    if not math.isfinite(v):
        raise FileFormatError(path, f"not a finite number: {text!r}", line=lineno, column=column)
    return v


def _ranges(nums: Sequence[int]) -> str:
    """[2,3,4,8] -> '2-4, 8'."""
    out: list[str] = []
    start = prev = None
    for x in nums:
        if start is None:
            start = prev = x
        elif x == prev + 1:
            prev = x
        else:
            out.append(f"{start}-{prev}" if prev != start else f"{start}")
            start = prev = x
    if start is not None:
        out.append(f"{start}-{prev}" if prev != start else f"{start}")
    return ", ".join(out)


# --------------------------------------------------------------------------------------------
# TOML
# --------------------------------------------------------------------------------------------


def toml_safe(obj):
    """Plain, TOML-writable values from rig info, judge details and the like: numpy scalars and
    arrays to Python, None dropped, anything else unknown as its string."""
    if isinstance(obj, dict):
        return {str(k): toml_safe(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [toml_safe(v) for v in obj if v is not None]
    if isinstance(obj, np.ndarray):
        return toml_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (str, int, float, bool)):
        return obj
    return str(obj)


def _drop_none(obj):
    if isinstance(obj, dict):
        return {str(k): _drop_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_drop_none(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return _drop_none(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_toml_atomic(path, data: dict) -> None:
    """Write ``data`` as TOML by write-then-rename: a temp file in the same folder, fsync,
    ``os.replace``, fsync of the folder. None values are left out (TOML has no null)."""
    path = Path(path)
    text = tomli_w.dumps(_drop_none(data))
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
    _fsync_dir(path.parent)


_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def read_toml(path) -> dict:
    """Read a TOML file; FileFormatError with the line (and column) on a syntax error."""
    path = Path(path)
    text = _read_text(path)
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


def _toml_line(path: Path, key: str) -> int | None:
    """Line where a top-level ``key =`` appears, for error messages."""
    try:
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.match(rf"^\s*{re.escape(key)}\s*=", line):
                return i
    except OSError:
        pass
    return None


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


#: session.toml fields: name -> (required, type check, description of the type)
_SESSION_FIELDS: dict[str, tuple[bool, object, str]] = {
    "schema_version": (True, lambda v: isinstance(v, int) and not isinstance(v, bool),
                       "an integer"),
    "name": (True, lambda v: isinstance(v, str), "a string"),
    "created": (True, lambda v: isinstance(v, (str, _dt.datetime)), "an ISO-8601 date-time"),
    "rate_hz": (True, lambda v: _is_num(v) and v > 0, "a positive number (Hz)"),
    "channels": (True, lambda v: isinstance(v, list) and len(v) == N_CHANNELS
                 and all(isinstance(c, str) for c in v), f"a list of {N_CHANNELS} strings"),
    "rig": (False, lambda v: isinstance(v, str), "a string"),
    "object": (False, lambda v: isinstance(v, str), "a string (object spec)"),
    "seed": (False, lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "notes": (False, lambda v: isinstance(v, str), "a string"),
    "source": (False, lambda v: isinstance(v, str), "a string"),
    "samples": (False, lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
                "a non-negative integer"),
    "duration_s": (False, lambda v: _is_num(v) and v >= 0, "a non-negative number (s)"),
    "dropped_frames": (False, lambda v: isinstance(v, int) and not isinstance(v, bool)
                       and v >= 0, "a non-negative integer"),
    "missing_frames": (False, lambda v: isinstance(v, int) and not isinstance(v, bool)
                       and v >= 0, "a non-negative integer"),
    "phase_boundaries": (False, lambda v: isinstance(v, dict) and all(
        isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v.values()),
        "a table of phase name = sample index"),
    "status": (False, lambda v: isinstance(v, str), "a string"),
}


def validate_session_meta(path, meta: dict) -> None:
    """Check session.toml contents; FileFormatError naming the field."""
    path = Path(path)
    sv = meta.get("schema_version")
    if isinstance(sv, int) and not isinstance(sv, bool) and sv > SCHEMA_VERSION:
        raise FileFormatError(path, f"schema_version {sv} is newer than this teachtool "
                              f"understands ({SCHEMA_VERSION}); upgrade teachtool",
                              line=_toml_line(path, "schema_version"), column="schema_version")
    for key, (required, ok, what) in _SESSION_FIELDS.items():
        if key not in meta:
            if required:
                raise FileFormatError(path, f"missing required field {key!r}", column=key)
            continue
        if not ok(meta[key]):
            raise FileFormatError(path, f"field {key!r} must be {what}, got {meta[key]!r}",
                                  line=_toml_line(path, key), column=key)
    if sv < 1:
        raise FileFormatError(path, f"schema_version {sv} is not valid (must be >= 1)",
                              line=_toml_line(path, "schema_version"), column="schema_version")


def _now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def validate_name(name: str, what: str = "session") -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise UserError(f"bad {what} name {name!r}: use 1-64 letters, digits, '.', '_' or '-', "
                        "starting with a letter or digit")
    return name


def convert_labels(meta: dict, from_schema: int, to_schema: int) -> dict:
    """A copy of trial metadata with its label and label history read as ``to_schema`` labels
    (``types.label_for_schema``); ``meta`` itself is unchanged."""
    if from_schema == to_schema:
        return meta
    out = dict(meta)
    if isinstance(out.get("label"), str):
        out["label"] = label_for_schema(out["label"], from_schema, to_schema)
    if isinstance(out.get("label_history"), list):
        out["label_history"] = [
            {**h, "label": label_for_schema(h["label"], from_schema, to_schema)}
            if isinstance(h, dict) and isinstance(h.get("label"), str) else h
            for h in out["label_history"]]
    return out


def validate_label(code: str) -> str:
    """An outcome code: S<digits> for success, F<digits> for a failure (case-insensitive)."""
    c = str(code).strip().upper()
    if not _LABEL_RE.match(c):
        raise UserError(f"bad outcome label {code!r}: expected S1 (success), F1..F4 (failure "
                        "modes), i.e. S or F followed by a number, or X (none of these)")
    return c


# --------------------------------------------------------------------------------------------
# Trials
# --------------------------------------------------------------------------------------------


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


def _validate_trial_meta(path: Path, meta: dict, index: int) -> None:
    def bad(key, what):
        raise FileFormatError(path, f"field {key!r} must be {what}, got {meta.get(key)!r}",
                              line=_toml_line(path, key), column=key)

    if "index" in meta and (not isinstance(meta["index"], int) or meta["index"] != index):
        bad("index", f"the folder's number {index}")
    st = meta.get("status")
    if st is None:
        raise FileFormatError(path, "missing required field 'status'", column="status")
    if st not in _TRIAL_STATUSES:
        bad("status", "one of " + ", ".join(_TRIAL_STATUSES))
    if "seed" in meta and (not isinstance(meta["seed"], int) or isinstance(meta["seed"], bool)):
        bad("seed", "an integer")
    if "label" in meta and (not isinstance(meta["label"], str)
                            or not _LABEL_RE.match(meta["label"])):
        bad("label", "an outcome code like S1 or F2")
    if "label_source" in meta and meta["label_source"] not in ("auto", "operator"):
        bad("label_source", "'auto' or 'operator'")
    pert = meta.get("perturbation")
    if pert is not None:
        if not isinstance(pert, dict) or not all(_is_num(v) for v in pert.values()):
            bad("perturbation", "a table of numbers {r_m, theta_rad, dx_m, dy_m}")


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
        self.meta.setdefault("started", _now_iso())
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
        self.meta["finished"] = _now_iso()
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


# --------------------------------------------------------------------------------------------
# Sessions
# --------------------------------------------------------------------------------------------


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
        root.mkdir(parents=True, exist_ok=True)
        path.mkdir(exist_ok=True)
        full = {
            "schema_version": SCHEMA_VERSION,
            "name": name,
            "created": _now_iso(),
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
        validate_session_meta(path / SESSION_FILE, _drop_none(full))
        s.save_meta()
        return s

    @classmethod
    def open(cls, path) -> "Session":
        """Open a session folder, validating session.toml (FileFormatError naming the field)."""
        path = Path(path)
        if not path.is_dir():
            raise UserError(f"{path}: no such session folder")
        f = path / SESSION_FILE
        if not f.exists():
            raise FileFormatError(f, "missing: not a session folder (no session.toml)")
        meta = read_toml(f)
        validate_session_meta(f, meta)
        if isinstance(meta.get("created"), _dt.datetime):
            meta["created"] = meta["created"].isoformat()
        return cls(path, meta)

    def save_meta(self) -> None:
        write_toml_atomic(self.path / SESSION_FILE, self.meta)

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

    def save_template(self, data: dict) -> None:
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
        self.trials_path.mkdir(exist_ok=True)
        idx = (max(self.trial_indices()) + 1) if self.trial_indices() else 0
        while True:
            p = self.trials_path / str(idx)
            try:
                p.mkdir()  # atomic claim: two writers never share a folder
                break
            except FileExistsError:
                idx += 1
        return TrialWriter(p, idx, meta, extra_columns, label_schema=self.schema_version)

    def trial_path(self, index: int) -> Path:
        return self.trials_path / str(int(index))

    def load_trial_meta(self, index: int) -> dict:
        p = self.trial_path(index)
        if not p.is_dir():
            raise UserError(f"session {self.name!r} has no trial {index}")
        f = p / TRIAL_FILE
        meta = read_toml(f)
        _validate_trial_meta(f, meta, index)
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
        """Label trial ``index`` with an outcome code (S.. / F..). The previous label, if any,
        is kept in ``label_history``."""
        code = validate_label(code)
        if source not in ("auto", "operator"):
            raise UserError(f"bad label source {source!r}: 'auto' or 'operator'")
        meta = self.load_trial_meta(index)
        hist = list(meta.get("label_history", []))
        if meta.get("label") is not None:
            hist.append({"label": meta["label"], "label_source": meta.get("label_source", ""),
                         "replaced": _now_iso()})
        meta["label_history"] = hist
        meta["label"] = code
        meta["label_source"] = source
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
        incomplete = m.get("status") == "recording"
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


def list_sessions(root) -> list[dict]:
    """One summary per session folder under ``root`` (sorted by name). A broken session is
    listed with an ``error`` field instead of stopping the listing."""
    root = Path(root)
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
