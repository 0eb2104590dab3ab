"""Build a Rig from spec strings, importing each backend's SDK only in its own branch.

Specs:
  ``--rig twin``                 arm and skin both from the MuJoCo twin (the default)
  ``--arm twin|ur5:HOST``        the arm alone
  ``--skin twin|serial:PORT[@BAUD]``  the skin alone
  ``--operator person|emulator:HOST[:PORT]``  who resets and judges a real rig's trials
                                 (``rig.operator``; default person; not for the twin rig)

Adding a backend means adding an entry to ``ARM_BACKENDS`` / ``SKIN_BACKENDS``; nothing in the
core changes.
"""

from __future__ import annotations

from typing import Callable

from teachtool.rig.base import Rig, RigOptions, WallClock

__all__ = ["RigOptions", "check_operator", "check_rig_specs", "load_rig_config", "limits_for",
           "make_rig", "parse_serial_spec", "rig_extra"]


def load_rig_config(path) -> dict:
    """``RigOptions.extra`` from a rig config TOML: the ``[ur5]`` table (UR5Arm options) with its
    ``[ur5.safety]`` limits, and the ``[twin.safety]`` limits of the twin (default: the same
    limits as a UR5). Errors name the file."""
    if not path:
        return {}
    from teachtool.errors import FileFormatError
    from teachtool.files import read_toml
    from teachtool.rig.safety import SafetyLimits
    from teachtool.rig.ur5 import load_ur5_options  # no SDK import at module level

    extra: dict = {"ur5": load_ur5_options(path)}
    twin_table = read_toml(path).get("twin", {})
    unknown = sorted(set(twin_table) - {"safety"}) if isinstance(twin_table, dict) else ["?"]
    if unknown:
        raise FileFormatError(path, f"[twin]: unknown option(s) {', '.join(unknown)}; known: "
                                    "safety")
    twin = SafetyLimits.from_toml(path, "twin.safety", missing=None)
    if twin is not None:
        extra["twin"] = {"limits": twin}
    return extra


def rig_extra(opts: RigOptions) -> dict:
    """The backend options of ``opts``: its ``extra``, else what its ``rig_config`` file says."""
    if not opts.extra and opts.rig_config:
        opts.extra = load_rig_config(opts.rig_config)
    return opts.extra


def limits_for(arm_spec: str | None, opts: RigOptions | None = None):
    """The ``SafetyLimits`` an arm built from ``arm_spec`` with ``opts`` will apply, without
    building it (to refuse a batch before anything connects)."""
    from teachtool.rig.safety import limits_for as _limits_for

    return _limits_for(arm_spec, rig_extra(opts) if opts is not None else {})


def _split(spec: str) -> tuple[str, str]:
    kind, _, arg = spec.partition(":")
    return kind.strip().lower(), arg.strip()


def _twin_rig(opts: RigOptions):
    from teachtool.rig.twin.rig import make_twin_rig  # lazy: imports MuJoCo

    return make_twin_rig(opts)


def _ur5_arm(arg: str, opts: RigOptions, clock):
    from teachtool.rig.ur5 import UR5Arm  # lazy: imports ur_rtde

    # The arm stamps poses on the rig clock, the same one the skin and the recorder use.
    return UR5Arm(arg, **{"clock": clock, **opts.extra.get("ur5", {})})


def _serial_skin(arg: str, opts: RigOptions, clock):
    from teachtool.rig.skin_serial import SerialSkin  # lazy: imports pyserial

    port, baud = parse_serial_spec(f"serial:{arg}")
    return SerialSkin(port, baud, clock=clock)


def parse_serial_spec(spec: str, option: str = "--skin") -> tuple[str, int]:
    """``(port, baud)`` of ``serial:PORT[@BAUD]`` (baud 115200 by default, as the firmware);
    SpecError (exit 2) saying what is expected."""
    from teachtool.errors import SpecError
    from teachtool.ranges import BAUD, RangeError

    kind, arg = _split(spec)
    port, _, baud = arg.partition("@")
    if kind != "serial" or not port.strip():
        raise SpecError(f"{option} {spec!r}: expected serial:PORT[@BAUD] (e.g. "
                        "serial:/dev/ttyACM0 or serial:/dev/ttyACM0@115200)")
    try:
        return port.strip(), BAUD.parse(baud, "baud") if baud else 115200
    except RangeError as e:
        raise SpecError(f"{option} {spec!r}: {e}") from None


