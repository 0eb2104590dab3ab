"""The SDK boundary: what the controller's mode numbers mean, the builders of the ur_rtde
interface objects (``RTDEInterfaces``, ``sdk_interfaces``, the replaceable ``INTERFACES_FACTORY``),
keeping the SDK's stdout chatter off a ``--json`` command's stdout, reading a status from a
receive interface, and what to do with an interface that cannot be closed.

ur_rtde is imported only inside ``sdk_interfaces``, never at module import. Tests inject a stand-in
of the interface classes through ``UR5Arm(interfaces=...)`` or by replacing ``INTERFACES_FACTORY``
on this module (``monkeypatch.setattr(teachtool.rig.ur5.sdk, "INTERFACES_FACTORY", ...)``): the
arm and the probe look it up here at call time. Imports only ``teachtool.rig.base``; must not
import the rest of ``teachtool.rig.ur5``, MuJoCo, pyserial, torch or Textual.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import sys
from dataclasses import dataclass
from typing import Callable

from teachtool.rig.base import RigError

log = logging.getLogger("teachtool.rig.ur5")  # one logger for the package, as before the split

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


def status_from_receive(rcv, rate_hz: float | None) -> dict:
    """What a receive interface reports (robot and safety mode, stops, rate, time, TCP pose), as
    ``UR5Arm.status()`` and ``check-rig`` show it."""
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
