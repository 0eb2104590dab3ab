"""``teachtool ui`` (and ``teachtool`` with no command): the terminal UI.

Imports Textual only inside ``run_ui``, so ``teachtool --help`` and the other commands stay
fast. The UI runs the twin in real time (like a real rig) unless ``--fast``.
"""

from __future__ import annotations

import argparse
import logging
import sys


def register(subparsers) -> None:
    from teachtool import ranges
    from teachtool.commands.argtypes import number
    from teachtool.commands.common import add_common, add_rig_options

    p = subparsers.add_parser(
        "ui", help="open the terminal UI (the default when no command is given)",
        description="Sessions, Teach and Author screens. Press ? in any screen for its keys.")
    add_common(p)
    add_rig_options(p)
    p.add_argument("--session", metavar="NAME|PATH", default=None,
                   help="session to open at start (default: the sample session, else the "
                        "newest recorded one)")
    if not any("--seed" in a.option_strings for a in p._actions):
        p.add_argument("--seed", type=number(ranges.SEED), default=0,
                       help="seed of the twin and of its scripted demonstration (default 0)")
    p.add_argument("--fast", action="store_true",
                   help="run the twin as fast as the physics allows instead of in real time "
                        "(for tests)")
    p.add_argument("--log", metavar="FILE", default=None,
                   help="write the UI's log to FILE (the terminal belongs to the UI)")
    p.set_defaults(func=run_ui)


def settings_from_args(args: argparse.Namespace):
    from teachtool.config import models_dir, sessions_dir
    from teachtool.errors import UserError
    from teachtool.tui.settings import UiSettings
    from teachtool.types import DEFAULT_OBJECT, ObjectSpec

    try:
        obj = ObjectSpec.parse(getattr(args, "object", None) or DEFAULT_OBJECT.spec)
    except ValueError as e:
        raise UserError(f"--object: {e}") from None
    from teachtool.rig.factory import check_rig_specs

    check_rig_specs(getattr(args, "rig", None) or "twin", getattr(args, "arm", None),
                    getattr(args, "skin", None), getattr(args, "operator", None))
    return UiSettings(
        sessions_dir=sessions_dir(getattr(args, "sessions_dir", None)),
        models_dir=models_dir(getattr(args, "models_dir", None)),
        rig=getattr(args, "rig", None) or "twin",
        arm=getattr(args, "arm", None),
        skin=getattr(args, "skin", None),
        seed=int(getattr(args, "seed", 0) or 0),
        object=obj,
        temperature_c=_temperature(args),
        realtime=not getattr(args, "fast", False),
        rig_config=getattr(args, "rig_config", None),
        operator=getattr(args, "operator", None),
        session=getattr(args, "session", None),
    )


def _temperature(args: argparse.Namespace) -> float:
    """--temperature-c as given (0 °C is a temperature, not "unset"), 22 °C when absent."""
    t = getattr(args, "temperature_c", None)
    return 22.0 if t is None else float(t)


def run_ui(args: argparse.Namespace) -> int:
    """Open the UI; returns its exit code (0 on quit, 2 for a user error, 129 after a
    hangup). The CLI calls it under its error handling (``cli.run_command``) for ``teachtool ui``
    and for ``teachtool`` with no command alike, so an error while the UI starts (a bad
    setting, a disk error, a rig fault) is the same one line and exit code as a command's."""
    return _run(args)


def _run(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    if settings.rig_config:
        from teachtool.rig.factory import load_rig_config

        load_rig_config(settings.rig_config)  # a bad file fails here, before the UI opens
    log_file = getattr(args, "log", None)
    if log_file:
        # A handler of its own, not basicConfig: that is silently a no-op once the root logger
        # has a handler, and the file would never be opened (nor a bad path reported).
        handler = logging.FileHandler(log_file)
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
        root = logging.getLogger()
        root.addHandler(handler)
        root.setLevel(min(root.level or logging.INFO, logging.INFO))
    if not sys.stdin.isatty() or not sys.stdout.isatty():
        from teachtool.errors import UserError

        raise UserError("the terminal UI needs a terminal; use a command instead "
                        "(teachtool --help lists them)")
    from teachtool.tui.app import make_app

    # The recorder (and the twin's physics) share the interpreter with the UI: a shorter
    # switch interval (default 5 ms) bounds how long a repaint can keep them from their tick.
    sys.setswitchinterval(0.001)
    app = make_app(settings)
    try:
        rc = app.run()
    finally:
        # Whatever happened inside (an exception, a signal), the rig is released and the
        # recording closed before the process goes; Textual has restored the terminal by now.
        try:
            app.shutdown_rig("exit")
        except Exception as e:  # noqa: BLE001
            print(f"teachtool: while releasing the rig: {e}", file=sys.stderr)
    if app.final_state:
        logging.getLogger("teachtool.tui").info("final state: %s", app.final_state)
    return int(rc or app.return_code or 0)
