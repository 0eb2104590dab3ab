"""The UR5 arm through ur_rtde: pose stream, free drive, streamed replay, faults, safety limits.

``UR5Arm(host)`` implements ``teachtool.rig.base.Arm``. The only place (with ``check-rig``) that
talks to a UR controller; ur_rtde is imported lazily in ``sdk_interfaces`` so tests can inject a
stand-in of the three interface classes through ``interfaces=`` (or by replacing the module-level
``INTERFACES_FACTORY``). Must not import MuJoCo, pyserial, torch or Textual.

Choices, and why:

* **Pose on its own thread.** ``RTDEReceiveInterface`` already receives at the controller's rate
  (125 Hz CB3, 500 Hz e-Series); the device thread polls its cached values, keeps the newest pose
  with the controller timestamp (``getTimestamp()``) and the rig-clock time it was first seen. A
  poll whose controller timestamp has not advanced brings no new reading; once no new reading has
  come for ``stale_timeout_s`` (default 0.1 s = 12 controller periods on a CB3, one recorder tick)
  ``latest_pose`` raises ``RigFault`` instead of handing out an old pose as fresh.
* **Free drive is ``teachMode()`` / ``endTeachMode()``**, which CB3 and e-Series both have
  (``freedriveMode`` is e-Series only). It is ended on every exit path: ``stop_free_drive``,
  ``disconnect``/``__exit__``, an ``atexit`` hook, and SIGHUP/SIGTERM handlers installed while free
  drive is on (they end it, then exit through ``SystemExit`` so ``finally``/``with`` blocks run).
  Ctrl-C arrives as ``KeyboardInterrupt`` and unwinds the same way.
* **Replay is streamed with ``servoL``**, one command per 10 Hz sample, rather than a blended
  ``moveL``/``movePath``: the predictor was trained on samples taken every 0.1 s, so sample i must
  be the same phase of the grasp in every trial. A blended path runs on the controller's own
  velocity profile (its timing changes with blend radii and speed scaling) and cannot take a
  recovery shift half-way; ``servoL`` with ``time`` = the step duration makes the controller reach
  each waypoint when the host's clock says so, and the next command can carry the shift.
* **Watchdog.** ``setWatchdog(watchdog_hz)`` (2 Hz: see the parameter) right after the control interface is built; the
  device thread kicks it, so if the process dies or freezes the kicks stop and the controller
  stops the arm. A stalled replay loop in a live process is caught too: if no ``servo`` command
  has come for ``stall_timeout_s`` past the last step's duration, the device thread calls
  ``servoStop`` itself and flags a fault.
* **Faults** (protective stop, emergency stop, a safety mode other than normal/reduced, a lost
  link) are seen by the device thread and raised as ``RigFault`` by the next ``latest_pose`` or
  motion command. They are sticky: after the operator clears the stop on the pendant,
  ``reconnect()`` rebuilds the interfaces (re-uploading the control script).
* **Safety limits** (``teachtool.rig.safety``) are applied to every motion command before it is
  sent; a command outside them is refused with ``SafetyLimitError``, never clipped.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import logging
import os
import sys
import math
import signal
import threading
import time
import weakref
from dataclasses import dataclass
from typing import Callable

import numpy as np

from teachtool.rig.base import (Arm, Clock, NotConnectedError, RigError, RigFault, RigTimeout,
                                WallClock)
from teachtool.rig.safety import MotionGuard, SafetyLimits, eased_steps
from teachtool.types import PoseReading

log = logging.getLogger(__name__)

#: UR robot modes (RTDE ``robot_mode``).
ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING",
               3: "POWER_OFF", 4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING",
               8: "UPDATING_FIRMWARE"}
#: UR safety modes (RTDE ``safety_mode``).
SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY",
                5: "SAFEGUARD_STOP", 6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP",
                8: "VIOLATION", 9: "FAULT", 10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE",
                12: "AUTOMATIC_MODE_SAFEGUARD_STOP", 13: "SYSTEM_THREE_POSITION_ENABLING_STOP"}
#: Safety modes in which the arm may move.
SAFE_TO_MOVE = (1, 2)


@dataclass
class RTDEInterfaces:
    """Builders of the ur_rtde interface objects: ``receive(host, frequency_hz)``,
    ``control(host, frequency_hz)``, ``io(host)`` and (for ``check-rig`` only)
    ``dashboard(host)``. ``frequency_hz`` -1 means the controller's own rate."""

    receive: Callable
    control: Callable
    io: Callable | None = None
    dashboard: Callable | None = None


