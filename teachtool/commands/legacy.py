"""``teachtool import-legacy`` and ``teachtool export-legacy``: the original lab's
``_data.csv`` / ``_traj.json`` files to and from sessions; ``teachtool register-twin``: the
assumed frame registration that lets the twin replay a real recording."""

from __future__ import annotations

import argparse
import sys

from teachtool import config
from teachtool.commands.argtypes import int_range
from teachtool.commands.common import add_common, emit_json, object_option
from teachtool.errors import UserError
from teachtool.files import check_writable


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import-legacy", help="import an original-lab recording (_data.csv [+ _traj.json])",
        description="Import a legacy _data.csv (and optionally its _traj.json) as a new session. "
                    "Rows without skin values are kept with empty skin and reported.")
    add_common(p)
    p.add_argument("data_csv", metavar="DATA_CSV", help="the legacy <stem>_data.csv")
    p.add_argument("--traj", metavar="TRAJ_JSON", default=None, help="the legacy <stem>_traj.json")
    p.add_argument("--session", required=True, metavar="NAME", help="name of the new session")
    p.add_argument("--object", default=None, metavar="SPEC",
                   help="object used in that recording (default: assume sphere:60:34)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run_import)

    p = subparsers.add_parser(
        "import-legacy-experiment",
        help="import an original-lab experiment folder (demo, replays, log) as a session",
        description="Import a lab experiment folder as a new session with trials: the "
                    "demonstration STEM_data.csv / STEM_traj.json becomes demo.csv; each replay "
                    "STEM_traj_kp[_shift|_noise|_kpnoise]_replay<N>_data.csv a trial with its "
                    "samples, its commanded trajectory (STEM_traj_kp..._replay<N>.json, where "
                    "present), its perturbation kind from the name, its recorded prediction and "
                    "decision (the two columns after the skin, where present) and its outcome "
                    "from the log's code column (0 S1, 1 F1 rolling, 2 F2 grip, 3 F3 shift, "
                    "4 F4 miss; source operator). Log rows without a data file, data files "
                    "without a log row and unreadable replays are reported, not fatal; kp<j> "
                    "columns of the log become the session's template.")
    add_common(p)
    p.add_argument("folder", metavar="DIR", help="the experiment folder")
    p.add_argument("--demo", required=True, metavar="STEM",
                   help="stem of the demonstration (STEM_data.csv in DIR)")
    p.add_argument("--log", required=True, metavar="LOG.csv",
                   help="the log CSV (replay,code,description,xshift,yshift,...)")
    p.add_argument("--session", required=True, metavar="NAME", help="name of the new session")
    p.add_argument("--object", default=None, metavar="SPEC",
                   help="object used in that experiment (default: assume sphere:60:34)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run_import_experiment)

    p = subparsers.add_parser(
        "export-legacy", help="export a session's demonstration in the original lab's layout",
        description="Write <stem>_data.csv and <stem>_traj.json for a session's demonstration.")
    add_common(p)
    p.add_argument("session", metavar="SESSION", help="session name or folder")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--stem", default=None, help="file name stem (default: the session name)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run_export)

    p = subparsers.add_parser(
        "register-twin",
        help="register a real recording's base frame onto the twin's world (an assumption)",
        description="Estimate the rigid transform from the recording's robot base frame to the "
                    "twin's world by ASSUMING that the hand at one sample (--at, e.g. a keypoint "
                    "tagged as a contact; default: the sample of peak summed skin activity) is "
                    "at the twin's nominal contact pose for the session's object: a rotation "
                    "about the vertical and a translation, plus a "
                    "fixed change of tool-frame convention. It stands in for the real cell's "
                    "object position, which the lab's files do not record. Stored in "
                    "session.toml [twin_registration]; every replay of the session on the twin "
                    "applies it before the safety checks; a real arm never does.")
    add_common(p)
    p.add_argument("session", metavar="SESSION", help="session name or folder")
    p.add_argument("--at", type=int_range(0, 10_000_000, "sample"), default=None,
                   metavar="SAMPLE", help="demo.csv sample to register at (default: see above)")
    p.add_argument("--force", action="store_true",
                   help="replace the session's existing registration")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run_register_twin)


def run_import(args: argparse.Namespace) -> int:
    from teachtool.legacy import import_legacy
    from teachtool.session import validate_name

    validate_name(args.session)
    obj = object_option(args.object)
    obj = obj.spec if obj else None
    root = config.sessions_dir(getattr(args, "sessions_dir", None))
    check_writable(root, "sessions folder")
    r = import_legacy(root, args.session, args.data_csv, args.traj, object_spec=obj)
    for w in r.warnings:
        print(f"teachtool: warning: {w}", file=sys.stderr)
    out = {"session": r.session.name, "path": str(r.session.path), "samples": r.samples,
           "short_rows": len(r.short_lines), "short_lines": r.short_lines,
           "traj_entries": r.traj_entries, "rate_hz": r.session.meta["rate_hz"],
           "warnings": r.warnings}
    if args.json:
        emit_json(out)
    else:
        print(f"imported {r.samples} samples into {r.session.path}"
              + (f"; {len(r.short_lines)} rows had no skin values" if r.short_lines else ""))
    return 0


