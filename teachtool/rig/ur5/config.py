"""The ``UR5Arm`` options from a rig config file: ``load_ur5_options(path)`` reads the ``[ur5]``
table (any keyword option of ``UR5Arm.__init__``: its signature is the one list of them) and the
``[ur5.safety]`` limits, through the project's one TOML reader (``teachtool.files.read_toml``).
Imports ``teachtool.rig.ur5.arm`` (for that signature), ``teachtool.rig.safety``,
``teachtool.files`` and ``teachtool.errors``; must not import the package itself, the SDK,
MuJoCo, pyserial, torch or Textual.
"""

from __future__ import annotations

import inspect

from teachtool.errors import FileFormatError
from teachtool.files import read_toml
from teachtool.ranges import Range, RangeError
from teachtool.rig.safety import SafetyLimits
from teachtool.rig.ur5.arm import UR5Arm

#: The documented range of each numeric ``[ur5]`` option (what ``UR5Arm`` means by it is in its
#: docstring). An option missing here is still checked to be a finite number if its default is
#: one, and true/false if its default is a bool. ``frequency_hz`` also takes -1 (the
#: controller's own rate).
UR5_OPTION_RANGES: dict[str, Range] = {
    "frequency_hz": Range(0.0, 500.0, "Hz", lo_open=True),
    "stale_timeout_s": Range(0.0, 10.0, "s", lo_open=True),
    "watchdog_hz": Range(0.0, 500.0, "Hz", lo_open=True),
    "stall_timeout_s": Range(0.0, 60.0, "s", lo_open=True),
    "lookahead_time_s": Range(0.03, 0.2, "s"),  # ur_rtde's servoL range
    "gain": Range(100.0, 2000.0),  # ur_rtde's servoL range
    "stop_accel_m_s2": Range(0.0, 10.0, "m/s²", lo_open=True),
    "connect_timeout_s": Range(0.0, 60.0, "s", lo_open=True),
    "poll_s": Range(0.0, 1.0, "s", lo_open=True),
    "max_step_s": Range(0.0, 10.0, "s", lo_open=True),
    "substep_s": Range(0.0, 1.0, "s", lo_open=True),
    "min_command_gap_s": Range(0.0, 0.05, "s"),
}
_ANY_NUMBER = Range(-1e12, 1e12)


def load_ur5_options(path) -> dict:
    """UR5Arm keyword options from the ``[ur5]`` table of a TOML file, with its ``[ur5.safety]``
    table as ``limits`` (a ``SafetyLimits``), ready for ``RigOptions.extra["ur5"]``. Unknown keys
    are an error naming the file, and so is a file that is missing, unreadable or not TOML."""
    doc = read_toml(path)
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
    for name, value in table.items():
        opts[name] = _checked(path, name, value, params[name].default)
    return opts


def _checked(path, name: str, value, default):
    """``value`` of ``[ur5] name`` if it has the option's type and lies in its range; else a
    FileFormatError naming the file and the key."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise FileFormatError(path, f"[ur5] {name}: must be true or false (got {value!r})")
        return value
    if not isinstance(default, (int, float)):
        return value
    if name == "frequency_hz" and value == -1 and not isinstance(value, bool):
        return -1.0
    try:
        v = UR5_OPTION_RANGES.get(name, _ANY_NUMBER).check(value, f"[ur5] {name}")
    except RangeError as e:
        extra = " or -1 (the controller's rate)" if name == "frequency_hz" else ""
        raise FileFormatError(path, f"{e}{extra}") from None
    return float(v) if isinstance(default, float) else v
