"""The documented range of every number a user can give teachtool, and the one check of it.

A number from the command line, a UI field or a config/model file is checked once, where it
enters ("at the edge"): it must be a finite number (a whole number where a count is meant) inside
its documented range, else it is refused with one line that says what was expected, e.g.
``--perturb-mm: must be a finite number in [0, 100] mm (got nan)``. Inside the program a value
is then trusted. The ranges bound what makes sense for the lab's cell and keep every run short
enough to finish; a rig's own motion limits (speed, workspace, perturbation, recovery shift)
stay in its ``SafetyLimits`` (``teachtool/rig/safety.py``), which apply on top of these.

Pure: no argparse, no numpy, no I/O, so the CLI (``commands/argtypes.py``), the UI and the file
readers share it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from teachtool.errors import UserError


class RangeError(UserError, ValueError):
    """A number that is not finite, not whole where a count is meant, or outside its range.
    ``detail`` is the message without the name of the option or field."""

    def __init__(self, what: str | None, detail: str) -> None:
        self.what = what
        self.detail = detail
        super().__init__(f"{what}: {detail}" if what else detail)


def _fmt(v: float) -> str:
    """A bound as a person would write it: 4294967295, not 4.29497e+09; -273.15; 0.5."""
    if float(v).is_integer() and abs(v) < 1e16:
        return str(int(v))
    return f"{v:.6g}"


@dataclass(frozen=True)
class Range:
    """An interval of allowed values, with its unit for messages.

    ``lo``/``hi``: the bounds; ``lo_open``/``hi_open``: the bound itself is excluded (a rate must
    be above 0 Hz). ``integer``: a whole number is meant (a count, a seed, an index); ``unit``:
    printed after the interval ("mm", "Hz", "samples")."""

    lo: float
    hi: float
    unit: str = ""
    integer: bool = False
    lo_open: bool = False
    hi_open: bool = False

    def describe(self) -> str:
        """``[0, 100] mm``, ``(0, 1000] Hz``."""
        text = (("(" if self.lo_open else "[") + f"{_fmt(self.lo)}, {_fmt(self.hi)}"
                + (")" if self.hi_open else "]"))
        return f"{text} {self.unit}" if self.unit else text

    def expected(self) -> str:
        kind = "a whole number" if self.integer else "a finite number"
        return f"must be {kind} in {self.describe()}"

    def contains(self, v: float) -> bool:
        if not math.isfinite(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def check(self, value, what: str | None = None):
        """``value`` (a number from a file or a widget) as an int or float if it is in range;
        else ``RangeError``. A bool or a string is not a number here (TOML ``true`` is not 1)."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            got = repr(value) if isinstance(value, str) else type(value).__name__
            raise RangeError(what, f"{self.expected()} (got {got})")
        v = float(value)
        if self.integer and not (math.isfinite(v) and v.is_integer()):
            raise RangeError(what, f"{self.expected()} (got {_fmt(v)})")
        if not self.contains(v):
            raise RangeError(what, f"{self.expected()} (got {_fmt(v)})")
        return int(v) if self.integer else v

    def parse(self, text: str, what: str | None = None):
        """A number typed by a person (command line, UI field), checked; else ``RangeError``
        quoting what was typed."""
        raw = str(text).strip()
        try:
            v: float = int(raw) if self.integer else float(raw)
        except ValueError:
            try:  # 1e3 is a whole number too; 1.5 and nan are refused by check()
                v = float(raw)
            except ValueError:
                raise RangeError(what, f"{self.expected()} (got {raw!r})") from None
        try:
            return self.check(v, what)
        except RangeError:
            raise RangeError(what, f"{self.expected()} (got {raw})") from None


def parse_list(text: str, rng: Range, counts: tuple[int, ...], what: str | None = None,
               form: str = "", example: str = "") -> list:
    """Comma-separated numbers, each checked against ``rng``; ``counts``: how many may be
    given; ``form`` (``DX,DY[,DZ]``) and ``example`` (``2,0``) go into the message."""
    parts = str(text).split(",")
    n_text = " or ".join(str(c) for c in counts)
    shape = f"{form}, " if form else ""
    ex = f" (e.g. {example})" if example else ""
    if len(parts) not in counts:
        raise RangeError(what, f"expected {shape}{n_text} comma-separated numbers{ex} "
                               f"(got {text!r})")
    out = []
    for j, p in enumerate(parts):
        try:
            out.append(rng.parse(p))
        except RangeError as e:
            raise RangeError(what, f"expected {form or 'numbers'}{ex}: item {j + 1} "
                                   f"{e.detail}") from None
    return out


# ----------------------------------------------------------------------------- shared ranges
# Quantities more than one command (or a command and the UI) take. Why each bound is where it is:

