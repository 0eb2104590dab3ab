"""The emulated controller: robot/safety/program state, the RTDE registers, the emulated
``rtde_control`` program, the watchdog, faults, and the event log. The network side is in
``servers.py``; everything here runs under ``Controller.lock``.
"""

from __future__ import annotations

import collections
import json
import threading
import time

from teachtool.rig.ur_emulator import rtde
from teachtool.rig.ur_emulator.arm import KinematicArm, unreachable

#: The UR5 home pose teachtool's tests use (x, y, z m, rx, ry, rz rad).
HOME_POSE = (-0.467, -0.358, 0.286, 1.2822, 1.0266, -2.6574)
E_SERIES_VERSION = (5, 11, 1, 108318)
CB3_VERSION = (3, 15, 7, 106331)
_HOME_Q = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]


class Controller:
    """State of one emulated UR controller. ``arm`` is a ``KinematicArm`` (or an object with
    the same methods, e.g. the twin's wrist). ``tick()`` advances one controller cycle."""

    def __init__(self, cb3: bool = False, pose=HOME_POSE, arm=None, log_path=None,
                 verbose: bool = False, max_events: int = 200_000):
        self.version = CB3_VERSION if cb3 else E_SERIES_VERSION
        self.freq = 125.0 if cb3 else 500.0
        self.dt = 1.0 / self.freq
        self.lock = threading.RLock()
        self.arm = arm or KinematicArm(pose)
        self.home = list(pose)
        self.cycles = 0
        self.robot_mode = rtde.ROBOT_RUNNING
        self.safety_mode = rtde.SAFETY_NORMAL
        self.estop = False
        self.runtime_state = rtde.RUNTIME_STOPPED
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.in_int_seq = [0] * 48  # write count per int register (the command handshake)
        self.in_int_written = [0.0] * 48  # monotonic time of the last write (the watchdog)
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.digital_out = 0
        self.script: ControlScript | None = None
        self.frozen_ts: float | None = None
        self.drop_inputs = False
        self.uploads: list[dict] = []
        self.events: collections.deque = collections.deque(maxlen=max_events)
        self._seq = 0
        self.stats = collections.Counter()
        self.t0 = time.monotonic()
        self.verbose = verbose
        self._log_fh = open(log_path, "a", buffering=1) if log_path else None
        self.on_drop_link = None  # set by the servers: close every client connection
        self._outputs = self._output_getters()

    # ------------------------------------------------------------------ events
    def now(self) -> float:
        """Controller time (s): cycles run so far."""
        return self.cycles * self.dt

    def log(self, kind: str, **detail) -> None:
        with self.lock:
            self._seq += 1
            ev = {"seq": self._seq, "t": round(time.monotonic() - self.t0, 4), "kind": kind,
                  **detail}
            self.events.append(ev)
            self.stats["event." + kind] += 1
        if self._log_fh is not None or self.verbose:
            line = json.dumps(ev, default=str)
            if self._log_fh is not None:
                self._log_fh.write(line + "\n")
            if self.verbose:
                print("ur-emulator:", line, flush=True)

    def events_since(self, since: int = 0, kinds=None) -> list[dict]:
        with self.lock:
            return [e for e in self.events if e["seq"] > since
                    and (kinds is None or e["kind"] in kinds)]

    @property
    def last_seq(self) -> int:
        return self._seq

    def close(self) -> None:
        if self._log_fh is not None:
            self._log_fh.close()
            self._log_fh = None

    # ------------------------------------------------------------------ outputs
    def safety_status_bits(self) -> int:
        bits = 0
        if self.safety_mode == rtde.SAFETY_NORMAL:
            bits |= 1 << 0
        if self.safety_mode == rtde.SAFETY_PROTECTIVE_STOP:
            bits |= 1 << 2
        if self.estop:
            bits |= (1 << 6) | (1 << 7)
        return bits

    def robot_status_bits(self) -> int:
        bits = 0
        if self.robot_mode >= rtde.ROBOT_IDLE:
            bits |= 1 << 0  # power on
        if self.runtime_state == rtde.RUNTIME_PLAYING:
            bits |= 1 << 1
        if self.arm.mode in ("teach", "freedrive"):
            bits |= 1 << 2  # freedrive button / mode
        return bits

    def timestamp(self) -> float:
        return self.frozen_ts if self.frozen_ts is not None else self.now()

    def _output_getters(self) -> dict:
        a = lambda: self.arm  # noqa: E731 - the arm may be replaced
        g = {
            "timestamp": self.timestamp,
            "actual_TCP_pose": lambda: a().pose, "target_TCP_pose": lambda: a().target,
            "actual_TCP_speed": lambda: a().speed, "target_TCP_speed": lambda: a().speed,
            "actual_q": lambda: _HOME_Q, "target_q": lambda: _HOME_Q,
            "robot_mode": lambda: self.robot_mode, "safety_mode": lambda: self.safety_mode,
            "safety_status": lambda: self.safety_mode,
            "runtime_state": lambda: self.runtime_state,
            "robot_status_bits": self.robot_status_bits,
            "safety_status_bits": self.safety_status_bits,
            "speed_scaling": lambda: 1.0, "target_speed_fraction": lambda: 1.0,
            "joint_mode": lambda: [253] * 6, "actual_digital_output_bits": lambda: self.digital_out,
            "joint_temperatures": lambda: [30.0] * 6, "actual_main_voltage": lambda: 48.0,
            "actual_robot_voltage": lambda: 48.0,
        }
        for i in range(48):
            g[f"output_int_register_{i}"] = (lambda i=i: self.out_int[i])
            g[f"output_double_register_{i}"] = (lambda i=i: self.out_double[i])
        return g

    def output_values(self, recipe: rtde.Recipe) -> list:
        out = []
        for name, t in zip(recipe.names, recipe.types):
            fn = self._outputs.get(name)
            if fn is not None:
                out.append(fn())
            else:
                n = rtde.FMT[t][1]
                out.append([0] * n if n > 1 else (False if t == "BOOL" else 0))
        return out

    # ------------------------------------------------------------------ inputs
    def write_inputs(self, rid: int, values: dict) -> None:
        """One input data package from a client (recipe ``rid``)."""
        with self.lock:
            if self.drop_inputs:
                self.stats["inputs_dropped"] += 1
                return
            now = time.monotonic()
            for name, v in values.items():
                if name.startswith("input_int_register_"):
                    i = int(name.rsplit("_", 1)[1])
                    if self.script is not None and i == self.script.off:
                        if (self.in_int_seq[i] != self.script.seen_seq
                                and now - self.in_int_written[i] > self.dt):
                            # The last write is older than a cycle: a controller has read it
                            # by now, even if this process was too busy to run that cycle.
                            self.stats["late_cycles_caught_up"] += 1
                            self.script.tick(self.now())
                        if self.script is not None:
                            self.script.on_command_write(self.in_int[i], v)
                    self.in_int[i] = int(v)
                    self.in_int_seq[i] += 1
                    self.in_int_written[i] = now
                elif name.startswith("input_double_register_"):
                    self.in_double[int(name.rsplit("_", 1)[1])] = float(v)
                elif name == "standard_digital_output_mask":
                    pass
                elif name == "standard_digital_output":
                    mask = int(values.get("standard_digital_output_mask", 0xFF))
                    self.digital_out = (self.digital_out & ~mask) | (int(v) & mask)
            cmd = values.get("input_int_register_0")
            if cmd is None:
                self.stats["inputs_other"] += 1
            elif cmd == 0:
                self.stats["inputs_no_cmd"] += 1  # kicks and clears: counted, not logged
            else:
                self.log("rtde_cmd", recipe=rid, cmd=cmd, name=rtde.CMD_NAMES.get(cmd, "?"))

    # ------------------------------------------------------------------ program
    def upload(self, port: int, text: str) -> None:
        """A program arrived on a script port: emulate ur_rtde's rtde_control, refuse the rest."""
        name = text.split("(", 1)[0].replace("def", "", 1).strip()
        offset = 0
        marker = "# float register offset\n"
        if marker in text:
            try:
                offset = int(text.split(marker, 1)[1].split("\n", 1)[0].strip())
            except ValueError:
                offset = 0
        entry = {"port": port, "program": name, "chars": len(text), "lines": text.count("\n")}
        with self.lock:
            self.uploads.append(entry)
            self.stats["uploads"] += 1
            if not is_rtde_control(text):
                self.stats["uploads_refused"] += 1
                self.log("script_refused", port=port, program=name, chars=len(text),
                         why="not ur_rtde's rtde_control program; the emulator never runs "
                             "URScript")
                return
            self.log("script_upload", port=port, program=name, chars=len(text),
                     reg_offset=offset)
            self.end_script("replaced by a new program")
            if self.safety_mode != rtde.SAFETY_NORMAL or self.estop:
                self.log("script_not_started", why=f"safety mode {self.safety_mode}")
                return
            if self.robot_mode != rtde.ROBOT_RUNNING:
                self.log("script_not_started", why=f"robot mode {self.robot_mode}")
                return
            self.script = ControlScript(self, offset)
            self.runtime_state = rtde.RUNTIME_PLAYING

    def end_script(self, why: str) -> None:
        with self.lock:
            if self.script is None:
                return
            self.script = None
            self.runtime_state = rtde.RUNTIME_STOPPED
            if self.arm.mode in ("teach", "freedrive"):
                self.log("teach_mode_ended", why="program stopped")
            self.arm.stop()
            self.arm.mode = "idle"
            self.log("script_stopped", why=why)

    # ------------------------------------------------------------------ cycle
    def tick(self) -> None:
        with self.lock:
            self.cycles += 1
            now = self.now()
            self.arm.step(now, self.dt)
            if self.script is not None:
                self.script.tick(now)

    # ------------------------------------------------------------------ faults
    def protective_stop(self, why: str = "injected") -> None:
        with self.lock:
            self.safety_mode = rtde.SAFETY_PROTECTIVE_STOP
            moving = self.arm.moving()
            self.arm.stop()
            self.stats["protective_stops"] += 1
            self.log("protective_stop", why=why, was_moving=moving)
            self.end_script("protective stop")

    def unlock_protective_stop(self) -> bool:
        with self.lock:
            if self.safety_mode != rtde.SAFETY_PROTECTIVE_STOP:
                return False
            self.safety_mode = rtde.SAFETY_NORMAL
            self.log("protective_stop_unlocked")
            return True

    def emergency_stop(self) -> None:
        with self.lock:
            self.estop = True
            self.safety_mode = rtde.SAFETY_ROBOT_EMERGENCY_STOP
            self.arm.stop()
            self.stats["emergency_stops"] += 1
            self.log("emergency_stop")
            self.end_script("emergency stop")
            self.robot_mode = rtde.ROBOT_POWER_OFF

    def release_emergency_stop(self, power_on: bool = True) -> None:
        """The button released and (``power_on``) the arm powered on and its brakes released,
        as the operator does on the pendant."""
        with self.lock:
            self.estop = False
            self.safety_mode = rtde.SAFETY_NORMAL
            if power_on:
                self.robot_mode = rtde.ROBOT_RUNNING
            self.log("emergency_stop_released", powered_on=power_on)

    def pendant_stop(self) -> None:
        self.end_script("stopped from the pendant")

    def hand_guide(self, pose) -> None:
        with self.lock:
            if self.arm.mode not in ("teach", "freedrive"):
                raise RuntimeError(f"the arm is in {self.arm.mode} mode, not teach/freedrive: "
                                   "it cannot be moved by hand")
            self.arm.place(pose)

    def reset(self, pose=None) -> None:
        """Back to a powered, unlocked, idle controller with no program and no faults (tests)."""
        with self.lock:
            self.end_script("reset")
            self.estop = False
            self.safety_mode = rtde.SAFETY_NORMAL
            self.robot_mode = rtde.ROBOT_RUNNING
            self.frozen_ts = None
            self.drop_inputs = False
            self.arm.stop()
            self.arm.mode = "idle"
            self.arm.place(pose if pose is not None else self.home)
            self.log("reset")

    def state(self) -> dict:
        with self.lock:
            s = self.script
            return {"pose": list(self.arm.pose), "mode": self.arm.mode,
                    "moving": self.arm.moving(), "robot_mode": self.robot_mode,
                    "safety_mode": self.safety_mode, "emergency_stop": self.estop,
                    "runtime_state": self.runtime_state, "program_running": s is not None,
                    "watchdog_hz": s.watchdog_hz if s else None,
                    "controller_time_s": self.now(), "frozen_timestamp": self.frozen_ts,
                    "drop_inputs": self.drop_inputs, "digital_out": self.digital_out,
                    "version": ".".join(map(str, self.version)), "rate_hz": self.freq,
                    "uploads": len(self.uploads), "last_event": self._seq}


