"""Build a Rig from spec strings, importing each backend's SDK only in its own branch.

Specs:
  ``--rig twin``                 arm and skin both from the MuJoCo twin (the default)
  ``--arm twin|ur5:HOST``        the arm alone
  ``--skin twin|serial:PORT[@BAUD]``  the skin alone

Adding a backend means adding an entry to ``ARM_BACKENDS`` / ``SKIN_BACKENDS``; nothing in the
core changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from teachtool.rig.base import Rig, RigError
from teachtool.types import DEFAULT_OBJECT, ObjectSpec


@dataclass
class RigOptions:
    """Options that apply to whichever backends are built.

    seed: seeds every random process of the twin (posture variation, skin noise).
    object: the object on the plate (twin only).
    temperature_c: ambient temperature (°C) the twin's skin sees; offsets its readings.
    realtime: pace the twin like a real rig (wall clock) instead of as fast as it can.
    extra: backend-specific options (e.g. safety limits for a UR5).
    """

    seed: int = 0
    object: ObjectSpec = DEFAULT_OBJECT
    temperature_c: float = 22.0
    realtime: bool = False
    extra: dict = field(default_factory=dict)


def load_rig_config(path) -> dict:
    """``RigOptions.extra`` from a rig config TOML: the ``[ur5]`` table (UR5Arm options) with its
    ``[ur5.safety]`` limits. Errors name the file."""
    if not path:
        return {}
    from teachtool.rig.ur5 import load_ur5_options  # no SDK import at module level

    return {"ur5": load_ur5_options(path)}


def _split(spec: str) -> tuple[str, str]:
    kind, _, arg = spec.partition(":")
    return kind.strip().lower(), arg.strip()


def _twin_rig(opts: RigOptions):
    from teachtool.rig.twin.rig import make_twin_rig  # lazy: imports MuJoCo

    return make_twin_rig(opts)


def _ur5_arm(arg: str, opts: RigOptions, clock):
    if not arg:
        raise RigError("arm spec 'ur5' needs a host: --arm ur5:HOST (e.g. ur5:192.168.1.10)")
    from teachtool.rig.ur5 import UR5Arm  # lazy: imports ur_rtde

    # The arm stamps poses on the rig clock, the same one the skin and the recorder use.
    return UR5Arm(arg, **{"clock": clock, **opts.extra.get("ur5", {})})


def _serial_skin(arg: str, opts: RigOptions, clock):
    if not arg:
        raise RigError("skin spec 'serial' needs a port: --skin serial:/dev/ttyACM0[@115200]")
    from teachtool.rig.skin_serial import SerialSkin  # lazy: imports pyserial

    port, _, baud = arg.partition("@")
    return SerialSkin(port, int(baud) if baud else 115200, clock=clock)


#: kind -> builder(arg, options, clock) for the non-twin backends.
ARM_BACKENDS: dict[str, Callable] = {"ur5": _ur5_arm}
SKIN_BACKENDS: dict[str, Callable] = {"serial": _serial_skin}


def make_rig(rig: str | None = "twin", arm: str | None = None, skin: str | None = None,
             options: RigOptions | None = None) -> Rig:
    """Build (not connect) a rig. ``rig`` sets both halves; ``arm``/``skin`` override either.

    A twin half combined with a real half shares the twin's simulation (e.g. a twin arm with a
    serial skin from the firmware emulator); a real rig runs on the wall clock.
    """
    opts = options or RigOptions()
    arm_spec = arm or rig or "twin"
    skin_spec = skin or rig or "twin"
    arm_kind, arm_arg = _split(arm_spec)
    skin_kind, skin_arg = _split(skin_spec)
    for kind, table, what in ((arm_kind, ARM_BACKENDS, "arm"), (skin_kind, SKIN_BACKENDS, "skin")):
        if kind != "twin" and kind not in table:
            known = ", ".join(["twin", *table])
            raise RigError(f"unknown {what} spec {kind!r}: known kinds are {known}")
    twin = None
    if arm_kind == "twin" or skin_kind == "twin":
        twin = _twin_rig(opts)
        if arm_kind != "twin" or skin_kind != "twin":
            # A real half needs real time; the twin half then follows the wall clock too.
            if not twin.clock.realtime:
                opts.realtime = True
                twin = _twin_rig(opts)
    if twin is not None and arm_kind == "twin" and skin_kind == "twin":
        return twin
    from teachtool.rig.base import WallClock

    clock = twin.clock if twin is not None else WallClock()
    arm_obj = twin.arm if arm_kind == "twin" else ARM_BACKENDS[arm_kind](arm_arg, opts, clock)
    skin_obj = twin.skin if skin_kind == "twin" else SKIN_BACKENDS[skin_kind](skin_arg, opts, clock)
    kind = "+".join(dict.fromkeys([arm_spec, skin_spec]))
    return Rig(arm=arm_obj, skin=skin_obj, clock=clock, kind=kind,
               info=(twin.info if twin is not None else {}))