def sdk_interfaces() -> RTDEInterfaces:
    """The real ur_rtde classes (imported here, not at module import)."""
    try:
        import rtde_control
        import rtde_io
        import rtde_receive
    except ImportError as e:  # pragma: no cover - installed with the package
        raise RigError(f"ur_rtde is not installed ({e}); pip install ur-rtde") from None

    def dashboard(host):
        import dashboard_client

        return dashboard_client.DashboardClient(host)

    return RTDEInterfaces(
        receive=lambda host, f: rtde_receive.RTDEReceiveInterface(host, f),
        control=lambda host, f: rtde_control.RTDEControlInterface(host, f),
        io=lambda host: rtde_io.RTDEIOInterface(host),
        dashboard=dashboard,
    )


@contextlib.contextmanager
def _sdk_output_to_stderr():
    """Send whatever the C++ SDK prints on stdout (connection chatter) to stderr while it is
    being set up, so a ``--json`` command's stdout stays one JSON object. Only when stdout is
    not a terminal: the redirection is process-wide, and on a terminal (the UI draws there) the
    chatter is harmless."""
    saved = None
    try:
        if not os.isatty(1):
            sys.stdout.flush()
            saved = os.dup(1)
            os.dup2(2, 1)
    except (OSError, ValueError, AttributeError):  # no usable fd 1 (e.g. closed)
        saved = None
    try:
        yield
    finally:
        if saved is not None:
            try:
                ctypes.CDLL(None).fflush(None)  # C stdio buffers hold the SDK's output
            except Exception:
                pass
            os.dup2(saved, 1)
            os.close(saved)


#: What ``UR5Arm`` and ``probe`` use when no ``interfaces`` is given (tests may replace it).
INTERFACES_FACTORY: Callable[[], RTDEInterfaces] = sdk_interfaces


