"""Plain data types shared by every layer: poses, skin frames, samples, objects, outcomes.

Imports numpy only. Units: metres, radians, seconds, raw ADC counts.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from teachtool.errors import SpecError

#: Number of barometric receptors on the hand (10 thumb, 10 index, 10 middle, 2 palm).
N_CHANNELS = 32
#: Pose vector layout: UR tool pose, x, y, z in metres and a rotation vector in radians (base
#: frame).
POSE_FIELDS = ("x", "y", "z", "rx", "ry", "rz")
#: Sampling rate of the paper's recorder (Hz).
DEFAULT_RATE_HZ = 10.0

#: Channel map: which receptor each skin column is. Index = channel number s0..s31.
#: Per finger: 4 fingertip receptors (tactile) then 6 around the joints (tactile + bending).
CHANNEL_MAP: tuple[str, ...] = tuple(
    [f"thumb.tip{i}" for i in range(4)]
    + [f"thumb.joint{i}" for i in range(6)]
    + [f"index.tip{i}" for i in range(4)]
    + [f"index.joint{i}" for i in range(6)]
    + [f"middle.tip{i}" for i in range(4)]
    + [f"middle.joint{i}" for i in range(6)]
    + ["palm.thumb_index", "palm.under_thumb"]
)
#: Channel groups for display and for sensor-context reasoning (channel indices).
CHANNEL_GROUPS: dict[str, tuple[int, ...]] = {
    "thumb": tuple(range(0, 10)),
    "index": tuple(range(10, 20)),
    "middle": tuple(range(20, 30)),
    "palm": (30, 31),
}


@dataclass(frozen=True)
class PoseReading:
    """The arm's tool pose at a moment.

    ``t_s``: timestamp in seconds on the rig's clock. ``pose``: (6,) float array,
    x, y, z metres and rx, ry, rz rotation vector radians, robot base frame.
    """

    t_s: float
    pose: np.ndarray


@dataclass(frozen=True)
class SkinFrame:
    """One reading of all 32 receptors.

    ``seq``: the rig's frame sequence number (consecutive; a gap means frames were dropped).
    ``t_s``: host timestamp in seconds on the rig's clock when the frame arrived.
    ``counts``: (32,) int array of raw 16-bit ADC counts.
    ``device_t``: the device's own timestamp if it sends one (firmware units), else None.
    """

    seq: int
    t_s: float
    counts: np.ndarray
    device_t: float | None = None


@dataclass(frozen=True)
class Sample:
    """One row of a recording: sample index, time (s since start), pose (6,), skin counts (32,)."""

    n: int
    t_s: float
    pose: np.ndarray
    skin: np.ndarray


@dataclass
class SkinCounters:
    """Frame counters of a skin stream: received (good), dropped (sequence gaps or overruns), bad
    (lines that failed validation and were skipped)."""

    received: int = 0
    dropped: int = 0
    bad: int = 0


_OBJ_RE = {
    "sphere": re.compile(r"^sphere:(?P<d>[0-9.]+)(?::(?P<m>[0-9.]+))?$"),
    "box": re.compile(r"^box:(?P<w>[0-9.]+)x(?P<dp>[0-9.]+)x(?P<h>[0-9.]+)(?::(?P<m>[0-9.]+))?$"),
    "cylinder": re.compile(r"^cylinder:(?P<d>[0-9.]+)x(?P<h>[0-9.]+)(?::(?P<m>[0-9.]+))?$"),
}

#: Mass used when an object spec gives none: the paper's 60 mm and 70 mm spheres both weigh 34 g
#: (hollow balls), so a size change alone does not change the mass.
DEFAULT_MASS_KG = 0.034


@dataclass(frozen=True)
class ObjectSpec:
    """The object on the plate. Dimensions in metres, mass in kilograms.

    ``size_m`` is (diameter,) for a sphere, (width, depth, height) for a box, (diameter, height)
    for a cylinder. ``radius_m`` is the characteristic radius used by template adaptation (dr):
    sphere and cylinder radius, box half-width.
    """

    shape: str = "sphere"
    size_m: tuple[float, ...] = (0.060,)
    mass_kg: float = 0.034

    @property
    def radius_m(self) -> float:
        return self.size_m[0] / 2.0

    @property
    def height_m(self) -> float:
        return self.size_m[0] if self.shape == "sphere" else self.size_m[-1]

    @property
    def spec(self) -> str:
        mm = [f"{v * 1000:g}" for v in self.size_m]
        return f"{self.shape}:{'x'.join(mm)}:{self.mass_kg * 1000:g}"

    @classmethod
    def parse(cls, text: str) -> "ObjectSpec":
        """Parse ``sphere:DIAMETER_MM[:MASS_G]``, ``box:WxDxH_MM[:MASS_G]`` or
        ``cylinder:DIAMETERxH_MM[:MASS_G]``. Raises ValueError with a message saying what is
        expected."""
        text = text.strip().lower()
        shape = text.split(":", 1)[0]
        rx = _OBJ_RE.get(shape)
        m = rx.match(text) if rx else None
        if not m:
            raise SpecError(
                f"bad object spec {text!r}: expected sphere:DIAMETER_MM[:MASS_G], "
                "box:WxDxH_MM[:MASS_G] or cylinder:DIAMETERxH_MM[:MASS_G] (e.g. sphere:60:34)"
            )
        from teachtool.ranges import OBJECT_MASS_G, OBJECT_SIZE_MM, RangeError

        g = m.groupdict()
        names = {"sphere": ("d",), "box": ("w", "dp", "h"), "cylinder": ("d", "h")}[shape]
        words = {"d": "diameter", "w": "width", "dp": "depth", "h": "height"}
        try:
            size = tuple(OBJECT_SIZE_MM.parse(g[k], words[k]) / 1000.0 for k in names)
            mass = OBJECT_MASS_G.parse(g["m"], "mass") / 1000.0 if g.get("m") \
                else DEFAULT_MASS_KG
        except RangeError as e:
            raise SpecError(f"bad object spec {text!r}: {e}") from None
        return cls(shape=shape, size_m=size, mass_kg=mass)


DEFAULT_OBJECT = ObjectSpec()


@dataclass(frozen=True)
class Outcome:
    """An outcome code and what it means. Codes: S1 success; F1..F4 the paper's failure modes, in
    the order of the original lab's codes 1-4 (the twin judge's definitions are in
    ``rig/twin/judge.py``); X for a trial no mode covers; labs may define more."""

    code: str
    meaning: str
    success: bool


BUILTIN_OUTCOMES: dict[str, Outcome] = {
    o.code: o
    for o in (
        Outcome("S1", "success: object held from lift until the dowel knocks it out", True),
        Outcome("F1", "rolling: trapped under the index and ejected before the thumb held it",
                False),
        Outcome("F2", "grip: lifted, then dropped before the dowel", False),
        Outcome("F3", "shift: never lifted, pushed out of the recess by the hand", False),
        Outcome("F4", "miss: never lifted, the object stayed in the recess", False),
        Outcome("X", "none of the above (e.g. still held at the end)", False),
    )
}

#: The original lab's outcome codes (its log CSV's ``code`` column): 0 success, 1 rolling,
#: 2 grip (lift and drop), 3 shift, 4 miss. X has no lab code.
LEGACY_MODE_CODES = {"S1": 0, "F1": 1, "F2": 2, "F3": 3, "F4": 4}

#: Session schema from which F3 means "shift" and F4 "miss" (the lab's order). Before it the
#: twin's F3 meant "missed" and F4 "pushed out / other": the two are swapped when read.
LABEL_SWAP_SCHEMA = 2


def label_for_schema(code: str | None, from_schema: int, to_schema: int) -> str | None:
    """An outcome label stored under session schema ``from_schema`` as it reads under
    ``to_schema`` (F3 and F4 swap across schema 2; every other code is unchanged)."""
    if code is None or (from_schema >= LABEL_SWAP_SCHEMA) == (to_schema >= LABEL_SWAP_SCHEMA):
        return code
    return {"F3": "F4", "F4": "F3"}.get(code, code)


def is_success(code: str) -> bool:
    """True for a success code (S...), False for a failure (F...)."""
    return code.upper().startswith("S")


@dataclass
class Perturbation:
    """A constant planar shift of the trajectory (paper): r metres at angle theta radians in the
    table plane (base x-y)."""

    r_m: float = 0.0
    theta_rad: float = 0.0

    @property
    def dx_m(self) -> float:
        return self.r_m * math.cos(self.theta_rad)

    @property
    def dy_m(self) -> float:
        return self.r_m * math.sin(self.theta_rad)

    @classmethod
    def draw(cls, rng: np.random.Generator, radius_m: float = 0.005) -> "Perturbation":
        """r ~ U(0, radius), theta ~ U(-pi, pi) as in the paper."""
        r = float(rng.uniform(0.0, radius_m))
        th = float(rng.uniform(-math.pi, math.pi))
        return cls(r, th)
