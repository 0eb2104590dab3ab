"""Command-line entry point: ``teachtool [COMMAND] ...``; no command opens the terminal UI.

Each command lives in ``teachtool/commands/<name>.py`` with ``register(subparsers)`` adding its
parser and setting ``func``; every numeric option takes its type from ``commands/argtypes.py``.
``--json`` commands print exactly one JSON object on stdout; progress and logs go to stderr.
Exit codes: 2 for a usage mistake, 3 for a rig fault (``teachtool/errors.py``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from teachtool import __version__
from teachtool.commands.argtypes import Parser, document_ranges
from teachtool.commands.common import add_common, add_rig_options, emit_json  # noqa: F401
from teachtool.errors import UserError, os_error_text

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


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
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
        importlib.import_module(f"teachtool.commands.{name}").register(sub)
    document_ranges(parser)
    return parser


def ui_when_no_command(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``teachtool`` with options but no command opens the UI (as with none at all), so the
    options are the UI's: ``teachtool --session S`` is ``teachtool ui --session S``. Left
    alone: a command anywhere, a word that is no option's value (``teachtool nosuch``: the top
    level names the commands), and help and version, which the top level answers."""
    commands = next(a.choices for a in parser._actions
                    if isinstance(a, argparse._SubParsersAction))
    if not argv or any(t in commands for t in argv) \
            or any(t in ("-h", "--help", "--version") for t in argv):
        return argv
    # A word not right after an option is a positional: a mistyped command, not the UI's.
    after_option = [i > 0 and argv[i - 1].startswith("-") and "=" not in argv[i - 1]
                    for i in range(len(argv))]
    if any(not t.startswith("-") and not after for t, after in zip(argv, after_option)):
        return argv
    return ["ui", *argv]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = ui_when_no_command(parser, list(sys.argv[1:] if argv is None else argv))
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        # A usage mistake (one line on stderr, exit 2) or --help/--version (exit 0): returned,
        # not raised, so an in-process caller gets the code like any other outcome.
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    func = getattr(args, "func", None)
    if not func:
        if args.command is not None:
            parser.print_help()
            return 2
        from teachtool.commands.ui import run_ui

        func = run_ui  # no command opens the UI: under the same error handling as a command
    return run_command(func, args)


def run_command(func, args: argparse.Namespace) -> int:
    """``func(args)`` with the CLI's error handling: a user or disk error is one line and exit
    2, a rig fault one line and exit 3, Ctrl-C exit 130; anything else is a bug (traceback)."""
    try:
        rc = func(args)
    except UserError as e:
        print(f"teachtool: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("teachtool: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (e.g. `teachtool report S | head`): not an error of ours. Point
        # stdout at /dev/null so the interpreter's final flush does not complain again.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as e:  # a rig error is for the operator, not a traceback
        from teachtool.rig.base import RigError

        if isinstance(e, RigError):
            print(f"teachtool: rig error: {e}", file=sys.stderr)
            return 3
        if isinstance(e, OSError):
            # The net under the writers (which raise StorageError naming their file): a disk
            # full, read-only or forbidden is the user's to fix, said on one line.
            print(f"teachtool: error: {os_error_line(e)}", file=sys.stderr)
            return 2
        raise
    return int(rc or 0)


def os_error_line(e: OSError) -> str:
    """One line for an OSError no writer named: the path(s) it carries and the errno's
    meaning; a chained cause's path when the error itself has none."""
    names = [n for n in (getattr(e, "filename", None), getattr(e, "filename2", None)) if n]
    cause = e.__cause__ or e.__context__
    while not names and isinstance(cause, OSError):
        names = [n for n in (cause.filename, cause.filename2) if n]
        cause = cause.__cause__ or cause.__context__
    where = " -> ".join(str(n) for n in names) or "(file not named)"
    return f"{where}: {os_error_text(e)}"