class UR5Arm(Arm):
    """A UR5 (CB3 or e-Series) through ur_rtde.

    host: controller address. limits: ``SafetyLimits`` (or a dict of them, as from TOML).
    frequency_hz: RTDE rate to ask for (-1: the controller's own, 125 or 500 Hz).
    stale_timeout_s: a pose older than this (no controller timestamp advance) raises RigFault.
    watchdog_hz: the controller-side watchdog's minimum kick rate (Hz). 2 Hz, not ur_rtde's
    10 Hz default: ``stopL``/``servoStop`` block until the arm is at rest (up to ~0.25 s at the
    default deceleration) and the kicks share that connection, so a tighter watchdog would trip
    on an ordinary stop.
    stall_timeout_s: while streaming, the longest gap between servo commands before the device
    thread stops the arm.
    lookahead_time_s, gain: ``servoL`` smoothing (0.03..0.2 s) and gain (100..2000).
    stop_accel_m_s2: deceleration for ``servoStop``/``stopL``.
    connect_timeout_s: how long ``connect`` waits for the first pose.
    poll_s: device-thread poll period (s); well under one controller period.
    max_step_s: ``move_waypoints`` sends a segment up to this long as one ``servoL`` step and
    splits longer ones into eased sub-steps of ``substep_s``.
    use_io: also build ``RTDEIOInterface`` (digital outputs).
    interfaces: ``RTDEInterfaces`` to use instead of ur_rtde. clock: the rig clock for pose
    timestamps (default: a new ``WallClock``).
    """

    def __init__(self, host: str, *, limits: SafetyLimits | dict | None = None,
                 frequency_hz: float = -1.0, stale_timeout_s: float = 0.1,
                 watchdog_hz: float = 2.0, stall_timeout_s: float = 0.5,
                 lookahead_time_s: float = 0.1, gain: float = 300.0,
                 stop_accel_m_s2: float = 2.0, connect_timeout_s: float = 2.0,
                 poll_s: float = 0.001, use_io: bool = True, max_step_s: float = 0.25,
                 substep_s: float = 0.02,
                 interfaces: RTDEInterfaces | None = None, clock: Clock | None = None) -> None:
        self.host = host
        self.spec = f"ur5:{host}"
        if isinstance(limits, dict):
            limits = SafetyLimits.from_dict(limits, source=f"{self.spec} limits")
        self.limits = limits or SafetyLimits()
        if not 0.03 <= lookahead_time_s <= 0.2:
            raise ValueError(f"lookahead_time_s must be in [0.03, 0.2] s, got {lookahead_time_s}")
        if not 100 <= gain <= 2000:
            raise ValueError(f"gain must be in [100, 2000], got {gain}")
        self.frequency_hz = float(frequency_hz)
        self.stale_timeout_s = float(stale_timeout_s)
        self.watchdog_hz = float(watchdog_hz)
        self.stall_timeout_s = float(stall_timeout_s)
        self.lookahead_time_s = float(lookahead_time_s)
        self.gain = float(gain)
        self.stop_accel_m_s2 = float(stop_accel_m_s2)
        self.connect_timeout_s = float(connect_timeout_s)
        self.poll_s = float(poll_s)
        self.max_step_s = float(max_step_s)
        self.substep_s = float(substep_s)
        self.use_io = use_io
        self._interfaces = interfaces
        self._clock = clock or WallClock()
        self._guard = MotionGuard(self.limits)

        self._rcv = self._ctl = self._io = None
        self._ctl_lock = threading.RLock()  # ur_rtde control calls from two threads
        self._lock = threading.Lock()  # pose/fault state
        self._thread: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self._connected = False
        self._reset_state()

    def _reset_state(self) -> None:
        self._pose: np.ndarray | None = None
        self._ctrl_ts: float | None = None
        self._pose_host_t: float | None = None
        self._fault: str | None = None
        self._free_drive = False
        self._servoing = False
        self._last_servo_t: float | None = None
        self._last_servo_sent: float | None = None
        self._last_servo_dur = 0.0
        self._rate_hz: float | None = None
        self._first_ts: tuple[float, float] | None = None  # (controller ts, host t) for rate
        self._n_readings = 0
        self._last_kick: float | None = None
        self._guard.reset(None)

    # ------------------------------------------------------------------ connection
    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if self._connected:
            return
        ifs = self._interfaces or INTERFACES_FACTORY()
        self._reset_state()
        self._stop_evt.clear()
        try:
            with _sdk_output_to_stderr():
                self._rcv = ifs.receive(self.host, self.frequency_hz)
                self._ctl = ifs.control(self.host, self.frequency_hz)
                if not self._ctl.setWatchdog(self.watchdog_hz):
                    raise RigFault(f"{self.spec}: the controller refused the RTDE watchdog")
                if self.use_io and ifs.io is not None:
                    self._io = ifs.io(self.host)
        except RigError:
            self._teardown()
            raise
        except Exception as e:  # ur_rtde raises RuntimeError for an unreachable controller
            self._teardown()
            raise RigFault(f"{self.spec}: cannot connect to the UR controller ({e}); check the "
                           "network cable, the IP address, and that the robot is powered on and "
                           "in remote control") from None
        self._connected = True
        self._thread = threading.Thread(target=self._run, name=f"ur5-{self.host}", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + self.connect_timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self._pose is not None or self._fault:
                    break
            time.sleep(0.005)
        with self._lock:
            ok, fault = self._pose is not None, self._fault
        if not ok:
            self.disconnect()
            if fault:
                raise RigFault(fault)
            raise RigTimeout(f"{self.spec}: no pose from the controller within "
                             f"{self.connect_timeout_s} s")
        _ACTIVE.add(self)

    def disconnect(self) -> None:
        """End free drive, stop motion, stop the device thread and close the interfaces. Safe on
        a half-open or already closed arm; never raises for the hardware's state."""
        if self._connected:
            for step in (self.stop_free_drive, self.stop):
                try:
                    step()
                except Exception as e:  # keep going: the interfaces must still be closed
                    log.warning("%s: %s during disconnect: %s", self.spec, step.__name__, e)
        self._teardown()

    def reconnect(self) -> None:
        """Rebuild the interfaces (after a lost link, or after the operator cleared a protective
        stop); clears a sticky fault."""
        self.disconnect()
        self.connect()

    def _teardown(self) -> None:
        self._connected = False
        self._stop_evt.set()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)
        for name in ("_io", "_ctl", "_rcv"):
            obj = getattr(self, name)
            setattr(self, name, None)
            if obj is not None:
                try:
                    obj.disconnect()
                except Exception as e:
                    log.warning("%s: closing %s: %s", self.spec, name[1:], e)
                    _close_after_lost_link(obj, f"{self.spec}: {name[1:]}")
        self._free_drive = False
        self._servoing = False
        _ACTIVE.discard(self)

    # ------------------------------------------------------------------ device thread
    def _run(self) -> None:
        rcv = self._rcv
        while not self._stop_evt.is_set():
            now = self._clock.now()
            try:
                if not rcv.isConnected():
                    self._set_fault(f"{self.spec}: lost the RTDE link to the controller")
                else:
                    self._poll(rcv, now)
                    self._watchdog(now)
            except Exception as e:
                self._set_fault(f"{self.spec}: lost the RTDE link to the controller ({e})")
            self._stop_evt.wait(self.poll_s)

    def _poll(self, rcv, now: float) -> None:
        ts = float(rcv.getTimestamp())
        # ts 0 means no data package yet; after that only an advance is a new reading.
        if ts > 0 and (self._ctrl_ts is None or ts > self._ctrl_ts):
            pose = np.asarray(rcv.getActualTCPPose(), dtype=float)
            with self._lock:
                self._pose, self._ctrl_ts, self._pose_host_t = pose, ts, now
                self._n_readings += 1
                if self._first_ts is None:
                    self._first_ts = (ts, now)
                elif ts > self._first_ts[0]:
                    # Controller-side rate: readings seen per controller second (a missed poll
                    # shows as a lower rate, which is what the recorder actually gets).
                    self._rate_hz = (self._n_readings - 1) / (ts - self._first_ts[0])
        if rcv.isEmergencyStopped():
            self._set_fault(f"{self.spec}: emergency stop is pressed; release it, then reconnect")
        elif rcv.isProtectiveStopped():
            self._set_fault(f"{self.spec}: protective stop (the arm hit something or exceeded a "
                            "controller limit); unlock it on the pendant, then reconnect")
        else:
            mode = int(rcv.getSafetyMode())
            if mode not in SAFE_TO_MOVE:
                self._set_fault(f"{self.spec}: controller safety mode "
                                f"{SAFETY_MODES.get(mode, mode)}; clear it, then reconnect")

    def _watchdog(self, now: float) -> None:
        ctl = self._ctl
        if ctl is None:
            return
        with self._ctl_lock:
            if (self._servoing and self._last_servo_t is not None
                    and now - self._last_servo_t > self.stall_timeout_s + self._last_servo_dur):
                # The replay loop stalled: stop the arm here rather than leave it holding servo
                # mode on a stale target.
                self._servoing = False
                try:
                    ctl.servoStop(self.stop_accel_m_s2)
                finally:
                    self._set_fault(f"{self.spec}: no servo command for "
                                    f"{now - self._last_servo_t:.2f} s (limit "
                                    f"{self.stall_timeout_s} s); the arm was stopped")
            # A few kicks per watchdog period are enough; each kick is an RTDE package.
            interval = 0.25 / self.watchdog_hz
            if self._last_kick is None or now - self._last_kick >= interval:
                if not ctl.isProgramRunning():
                    # The control script is gone (watchdog tripped, a stop, or stopped on the
                    # pendant): nothing sent from now on would be executed.
                    self._set_fault(self._diagnose(
                        "the control script on the controller stopped (watchdog tripped, or "
                        "stopped from the pendant); reconnect"))
                    return
                # The kick race: a kick writes NO_CMD into the register that carries servoL, so
                # one sent within a controller cycle after a servoL replaces it before the
                # control script reads it (seen against the emulator: ~1 in 10 kicks during a
                # stream lost a sample). A servoL is itself a write the watchdog counts, so no
                # kick goes out until one kick interval has passed since the last servoL.
                sent = self._last_servo_sent
                if sent is None or self._clock.now() - sent >= interval:
                    ctl.kickWatchdog()
                self._last_kick = now

    def _set_fault(self, msg: str) -> None:
        with self._lock:
            if self._fault is None:
                self._fault = msg
                log.error(msg)

    @property
    def fault(self) -> str | None:
        """The sticky fault message, or None."""
        with self._lock:
            return self._fault

    def _check_fault(self) -> None:
        f = self.fault
        if f:
            raise RigFault(f)

    # ------------------------------------------------------------------ readings
    def latest_pose(self) -> PoseReading:
        self._require()
        self._check_fault()
        with self._lock:
            pose, host_t = self._pose, self._pose_host_t
        if pose is None:
            raise RigFault(f"{self.spec}: no pose received yet")
        age = self._clock.now() - host_t
        if age > self.stale_timeout_s:
            raise RigFault(f"{self.spec}: pose is stale: the controller timestamp has not advanced "
                           f"for {age:.3f} s (limit {self.stale_timeout_s} s)")
        return PoseReading(t_s=host_t, pose=pose.copy())

    @property
    def controller_timestamp_s(self) -> float | None:
        """Controller time (s since it started) of the newest pose."""
        with self._lock:
            return self._ctrl_ts

    @property
    def rate_hz(self) -> float | None:
        """Measured rate of fresh pose readings (Hz), None until two have arrived."""
        with self._lock:
            return self._rate_hz

    # ------------------------------------------------------------------ free drive
    @property
    def free_drive_active(self) -> bool:
        return self._free_drive

    def start_free_drive(self) -> None:
        self._require()
        self._check_fault()
        with self._ctl_lock:
            self._leave_servo()
            if not self._ctl.teachMode():
                raise RigFault(f"{self.spec}: the controller refused teach mode")
            self._free_drive = True
        _install_exit_handlers()

    def stop_free_drive(self) -> None:
        if not self._free_drive:
            return
        ctl = self._ctl
        # Mark it off first: a second attempt (atexit after a signal) must not repeat it, and a
        # dead link ends teach mode anyway when the control script stops.
        self._free_drive = False
        if ctl is not None and not self._link_lost():
            with self._ctl_lock:
                ctl.endTeachMode()

    def _link_lost(self) -> bool:
        """True once the RTDE link is known to be gone. Then no command is sent: ur_rtde 1.6.5's
        blocking commands (``stopL``, ``servoStop``, ``endTeachMode``) wait for the controller's
        answer without a timeout, so ``disconnect`` (and ``reconnect``) hung forever after a
        pulled cable (found against the emulator). The controller's watchdog stops the program,
        which stops the arm and ends teach mode."""
        try:
            rcv, ctl = self._rcv, self._ctl
            return (rcv is None or not rcv.isConnected()
                    or (ctl is not None and not ctl.isConnected()))
        except Exception:
            return True

    # ------------------------------------------------------------------ motion
    def servo(self, pose: np.ndarray, duration_s: float) -> np.ndarray:
        """Send one streamed step: reach ``pose`` (x, y, z m, rx, ry, rz rad) in ``duration_s``
        seconds via ``servoL``. Returns the pose sent. Refuses (SafetyLimitError) a command
        outside the limits, and (RigError) any command while free drive is on."""
        self._require()
        self._check_fault()
        if self._free_drive:
            raise RigError(f"{self.spec}: free drive is on; end it before commanding motion")
        now = self._clock.now()
        with self._ctl_lock:
            idle = (not self._servoing or self._last_servo_t is None
                    or now - self._last_servo_t > self._last_servo_dur + 0.2)
            if idle or self._guard.reference is None:
                # A new stream starts from the measured pose, at rest.
                self._guard.reset(self.latest_pose().pose)
            target = self._guard.check(pose, float(duration_s))
            try:
                ok = self._ctl.servoL(target.tolist(), 0.0, 0.0, float(duration_s),
                                      self.lookahead_time_s, self.gain)
            except Exception as e:
                self._servoing = False
                self._guard.reset(None)
                self._raise_motion_failure(f"servoL failed ({e})")
            if ok is False:
                self._servoing = False
                self._guard.reset(None)
                self._raise_motion_failure("the controller refused servoL")
            self._servoing = True
            self._last_servo_t = now
            self._last_servo_sent = self._clock.now()  # after the send: see _watchdog
            self._last_servo_dur = float(duration_s)
        return target

    def _diagnose(self, otherwise: str) -> str:
        """The most specific reason the controller gives for a failure (a stop wins over the
        symptom), else ``otherwise``."""
        rcv = self._rcv
        try:
            if rcv is not None and rcv.isEmergencyStopped():
                return f"{self.spec}: emergency stop is pressed; release it, then reconnect"
            if rcv is not None and rcv.isProtectiveStopped():
                return (f"{self.spec}: protective stop (the arm hit something or exceeded a "
                        "controller limit); unlock it on the pendant, then reconnect")
        except Exception:
            pass
        return f"{self.spec}: {otherwise}"

    def _raise_motion_failure(self, what: str) -> None:
        # The device thread may not have seen the stop yet: ask the controller directly.
        msg = self._diagnose(what)
        if msg != f"{self.spec}: {what}":
            self._set_fault(msg)
        self._check_fault()
        raise RigFault(msg)

    def move_waypoints(self, poses: np.ndarray, times_s: np.ndarray, clock: Clock) -> None:
        """Move through (N, 6) poses, reaching pose i at ``times_s[i]`` seconds from now, then
        stop servo mode so the arm holds the last pose under position control.

        Each segment longer than ``max_step_s`` is streamed as ``servoL`` sub-steps with a
        cosine ease from rest to rest (``safety.eased_steps``): a single long ``servoL`` step
        (e.g. a replay's 1 s approach to the start pose) would ask for an instant jump in speed.
        Every waypoint is checked against the workspace before anything is sent, so a refused
        plan never starts moving."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 6)
        times_s = np.asarray(times_s, dtype=float).reshape(-1)
        if len(poses) != len(times_s):
            raise ValueError(f"{len(poses)} poses but {len(times_s)} times")
        for p in poses:
            self.limits.check_pose(p)
        t_start = clock.now()
        try:
            prev_pose = self.latest_pose().pose
            prev_t = 0.0
            for pose, t in zip(poses, times_s):
                seg = float(t) - prev_t
                if seg > self.max_step_s + 1e-9:
                    sub, sub_t = eased_steps(prev_pose, pose, seg, self.substep_s)
                else:
                    sub, sub_t = pose[None, :], np.array([max(seg, self.limits.min_step_s)])
                last = 0.0
                for p, st in zip(sub, sub_t):
                    self.servo(p, float(st) - last)
                    last = float(st)
                    clock.sleep_until(t_start + prev_t + last)
                prev_pose, prev_t = pose, float(t)
        except BaseException:
            # Stop, but never let a failing stop (the script dies with a protective stop) hide
            # the reason the move ended.
            try:
                with self._ctl_lock:
                    self._leave_servo()
            except Exception as e:
                log.warning("%s: servoStop after a failed move: %s", self.spec, e)
            raise
        with self._ctl_lock:
            self._leave_servo()

    def _leave_servo(self) -> None:
        if self._servoing and self._ctl is not None:
            self._servoing = False
            if not self._link_lost():
                self._ctl.servoStop(self.stop_accel_m_s2)
        self._guard.reset(None)

    def stop(self) -> None:
        """Decelerate to rest: ``servoStop`` when streaming, else ``stopL``. Idempotent."""
        if self._ctl is None:
            return
        with self._ctl_lock:
            if self._servoing:
                self._leave_servo()
            elif not self._link_lost():
                self._ctl.stopL(self.stop_accel_m_s2)

    def set_digital_out(self, pin: int, on: bool) -> None:
        """Set standard digital output ``pin`` (0..7), e.g. the legacy trajectories' DO."""
        self._require()
        if self._io is None:
            raise RigError(f"{self.spec}: built without the IO interface (use_io=False)")
        if not 0 <= int(pin) <= 7:
            raise ValueError(f"digital output pin must be 0..7, got {pin}")
        self._io.setStandardDigitalOut(int(pin), bool(on))

    def status(self) -> dict:
        """What the controller reports (robot and safety mode, stops, rate), for displays and
        ``check-rig``."""
        self._require()
        return _status_from_receive(self._rcv, self.rate_hz)


