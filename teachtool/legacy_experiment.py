"""Import an original-lab experiment folder (kg398/sensing_hand layout) as a session with trials.

A folder holds the demonstration ``STEM_data.csv`` / ``STEM_traj.json`` and its replays
``STEM_traj_kp[_shift|_noise|_kpnoise]_replay<N>_data.csv`` (each with its commanded trajectory
``STEM_traj_kp..._replay<N>.json`` where it was kept), plus a hand-written log CSV with a header
``replay,code,...``: one row per replay, ``code`` the operator's outcome (0 success, 1 rolling,
2 grip failure / lift and drop, 3 shift, 4 miss; teachtool's S1, F1..F4), optional
``xshift,yshift`` (metres) for shifted replays, and optional keypoint columns (``kp0, kp1, ...``,
sample indices) that become the session's template.

Per replay: the samples (rows without skin kept as such, as the demo importer does), the
recorded live prediction (Z and chosen class) where the file has the two extra columns, the
commanded poses from its trajectory file where present, the perturbation kind from its name
(``_shift``: a constant planar shift from the log's ``xshift,yshift`` or else the replay
trajectory's first pose minus the demonstration's; ``_noise`` / ``_kpnoise``: per-sample or
per-keypoint Gaussian noise, stored as such with no single shift; none: unperturbed), and the
outcome from the log, source ``operator``.

Nothing is fatal that concerns one replay: a log row without a data file, a data file without a
log row, an unknown code, an unreadable replay file: each is reported as a warning naming the file
and line, and the rest is imported. A missing log, folder or demonstration is an error, raised
before anything is written.

Core module: numpy only (through ``legacy`` and the session module).
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teachtool.errors import FileFormatError, UserError
from teachtool.legacy import import_legacy, read_legacy_csv, read_legacy_traj
from teachtool.types import LEGACY_MODE_CODES, Sample

#: The lab's outcome code -> teachtool's label.
CODE_TO_LABEL = {v: k for k, v in LEGACY_MODE_CODES.items()}
#: Perturbation kind by the part of the replay's name after ``_kp``.
KINDS = {"": "none", "_shift": "shift", "_noise": "noise", "_kpnoise": "kpnoise"}
KIND_TEXT = {
    "none": "unperturbed",
    "shift": "a constant planar shift (x, y)",
    "noise": "Gaussian noise on every sample's x, y (no single shift)",
    "kpnoise": "Gaussian noise on each keypoint's x, y (no single shift)",
}
#: Extra per-sample columns of an imported trial: the commanded pose (where the replay's
#: trajectory file was kept), the recorded prediction Z and the chosen class (-1 undecided).
TRIAL_COLUMNS = ("cmd_x", "cmd_y", "cmd_z", "cmd_rx", "cmd_ry", "cmd_rz", "pred_z", "decision")


@dataclass
class ReplayFile:
    number: int
    kind: str
    data: Path
    traj: Path | None


@dataclass
class LogRow:
    line: int
    replay: int
    code: int | None
    description: str
    shift_m: tuple[float, float] | None


@dataclass
class ExperimentImport:
    session: object
    trials: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    template_indices: list[int] | None = None


def find_replays(folder: Path, stem: str) -> tuple[list[ReplayFile], list[str]]:
    """The replay data files of ``stem`` in ``folder``, by replay number, and warnings for
    files that look like replays of it but do not parse as a name."""
    pat = re.compile(re.escape(stem) + r"_traj_kp(_shift|_noise|_kpnoise)?_replay(\d+)_data\.csv$")
    out, warn = [], []
    for p in sorted(folder.iterdir()):
        if not p.name.startswith(f"{stem}_traj_kp") or not p.name.endswith("_data.csv"):
            continue
        m = pat.match(p.name)
        if not m:
            warn.append(f"{p}: not a replay name this importer knows "
                        f"({stem}_traj_kp[_shift|_noise|_kpnoise]_replay<N>_data.csv); skipped")
            continue
        kind = KINDS[m.group(1) or ""]
        num = int(m.group(2))
        traj = p.with_name(p.name[:-len("_data.csv")] + ".json")
        out.append(ReplayFile(num, kind, p, traj if traj.exists() else None))
    out.sort(key=lambda r: (r.number, r.kind))
    return out, warn


def read_log(path: Path) -> tuple[dict[int, LogRow], list[int] | None, list[str]]:
    """The log CSV: rows by replay number, the keypoint indices from ``kp<j>`` columns (None
    without them) and warnings (file:line) for rows that cannot be used."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise UserError(f"{path}: no such log file (--log)") from None
    except UnicodeDecodeError:
        raise FileFormatError(path, "not a text file (invalid UTF-8)", line=1) from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or not any(c.strip() for c in rows[0]):
        raise FileFormatError(path, "empty log (expected a header replay,code,...)", line=1)
    head = [h.strip().lower() for h in rows[0]]
    for need in ("replay", "code"):
        if need not in head:
            raise FileFormatError(path, f"the header has no {need!r} column (expected "
                                  "replay,code,description,xshift,yshift,...)", line=1)
    col = {h: j for j, h in enumerate(head)}
    kp_cols = sorted(((int(h[2:]), j) for h, j in col.items() if re.fullmatch(r"kp\d+", h)))
    out: dict[int, LogRow] = {}
    warns: list[str] = []
    kps: list[int] | None = None

    def cell(r, name):
        j = col.get(name)
        return r[j].strip() if j is not None and j < len(r) else ""

    for k, r in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in r):
            continue
        rep_txt = cell(r, "replay")
        try:
            rep = int(rep_txt)
        except ValueError:
            warns.append(f"{path}:{k}: replay {rep_txt!r} is not a replay number; row skipped")
            continue
        if rep in out:
            warns.append(f"{path}:{k}: replay {rep} is logged twice (first on line "
                         f"{out[rep].line}); this row skipped")
            continue
        code_txt = cell(r, "code")
        code = None
        try:
            code = int(float(code_txt))
            if code not in CODE_TO_LABEL or float(code_txt) != code:
                raise ValueError
        except ValueError:
            warns.append(f"{path}:{k}: code {code_txt!r} of replay {rep} is not one of 0 success, "
                         "1 rolling, 2 grip, 3 shift, 4 miss; the trial is imported unlabelled")
            code = None
        shift = None
        xs, ys = cell(r, "xshift"), cell(r, "yshift")
        if xs or ys:
            try:
                shift = (float(xs), float(ys))
                if not all(math.isfinite(v) and abs(v) < 0.5 for v in shift):
                    raise ValueError
            except ValueError:
                warns.append(f"{path}:{k}: xshift,yshift {xs!r},{ys!r} of replay {rep} are not a "
                             "shift in metres; not used")
                shift = None
        if kp_cols and kps is None:
            try:
                kps = [int(cell(r, f"kp{n}")) for n, _ in kp_cols]
            except ValueError:
                warns.append(f"{path}:{k}: keypoint columns kp* are not sample indices; no "
                             "template taken from this row")
        out[rep] = LogRow(k, rep, code, cell(r, "description"), shift)
    return out, kps, warns


