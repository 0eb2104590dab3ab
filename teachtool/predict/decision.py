"""The decision filter (paper "Error recovery", equations 5-6): turns the predictor's raw output Z,
one value per sample, into a decision "failure" (1) or "success" (0) once the filtered output is
steady near a class. numpy only — must NOT import torch (the replay loop imports it directly).

Equation 5, a six-tap FIR filter over the last six outputs:

    Zf(i) = sum_{j=0..5} a_j Z(i - j),   a = [0.5, 0.25, 0.025, 0.03125, 0.03125, 0.03125]

Samples before the first one are taken equal to the first (Z(-1) = Z(-2) = ... = Z(0)), so the
filter starts settled instead of ramping up from zero. Note the taps sum to 0.86875, not 1, as
printed in the paper: a steady Z = 1 gives Zf = 0.869, still inside the failure band 0.8..1.2, a
steady Z = 0 gives 0. (The paper calls it "a first order digital filter with transfer function
coefficients a"; equation 5 writes it as this FIR sum, and this module follows equation 5.)

The derivative is per sample: dZf(i) = Zf(i) - Zf(i - 1), with dZf(0) = 0. At the recorder's 10 Hz
that is 0.1 s per step; the paper's "derivative within 0.2 of 0" reads naturally per sample (a
per-second limit of 0.2 would be 0.02 per sample, far stricter than anything its traces show).

Equation 6, with the bands configurable:

    Zd(i) = 1  if 0.8 < Zf(i) < 1.2 and -0.2 < dZf(i) < 0.2     (failure)
    Zd(i) = 0  if -0.2 < Zf(i) < 0.2 and -0.2 < dZf(i) < 0.2    (success)
    none otherwise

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

#: Filter taps of equation 5, newest first.
PAPER_TAPS: tuple[float, ...] = (0.5, 0.25, 0.025, 0.03125, 0.03125, 0.03125)

FAILURE = 1
SUCCESS = 0


@dataclass
class DecisionConfig:
    """Settings of the decision filter."""

    taps: tuple[float, ...] = PAPER_TAPS
    """FIR coefficients a_0..a_n of equation 5, applied newest first."""

    failure_level: float = 1.0
    """Class value of a failure (Z target in training)."""

    success_level: float = 0.0
    """Class value of a success."""

    band: float = 0.2
    """Zf must be strictly within +-band of a class value (paper: 0.2)."""

    slope_band: float = 0.2
    """|dZf| per sample must be strictly below this (paper: 0.2)."""

    warmup_samples: int = 70
    """No decision before this sample index (original lab code: 70 samples = 7 s at 10 Hz)."""

    rate_hz: float = DEFAULT_RATE_HZ
    """Samples per second, for the decision time when ``step`` is given no timestamp."""


@dataclass(frozen=True)
class Decision:
    """A latched decision: ``value`` 1 failure / 0 success, at sample ``index`` (0-based) and time
    ``t_s`` seconds, with the filtered output and slope that triggered it."""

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
        self._taps = np.asarray(self.config.taps, dtype=np.float64)
        self.reset()

    def reset(self) -> None:
        self._hist = np.zeros(len(self._taps))  # newest first
        self._started = False
        self._prev_zf = 0.0
        self.index = -1
        self.decision: Decision | None = None

    def classify(self, zf: float, dzf: float) -> int | None:
        """Equation 6 for one sample, ignoring the warm-up."""
        c = self.config
        if not abs(dzf) < c.slope_band:
            return None
        if abs(zf - c.failure_level) < c.band:
            return FAILURE
        if abs(zf - c.success_level) < c.band:
            return SUCCESS
        return None

    def step(self, z: float, t_s: float | None = None) -> tuple[float, float, int | None]:
        """Feed the next Z; returns ``(zf, dzf, decision)`` for this sample, decision being
        1, 0 or None (warm-up, not steady, or between classes)."""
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
        d = self.classify(zf, dzf) if self.index >= self.config.warmup_samples else None
        if d is not None and self.decision is None:
            t = float(t_s) if t_s is not None else self.index / self.config.rate_hz
            self.decision = Decision(d, self.index, t, zf, dzf)
        return zf, dzf, d


def filter_series(z: np.ndarray, config: DecisionConfig | None = None,
                  t_s: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Decision | None]:
    """Equations 5-6 over a whole trace: returns (zf, dzf, zd, first decision); zd is NaN where
    there is no decision. Same results as stepping a ``DecisionFilter``."""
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