def load_ur5_options(path) -> dict:
    """UR5Arm keyword options from the ``[ur5]`` table of a TOML file, with its ``[ur5.safety]``
    table as ``limits`` (a ``SafetyLimits``), ready for ``RigOptions.extra["ur5"]``. Unknown keys
    are an error naming the file."""
    import inspect
    import tomllib

    from teachtool.errors import FileFormatError

    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise FileFormatError(path, f"not valid TOML: {e}") from None
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {e.strerror}") from None
    table = dict(doc.get("ur5", {}))
    opts: dict = {}
    if "safety" in table:
        opts["limits"] = SafetyLimits.from_dict(table.pop("safety"), source=f"{path} [ur5.safety]")
    params = inspect.signature(UR5Arm.__init__).parameters
    allowed = {n for n, p in params.items()
               if p.kind is p.KEYWORD_ONLY and n not in ("interfaces", "clock", "limits")}
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise FileFormatError(path, f"[ur5]: unknown option(s) {', '.join(unknown)}; known: "
                                    f"{', '.join(sorted(allowed))}")
    opts.update(table)
    return opts


#: ur_rtde interfaces that could not be closed (see ``_close_after_lost_link``): kept forever.
_UNCLOSABLE: list = []


def _close_after_lost_link(obj, what: str) -> None:
    """After the controller dropped the link, ur_rtde 1.6.5's ``RTDEIOInterface.disconnect()``
    raises, and its destructor then disconnects again and throws through the C++ destructor:
    ``std::terminate`` aborts the whole process (found against the emulator). Reconnect and
    close it properly if the controller answers; otherwise keep the object alive for the rest
    of the process (one extra reference, so not even interpreter shutdown destroys it)."""
    reconnect = getattr(obj, "reconnect", None)
    if reconnect is not None:
        try:
            if reconnect() is not False:
                obj.disconnect()
                return
        except Exception as e:
            log.debug("%s: reconnect to close it: %s", what, e)
    _UNCLOSABLE.append(obj)
    try:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))
    except Exception:  # pragma: no cover - not CPython
        pass
    log.warning("%s: left open (its link is gone; closing it would abort the process)", what)


