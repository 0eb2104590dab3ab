"""Command-line entry point: ``teachtool [COMMAND] ...``; no command opens the terminal UI.

Each command lives in ``teachtool/commands/<name>.py`` with ``register(subparsers)`` adding its
parser and setting ``func``. ``--json`` commands print exactly one JSON object on stdout; progress
and logs go to stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from teachtool import __version__
from teachtool.errors import UserError

#: Command modules, in the order ``--help`` lists them.
COMMAND_MODULES = (
    "record",
    "sessions",
    "legacy",
    "keypoints",
    "trials",
    "predict",
    "rigtools",
    "ur_emulator",
    "ui",
)


def add_common(p: argparse.ArgumentParser) -> None:
    """Options every command accepts (also valid after the command name)."""
    p.add_argument("--sessions-dir", metavar="DIR", default=argparse.SUPPRESS,
                   help="folder of sessions (default: $TEACHTOOL_SESSIONS or ./sessions)")
    p.add_argument("--models-dir", metavar="DIR", default=argparse.SUPPRESS,
                   help="folder of models (default: $TEACHTOOL_MODELS or ./models)")


def add_rig_options(p: argparse.ArgumentParser) -> None:
    """--rig/--arm/--skin/--object/--temperature-c/--realtime/--seed, shared by commands that
    touch a rig."""
    g = p.add_argument_group("rig")
    g.add_argument("--rig", default="twin", metavar="SPEC",
                   help="rig for both arm and skin: 'twin' (MuJoCo digital twin, default)")
    g.add_argument("--arm", default=None, metavar="SPEC",
                   help="arm only: 'twin' or 'ur5:HOST' (overrides --rig)")
    g.add_argument("--skin", default=None, metavar="SPEC",
                   help="skin only: 'twin' or 'serial:PORT[@BAUD]' (overrides --rig)")
    g.add_argument("--object", default=None, metavar="SPEC",
                   help="object on the plate (twin): sphere:DIAMETER_MM[:MASS_G], box:WxDxH_MM, "
                        "cylinder:DIAMETERxH_MM; mass defaults to 34 g (default: sphere:60:34 "
                        "for a recording; the session's taught object for trials)")
    g.add_argument("--temperature-c", type=float, default=22.0, metavar="C",
                   help="ambient temperature seen by the twin's skin, in °C (default 22)")
    g.add_argument("--realtime", action="store_true",
                   help="pace the twin like a real rig (default: as fast as the physics allows)")
    g.add_argument("--rig-config", default=None, metavar="FILE",
                   help="TOML with [ur5] arm options and [ur5.safety] limits for a real arm "
                        "(see README, 'Real rig')")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="teachtool",
        description=(
            "Teach, author, replay and learn grasps with a passive sensorised hand on a UR5 "
            "or its MuJoCo digital twin. Run with no command to open the terminal UI."
        ),
        epilog="Typical chain on the twin: record -> keypoints -> tag -> trials -> train -> "
               "trials --predict --recover --alternate -> report. "
               "'teachtool COMMAND --help' explains each.",
    )
    parser.add_argument("--version", action="version", version=f"teachtool {__version__}")
    add_common(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(f"teachtool.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"teachtool.commands.{name}":
                continue  # command not built yet
            raise
        mod.register(sub)
    return parser


def emit_json(obj) -> None:
    """Print one JSON object on stdout (the only thing a --json command prints there)."""
    sys.stdout.write(json.dumps(obj, indent=2, default=_json_default) + "\n")
    sys.stdout.flush()


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if hasattr(o, "__fspath__"):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        if args.command is None:
            try:
                from teachtool.commands.ui import run_ui
            except ModuleNotFoundError:
                parser.print_help()
                return 0
            return run_ui(args)
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except UserError as e:
        print(f"teachtool: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("teachtool: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a rig error is for the operator, not a traceback
        from teachtool.rig.base import RigError

        if isinstance(e, RigError):
            print(f"teachtool: rig error: {e}", file=sys.stderr)
            return 3
        raise
    return int(rc or 0)