def is_rtde_control(text: str) -> bool:
    """ur_rtde's control program, by its header (``def rtde_control():`` first, the register
    offset marker, and its command loop's markers)."""
    head = text.lstrip()[:200]
    return (head.startswith("def rtde_control():") and "# float register offset" in text
            and "rtde_set_watchdog" in text and text.rstrip().endswith("end"))


class ControlScript:
    """ur_rtde's ``rtde_control`` main loop, emulated: one iteration per controller cycle.

    Register protocol: ``output_int_register_0`` = 1 ready, 2 done; the client writes the command
    code in ``input_int_register_0``. A realtime command runs once per write; any other runs once
    and then waits for the client's NO_CMD. Registers are offset by the program's register
    offset."""

    def __init__(self, ctl: Controller, off: int):
        self.c, self.off = ctl, off
        self.executing = False
        self.busy_until: float | None = None  # a blocking command (moveL, stopL) in progress
        self.watchdog_hz: float | None = None
        self.seen_seq = ctl.in_int_seq[off]
        ctl.out_int[2 + off] = 65536  # reset_async_progress()
        ctl.out_int[0 + off] = 1  # signal_ready()
        ctl.log("script_started", reg_offset=off)

    def ri(self, i: int) -> int:
        return self.c.in_int[i + self.off]

    def rd(self, i: int) -> float:
        return self.c.in_double[i + self.off]

    def on_command_write(self, old: int, new: int) -> None:
        """A package rewrites the command register before this program read the last write:
        the earlier command is lost (the kick race)."""
        if self.c.in_int_seq[self.off] != self.seen_seq and old in rtde.REALTIME_CMDS:
            self.c.stats["commands_overwritten"] += 1
            self.c.log("cmd_overwritten", lost=rtde.CMD_NAMES.get(old, old),
                       by=rtde.CMD_NAMES.get(new, new))

    def tick(self, now: float) -> None:
        c = self.c
        if self.watchdog_hz:
            if time.monotonic() - c.in_int_written[self.off] > 1.0 / self.watchdog_hz:
                c.stats["watchdog_trips"] += 1
                c.end_script(f"RTDE watchdog ({self.watchdog_hz:g} Hz) tripped: no write to "
                             "input_int_register_0")
                return
        seq = c.in_int_seq[self.off]
        fresh = seq != self.seen_seq
        self.seen_seq = seq
        if self.busy_until is not None:
            if c.arm.moving() or now < self.busy_until:
                return
            self.busy_until = None
            c.out_int[0 + self.off] = 2  # signal_done_with_cmd()
            return
        cmd = self.ri(0)
        if cmd in rtde.REALTIME_CMDS:
            if fresh:
                self.process(cmd, now)
            c.out_int[0 + self.off] = 1
        elif cmd == 0:
            self.executing = False
            c.out_int[0 + self.off] = 1
        elif not self.executing:
            self.executing = True
            self.process(cmd, now)

    def _pose(self, i: int = 0) -> list[float]:
        return [self.rd(i + k) for k in range(6)]

    def _done(self) -> None:
        self.c.out_int[0 + self.off] = 2

    def process(self, cmd: int, now: float) -> None:
        c, arm = self.c, self.c.arm
        name = rtde.CMD_NAMES.get(cmd, str(cmd))
        c.stats["cmd." + name] += 1
        if cmd in rtde.MOTION_CMDS and arm.mode in ("teach", "freedrive"):
            c.stats["refused_in_teach_mode"] += 1
            c.log("cmd_refused", name=name, why=f"{arm.mode} mode is on")
            if cmd not in rtde.REALTIME_CMDS:
                self._done()
            return
        if cmd == 24:  # servoL(pose, v, a, time, lookahead, gain)
            target = self._pose(0)
            why = unreachable(target)
            c.log("script_cmd", name=name, pose=[round(v, 6) for v in target],
                  time=round(self.rd(8), 6))
            if why:
                c.end_script(f"servoL: inverse kinematics failed ({why})")
                return
            arm.servo_to(now, target, self.rd(8))
            return
        c.log("script_cmd", name=name)
        if cmd == 3:  # moveL(pose, speed, accel, async)
            target = self._pose(0)
            why = unreachable(target)
            if why:
                c.end_script(f"moveL: inverse kinematics failed ({why})")
                return
            arm.move_to(now, target, self.rd(6), self.rd(7))
            if self.ri(1) == 1:
                self._done()
            else:
                self.busy_until = now
            return
        if cmd == 16:  # servoStop(a): brake along the path, done when at rest
            arm.decelerate(now, self.rd(0))
            self.busy_until = now + c.dt
            return
        if cmd in (33, 34):  # stopL / stopJ(a, async)
            arm.decelerate(now, self.rd(0))
            if self.ri(1) != 1:
                self.busy_until = now + c.dt
                return
        elif cmd == 18:
            arm.stop()
            arm.mode = "teach"
        elif cmd == 19:
            if arm.mode == "teach":
                arm.mode = "idle"
        elif cmd == 52:
            arm.stop()
            arm.mode = "freedrive"
        elif cmd == 53:
            if arm.mode == "freedrive":
                arm.mode = "idle"
        elif cmd == 35:
            self.watchdog_hz = float(self.rd(0))
            c.log("watchdog_set", hz=self.watchdog_hz)
        elif cmd == 31:
            c.protective_stop("triggerProtectiveStop")
            return
        elif cmd == 255:
            c.end_script("STOP_SCRIPT command")
            return
        else:
            c.stats["not_emulated"] += 1
            c.log("cmd_not_emulated", cmd=cmd, name=name)
        self._done()