# ---------------------------------------------------------------------- exit paths
#: Arms connected in this process; the exit handlers end free drive on each.
_ACTIVE: "weakref.WeakSet[UR5Arm]" = weakref.WeakSet()
_handlers_installed = False
_previous_handlers: dict[int, object] = {}


def release_all() -> None:
    """End free drive and stop every connected arm; used by the atexit and signal handlers."""
    for arm in list(_ACTIVE):
        for step in (arm.stop_free_drive, arm.stop):
            try:
                step()
            except Exception as e:
                log.warning("%s: %s at exit: %s", arm.spec, step.__name__, e)


def _on_signal(signum, frame) -> None:
    release_all()
    prev = _previous_handlers.get(signum)
    if callable(prev):
        prev(signum, frame)
    elif prev == signal.SIG_IGN:
        return
    else:
        # The default action would kill the process without unwinding; exit through SystemExit
        # instead so with/finally blocks (and atexit) still run.
        raise SystemExit(128 + signum)


def _install_exit_handlers() -> None:
    """At each free-drive start: the atexit hook (once per process), and SIGHUP/SIGTERM handlers
    unless ours are already in place. Whatever handler was there is chained to (a CLI command's
    own graceful-stop handler keeps working), and re-installing covers a command that restored
    its previous handlers in between. Main thread only (``signal.signal`` cannot be called
    elsewhere; there, the atexit hook and ``disconnect`` remain)."""
    global _handlers_installed
    if not _handlers_installed:
        atexit.register(release_all)
        _handlers_installed = True
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in (getattr(signal, "SIGHUP", None), signal.SIGTERM):
        if sig is None:
            continue
        cur = signal.getsignal(sig)
        if cur is not _on_signal:
            _previous_handlers[sig] = cur
            signal.signal(sig, _on_signal)


