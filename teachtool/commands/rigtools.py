"""``teachtool check-rig`` (what a real arm and skin report, moving nothing) and ``teachtool
skin-emulator`` (the skin firmware on a pseudo-terminal, for recording without the hardware).

Imports the rig backends lazily inside the handlers.
"""

from __future__ import annotations

import json
import signal
import sys
import threading

from teachtool import ranges
from teachtool.commands.argtypes import number
from teachtool.commands.common import add_common, emit_json
from teachtool.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check-rig", help="report what a real arm and skin say, without moving anything",
        description="Connect read-only to a UR controller (RTDE receive + dashboard: no program "
                    "is uploaded, nothing moves) and/or a skin on a serial port (reset, stream "
                    "briefly), and print controller version, robot mode, safety status, rates "
                    "and line counters. Exit 0 if everything is ready, 1 if a problem was found.")
    add_common(p)
    p.add_argument("--arm", metavar="SPEC", help="ur5:HOST (e.g. ur5:192.168.1.10)")
    p.add_argument("--skin", metavar="SPEC", help="serial:PORT[@BAUD] (e.g. serial:/dev/ttyACM0)")
    p.add_argument("--seconds", type=number(ranges.PROBE_S), default=1.0, metavar="S",
                   help="how long to measure each stream's rate (default 1 s)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=check_rig)

    e = subparsers.add_parser(
        "skin-emulator", help="emulate the skin firmware on a pseudo-terminal",
        description="Open a pseudo-terminal, print its path (e.g. /dev/pts/5) on stdout, and "
                    "answer R0/S1/S0 like the skin firmware, streaming 32-channel readings at "
                    "--rate-hz. Record through it with: teachtool record --arm twin --skin "
                    "serial:/dev/pts/N. Runs until Ctrl-C or SIGTERM; counts of what it sent "
                    "and corrupted go to stderr (and --stats FILE) at exit.")
    add_common(e)
    src = e.add_mutually_exclusive_group()
    src.add_argument("--from", dest="from_session", metavar="SESSION",
                     help="replay the skin values of a session's demo.csv (or a CSV file, e.g. "
                          "a legacy _data.csv)")
    src.add_argument("--twin", action="store_true",
                     help="stream the MuJoCo twin's skin while its scripted operator grasps")
    e.add_argument("--corrupt-rate", type=number(ranges.CORRUPT_RATE), default=0.0, metavar="P",
                   help="fraction of lines to garble (truncate, wrong field count, non-numeric, "
                        "out of range, merged lines); default 0")
    e.add_argument("--seed", type=number(ranges.SEED), default=0,
                   help="seed of the corruption draws (default 0)")
    e.add_argument("--rate-hz", type=number(ranges.RATE_HZ), default=10.0, metavar="R",
                   help="readings per second while streaming (firmware: 10)")
    e.add_argument("--frames", type=number(ranges.FRAMES), default=None, metavar="N",
                   help="stop streaming after N readings (the port stays open)")
    e.add_argument("--no-loop", action="store_true",
                   help="with --from: stop at the end of the recording instead of looping")
    e.add_argument("--stats", metavar="FILE", help="write the emulator's counts as JSON at exit")
    e.set_defaults(func=skin_emulator)


# ---------------------------------------------------------------------- check-rig
def check_rig(args) -> int:
    from teachtool.rig.base import RigError

    if not args.arm and not args.skin:
        raise UserError("check-rig needs --arm ur5:HOST and/or --skin serial:PORT[@BAUD]")
    # Both specs are checked before anything connects (a spec is usage, exit 2).
    host = None
    if args.arm:
        kind, _, host = args.arm.partition(":")
        if kind.lower() != "ur5" or not host:
            raise UserError(f"--arm {args.arm!r}: check-rig checks a real arm, ur5:HOST")
    if args.skin:
        from teachtool.rig.factory import parse_serial_spec

        port, baud = parse_serial_spec(args.skin)  # check-rig checks a real skin only
    report: dict = {}
    problems: list[str] = []
    if args.arm:
        from teachtool.rig.ur5 import probe

        try:
            arm = probe(host, seconds=args.seconds)
        except RigError as e:
            arm = {"host": host, "error": str(e)}
            problems.append(str(e))
        else:
            if not arm.get("safe_to_move"):
                problems.append(f"arm: robot mode {arm['robot_mode']}, safety mode "
                                f"{arm['safety_mode']} (needs RUNNING and NORMAL/REDUCED)")
            if arm.get("problem"):
                problems.append(f"arm: {arm['problem']}")
        report["arm"] = arm
    if args.skin:
        from teachtool.rig.skin_serial import probe_serial

        try:
            skin = probe_serial(port, baud, seconds=args.seconds)
        except RigError as e:
            skin = {"port": port, "error": str(e)}
            problems.append(str(e))
        else:
            if skin.get("problem"):
                problems.append(f"skin: {skin['problem']}")
            if skin["bad"]:
                problems.append(f"skin: {skin['bad']} bad line(s) in {args.seconds} s")
        report["skin"] = skin
    report["ok"] = not problems
    report["problems"] = problems
    if args.json:
        emit_json(report)
    else:
        _print_report(report)
    return 0 if not problems else 1


def _print_report(report: dict) -> None:
    labels = {
        "arm": [("host", "host"), ("controller_version", "controller"), ("robot_model", "model"),
                ("controller_kind", "kind"), ("robot_mode", "robot mode"),
                ("safety_mode", "safety mode"), ("protective_stopped", "protective stop"),
                ("emergency_stopped", "emergency stop"), ("rate_hz", "RTDE rate (Hz)"),
                ("tcp_pose", "tool pose (m, rad)"), ("error", "error")],
        "skin": [("port", "port"), ("baud", "baud"), ("banner", "banner 'Skin Sense'"),
                 ("frames", "frames"), ("bad", "bad lines"), ("dropped", "dropped frames"),
                 ("rate_hz", "rate (Hz)"), ("counts_min", "min count"),
                 ("counts_max", "max count"), ("error", "error")],
    }
    for part in ("arm", "skin"):
        if part not in report:
            continue
        print(f"{part}:")
        for key, label in labels[part]:
            if key in report[part]:
                print(f"  {label:<22} {report[part][key]}")
    if report["problems"]:
        print("problems:")
        for p in report["problems"]:
            print(f"  - {p}")
    else:
        print("ready: nothing wrong found")


# ---------------------------------------------------------------------- skin-emulator
def skin_emulator(args) -> int:
    import numpy as np

    from teachtool.rig.emulator import ArraySource, SkinEmulator, TwinSource, load_session_skin

    # --rate-hz, --corrupt-rate, --frames, --seed: range-checked by argparse.
    if args.from_session:
        counts = load_session_skin(args.from_session, getattr(args, "sessions_dir", None))
        source = ArraySource(counts, loop=not args.no_loop)
        what = f"{args.from_session} ({len(source.counts)} rows)"
    elif args.twin:
        source = TwinSource(seed=args.seed)
        what = "the twin's skin (scripted grasps)"
    else:
        # No source named: a resting hand, 6500 counts +- a few, seeded.
        rng = np.random.default_rng(args.seed)
        source = ArraySource(6500 + rng.integers(-3, 4, size=(1000, 32)))
        what = "a synthetic resting skin"
    emu = SkinEmulator(source, rate_hz=args.rate_hz, corrupt_rate=args.corrupt_rate,
                       seed=args.seed, max_frames=args.frames)
    done = threading.Event()

    def _on_term(signum, frame):
        done.set()

    prev = {s: signal.signal(s, _on_term) for s in (signal.SIGTERM, signal.SIGHUP)}
    path = emu.start()
    print(path, flush=True)
    print(f"skin-emulator: {path} streaming {what} at {args.rate_hz:g} Hz when asked (S1), "
          f"corrupting {args.corrupt_rate:.1%} of lines; Ctrl-C to stop", file=sys.stderr)
    try:
        while not done.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
        for s, h in prev.items():
            signal.signal(s, h)
        stats = emu.stats.to_dict()
        print(f"skin-emulator: {json.dumps(stats)}", file=sys.stderr)
        if args.stats:
            with open(args.stats, "w") as fh:
                json.dump(stats, fh)
    return 0
