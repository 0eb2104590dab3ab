"""What every command shares: the common options, the rig options, and the one JSON object a
``--json`` command prints. (Re-exported by ``teachtool.cli`` for command modules that import them
from there.)"""

from __future__ import annotations

import argparse
import json
import sys

from teachtool import ranges
from teachtool.commands.argtypes import number


def add_common(p: argparse.ArgumentParser) -> None:
    """Options every command accepts (also valid after the command name)."""
    p.add_argument("--sessions-dir", metavar="DIR", default=argparse.SUPPRESS,
                   help="folder of sessions (default: $TEACHTOOL_SESSIONS or ./sessions)")
    p.add_argument("--models-dir", metavar="DIR", default=argparse.SUPPRESS,
                   help="folder of models (default: $TEACHTOOL_MODELS or ./models)")


def add_rig_options(p: argparse.ArgumentParser) -> None:
    """--rig/--arm/--skin/--operator/--object/--temperature-c/--realtime/--rig-config, shared by
    commands that touch a rig."""
    g = p.add_argument_group("rig")
    g.add_argument("--rig", default="twin", metavar="SPEC",
                   help="rig for both arm and skin: 'twin' (MuJoCo digital twin, default)")
    g.add_argument("--arm", default=None, metavar="SPEC",
                   help="arm only: 'twin' or 'ur5:HOST' (overrides --rig)")
    g.add_argument("--skin", default=None, metavar="SPEC",
                   help="skin only: 'twin' or 'serial:PORT[@BAUD]' (overrides --rig)")
    g.add_argument("--object", default=None, metavar="SPEC",
                   help="object on the plate (twin): sphere:DIAMETER_MM[:MASS_G], box:WxDxH_MM, "
                        "cylinder:DIAMETERxH_MM; mass defaults to 34 g, the teaching sphere's, "
                        "whatever the size (the paper's hollow 50 mm ball weighs 18 g: "
                        "sphere:50:18; a passive hand holds a light ball far more often) "
                        "(default: sphere:60:34 for a recording; the session's taught object for "
                        "trials)")
    g.add_argument("--temperature-c", type=number(ranges.TEMPERATURE_C), default=22.0, metavar="C",
                   help="ambient temperature seen by the twin's skin, in °C (default 22)")
    g.add_argument("--realtime", action="store_true",
                   help="pace the twin like a real rig (default: as fast as the physics allows)")
    g.add_argument("--rig-config", default=None, metavar="FILE",
                   help="TOML with [ur5] arm options and [ur5.safety] limits for a real arm, "
                        "[twin.safety] limits of the twin (see README, 'Real rig')")
    g.add_argument("--operator", default=None, metavar="SPEC",
                   help="who resets the scene and judges each trial on a real rig: 'person' "
                        "(default: trials stay unlabelled for 'teachtool label') or "
                        "'emulator:HOST[:PORT]' (the 'ur-emulator --twin' control channel, "
                        "port 29990 by default, resets the twin's scene and judges)")


def object_option(text: str | None, default: str | None = None):
    """``--object SPEC`` as an ``ObjectSpec`` (``default`` when not given; None when neither is),
    or a usage error naming the option. One parser for every command that takes an object."""
    from teachtool.errors import UserError
    from teachtool.types import ObjectSpec

    text = text or default
    if not text:
        return None
    try:
        return ObjectSpec.parse(text)
    except ValueError as e:
        raise UserError(f"--object: {e}") from None


def emit_json(obj) -> None:
    """Print one JSON object on stdout (the only thing a --json command prints there). NaN and
    ±inf, which JSON has no words for (Python would print a bare NaN that other readers
    reject), are printed as null."""
    text = json.dumps(_finite(obj), indent=2, default=_json_default, allow_nan=False)
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def _finite(o):
    """``o`` with every non-finite float (and numpy value) replaced by None, recursively."""
    import math

    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    try:
        import numpy as np

        if isinstance(o, (np.generic, np.ndarray)):
            return _finite(o.tolist())
    except ImportError:  # pragma: no cover
        pass
    return o


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if hasattr(o, "__fspath__"):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
