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
from teachtool.rig.safety import SafetyLimits
from teachtool.rig.ur5.arm import UR5Arm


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
    opts.update(table)
    return opts
