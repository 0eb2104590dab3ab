"""A stand-in for the ur_rtde interface classes (receive, control, io, and the dashboard client),
for testing ``teachtool.rig.ur5`` at the SDK boundary without a controller.

One ``FakeController`` holds the robot's state; ``controller.interfaces()`` gives the builders
``UR5Arm(interfaces=...)`` takes. Every call is recorded (``controller.calls``, and appended to
``journal_path`` if given, so a test in another process can read them). Arguments are checked
for units and ranges the way the real controller would misbehave on them: a pose in millimetres
or a servo time out of range raises ``StandinArgumentError`` and is listed in ``violations``.

Faults to inject: ``disconnect()`` (lost link), ``protective_stop()``, ``emergency_stop()``,
``freeze_timestamp()`` (controller timestamp stops advancing while the link stays up). The
watchdog is modelled: once ``setWatchdog(f)`` was called, a gap of more than 1/f s between kicks (or
other commands: each writes the watched register) stops the control script (``watchdog_tripped``),
ending servo and teach mode.
"""

from __future__ import annotations

import math
import threading
import time

from teachtool.rig.ur5 import RTDEInterfaces

HOME_POSE = (-0.467, -0.358, 0.286, 1.2822, 1.0266, -2.6574)


class StandinArgumentError(AssertionError):
    """A call with arguments a real controller would reject or misread."""


class FakeController:
    def __init__(self, rate_hz: float = 125.0, pose=HOME_POSE, journal_path=None,
                 version: str = "URSoftware 3.15.7.106331 (Dec 01 2021)", model: str = "UR5"):
        self.rate_hz = rate_hz
        self.pose = list(map(float, pose))
        self.journal_path = journal_path
        self.version, self.model = version, model
        self.lock = threading.Lock()
        self.calls: list[tuple[str, str, tuple]] = []
        self.violations: list[str] = []
        self.linked = True
        self.protective = False
        self.estop = False
        self.safety_mode = 1
        self.robot_mode = 7
        self.teach = False
        self.servoing = False
        self.script_running = False
        self.watchdog_hz = None
        self.kicks = 0
        self.last_kick = None
        self.watchdog_tripped = False
        self._frozen_ts = None
        self._t0 = time.monotonic()

    # ---------------------------------------------------------------- state
    def timestamp(self) -> float:
        if self._frozen_ts is not None:
            return self._frozen_ts
        k = math.floor((time.monotonic() - self._t0) * self.rate_hz)
        return 1000.0 + k / self.rate_hz

    def record(self, iface: str, name: str, args: tuple = ()) -> None:
        with self.lock:
            self.calls.append((iface, name, args))
        if self.journal_path:
            with open(self.journal_path, "a") as fh:
                fh.write(f"{iface}.{name}\n")

    def names(self, iface: str | None = None) -> list[str]:
        with self.lock:
            return [n for i, n, _ in self.calls if iface is None or i == iface]

    def args_of(self, name: str) -> list[tuple]:
        with self.lock:
            return [a for _, n, a in self.calls if n == name]

    def violate(self, msg: str):
        self.violations.append(msg)
        raise StandinArgumentError(msg)

    # ---------------------------------------------------------------- faults
    def disconnect(self) -> None:
        self.linked = False

    def protective_stop(self) -> None:
        self.protective = True
        self.safety_mode = 3
        self.servoing = False
        self.script_running = False  # a protective stop ends the control script

    def emergency_stop(self) -> None:
        self.estop = True
        self.safety_mode = 7
        self.servoing = False
        self.script_running = False

    def freeze_timestamp(self) -> None:
        self._frozen_ts = self.timestamp()

    def interfaces(self, with_dashboard: bool = True) -> RTDEInterfaces:
        return RTDEInterfaces(
            receive=lambda host, f: FakeReceive(self, host, f),
            control=lambda host, f: FakeControl(self, host, f),
            io=lambda host: FakeIO(self, host),
            dashboard=(lambda host: FakeDashboard(self, host)) if with_dashboard else None,
        )


def _check_host(ctrl: FakeController, host) -> None:
    if not isinstance(host, str) or not host:
        ctrl.violate(f"host must be a non-empty string, got {host!r}")
    if host == "unreachable":
        raise RuntimeError("Connection refused")


class FakeReceive:
    def __init__(self, ctrl: FakeController, host, frequency):
        _check_host(ctrl, host)
        if not (frequency == -1.0 or 1.0 <= frequency <= 500.0):
            ctrl.violate(f"receive frequency {frequency} Hz out of range (-1 or 1..500)")
        self.c = ctrl
        self._open = True
        ctrl.record("receive", "__init__", (host, frequency))

    def _live(self):
        if not self._open:
            raise RuntimeError("RTDEReceiveInterface used after disconnect()")

    def isConnected(self):
        return self._open and self.c.linked

    def getTimestamp(self):
        self._live()
        return self.c.timestamp()

    def getActualTCPPose(self):
        self._live()
        return list(self.c.pose)

    def isProtectiveStopped(self):
        return self.c.protective

    def isEmergencyStopped(self):
        return self.c.estop

    def getSafetyMode(self):
        return self.c.safety_mode

    def getRobotMode(self):
        return self.c.robot_mode

    def getSafetyStatusBits(self):
        return 1 if self.c.safety_mode == 1 else 0

    def disconnect(self):
        self._open = False
        self.c.record("receive", "disconnect")