def _traj_poses(path: Path) -> np.ndarray:
    """The commanded poses of a trajectory file. Its first entry (dt 0) is the start pose the
    arm moves to before the replay (the lab's files hold one or two entries more than the
    replay's rows); the samples' commands follow it."""
    traj = read_legacy_traj(path)
    if len(traj) > 1 and traj[0][1] == 0:
        traj = traj[1:]
    return np.asarray([e[0] for e in traj], dtype=float).reshape(-1, 6)


def import_experiment(root, name: str, folder, stem: str, log, *,
                      object_spec: str | None = None) -> ExperimentImport:
    """Import ``folder`` (demonstration ``stem``, log CSV ``log``) as the new session
    ``root/name`` with one trial per replay data file (see the module docstring)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder}: no such experiment folder")
    data_csv = folder / f"{stem}_data.csv"
    traj_json = folder / f"{stem}_traj.json"
    if not data_csv.exists():
        raise UserError(f"{data_csv}: the demonstration of --demo {stem} is not in {folder}")
    log_rows, kp_idx, warnings = read_log(Path(log))
    replays, w2 = find_replays(folder, stem)
    warnings += w2
    # Read every replay before creating the session, so a bad demonstration or log leaves
    # nothing behind and per-replay problems are known up front.
    loaded = []
    for rf in replays:
        try:
            ld = read_legacy_csv(rf.data, prediction_columns=True)
            cmd = _traj_poses(rf.traj) if rf.traj is not None else None
        except (FileFormatError, UserError) as e:
            warnings.append(f"{e}; replay {rf.number} skipped")
            continue
        loaded.append((rf, ld, cmd))
    have = {rf.number for rf, _, _ in loaded} | {rf.number for rf in replays}
    for rep, row in sorted(log_rows.items()):
        if rep not in have:
            warnings.append(f"{Path(log)}:{row.line}: replay {rep} is logged but has no data file "
                            f"({stem}_traj_kp*_replay{rep}_data.csv) in {folder}")
    imp = import_legacy(root, name, data_csv, traj_json if traj_json.exists() else None,
                        object_spec=object_spec)
    session = imp.session
    warnings = list(imp.warnings) + warnings
    demo = session.load_demo()
    session.meta["source"] = f"legacy experiment:{folder.name}/{stem}"
    session.meta["legacy_log"] = Path(log).name
    out = ExperimentImport(session, warnings=warnings)
    for rf, ld, cmd in loaded:
        row = log_rows.get(rf.number)
        if row is None:
            warnings.append(f"{rf.data}: replay {rf.number} has no row in the log {Path(log)}; "
                            "imported unlabelled")
        out.trials.append(_write_trial(session, rf, ld, cmd, row, demo, warnings))
    if kp_idx is not None:
        tw = _template_from_log(session, demo, kp_idx, Path(log))
        if tw is None:
            out.template_indices = kp_idx
        else:
            warnings.append(tw)
    session.meta["legacy_replays"] = len(out.trials)
    session.save_meta()
    return out


def _write_trial(session, rf: ReplayFile, ld, cmd, row: LogRow | None, demo, warnings) -> dict:
    rec = ld.recording
    n = len(rec.t_s)
    meta: dict = {"mode": "open-loop", "legacy_replay": rf.number, "legacy_file": rf.data.name,
                  "perturbation_kind": rf.kind, "perturbation_text": KIND_TEXT[rf.kind],
                  "rig": "legacy"}
    if rf.traj is not None:
        meta["legacy_traj"] = rf.traj.name
    shift = None
    if rf.kind == "shift":
        if row is not None and row.shift_m is not None:
            shift, how = row.shift_m, "log xshift,yshift"
        elif cmd is not None and len(cmd) and len(demo.pose):
            d = cmd[0, :2] - demo.pose[0, :2]
            shift, how = ((float(d[0]), float(d[1])),
                          "replay trajectory's first pose minus the demo's")
        else:
            warnings.append(f"{rf.data}: a _shift replay without xshift,yshift in the log or a "
                            "trajectory file: its shift is unknown")
        if shift is not None:
            r = math.hypot(*shift)
            meta["perturbation"] = {"r_m": r, "theta_rad": math.atan2(shift[1], shift[0]),
                                    "dx_m": shift[0], "dy_m": shift[1]}
            meta["perturbation_source"] = how
    elif rf.kind == "none":
        meta["perturbation"] = {"r_m": 0.0, "theta_rad": 0.0, "dx_m": 0.0, "dy_m": 0.0}
    if row is not None and row.code is not None:
        meta["label"] = CODE_TO_LABEL[row.code]
        meta["label_source"] = "operator"
        meta["legacy_code"] = row.code
    if row is not None and row.description:
        meta["legacy_description"] = row.description
    pred = ld.prediction
    has_pred = pred is not None and np.isfinite(pred).any()
    if has_pred:
        cls = pred[:, 1]
        dec = np.flatnonzero(np.isfinite(cls) & (cls >= 0))
        if len(dec):
            i = int(dec[0])
            k = int(cls[i])
            meta["decision"] = {"value": 0 if k == 0 else 1, "class": k, "sample": i,
                                "t_s": float(rec.t_s[i] - rec.t_s[0]), "source": "recorded"}
        else:
            meta["decision"] = {"value": -1, "source": "recorded"}
        # The lab's own replay code decided these (lab-code-facts: the rule that is
        # predict.decision's "lab"), so the report names that rule for them.
        meta["decision_rule"] = "lab"
    if cmd is not None and len(cmd) < n:
        warnings.append(f"{rf.traj}: {len(cmd)} commanded poses for {n} samples of "
                        f"{rf.data.name}; the samples after {len(cmd)} have none")
    t0 = float(rec.t_s[0]) if n else 0.0
    with session.new_trial(meta, TRIAL_COLUMNS) as w:
        for i in range(n):
            extra = {c: float("nan") for c in TRIAL_COLUMNS}
            if cmd is not None and i < len(cmd):
                extra.update(zip(TRIAL_COLUMNS[:6], (float(v) for v in cmd[i])))
            if has_pred:
                extra["pred_z"], extra["decision"] = float(pred[i, 0]), float(pred[i, 1])
            w.append(Sample(n=int(rec.n[i]), t_s=float(rec.t_s[i]) - t0, pose=rec.pose[i],
                            skin=rec.skin[i]), extra)
        w.finish({"legacy_short_lines": list(ld.short_lines),
                  "missing_frames": len(ld.short_lines)})
    for wmsg in rec.warnings:
        warnings.append(str(wmsg))
    return {"replay": rf.number, "index": w.index, "kind": rf.kind, "samples": n,
            "label": meta.get("label"), "prediction": bool(has_pred),
            "shift_mm": None if shift is None else [1000 * shift[0], 1000 * shift[1]]}


def _template_from_log(session, demo, kps: list[int], log: Path) -> str | None:
    """Store the log's keypoints as the session's template; a warning text if they are not a
    valid keypoint list for the demonstration (then no template)."""
    from teachtool.keypoints import Keypoint, validate_indices
    from teachtool.template import make_template, template_to_dict

    n = len(demo.t_s)
    idx = sorted(set(kps))
    # The lab's keypoints always started at sample 0; the last one is where the keyframed part
    # ends (it replayed the rest as recorded), so it becomes B unless it is the last sample.
    if not idx or idx[0] != 0:
        idx = [0] + idx
    until = idx[-1] if idx[-1] < n - 1 else None
    try:
        validate_indices(idx, n, last=until)
    except UserError as e:
        return f"{log}: keypoint columns {kps}: {e}; no template made"
    reasons = ["first sample" if i == 0 else "from the lab's log" for i in idx]
    tpl = make_template([Keypoint(i, r) for i, r in zip(idx, reasons)], demo.pose, until=until)
    session.save_template(template_to_dict(tpl))
    return None
