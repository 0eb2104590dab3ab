"""``teachtool record``: record a demonstration into a new session.

With ``--demo scripted`` (twin) the twin's scripted operator performs the demonstration and the
recording lasts its duration; without ``--demo`` it is a free-drive recording until Ctrl-C (or
``--duration``). Ctrl-C, SIGTERM and SIGHUP stop it cleanly: free drive ends, files are closed,
metadata written. Progress goes to stderr; ``--json`` prints one summary object on stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time

from teachtool import config, ranges
from teachtool.commands.argtypes import number, numbers
from teachtool.commands.common import add_common, add_rig_options, emit_json, object_option
from teachtool.errors import StorageError, UserError
from teachtool.files import check_writable


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "record", help="record a demonstration into a new session",
        description="Record a demonstration (pose + 32 skin channels at a fixed rate) into "
                    "sessions/NAME/demo.csv. '--demo scripted' lets the twin's scripted operator "
                    "do it; otherwise free drive until Ctrl-C or --duration.")
    add_common(p)
    add_rig_options(p)
    if not any("--seed" in a.option_strings for a in p._actions):
        p.add_argument("--seed", type=number(ranges.SEED), default=0, metavar="N",
                       help="seed of the twin's random processes and scripted demo (default 0)")
    p.add_argument("--session", required=True, metavar="NAME",
                   help="name of the new session (must not exist yet)")
    p.add_argument("--demo", choices=["scripted"], default=None,
                   help="'scripted': the twin's scripted operator performs the demonstration")
    p.add_argument("--demo-offset-mm", default=None, metavar="DX,DY",
                   type=numbers(ranges.DEMO_OFFSET_MM, (2,), "DX,DY", "0,2.5"),
                   help="with --demo scripted: the operator teaches the grasp this far from its "
                        "nominal pose, in mm along the base frame's x (towards the fingertips) "
                        "and y, every keypoint moved alike; a few mm move the grasp across its "
                        "success band (BENCHMARKS.md, 'On the shipped template itself'); "
                        "write a negative DX as --demo-offset-mm=-1,2. Default: the nominal pose")
    p.add_argument("--duration", type=number(ranges.DURATION_S), default=None, metavar="S",
                   help="stop after S seconds (default: the scripted demo's length, or Ctrl-C)")
    p.add_argument("--rate-hz", type=number(ranges.RATE_HZ), default=10.0, metavar="R",
                   help="sampling rate in Hz (default 10, as in the paper)")
    p.add_argument("--notes", default="", metavar="TEXT", help="free text stored with the session")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


@contextlib.contextmanager
def stop_on_signals(event: threading.Event):
    """Set ``event`` on SIGINT, SIGTERM and SIGHUP for the duration (main thread only); a second
    Ctrl-C while stopping raises KeyboardInterrupt as usual."""
    sigs = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    old = {}

    def handler(signum, frame):
        if event.is_set() and signum == signal.SIGINT:
            raise KeyboardInterrupt
        event.set()

    if threading.current_thread() is threading.main_thread():
        for s in sigs:
            old[s] = signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class _Progress:
    """Throttled progress line on stderr (at most 4 updates per wall second)."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet
        self.total: float | None = None
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def start(self, info: dict) -> None:
        self.total = info.get("duration_s")
        if not self.quiet:
            what = f"{self.total:.1f} s" if self.total else "until Ctrl-C"
            print(f"recording ({what})...", file=sys.stderr, flush=True)

    def sample(self, sample, st) -> None:
        now = time.monotonic()
        if self.quiet or now - self._last < 0.25:
            return
        self._last = now
        tot = f"/{self.total:.1f}" if self.total else ""
        line = (f"  t={sample.t_s:6.1f}{tot} s  samples={st.samples}  "
                f"missing={st.missing_frames}  dropped={st.dropped_frames}")
        if self._tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def end(self) -> None:
        if not self.quiet and self._tty:
            print(file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    from teachtool.record import judge_demonstration, record_demo
    from teachtool.rig.factory import RigOptions, check_rig_specs, make_rig
    from teachtool.session import Session, validate_name
    from teachtool.types import DEFAULT_OBJECT

    validate_name(args.session)  # the numbers were range-checked by argparse
    offset_mm = tuple(args.demo_offset_mm) if args.demo_offset_mm else (0.0, 0.0)
    if args.demo_offset_mm and args.demo != "scripted":
        raise UserError("--demo-offset-mm moves the twin's scripted operator: it needs "
                        "--demo scripted")
    check_rig_specs(args.rig, args.arm, args.skin, getattr(args, "operator", None))
    obj = object_option(args.object, default=DEFAULT_OBJECT.spec)
    root = config.sessions_dir(getattr(args, "sessions_dir", None))
    check_writable(root, "sessions folder")  # a full or read-only disk: say so before recording
    if (root / args.session).exists() and any((root / args.session).iterdir()):
        raise UserError(f"session {args.session!r} already exists at {root / args.session}; "
                        "choose another name")
    opts = RigOptions(seed=args.seed, object=obj, temperature_c=args.temperature_c,
                      realtime=args.realtime, rig_config=getattr(args, "rig_config", None),
                      operator=getattr(args, "operator", None))
    rig = make_rig(args.rig, arm=args.arm, skin=args.skin, options=opts)
    if args.demo is None and args.duration is None and not rig.clock.realtime:
        # Nobody moves a fast-mode twin in free drive, and it would fill the disk as fast as the
        # physics runs until Ctrl-C.
        raise UserError("free drive on a fast (simulated-time) rig needs --duration S, or "
                        "--realtime, or --demo scripted")
    stop = threading.Event()
    prog = _Progress(quiet=False)
    with stop_on_signals(stop):
        rig.connect()
        session = None
        try:
            session = Session.create(root, args.session, {
                "rig": rig.kind, "object": obj.spec, "seed": args.seed,
                "rate_hz": float(args.rate_hz), "notes": args.notes,
                "source": "scripted" if args.demo else "free drive",
                "temperature_c": float(args.temperature_c),
                **({"demo_offset_mm": [float(v) for v in offset_mm]} if any(offset_mm) else {}),
            })
            st = record_demo(rig, session, rate_hz=args.rate_hz, duration_s=args.duration,
                             scripted_seed=args.seed if args.demo == "scripted" else None,
                             scripted_offset_m=(offset_mm[0] / 1000.0, offset_mm[1] / 1000.0),
                             stop_event=stop, on_sample=prog.sample, on_start=prog.start)
            verdict = judge_demonstration(rig, session, st)
        except StorageError:
            if session is not None:
                # the disk refused the recording before its first row: no empty session left
                session.discard_if_empty()
            raise
        finally:
            prog.end()
            rig.disconnect()
    out = {
        "session": session.name,
        "path": str(session.path),
        "samples": st.samples,
        "duration_s": st.duration_s,
        "rate_hz": st.rate_hz,
        "channels": len(session.meta.get("channels", [])),
        "dropped_frames": st.dropped_frames,
        "bad_frames": st.bad_frames,
        "missing_frames": st.missing_frames,
        "superseded_frames": st.superseded_frames,
        "overrun_ticks": st.overrun_ticks,
        "realtime": st.realtime,
        "stopped_by": st.stopped_by,
        **st.jitter,
    }
    if "phase_boundaries" in session.meta:
        out["phase_boundaries"] = session.meta["phase_boundaries"]
    if verdict is not None:
        out["demo_outcome"] = session.meta["demo_outcome"]
    if args.json:
        emit_json(out)
    else:
        print(f"recorded {st.samples} samples ({st.duration_s:.1f} s at {st.rate_hz:g} Hz) into "
              f"{session.path}; missing frames {st.missing_frames}, dropped {st.dropped_frames}, "
              f"bad lines {st.bad_frames}")
        if verdict is not None:
            print(f"the twin's judge on the demonstration: {verdict[0]} ({verdict[1]})")
    if verdict is not None and verdict[0] != "S1":
        print(f"warning: the demonstrated grasp did not succeed ({verdict[0]}): a template taught "
              "from it replays a failed grasp; record it again (on the twin: another --seed or "
              "--demo-offset-mm)", file=sys.stderr)
    return 0