# ---------------------------------------------------------------------- check-rig
def _status_from_receive(rcv, rate_hz: float | None) -> dict:
    robot_mode = int(rcv.getRobotMode())
    safety_mode = int(rcv.getSafetyMode())
    return {
        "robot_mode": ROBOT_MODES.get(robot_mode, str(robot_mode)),
        "safety_mode": SAFETY_MODES.get(safety_mode, str(safety_mode)),
        "protective_stopped": bool(rcv.isProtectiveStopped()),
        "emergency_stopped": bool(rcv.isEmergencyStopped()),
        "safe_to_move": safety_mode in SAFE_TO_MOVE and robot_mode == 7,
        "rate_hz": None if rate_hz is None else round(float(rate_hz), 1),
        "controller_time_s": float(rcv.getTimestamp()),
        "tcp_pose": [round(float(v), 6) for v in rcv.getActualTCPPose()],
    }


def probe(host: str, seconds: float = 0.5, interfaces: RTDEInterfaces | None = None) -> dict:
    """Read what a controller reports without moving anything: only the receive interface (which
    uploads no program) and the dashboard server (read-only queries) are used.

    Returns controller version and model (when the dashboard answers), robot and safety mode,
    stops, and the measured RTDE rate over ``seconds``."""
    ifs = interfaces or INTERFACES_FACTORY()
    try:
        with _sdk_output_to_stderr():
            rcv = ifs.receive(host, -1.0)
    except Exception as e:
        raise RigFault(f"ur5:{host}: cannot reach the RTDE interface ({e}); check the cable, "
                       "the IP address and that the controller is on") from None
    try:
        t_end = time.monotonic() + seconds
        first = last = float(rcv.getTimestamp())
        n = 0
        while time.monotonic() < t_end:
            ts = float(rcv.getTimestamp())
            if ts > last:
                n += 1
                last = ts
            time.sleep(0.0005)
        rate = n / (last - first) if last > first else None
        out = {"host": host, **_status_from_receive(rcv, rate)}
        if rate is None:
            out["problem"] = f"controller timestamp did not advance in {seconds} s"
    finally:
        try:
            rcv.disconnect()
        except Exception:
            pass
    out.update(_dashboard_info(host, ifs))
    if out.get("rate_hz"):
        out["controller_kind"] = ("e-Series (500 Hz)" if out["rate_hz"] > 300 else "CB3 (125 Hz)")
    return out


def _dashboard_info(host: str, ifs: RTDEInterfaces) -> dict:
    if ifs.dashboard is None:
        return {}
    info: dict = {}
    try:
        with _sdk_output_to_stderr():
            db = ifs.dashboard(host)
            db.connect()
        try:
            for key, call in (("controller_version", "polyscopeVersion"),
                              ("robot_model", "getRobotModel"),
                              ("serial_number", "getSerialNumber")):
                try:
                    info[key] = str(getattr(db, call)()).strip()
                except Exception as e:  # older controllers lack some queries
                    info[key] = None
                    log.debug("dashboard %s: %s", call, e)
        finally:
            db.disconnect()
    except Exception as e:
        info["dashboard_error"] = str(e)
    return info


__all__ = ["UR5Arm", "RTDEInterfaces", "sdk_interfaces", "probe", "release_all", "load_ur5_options",
           "ROBOT_MODES", "SAFETY_MODES", "NotConnectedError"]