class FakeControl:
    def __init__(self, ctrl: FakeController, host, frequency):
        _check_host(ctrl, host)
        if not (frequency == -1.0 or 1.0 <= frequency <= 500.0):
            ctrl.violate(f"control frequency {frequency} Hz out of range")
        self.c = ctrl
        self._open = True
        ctrl.script_running = True
        ctrl.record("control", "__init__", (host, frequency))

    def _check_watchdog(self):
        c = self.c
        if (c.watchdog_hz and c.script_running and c.last_kick is not None
                and time.monotonic() - c.last_kick > 1.0 / c.watchdog_hz):
            c.script_running = False  # what the real control script does: stop everything
            c.watchdog_tripped = True
            c.servoing = False
            c.teach = False

    def isProgramRunning(self):
        self._check_watchdog()
        return self._open and self.c.script_running

    def _script(self, name):
        self._check_watchdog()
        if not self._open:
            raise RuntimeError(f"{name}: RTDEControlInterface used after disconnect()")
        if not self.c.linked:
            raise RuntimeError(f"{name}: RTDE control interface is not connected")
        if not self.c.script_running:
            raise RuntimeError("RTDE control script is not running!")
        # Every command writes the register the watchdog watches, as a kick does.
        self.c.last_kick = time.monotonic()

    def isConnected(self):
        return self._open and self.c.linked

    def setWatchdog(self, min_frequency=10.0):
        self.c.record("control", "setWatchdog", (min_frequency,))
        if not 1.0 <= min_frequency <= 500.0:
            self.c.violate(f"setWatchdog min_frequency {min_frequency} Hz out of range")
        self.c.watchdog_hz = min_frequency
        self.c.last_kick = time.monotonic()
        return True

    def kickWatchdog(self):
        self._script("kickWatchdog")
        self.c.kicks += 1
        self.c.last_kick = time.monotonic()
        return True

    def teachMode(self):
        self._script("teachMode")
        if self.c.servoing:
            self.c.violate("teachMode while servoing (call servoStop first)")
        self.c.teach = True
        self.c.record("control", "teachMode")
        return True

    def endTeachMode(self):
        self.c.record("control", "endTeachMode")
        self._script("endTeachMode")
        self.c.teach = False
        return True

    def servoL(self, pose, speed, acceleration, time_s, lookahead_time, gain):
        self.c.record("control", "servoL", (list(pose), speed, acceleration, time_s,
                                            lookahead_time, gain))
        self._script("servoL")
        if self.c.teach:
            self.c.violate("servoL in teach mode: the robot cannot follow a trajectory")
        if not isinstance(pose, list) or len(pose) != 6:
            self.c.violate(f"servoL pose must be a list of 6 floats, got {pose!r}")
        if any(not math.isfinite(v) for v in pose):
            self.c.violate(f"servoL pose not finite: {pose}")
        if math.hypot(*pose[:3]) > 1.0:
            self.c.violate(f"servoL position {pose[:3]} beyond a UR5's reach (metres expected)")
        if math.hypot(*pose[3:]) > 2 * math.pi:
            self.c.violate(f"servoL rotation vector {pose[3:]} too long (radians expected)")
        if not 0.002 <= time_s <= 1.0:
            self.c.violate(f"servoL time {time_s} s out of range (0.002..1 s)")
        if not 0.03 <= lookahead_time <= 0.2:
            self.c.violate(f"servoL lookahead_time {lookahead_time} out of [0.03, 0.2] s")
        if not 100 <= gain <= 2000:
            self.c.violate(f"servoL gain {gain} out of [100, 2000]")
        self.c.servoing = True
        self.c.pose = list(map(float, pose))  # the stand-in arm follows at once
        return True

    def servoStop(self, a=10.0):
        self.c.record("control", "servoStop", (a,))
        if not 0 < a <= 40:
            self.c.violate(f"servoStop deceleration {a} m/s^2 out of range")
        self._script("servoStop")
        self.c.servoing = False
        return True

    def stopL(self, a=10.0, asynchronous=False):
        self.c.record("control", "stopL", (a,))
        if not 0 < a <= 40:
            self.c.violate(f"stopL deceleration {a} m/s^2 out of range")
        self._script("stopL")

    def disconnect(self):
        self.c.record("control", "disconnect")
        if self._open:
            self._open = False
            # ur_rtde stops the control script on disconnect, which also ends teach mode.
            self.c.script_running = False
            self.c.teach = False
            self.c.servoing = False


class FakeIO:
    def __init__(self, ctrl: FakeController, host):
        _check_host(ctrl, host)
        self.c = ctrl
        ctrl.record("io", "__init__", (host,))

    def setStandardDigitalOut(self, pin, value):
        self.c.record("io", "setStandardDigitalOut", (pin, value))
        if not (isinstance(pin, int) and 0 <= pin <= 7 and isinstance(value, bool)):
            self.c.violate(f"setStandardDigitalOut({pin!r}, {value!r}): pin 0..7, bool value")
        return True

    def disconnect(self):
        self.c.record("io", "disconnect")


class FakeDashboard:
    def __init__(self, ctrl: FakeController, host):
        self.c = ctrl

    def connect(self):
        self.c.record("dashboard", "connect")

    def disconnect(self):
        self.c.record("dashboard", "disconnect")

    def polyscopeVersion(self):
        return self.c.version

    def getRobotModel(self):
        return self.c.model

    def getSerialNumber(self):
        return "20185500000"
