"""The UR5 arm through ur_rtde: pose stream, free drive, streamed replay, faults, safety limits.

``UR5Arm(host)`` implements ``teachtool.rig.base.Arm``. This package is the only place (with
``check-rig``, whose probe lives here too) that talks to a UR controller; ur_rtde is imported
lazily in ``sdk.sdk_interfaces`` so tests can inject a stand-in of the interface classes through
``interfaces=`` (or by replacing ``teachtool.rig.ur5.sdk.INTERFACES_FACTORY``). Must not import
MuJoCo, pyserial, torch or Textual.

By idea (each module's docstring says why it works the way it does and what it must not import):

* ``sdk.py``: the SDK boundary: mode names, ``RTDEInterfaces`` and the replaceable
  ``INTERFACES_FACTORY``, keeping the SDK's stdout chatter off stdout, interfaces that cannot
  be closed after a lost link.
* ``device.py``: the device thread (``DeviceLoop``, a mixin of ``UR5Arm``): pose polling,
  staleness, watchdog kicks, fault and stall detection.
* ``arm.py``: ``UR5Arm``: connect/disconnect/reconnect, free drive and its exit handlers
  (atexit, SIGHUP/SIGTERM), ``servo``, ``move_waypoints``, ``stop``.
* ``config.py``: ``load_ur5_options``, the ``[ur5]`` table of a rig config.
* ``check_rig.py``: ``probe``, the read-only look at a controller for ``teachtool check-rig``.

The submodules import each other, never this package; it only re-exports their public names.
"""

from teachtool.rig.base import NotConnectedError
from teachtool.rig.ur5.sdk import (ROBOT_MODES, SAFE_TO_MOVE, SAFETY_MODES, RTDEInterfaces,
                                   sdk_interfaces)
from teachtool.rig.ur5.arm import UR5Arm, release_all
from teachtool.rig.ur5.config import load_ur5_options
from teachtool.rig.ur5.check_rig import probe

__all__ = ["UR5Arm", "RTDEInterfaces", "sdk_interfaces", "probe", "release_all", "load_ur5_options",
           "ROBOT_MODES", "SAFETY_MODES", "SAFE_TO_MOVE", "NotConnectedError"]