def check_rig_specs(rig: str | None, arm: str | None = None, skin: str | None = None,
                    operator: str | None = None) -> None:
    """Refuse malformed ``--rig``/``--arm``/``--skin``/``--operator`` specs before anything is
    built: a spec is a usage mistake (SpecError, exit 2), not a rig fault (exit 3). The message
    says what is wrong and what is expected."""
    from teachtool.errors import SpecError

    rig_spec = rig or "twin"
    rig_kind, _ = _split(rig_spec)
    # --rig fills whichever half --arm/--skin leave open; only the twin is both halves.
    if rig_kind != "twin" and ((arm is None and rig_kind not in ARM_BACKENDS)
                               or (skin is None and rig_kind not in SKIN_BACKENDS)):
        if rig_kind in ARM_BACKENDS:
            hint = (f"'{rig_kind}' is an arm only: use --arm {rig_spec} with --skin "
                    "serial:PORT[@BAUD] (or --skin twin)")
        elif rig_kind in SKIN_BACKENDS:
            hint = (f"'{rig_kind}' is a skin only: use --skin {rig_spec} with --arm "
                    "ur5:HOST (or --arm twin)")
        else:
            hint = ("expected 'twin', or a real arm and skin given apart: --arm ur5:HOST "
                    "--skin serial:PORT[@BAUD]")
        raise SpecError(f"--rig {rig_spec!r}: --rig sets both the arm and the skin; {hint}")
    arm_spec = arm or rig_spec
    skin_spec = skin or rig_spec
    arm_kind, arm_arg = _split(arm_spec)
    skin_kind, _ = _split(skin_spec)
    if arm_kind != "twin":
        if arm_kind not in ARM_BACKENDS:
            known = ", ".join(["twin", *(f"{k}:HOST" for k in ARM_BACKENDS)])
            raise SpecError(f"--arm {arm_spec!r}: unknown arm; expected one of {known}")
        if not arm_arg:
            raise SpecError(f"--arm {arm_spec!r}: needs the controller's address: "
                            f"{arm_kind}:HOST (e.g. {arm_kind}:192.168.1.10)")
    if skin_kind != "twin":
        if skin_kind not in SKIN_BACKENDS:
            raise SpecError(f"--skin {skin_spec!r}: unknown skin; expected twin or "
                            "serial:PORT[@BAUD]")
        if skin_kind == "serial":
            parse_serial_spec(skin_spec)
    check_operator(arm_spec, skin_spec, operator)


#: kind -> builder(arg, options, clock) for the non-twin backends.
ARM_BACKENDS: dict[str, Callable] = {"ur5": _ur5_arm}
SKIN_BACKENDS: dict[str, Callable] = {"serial": _serial_skin}


def make_rig(rig: str | None = "twin", arm: str | None = None, skin: str | None = None,
             options: RigOptions | None = None) -> Rig:
    """Build (not connect) a rig. ``rig`` sets both halves; ``arm``/``skin`` override either.

    A twin half combined with a real half shares the twin's simulation (e.g. a twin arm with a
    serial skin from the firmware emulator); a real rig runs on the wall clock.
    """
    from teachtool.rig.operator import make_operator

    opts = options or RigOptions()
    check_rig_specs(rig, arm, skin, opts.operator)  # a bad spec is usage (exit 2), checked first
    rig_extra(opts)  # the rig config file, read once, before anything is built
    arm_spec = arm or rig or "twin"
    skin_spec = skin or rig or "twin"
    arm_kind, arm_arg = _split(arm_spec)
    skin_kind, skin_arg = _split(skin_spec)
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
    clock = twin.clock if twin is not None else WallClock()
    arm_obj = twin.arm if arm_kind == "twin" else ARM_BACKENDS[arm_kind](arm_arg, opts, clock)
    skin_obj = twin.skin if skin_kind == "twin" else SKIN_BACKENDS[skin_kind](skin_arg, opts, clock)
    kind = "+".join(dict.fromkeys([arm_spec, skin_spec]))
    return Rig(arm=arm_obj, skin=skin_obj, clock=clock, kind=kind,
               info=(twin.info if twin is not None else {}),
               operator=make_operator(opts.operator, clock=clock))


def check_operator(arm_spec: str | None, skin_spec: str | None, operator: str | None) -> None:
    """Refuse an ``--operator`` spec that is malformed, or given for the twin rig (which resets
    and judges itself): SpecError, exit 2."""
    from teachtool.errors import SpecError
    from teachtool.rig.operator import parse_operator_spec

    parse_operator_spec(operator)
    if operator is not None and _split(arm_spec or "twin")[0] == "twin" \
            and _split(skin_spec or "twin")[0] == "twin":
        raise SpecError(f"--operator {operator!r}: the twin rig resets and judges its trials "
                        "itself; --operator is for a real arm (--arm ur5:HOST)")