def run_import_experiment(args: argparse.Namespace) -> int:
    from pathlib import Path

    from teachtool.legacy_experiment import import_experiment
    from teachtool.session import validate_name

    validate_name(args.session)
    obj = object_option(args.object)
    obj = obj.spec if obj else None
    log = Path(args.log)
    if not log.is_absolute() and not log.exists() and (Path(args.folder) / log).exists():
        log = Path(args.folder) / log  # a log named relative to the experiment folder
    root = config.sessions_dir(getattr(args, "sessions_dir", None))
    r = import_experiment(root, args.session, args.folder, args.demo, log, object_spec=obj)
    for w in r.warnings:
        print(f"teachtool: warning: {w}", file=sys.stderr)
    counts: dict[str, int] = {}
    kinds: dict[str, int] = {}
    for t in r.trials:
        counts[t["label"] or "unlabelled"] = counts.get(t["label"] or "unlabelled", 0) + 1
        kinds[t["kind"]] = kinds.get(t["kind"], 0) + 1
    out = {"session": r.session.name, "path": str(r.session.path), "trials": len(r.trials),
           "labels": dict(sorted(counts.items())),
           "perturbation_kinds": dict(sorted(kinds.items())),
           "with_prediction": sum(1 for t in r.trials if t["prediction"]),
           "template": r.template_indices, "replays": r.trials, "warnings": r.warnings}
    if args.json:
        emit_json(out)
    else:
        print(f"imported {len(r.trials)} replays into {r.session.path}: "
              + ", ".join(f"{k} {v}" for k, v in out["labels"].items())
              + "; perturbations "
              + ", ".join(f"{k} {v}" for k, v in out["perturbation_kinds"].items())
              + (f"; template from the log: {r.template_indices}" if r.template_indices else "")
              + (f"; {len(r.warnings)} warning(s) above" if r.warnings else ""))
    return 0


def run_export(args: argparse.Namespace) -> int:
    from teachtool.legacy import export_legacy
    from teachtool.session import Session

    path = config.resolve_session(args.session, getattr(args, "sessions_dir", None))
    s = Session.open(path)
    data_p, traj_p = export_legacy(s, args.out, args.stem, overwrite=args.force)
    if args.json:
        emit_json({"session": s.name, "data_csv": str(data_p), "traj_json": str(traj_p)})
    else:
        print(f"wrote {data_p} and {traj_p}")
    return 0


def run_register_twin(args: argparse.Namespace) -> int:
    import numpy as np

    from teachtool import twin_registration as tr
    from teachtool.rig.twin.demo import DEFAULT_PLAN, PHASES  # numpy/scipy only, no MuJoCo
    from teachtool.session import Session
    from teachtool.types import ObjectSpec

    session = Session.open(config.resolve_session(args.session,
                                                  getattr(args, "sessions_dir", None)))
    check_writable(session.path, "session folder")
    with session.locked():  # from reading session.toml to writing it back
        if session.meta.get(tr.META_KEY) is not None and not args.force:
            old = tr.from_meta(session.meta, session.path / "session.toml")
            raise UserError(f"session {session.name!r} is already registered (at sample "
                            f"{old.at_sample}, {old.how}); add --force to replace it")
        demo = session.load_demo()
        if args.at is not None:
            at, how = int(args.at), "--at given by the user"
        else:
            at, how = tr.contact_sample(demo.skin)
        obj = ObjectSpec.parse(session.meta.get("object") or "sphere:60:34")
        twin_pose = DEFAULT_PLAN.keypoint_poses(obj)[PHASES.index("contact")]
        reg = tr.estimate(demo.pose, at, twin_pose, how)
        replaced = session.meta.get(tr.META_KEY) is not None
        session.meta[tr.META_KEY] = reg.to_meta()
        session.save_meta()
    if replaced and session.trial_indices():
        # Their commanded poses (cmd_* columns) were planned with the registration replaced.
        print(f"teachtool: warning: session {session.name!r} already has trials "
              f"{session.trial_indices()[0]}..{session.trial_indices()[-1]}, replayed with the "
              "registration now replaced", file=sys.stderr)
    moved = reg.apply(demo.pose)
    ok = np.all(np.isfinite(moved), axis=1)
    lo, hi = moved[ok, :3].min(axis=0), moved[ok, :3].max(axis=0)
    tool_deg = float(np.degrees(np.arccos(np.clip((np.trace(reg.tool_rotation) - 1) / 2,
                                                  -1, 1))))
    out = {"session": session.name, "at_sample": at, "how": how,
           "yaw_deg": float(np.degrees(reg.yaw_rad)), "tool_rotation_deg": tool_deg,
           "world_from_base": reg.to_meta()["world_from_base"],
           "twin_contact_pose": [float(v) for v in twin_pose],
           "twin_min_m": lo.tolist(), "twin_max_m": hi.tolist()}
    if args.json:
        emit_json(out)
    else:
        print(f"registered {session.name} onto the twin at sample {at} ({how}): base yaw "
              f"{out['yaw_deg']:.1f}°, translation "
              f"({', '.join(f'{v:.3f}' for v in reg.world_from_base[:3, 3])}) m, tool frame "
              f"turned {tool_deg:.1f}°; the demo spans x {lo[0]:.3f}..{hi[0]:.3f}, "
              f"y {lo[1]:.3f}..{hi[1]:.3f}, z {lo[2]:.3f}..{hi[2]:.3f} m in the twin's world")
        print("this is an assumption standing in for the real cell's measured object position; "
              "replays of this session on the twin apply it, a real arm does not")
    return 0
