"""``teachtool import-legacy`` and ``teachtool export-legacy``: the original lab's
``_data.csv`` / ``_traj.json`` files to and from sessions."""

from __future__ import annotations

import argparse
import sys

from teachtool import config
from teachtool.commands.common import add_common, emit_json
from teachtool.errors import UserError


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
        "export-legacy", help="export a session's demonstration in the original lab's layout",
        description="Write <stem>_data.csv and <stem>_traj.json for a session's demonstration.")
    add_common(p)
    p.add_argument("session", metavar="SESSION", help="session name or folder")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--stem", default=None, help="file name stem (default: the session name)")
    p.add_argument("--force", action="store_true", help="overwrite existing files")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run_export)


def run_import(args: argparse.Namespace) -> int:
    from teachtool.legacy import import_legacy
    from teachtool.session import validate_name
    from teachtool.types import ObjectSpec

    validate_name(args.session)
    obj = None
    if args.object:
        try:
            obj = ObjectSpec.parse(args.object).spec
        except ValueError as e:
            raise UserError(f"--object: {e}") from None
    root = config.sessions_dir(getattr(args, "sessions_dir", None))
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
