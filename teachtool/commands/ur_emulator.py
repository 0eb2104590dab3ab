"""``teachtool ur-emulator``: a UR controller emulator for the real ur_rtde client
(``teachtool.rig.ur_emulator``)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from teachtool import ranges
from teachtool.commands.argtypes import PoseType, number
from teachtool.commands.common import add_common, object_option
from teachtool.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "ur-emulator", help="emulate a UR controller for ur_rtde (dashboard, RTDE, script port)",
        description="Serve a UR controller's dashboard (29999), RTDE (30004) and script port "
                    "(30003) on --host, so the real ur_rtde library (teachtool record/trials "
                    "--arm ur5:HOST, check-rig) talks to it. ur_rtde's rtde_control program is "
                    "recognised and emulated, never executed; other URScript is refused. Faults "
                    "on demand through the control channel (--control-port, JSON lines; see "
                    "README 'Without the hardware'). Prints its address on stdout; runs until "
                    "Ctrl-C or SIGTERM; counts go to stderr (and --stats FILE) at exit.")
    add_common(p)
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1; others make ur_rtde ask "
                        "'is in remote control')")
    p.add_argument("--cb3", action="store_true",
                   help="report a CB3 controller (3.15, 125 Hz) instead of an e-Series (5.11, "
                        "500 Hz)")
    p.add_argument("--control-port", type=number(ranges.PORT), default=29990, metavar="PORT",
                   help="port of the local control channel (default 29990)")
    p.add_argument("--twin", action="store_true",
                   help="drive the MuJoCo twin's wrist (real time) and serve the twin's skin on "
                        "a pseudo-terminal in the firmware protocol, both from one simulation")
    p.add_argument("--demo", choices=["scripted"], default=None,
                   help="with --twin: the twin's scripted operator guides the arm whenever "
                        "teach mode goes on")
    p.add_argument("--seed", type=number(ranges.SEED), default=0,
                   help="with --twin: the twin's seed (default 0)")
    p.add_argument("--object", default=None, metavar="SPEC",
                   help="with --twin: the object on the plate (default sphere:60:34)")
    p.add_argument("--pose", default=None, metavar="X,Y,Z,RX,RY,RZ",
                   type=PoseType(ranges.POSE_M, ranges.POSE_RAD),
                   help="initial tool pose (m, rad; default the lab's home pose)")
    p.add_argument("--stats", metavar="FILE", help="write the emulator's counts as JSON at exit")
    p.add_argument("--log", metavar="FILE",
                   help="append every event (connections, commands, faults) as JSON lines")
    p.add_argument("--verbose", action="store_true", help="print every event on stdout")
    # For a parent process (tests): stop when stdin closes, so a crashed parent leaves no
    # emulator holding the ports.
    p.add_argument("--exit-on-stdin-eof", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(func=ur_emulator)


def ur_emulator(args) -> int:
    from teachtool.rig.ur_emulator import ControlOps, Controller, Servers
    from teachtool.rig.ur_emulator.controller import HOME_POSE

    pose = args.pose or HOME_POSE  # six finite numbers in range (argtypes.PoseType)
    if (args.demo or args.object) and not args.twin:
        raise UserError("--demo and --object need --twin")
    object_option(args.object)  # before the servers open their ports
    rig = skin = None
    extra_ops: dict = {}
    arm_what = "UR5 kinematic arm"
    if args.twin:
        from teachtool.rig.emulator import SkinEmulator
        from teachtool.rig.ur_emulator.twin import LiveSkinSource, TwinWristArm, make_twin, \
            twin_ops

        rig = make_twin(args.seed, args.object)
        arm = TwinWristArm(rig, demo=args.demo, seed=args.seed)
        if args.pose:
            arm.place(pose)
        ctl = Controller(cb3=args.cb3, pose=arm.pose, arm=arm, log_path=args.log,
                         verbose=args.verbose)
        extra_ops = twin_ops(rig, arm, ctl)
        arm_what = "the twin's wrist" + (" (scripted operator in teach mode)" if args.demo else "")
    else:
        ctl = Controller(cb3=args.cb3, pose=pose, log_path=args.log, verbose=args.verbose)
    servers = Servers(ctl, host=args.host, control_port=args.control_port,
                      control_ops=ControlOps(ctl, extra_ops))
    try:
        servers.start()
    except OSError as e:
        ctl.close()
        if rig is not None:
            rig.disconnect()
        raise UserError(f"ur-emulator: cannot serve on {args.host}: {e} (is another emulator "
                        "or controller running there?)") from None
    if rig is not None:
        skin = SkinEmulator(LiveSkinSource(rig), rate_hz=10.0)
        arm_what += f"; skin serial:{skin.start()}"

    def _on_term(signum, frame):
        raise KeyboardInterrupt

    prev = {s: signal.signal(s, _on_term) for s in (signal.SIGTERM, signal.SIGHUP)}
    kind = "CB3" if args.cb3 else "e-Series"
    print(f"ur-emulator: {args.host} dashboard {servers.ports['dashboard']}, RTDE "
          f"{servers.ports['rtde']}, script {servers.ports['script']}, control "
          f"{args.control_port}; URSoftware {'.'.join(map(str, ctl.version))} ({kind}, "
          f"{ctl.freq:.0f} Hz), {arm_what}", flush=True)
    print("ur-emulator: connect with --arm ur5:" + args.host + "; Ctrl-C to stop",
          file=sys.stderr, flush=True)
    eof = threading.Event()
    if args.exit_on_stdin_eof:
        def _watch_stdin():
            try:
                while sys.stdin.buffer.read(4096):
                    pass
            except (OSError, ValueError):
                pass
            eof.set()

        threading.Thread(target=_watch_stdin, daemon=True).start()
    try:
        while not servers.wait(0.5) and not eof.is_set():
            pass
    except KeyboardInterrupt:
        pass
    finally:
        for s, h in prev.items():
            signal.signal(s, h)
        servers.close()
        if skin is not None:
            ctl.stats.update({f"skin.{k}": v for k, v in skin.stats.to_dict().items()
                              if isinstance(v, int)})
            skin.stop()
        if rig is not None:
            try:
                rig.disconnect()
            except Exception as e:  # the counts still go out
                print(f"ur-emulator: closing the twin: {e}", file=sys.stderr)
        stats = dict(sorted(ctl.stats.items()))
        ctl.close()
        print(f"ur-emulator: {json.dumps(stats)}", file=sys.stderr, flush=True)
        if args.stats:
            with open(args.stats, "w") as fh:
                json.dump(stats, fh, indent=1)
    return 0
