"""Read and write the original lab's recording files (kg398/sensing_hand), so data recorded with
its code can be used here and ours can go back to it.

``<stem>_data.csv``: header ``n,t,x,y,z,rx,ry,rz,fx,fy,fz,tx,ty,tz,skin``; each row 46 values
(n, t seconds, tool pose metres / rotation vector radians, six F/T values — zero on that rig —
then 32 raw skin counts written as floats with ``.0``), or 14 values when the row has no skin
reading (the sensor stream had not started). Lines end with ``\\r\\n``.

``<stem>_traj.json``: a JSON list of ``[[x, y, z, rx, ry, rz], dt_s, digital_out]``.

Import validates every row (file/line messages), keeps short rows with NaN skin and reports
which lines they were. Export writes the original layout. Imports numpy and the session module
only.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teachtool.errors import FileFormatError, UserError
from teachtool.files import atomic_file
from teachtool.session import COUNT_MAX, COUNT_MIN, POSE_ABS_MAX, Recording, Session
from teachtool.session.reader import line_ranges
from teachtool.types import DEFAULT_OBJECT, N_CHANNELS

LEGACY_HEADER = ["n", "t", "x", "y", "z", "rx", "ry", "rz", "fx", "fy", "fz", "tx", "ty", "tz",
                 "skin"]
#: Field count of a row without / with skin values.
SHORT_FIELDS = 14
FULL_FIELDS = 14 + N_CHANNELS
#: Replays recorded with live prediction carry two more values after the skin (or after the
#: zeros of a row without skin): the prediction Z and the chosen class (-1 undecided).
PREDICTION_FIELDS = 2
#: Name under which an imported trajectory file is kept inside the session.
LEGACY_TRAJ_FILE = "legacy_traj.json"


@dataclass
class LegacyData:
    """What a legacy ``_data.csv`` held. ``short_lines``: file line numbers (1-based, header is
    line 1) of rows without skin; ``ft_nonzero``: rows whose F/T values were not all zero."""

    recording: Recording
    short_lines: list[int] = field(default_factory=list)
    ft_nonzero: int = 0
    #: (N, 2) recorded prediction Z and chosen class per row (NaN where the file has none).
    prediction: np.ndarray | None = None


def read_legacy_csv(path, prediction_columns: bool = False) -> LegacyData:
    """Read and validate a legacy ``_data.csv``. FileFormatError(path, line, column) for a wrong
    header, a field count other than 14 or 46, a non-number, skin counts outside 0..65535 or n/t
    not increasing. A torn last line (no line end, wrong field count) is dropped with a warning.

    ``prediction_columns``: a replay file, whose rows may also carry the two live-prediction
    values (16 or 48 fields; the header may name them after ``skin``), kept in ``prediction``."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: no such file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FileFormatError(path, "not a text file (invalid UTF-8)",
                              line=raw[: e.start].count(b"\n") + 1)
    lines = text.split("\n")
    warnings: list[str] = []
    last = lines[-1].rstrip("\r")
    if last.strip():
        nf = len(last.split(","))
        if nf not in _field_counts(prediction_columns) or not _row_parses(last):
            warnings.append(f"{path}:{len(lines)}: last line is incomplete (torn write); "
                            "dropped it")
            lines[-1] = ""
        else:
            lines[-1] = last
            lines.append("")
    lines = lines[:-1]  # the (now empty) part after the final line end
    if not lines:
        raise FileFormatError(path, "empty file (expected the legacy header "
                              f"{','.join(LEGACY_HEADER)})", line=1)
    header = [h.strip() for h in lines[0].rstrip("\r").split(",")]
    if prediction_columns and len(header) == len(LEGACY_HEADER) + PREDICTION_FIELDS:
        header = header[:len(LEGACY_HEADER)]  # the two prediction columns may be named
    if header != LEGACY_HEADER:
        raise FileFormatError(path, f"header is {','.join(header)!r}, expected the legacy header "
                              f"{','.join(LEGACY_HEADER)!r}", line=1)
    rows = len(lines) - 1
    n = np.zeros(rows, dtype=np.int64)
    t = np.zeros(rows)
    pose = np.zeros((rows, 6))
    skin = np.full((rows, N_CHANNELS), np.nan)
    short: list[int] = []
    ft_nonzero = 0
    pred = np.full((rows, PREDICTION_FIELDS), np.nan)
    names = LEGACY_HEADER[:14] + [f"skin[{j}]" for j in range(N_CHANNELS)]
    for i in range(rows):
        lineno = i + 2
        line = lines[i + 1].rstrip("\r")
        if not line.strip():
            raise FileFormatError(path, "empty line", line=lineno)
        parts = line.split(",")
        if len(parts) not in _field_counts(prediction_columns):
            more = (f", or {SHORT_FIELDS + PREDICTION_FIELDS} / {FULL_FIELDS + PREDICTION_FIELDS} "
                    "with the two prediction values") if prediction_columns else ""
            raise FileFormatError(path, f"{len(parts)} fields, expected {SHORT_FIELDS} (no skin) "
                                  f"or {FULL_FIELDS} (with 32 skin values){more}", line=lineno)
        if len(parts) in (SHORT_FIELDS + PREDICTION_FIELDS, FULL_FIELDS + PREDICTION_FIELDS):
            tail = parts[-PREDICTION_FIELDS:]
            parts = parts[:-PREDICTION_FIELDS]
            for j, (tok, nm) in enumerate(zip(tail, ("prediction Z", "class"))):
                try:
                    pred[i, j] = float(tok)
                except ValueError:
                    raise FileFormatError(path, f"not a number: {tok!r}", line=lineno,
                                          column=nm) from None
                if not math.isfinite(pred[i, j]):
                    raise FileFormatError(path, f"not a finite number: {tok!r}", line=lineno,
                                          column=nm)
        vals = []
        for j, p in enumerate(parts):
            try:
                v = float(p)
            except ValueError:
                raise FileFormatError(path, f"not a number: {p!r}", line=lineno,
                                      column=names[j])
            if not math.isfinite(v):
                raise FileFormatError(path, f"not a finite number: {p!r}", line=lineno,
                                      column=names[j])
            vals.append(v)
        if not vals[0].is_integer():
            raise FileFormatError(path, f"not an integer: {parts[0]!r}", line=lineno, column="n")
        for j in range(2, 8):
            if abs(vals[j]) > POSE_ABS_MAX:
                raise FileFormatError(path, f"{vals[j]!r} is out of range", line=lineno,
                                      column=names[j])
        if i and vals[0] <= n[i - 1]:
            raise FileFormatError(path, f"n={int(vals[0])} does not increase", line=lineno,
                                  column="n")
        if i and vals[1] <= t[i - 1]:
            raise FileFormatError(path, f"t={vals[1]!r} does not increase", line=lineno,
                                  column="t")
        n[i] = int(vals[0])
        t[i] = vals[1]
        pose[i] = vals[2:8]
        if any(vals[8:14]):
            ft_nonzero += 1
        if len(vals) == FULL_FIELDS:
            for j, v in enumerate(vals[14:]):
                if not (COUNT_MIN <= v <= COUNT_MAX):
                    raise FileFormatError(path, f"{v!r} is outside the ADC range 0..65535 counts",
                                          line=lineno, column=names[14 + j])
            skin[i] = vals[14:]
        else:
            short.append(lineno)
    if short:
        warnings.append(f"{path}: {len(short)} row(s) without skin values (lines "
                        f"{line_ranges(short)}); imported with empty skin")
    if ft_nonzero:
        warnings.append(f"{path}: {ft_nonzero} row(s) carry non-zero force/torque values; "
                        "they are not imported")
    return LegacyData(Recording(n, t, pose, skin, {}, warnings), short, ft_nonzero,
                      pred if prediction_columns else None)