#: Seeds go to numpy's generators and the twin's; 2**32 - 1 is the largest every one accepts.
SEED = Range(0, 2**32 - 1, integer=True)
#: Ambient temperature of the twin's skin: the operating range of its MPXH6300A pressure
#: sensors (−40..125 °C); far outside it the ideal-gas scaling saturates every channel.
TEMPERATURE_C = Range(-40.0, 125.0, "°C")
#: Sampling/streaming rate; the skin firmware streams at 10 Hz, the UR controller at 125..500.
RATE_HZ = Range(0.0, 1000.0, "Hz", lo_open=True)
#: Object dimensions: the hand grasps objects of 18..140 mm (paper, Table 2); below 10 mm a
#: sphere falls through the recess ring, above 150 mm nothing fits between the fingers.
OBJECT_SIZE_MM = Range(10.0, 150.0, "mm")
#: Object mass: more than 5 kg would not be held by a passive hand (or lifted by the twin).
OBJECT_MASS_G = Range(0.0, 5000.0, "g", lo_open=True)
#: Trials in one batch (about 10 s each on the twin: 10000 trials is a day).
N_TRIALS = Range(1, 10000, integer=True)
#: Perturbation radius R: the paper drew r ~ U(0, 5 mm); the rig's max_perturbation_m (10 mm by
#: default) applies on top.
PERTURB_MM = Range(0.0, 100.0, "mm")
#: Samples before a live decision; a trial is about 250 samples.
WARMUP_SAMPLES = Range(0, 10000, "samples", integer=True)
#: Where the twin's scripted operator teaches, relative to its nominal demonstration: one
#: component of the planar offset (a few mm moves the grasp across its success band).
DEMO_OFFSET_MM = Range(-10.0, 10.0, "mm")
#: One component of the recovery shift per ramp step; the rig's max_recovery_shift_m bounds the
#: whole shift.
RECOVER_STEP_MM = Range(-20.0, 20.0, "mm")
#: Ramp-in steps of the recovery shift (``RecoveryConfig.validate`` allows 1..50).
RECOVER_STEPS = Range(1, 50, "samples", integer=True)
#: Seconds over which the recovery shift returns to zero before the release (the carry lasts
#: ~3 s on the shipped template; where the ramp-out would begin before the ramp-in ends, the
#: shift follows the lower of the two ramps, so its peak is smaller).
RECOVER_RAMP_OUT_S = Range(0.0, 10.0, "s")
#: The latest failure decision that still triggers a recovery, trajectory time (trials last
#: about 25 s; the default is RecoveryConfig.latest_decision_s, 9.0 s).
RECOVER_LATEST_S = Range(0.0, 60.0, "s")
#: When the blind control group's recovery starts, trajectory time (trials last about 25 s).
BLIND_AT_S = Range(0.0, 60.0, "s")
#: Its default (s): near the gated group's failure decisions (mean 7.1-7.2 s on the twin,
#: BENCHMARKS.md "Shipped model"), so blind and gated recoveries start alike; every front end
#: (trials --blind-at, the Replay settings, BatchConfig) starts from it.
BLIND_AT_DEFAULT_S = 7.0
#: Segments of a keypoint proposal (the paper: 7); the demonstration's length bounds it too.
K_SEGMENTS = Range(1, 1000, integer=True)
#: Interpolation tolerances of the automatic keypoint proposal.
TOL_MM = Range(0.0, 1000.0, "mm", lo_open=True)
TOL_DEG = Range(0.0, 180.0, "°", lo_open=True)
#: One component of the thumb direction (tool frame; normalised later, so only finiteness and
#: a sane magnitude matter).
AXIS_COMPONENT = Range(-1000.0, 1000.0)
#: Training epochs (4 is the shipped model; one epoch on 650 trials takes minutes).
EPOCHS = Range(1, 1000, integer=True)
#: Held-out trials: a fraction (< 1) or a count (>= 1) of the labelled trials.
HELD_OUT = Range(0.0, 100000.0)
#: Augmented copies per trial per epoch (paper: 80).
AUGMENT_FACTOR = Range(1, 10000, integer=True)
#: torch CPU threads; 0 = all cores.
THREADS = Range(0, 256, integer=True)
#: Worker processes of a twin batch.
WORKERS = Range(1, 64, integer=True)
#: Length of a recording: a day at most (864000 samples at 10 Hz).
DURATION_S = Range(0.0, 86400.0, "s", lo_open=True)
#: How long check-rig measures each stream.
PROBE_S = Range(0.0, 60.0, "s", lo_open=True)
#: Fraction of serial lines the skin emulator garbles.
CORRUPT_RATE = Range(0.0, 1.0)
#: Readings the skin emulator streams before it stops (10**9 is three years at 10 Hz).
FRAMES = Range(1, 10**9, "readings", integer=True)
#: A TCP port.
PORT = Range(1, 65535, integer=True)
#: A serial line's baud rate.
BAUD = Range(300, 4_000_000, "baud", integer=True)
#: A trial's index in a session (folder trials/<n>).
TRIAL_INDEX = Range(0, 10**6, integer=True)
#: A tool pose: position (base frame) and rotation vector.
POSE_M = Range(-2.0, 2.0, "m")
POSE_RAD = Range(-2 * math.pi, 2 * math.pi, "rad")
#: The object moved by this much in a template preview (UI).
OFFSET_MM = Range(-100.0, 100.0, "mm")
