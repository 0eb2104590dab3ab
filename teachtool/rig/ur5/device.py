"""The device thread's half of ``UR5Arm`` (the ``DeviceLoop`` mixin): polling the pose the
receive interface caches, staleness, watchdog kicks (with the kick-race rule), fault detection
(stops, safety modes, a lost link, a dead control script), stall detection while streaming, and
the readings the arm hands out (``latest_pose``, ``controller_timestamp_s``, ``rate_hz``).

It works on the state ``UR5Arm.__init__``/``_reset_state`` set up (``_rcv``, ``_ctl``, ``_lock``,
``_ctl_lock``, ``_stop_evt``, ``_clock``, the pose, servo and kick fields); ``UR5Arm`` starts
``_run`` on its thread in ``connect``. Imports ``teachtool.rig.base``, ``teachtool.types`` and
``teachtool.rig.ur5.sdk`` only; must not import ``teachtool.rig.ur5.arm`` (the arm builds on
this, not the reverse), the package itself, the SDK, MuJoCo, pyserial, torch or Textual.

Why the pose has its own thread: ``RTDEReceiveInterface`` already receives at the controller's
rate (125 Hz CB3, 500 Hz e-Series); this thread polls its cached values, keeps the newest pose
with the controller timestamp (``getTimestamp()``) and the rig-clock time it was first seen. A
poll whose controller timestamp has not advanced brings no new reading; once no new reading has
come for ``stale_timeout_s`` ``latest_pose`` raises ``RigFault`` instead of handing out an old
pose as fresh.
"""

from __future__ import annotations

import logging

import numpy as np

from teachtool.rig.base import RigFault
from teachtool.rig.ur5.sdk import SAFE_TO_MOVE, SAFETY_MODES
from teachtool.types import PoseReading

log = logging.getLogger("teachtool.rig.ur5")  # one logger for the package, as before the split


class DeviceLoop:
    """Mixin for ``UR5Arm``: the device thread (``_run``) and the fault and pose state it keeps."""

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
