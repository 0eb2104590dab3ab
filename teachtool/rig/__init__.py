"""Rigs: an Arm and a Skin behind one interface each (base.py), built from spec strings
(factory.py). This package is the only place that imports MuJoCo, ur_rtde or pyserial, and each
backend imports its SDK lazily so the core never pays for it."""

from teachtool.rig.base import (  # noqa: F401
    Arm,
    Clock,
    NotConnectedError,
    Rig,
    RigError,
    RigFault,
    RigTimeout,
    SafetyLimitError,
    Skin,
    WallClock,
)