def _field_counts(prediction_columns: bool) -> tuple[int, ...]:
    base = (SHORT_FIELDS, FULL_FIELDS)
    return base + tuple(f + PREDICTION_FIELDS for f in base) if prediction_columns else base


def _row_parses(line: str) -> bool:
    try:
        [float(p) for p in line.split(",")]
        return True
    except ValueError:
        return False


def read_legacy_traj(path) -> list:
    """Read and validate a legacy ``_traj.json``: a list of ``[[6 numbers], dt_s >= 0, 0|1]``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise FileFormatError(path, f"JSON syntax error: {e.msg} (column {e.colno})",
                              line=e.lineno)
    if not isinstance(data, list):
        raise FileFormatError(path, "expected a JSON list of [[x,y,z,rx,ry,rz], dt, digital_out]")
    for k, e in enumerate(data):
        ok = (isinstance(e, list) and len(e) == 3 and isinstance(e[0], list) and len(e[0]) == 6
              and all(_jnum(v) and abs(v) <= POSE_ABS_MAX for v in e[0])
              and _jnum(e[1]) and e[1] >= 0 and e[2] in (0, 1))
        if not ok:
            raise FileFormatError(path, f"entry {k} is {json.dumps(e)[:80]}: expected "
                                  "[[x,y,z,rx,ry,rz], dt_s >= 0, digital_out 0|1]",
                                  column=f"[{k}]")
    return data


#: How many more trajectory entries than data rows a legacy pair may have: the lab's recorder
#: wrote one or two more (78 for 76 rows, 250 for 248, in the real files), our export writes
#: N + 1 (the start pose, then one per sample).
TRAJ_EXTRA_ENTRIES = (0, 1, 2)


def check_traj_length(traj_path, n_entries: int, data_path, n_rows: int) -> None:
    """Refuse a ``_traj.json`` whose length does not go with its ``_data.csv``: N, N + 1 or
    N + 2 entries for N rows are accepted (``TRAJ_EXTRA_ENTRIES``); anything else is a
    trajectory from another recording, refused with both lengths."""
    if n_entries - n_rows not in TRAJ_EXTRA_ENTRIES:
        raise FileFormatError(
            traj_path, f"{n_entries} trajectory entries for the {n_rows} data rows of "
                       f"{Path(data_path).name}: expected {n_rows} to {n_rows + 2} (the lab's "
                       "files have one or two more entries than rows); is it from another "
                       "recording?")


def _jnum(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass
class ImportResult:
    session: Session
    samples: int
    short_lines: list[int]
    traj_entries: int | None
    warnings: list[str]


def import_legacy(root, name: str, data_csv, traj_json=None, *, object_spec: str | None = None,
                  notes: str = "") -> ImportResult:
    """Import a legacy recording as a new session ``root/name`` (demo.csv + session.toml, and
    the trajectory kept as legacy_traj.json). Everything is validated before the session is
    created, so a bad file leaves nothing behind."""
    data_csv = Path(data_csv)
    data = read_legacy_csv(data_csv)
    traj = read_legacy_traj(traj_json) if traj_json is not None else None
    rec = data.recording
    if traj is not None:
        check_traj_length(traj_json, len(traj), data_csv, len(rec))
    dt = np.diff(rec.t_s)
    rate = float(round(1.0 / float(np.median(dt)), 1)) if dt.size else 10.0
    meta = {
        "rig": "legacy",
        "object": object_spec or DEFAULT_OBJECT.spec,
        "rate_hz": rate,
        "source": f"legacy:{data_csv.name}" + (f"+{Path(traj_json).name}" if traj_json else ""),
        "notes": notes or ("imported from the original lab's files; the object is not recorded "
                           "there" + ("" if object_spec else " (assumed the paper's sphere)")),
        "samples": len(rec),
        "duration_s": float(rec.t_s[-1] - rec.t_s[0]) if len(rec) else 0.0,
        "dropped_frames": 0,
        "missing_frames": len(data.short_lines),
        "legacy_short_lines": data.short_lines,
        "legacy_t0_s": float(rec.t_s[0]) if len(rec) else 0.0,
        "status": "complete",
    }
    if traj is not None:
        meta["legacy_traj"] = LEGACY_TRAJ_FILE
    session = Session.create(root, name, meta)
    try:
        with session.demo_writer() as w:
            for s in rec.samples():
                w.append(s)
        if traj is not None:
            _write_atomic(session.path / LEGACY_TRAJ_FILE, json.dumps(traj))
    except BaseException:
        # A disk that fills up during the import leaves no half session claiming to be
        # complete; the legacy files it came from are untouched, so nothing is lost.
        _remove_new_session(session.path)
        raise
    return ImportResult(session, len(rec), data.short_lines,
                        len(traj) if traj is not None else None, list(rec.warnings))


def _remove_new_session(path: Path) -> None:
    from teachtool.session import DEMO_FILE, SESSION_FILE
    from teachtool.session.lock import LOCK_FILE

    for name in (DEMO_FILE, LEGACY_TRAJ_FILE, SESSION_FILE, LOCK_FILE):
        try:
            (path / name).unlink()
        except OSError:
            pass
    try:
        path.rmdir()
    except OSError:
        pass


def _write_atomic(path: Path, text: str, newline: str = "\n") -> None:
    with atomic_file(path, newline=newline) as f:
        f.write(text)


def _lfmt(v: float) -> str:
    return repr(float(v))


def legacy_csv_text(rec: Recording) -> str:
    """The legacy ``_data.csv`` text of a recording (CRLF line ends, skin floats with .0, F/T
    zeros, rows without skin written short)."""
    out = [",".join(LEGACY_HEADER)]
    for i in range(len(rec)):
        f = [str(int(rec.n[i])), _lfmt(rec.t_s[i]), *(_lfmt(v) for v in rec.pose[i])]
        f += ["0"] * 6
        if not np.isnan(rec.skin[i]).any():
            f += [f"{float(v):.1f}" if float(v).is_integer() else repr(float(v))
                  for v in rec.skin[i]]
        out.append(",".join(f))
    return "\r\n".join(out) + "\r\n"


def synth_traj(rec: Recording) -> list:
    """A legacy trajectory for a recording: the start pose with dt 0, then one entry per sample
    with dt = time since the previous one (the first measured from t = 0), digital out 0."""
    if not len(rec):
        return []
    out = [[[float(v) for v in rec.pose[0]], 0, 0]]
    prev = 0.0
    for i in range(len(rec)):
        t = float(rec.t_s[i])
        out.append([[float(v) for v in rec.pose[i]], t - prev, 0])
        prev = t
    return out


def export_legacy(session: Session, out_dir, stem: str | None = None, *,
                  overwrite: bool = False) -> tuple[Path, Path]:
    """Write ``<stem>_data.csv`` and ``<stem>_traj.json`` for a session's demonstration into
    ``out_dir`` (stem defaults to the session name). An imported trajectory is written back as
    it was; otherwise one is made from the samples. Refuses to overwrite unless asked."""
    out_dir = Path(out_dir)
    stem = stem or session.name
    if out_dir.exists() and not out_dir.is_dir():
        # Never written over, --force or not: --force is for the two files inside the folder.
        raise UserError(f"{out_dir}: is a file, not a folder; refusing to touch it "
                        "(give a folder for the _data.csv and _traj.json)")
    rec = session.load_demo()
    data_p = out_dir / f"{stem}_data.csv"
    traj_p = out_dir / f"{stem}_traj.json"
    if not overwrite:
        for p in (data_p, traj_p):
            if p.exists():
                raise UserError(f"{p}: already exists; refusing to overwrite (use --force)")
    kept = session.path / LEGACY_TRAJ_FILE
    traj = read_legacy_traj(kept) if kept.exists() else synth_traj(rec)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_atomic(data_p, legacy_csv_text(rec), newline="")
    _write_atomic(traj_p, json.dumps(traj))
    return data_p, traj_p

