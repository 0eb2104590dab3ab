"""``UR5Arm``: the UR5 (CB3 or e-Series) through ur_rtde, implementing ``teachtool.rig.base.Arm``:
connect/disconnect/reconnect, free drive and the exit paths that end it (atexit, SIGHUP/SIGTERM),
streamed ``servoL`` motion, ``move_waypoints``, ``stop``, digital outputs, status. The device
thread is its ``DeviceLoop`` half (``device.py``). Imports ``teachtool.rig.base``,
``teachtool.rig.safety``, ``teachtool.rig.ur5.sdk`` and ``teachtool.rig.ur5.device``; must not
import the package itself, ``config``/``check_rig``, the SDK at module level, MuJoCo, pyserial,
torch or Textual.

Choices, and why:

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
* **Watchdog.** ``setWatchdog(watchdog_hz)`` (2 Hz: see the parameter) right after the control
  interface is built; the device thread kicks it, so if the process dies or freezes the kicks
  stop and the controller stops the arm. A stalled replay loop in a live process is caught too:
  if no ``servo`` command has come for ``stall_timeout_s`` past the last step's duration, the
  device thread calls ``servoStop`` itself and flags a fault.
* **Faults** (protective stop, emergency stop, a safety mode other than normal/reduced, a lost
  link) are seen by the device thread and raised as ``RigFault`` by the next ``latest_pose`` or
  motion command. They are sticky: after the operator clears the stop on the pendant,
  ``reconnect()`` rebuilds the interfaces (re-uploading the control script).
* **Safety limits** (``teachtool.rig.safety``) are applied to every motion command before it is
  sent; a command outside them is refused with ``SafetyLimitError``, never clipped.
"""

from __future__ import annotations

import atexit
import logging
import signal
import threading
import time
import weakref

import numpy as np

from teachtool.rig.base import (Arm, Clock, RigError, RigFault, RigTimeout, SafetyLimitError,
                                WallClock)
from teachtool.rig.safety import MotionGuard, SafetyLimits, plan_waypoints
from teachtool.rig.ur5 import sdk
from teachtool.rig.ur5.device import DeviceLoop
from teachtool.rig.ur5.sdk import (RTDEInterfaces, _close_after_lost_link, _sdk_output_to_stderr,
                                   status_from_receive)

log = logging.getLogger("teachtool.rig.ur5")  # one logger for the package, as before the split


class UR5Arm(DeviceLoop, Arm):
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
    min_command_gap_s: the least time between two ``servoL`` sends (default 8 ms, one cycle of a
    CB3's 125 Hz controller, four of an e-Series'). The controller reads the command registers
    once a cycle, so a servoL sent within a cycle of the last one replaces it unread: a stream
    that fell behind (a slow first step, a busy host) and sent its late steps back to back would
    lose setpoints, and the controller would then take two checked steps as one, at twice the
    speed the guard allowed. A late step waits out the gap instead.
    interfaces: ``RTDEInterfaces`` to use instead of ur_rtde. clock: the rig clock for pose
    timestamps (default: a new ``WallClock``).
    """

    def __init__(self, host: str, *, limits: SafetyLimits | dict | None = None,
                 frequency_hz: float = -1.0, stale_timeout_s: float = 0.1,
                 watchdog_hz: float = 2.0, stall_timeout_s: float = 0.5,
                 lookahead_time_s: float = 0.1, gain: float = 300.0,
                 stop_accel_m_s2: float = 2.0, connect_timeout_s: float = 2.0,
                 poll_s: float = 0.001, use_io: bool = True, max_step_s: float = 0.25,
                 substep_s: float = 0.02, min_command_gap_s: float = 0.008,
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
        if not 0.0 <= min_command_gap_s <= 0.05:
            raise ValueError(f"min_command_gap_s must be in [0, 0.05] s, got {min_command_gap_s}")
        self.min_command_gap_s = float(min_command_gap_s)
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
        ifs = self._interfaces or sdk.INTERFACES_FACTORY()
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
        outside the limits (workspace, speed, acceleration, and a duration outside
        [``min_step_s``, ``max_servo_step_s``]: ``servo(pose, 1e6)`` is never sent), and
        (RigError) any command while free drive is on."""
        self._require()
        self._check_fault()
        if self._free_drive:
            raise RigError(f"{self.spec}: free drive is on; end it before commanding motion")
        last = self._last_servo_sent
        if last is not None and self._servoing:
            if self._clock.now() - last < self.min_command_gap_s:
                # See min_command_gap_s: the controller must have read the last servoL.
                self._clock.sleep_until(last + self.min_command_gap_s)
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

        Each segment longer than ``max_step_s`` (or the limits' ``max_servo_step_s``, whichever
        is shorter) is streamed as ``servoL`` sub-steps with a cosine ease from rest to rest
        (``safety.eased_steps``): a single long ``servoL`` step (e.g. a replay's 1 s approach to
        the start pose) would ask for an instant jump in speed.

        The whole plan, every step that will be sent, is checked before the first command
        (``safety.check_plan``: times that increase, step durations, workspace, speed and
        acceleration from the measured pose at rest), so a refused plan never starts moving:
        ``SafetyLimitError`` naming the waypoint and the limit, and no ``servoL`` sent. Each
        ``servo`` checks its step again as it goes (a second line)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 6)
        times_s = np.asarray(times_s, dtype=float).reshape(-1)
        if len(poses) != len(times_s):
            raise ValueError(f"{len(poses)} poses but {len(times_s)} times")
        self._require()
        self._check_fault()
        t_start = clock.now()
        start = self.latest_pose().pose
        try:
            stream = plan_waypoints(self.limits, start, poses, times_s,
                                    split_s=min(self.max_step_s, self.limits.max_servo_step_s),
                                    substep_s=self.substep_s)
        except SafetyLimitError as e:
            raise SafetyLimitError(f"{self.spec}: plan refused before any motion: {e}") from None
        try:
            for p, dur, t in zip(stream.poses, stream.durations_s, stream.times_s):
                self.servo(p, float(dur))
                clock.sleep_until(t_start + float(t))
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
        return status_from_receive(self._rcv, self.rate_hz)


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
