"""The decision filter (paper "Error recovery", equations 5-6): turns the predictor's raw output Z,
one value per sample, into a decision "failure" (1) or "success" (0) once the output is steady
near a class. numpy only — must NOT import torch (the replay loop imports it directly).

Three rules, chosen by ``DecisionConfig.rule``:

``"threshold"`` (the default since 2026-12-25): one decision, at the first sample the warm-up
allows (sample 70, 7.0 s): failure if Z > threshold (0.5, the threshold of every accuracy figure:
``teachtool eval``'s "predicted failure when Z > 0.5"), success otherwise. No filter, no
steadiness test: the network's output at that sample is the decision, so its accuracy is the
model's accuracy at that data length. Later samples report the same test on their own Z.

``"lab"``: what the original lab's replay code ran (``../shared/notes/lab-code-facts.md``,
"Decision and recovery"), the rule behind the paper's measured decision times (7.3-8.6 s in its
recorded recovery trials). The per-sample derivative of Z is filtered with the six taps
LAB_TAPS = [0.5, 0.25, 0.125, 0.0625, 0.03125, 0.03125] (newest first; they sum to 1), and class
k is chosen when Z itself is within the band of k and the filtered derivative is within the
slope band of 0. Filtering the derivative is the same as taking the derivative of the filtered Z
(both are linear), so with Zf the FIR sum below under these taps:

    Zf(i) = sum_{j=0..5} a_j Z(i - j),   dZf(i) = Zf(i) - Zf(i - 1),   dZf(0) = 0
    Zd(i) = k  if |Z(i) - k| < 0.2 and |dZf(i)| < 0.2

``"paper"``: equation 5 as printed, a six-tap FIR filter over the last six outputs, the bands
tested on the filtered value:

    Zf(i) = sum_{j=0..5} a_j Z(i - j),  a = PAPER_TAPS = [0.5, 0.25, 0.025, 0.03125, 0.03125,
                                                          0.03125]
    dZf(i) = Zf(i) - Zf(i - 1),   dZf(0) = 0
    Zd(i) = k  if |Zf(i) - k| < 0.2 and |dZf(i)| < 0.2

Why the threshold rule is the default: the band 0.2 asks the network to be at least 0.8 sure
before a failure decision. The shipped model (trained on 5200 twin trials) is right more often
than the earlier ones but less often that sure at 7.0 s; under the lab's rule its failure
decisions wait (mean 7.3-7.6 s), and on the twin a later shift rescues fewer trapped spheres, so
it gated no better than the blind shift; at the warm-up's end it gates ahead of the blind shift
on every seed measured (BENCHMARKS.md, "5200 training trials, and the decision rule they
need" and "The 5200-trial model and the threshold rule: what ships"). The lab's rule with its
band widened to 0.5 (``band=0.5``) made the same decisions as the threshold rule on the
trials measured there: the slope test never held a decision back. The cost: every failure
decision falls at the warm-up's end, so the decision times describe the warm-up, not the
predictor; ``--decision-rule lab`` gives the lab's timing with the same model.

The printed rule stays available (``--decision-rule paper``) to compare: its taps break the
halving sequence the lab's code used (0.025 where it had 0.125, 0.03125 where it had 0.0625)
and sum to 0.86875, so a steady Z = 1 gives Zf = 0.869 and a failure decision needs the network
at least 0.92 sure (0.8 / 0.869) and steady for six samples.

Samples before the first one are taken equal to the first (Z(-1) = Z(-2) = ... = Z(0)), so a
filter starts settled instead of ramping up from zero.

The derivative is per sample (0.1 s at the recorder's 10 Hz); the paper's "derivative within 0.2
of 0" reads naturally per sample (a per-second limit of 0.2 would be 0.02 per sample, far
stricter than anything its traces show).

``step`` returns ``(Zf, dZf, decision)`` under either rule (the replay stores them as
``pred_zf`` and ``pred_dzf`` beside ``pred_z``); only the level the bands test differs.

No decision is made during a warm-up: samples 0 .. warmup_samples-1 (the original lab code acted
only after sample 70, i.e. 7 s at 10 Hz; the first possible decision is at sample index 70). The
first decision is latched with its sample index and time; later samples still report Zd(i).

A NaN Z (the predictor has no skin yet) is not fed to the filter: the sample index advances, the
step returns NaNs and no decision, and Z(0) above means the first finite Z.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from teachtool.types import DEFAULT_RATE_HZ

#: Filter taps of equation 5 as printed, newest first (sum 0.86875).
PAPER_TAPS: tuple[float, ...] = (0.5, 0.25, 0.025, 0.03125, 0.03125, 0.03125)
#: The original lab code's taps on the derivative, newest first (sum 1).
LAB_TAPS: tuple[float, ...] = (0.5, 0.25, 0.125, 0.0625, 0.03125, 0.03125)
#: The decision rules (see the module docstring).
RULES: tuple[str, ...] = ("lab", "paper", "threshold")
#: The rule used when none is named (see the module docstring for why).
DEFAULT_RULE = "threshold"

FAILURE = 1
SUCCESS = 0


@dataclass
class DecisionConfig:
    """Settings of the decision filter."""

    rule: str = DEFAULT_RULE
    """``"threshold"`` (the default: Z > ``threshold`` at the first sample after the warm-up),
    ``"lab"`` (the original lab code's rule) or ``"paper"`` (equation 5 as printed)."""

    taps: tuple[float, ...] | None = None
    """FIR coefficients a_0..a_n, newest first; None: the rule's own (LAB_TAPS, PAPER_TAPS)."""

    failure_level: float = 1.0
    """Class value of a failure (Z target in training)."""

    success_level: float = 0.0
    """Class value of a success."""

    band: float = 0.2
    """Zf must be strictly within +-band of a class value (paper: 0.2)."""

    slope_band: float = 0.2
    """|dZf| per sample must be strictly below this (paper: 0.2)."""

    threshold: float = 0.5
    """The ``"threshold"`` rule's level: failure when Z > threshold (the band rules ignore it)."""

    warmup_samples: int = 70
    """No decision before this sample index (original lab code: 70 samples = 7 s at 10 Hz)."""

    rate_hz: float = DEFAULT_RATE_HZ
    """Samples per second, for the decision time when ``step`` is given no timestamp."""


@dataclass(frozen=True)
class Decision:
    """A latched decision: ``value`` 1 failure / 0 success, at sample ``index`` (0-based) and time
    ``t_s`` seconds, with the filtered output and slope when it was made."""

    value: int
    index: int
    t_s: float
    zf: float
    dzf: float

    @property
    def failure(self) -> bool:
        return self.value == FAILURE


class DecisionFilter:
    """Streaming equations 5-6. ``step(z)`` once per sample, in order; ``reset()`` per trial.

    ``DecisionFilter(config)`` or ``DecisionFilter(warmup_samples=50, ...)``: keyword arguments
    override fields of ``config`` (default ``DecisionConfig()``)."""

    def __init__(self, config: DecisionConfig | None = None, **overrides):
        self.config = replace(config or DecisionConfig(), **overrides)
        if self.config.rule not in RULES:
            raise ValueError(f"decision rule {self.config.rule!r}: expected one of "
                             f"{', '.join(RULES)}")
        taps = self.config.taps
        if taps is None:
            # The threshold rule tests Z itself; the lab's taps still give the Zf and dZf that
            # the replay stores beside it.
            taps = PAPER_TAPS if self.config.rule == "paper" else LAB_TAPS
        self._taps = np.asarray(taps, dtype=np.float64)
        self._threshold = self.config.rule == "threshold"
        self.reset()

    def reset(self) -> None:
        self._hist = np.zeros(len(self._taps))  # newest first
        self._started = False
        self._prev_zf = 0.0
        self.index = -1
        self.decision: Decision | None = None

    def classify(self, zf: float, dzf: float) -> int | None:
        """Equation 6 for one sample, ignoring the warm-up: ``zf`` is the level the bands test
        (Z under the lab's rule and the threshold rule)."""
        c = self.config
        if self._threshold:
            return FAILURE if zf > c.threshold else SUCCESS
        if not abs(dzf) < c.slope_band:
            return None
        if abs(zf - c.failure_level) < c.band:
            return FAILURE
        if abs(zf - c.success_level) < c.band:
            return SUCCESS
        return None

    def step(self, z: float, t_s: float | None = None) -> tuple[float, float, int | None]:
        """Feed the next Z; returns ``(zf, dzf, decision)`` for this sample, decision being
        1, 0 or None (warm-up, not steady, or between classes). Zf is Z filtered with the
        rule's taps, dZf its change since the previous sample; the bands test Zf under the
        paper's rule and Z itself under the lab's; the threshold rule tests Z."""
        self.index += 1
        z = float(z)
        if not np.isfinite(z):
            return float("nan"), float("nan"), None
        if not self._started:
            self._hist[:] = z
            self._started = True
            zf = float(self._taps @ self._hist)
            self._prev_zf = zf
        else:
            self._hist[1:] = self._hist[:-1]
            self._hist[0] = z
            zf = float(self._taps @ self._hist)
        dzf = zf - self._prev_zf
        self._prev_zf = zf
        level = zf if self.config.rule == "paper" else z
        d = self.classify(level, dzf) if self.index >= self.config.warmup_samples else None
        if d is not None and self.decision is None:
            t = float(t_s) if t_s is not None else self.index / self.config.rate_hz
            self.decision = Decision(d, self.index, t, zf, dzf)
        return zf, dzf, d


def filter_series(z: np.ndarray, config: DecisionConfig | None = None,
                  t_s: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Decision | None]:
    """The decision rule over a whole trace: returns (zf, dzf, zd, first decision) as
    ``DecisionFilter.step`` gives them; zd is NaN where there is no decision. Same results as
    stepping a ``DecisionFilter``."""
    f = DecisionFilter(config)
    z = np.asarray(z, dtype=np.float64)
    zf = np.empty_like(z)
    dzf = np.empty_like(z)
    zd = np.full_like(z, np.nan)
    for i, v in enumerate(z):
        a, b, d = f.step(v, None if t_s is None else float(t_s[i]))
        zf[i], dzf[i] = a, b
        if d is not None:
            zd[i] = d
    return zf, dzf, zd, f.decision
