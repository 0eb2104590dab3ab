"""Recovery policy: the shift added to the rest of a replayed trajectory once failure is decided.

The paper's heuristic (and the original lab code): when the predictor is certain of failure, add
a planar shift to the wrist that relieves the sphere trapped under the index finger and rolls it
into the thumb; apply it at once or ramp it in over a few samples (−5 mm x and +1 mm y per step,
up to 4 steps in the original) and ramp it out before the release so the hand still meets the
dowel where it was taught. Direction, size and ramps are configurable and bounded.

Core module: numpy and the safety limits only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachtool.rig.safety import DEFAULT_LIMITS


@dataclass
class RecoveryConfig:
    """How the recovery shift is shaped.

    step_m: shift added per ramp-in step, base frame (x, y, z) in metres. The original lab code
        used (−0.005, +0.001, 0) in its robot's base frame. The default, +10 mm x in one step
        (towards the fingertips: it brings the thumb to the sphere and moves the index beyond
        its top, so the trapped sphere rolls back into the thumb), is the size the twin's
        recovery oracle found to rescue most index traps (BENCHMARKS.md, "Twin outcomes": 10 mm
        rescued 21 of 32 from 7.0 s where 8 mm rescued 18), applied at once: the sooner the
        index is relieved, the more traps roll into the thumb and the fewer freed spheres are
        pushed out of the recess. The alternating experiment on the twin since 2026-12-24
        (evening), the same draws with one step and with the 4 × 2.5 mm ramp that shipped
        before: gated 198 against 177 of 250, blind 178 against 166 (seeds 611, 612; four fresh
        seeds in BENCHMARKS.md, "The recovery shift in one step, adopted"). The lab's step
        (5 mm per 0.1 s sample) asks the arm for 0.05 m/s on top of the trajectory; this one
        for 0.1 m/s, and about 1 m/s² for one sample, inside the default limits (0.5 m/s,
        3 m/s²); every trial's plan is checked with the shift before it moves.
    steps: number of ramp-in samples (the full shift is ``steps * step_m``).
    ramp_out_s: seconds over which the shift returns to zero, ending at the release sample.
    max_shift_m: bound on the norm of the full shift; a config beyond it is refused (default:
        the safety limits' ``max_recovery_shift_m``; a replay also checks it against the rig's
        own limits before the trial moves).
    latest_decision_s: a failure decided after this time (s since trial start) does not trigger
        recovery: it is too late to help (paper: no recovery succeeded after ~8.1 s). On the
        twin since 2026-12-24 (evening) the tuning replay's oracle rescues 35 / 39 / 27 / 19 of
        60 index traps with the shift from 7.0 / 7.5 / 8.0 / 8.5 s, and half the traps are
        ejected by 8.46 s (``twin_windows.py --n 120 --start 2200 --times 7.0,7.5,8.0,8.5
        --shift-mm 10,0``); 9.0 s lets the late decisions still try. None: no limit.
        ``teachtool trials --recover-latest-s``.
    """

    step_m: tuple[float, float, float] = (0.010, 0.0, 0.0)
    steps: int = 1
    ramp_out_s: float = 0.4
    max_shift_m: float = DEFAULT_LIMITS.max_recovery_shift_m
    latest_decision_s: float | None = 9.0

    @classmethod
    def from_user(cls, step_mm=None, steps: int | None = None,
                  ramp_out_s: float | None = None,
                  latest_decision_s: float | None = None) -> "RecoveryConfig":
        """The shift a person asked for (``teachtool trials --recover-step-mm/--recover-steps/
        --recover-ramp-out-s/--recover-latest-s``, the Replay screen's fields), each value
        already range-checked, None for the default; ``step_mm`` 2 or 3 values (z 0 when left
        out). Validated: a shift beyond the safety bound is refused here."""
        cfg = cls()
        if step_mm:
            vals = [float(v) / 1000.0 for v in step_mm]
            cfg.step_m = tuple(vals + [0.0] * (3 - len(vals)))
        if steps is not None:
            cfg.steps = int(steps)
        if ramp_out_s is not None:
            cfg.ramp_out_s = float(ramp_out_s)
        if latest_decision_s is not None:
            cfg.latest_decision_s = float(latest_decision_s)
        cfg.validate()
        return cfg

    def validate(self) -> None:
        from teachtool.errors import UserError

        if self.steps < 1 or self.steps > 50:
            raise UserError(f"recovery steps must be 1..50, got {self.steps}")
        full = np.linalg.norm(np.asarray(self.step_m) * self.steps)
        if full > self.max_shift_m + 1e-12:
            raise UserError(
                f"recovery shift {full * 1000:.1f} mm exceeds the bound "
                f"{self.max_shift_m * 1000:.1f} mm (step "
                f"{','.join(f'{v * 1000:g}' for v in self.step_m)} mm × {self.steps})"
            )
        if self.ramp_out_s < 0:
            raise UserError("recovery ramp_out_s must be ≥ 0")

    @property
    def full_shift_m(self) -> np.ndarray:
        return np.asarray(self.step_m, dtype=float) * self.steps


def recovery_profile(cfg: RecoveryConfig, decided_sample: int, release_sample: int,
                     n_samples: int, rate_hz: float) -> np.ndarray:
    """The recovery shift for every sample of a trial, (n_samples, 6) (x, y, z m; no rotation).

    Ramps in linearly over ``cfg.steps`` samples starting the sample after ``decided_sample``,
    holds, and ramps out over ``cfg.ramp_out_s`` so it is zero at ``release_sample``. If the
    decision comes too close to the release for a full ramp, the ramp-out starts where the ramp-in
    ends and the peak is whatever was reached: the shift is never applied at the release."""
    out = np.zeros((n_samples, 6))
    out[:, :3] = _ramps(cfg, np.array([int(decided_sample)]), release_sample, n_samples,
                        rate_hz)[0]
    return out


def _ramps(cfg: RecoveryConfig, decided: np.ndarray, release_sample: int, n_samples: int,
           rate_hz: float) -> np.ndarray:
    """The shift profiles (x, y, z m) of decisions at the samples ``decided``, (D, n_samples,
    3): the one definition of the ramp that ``recovery_profile`` (one decision, live) and
    ``recovery_envelope`` (every decision, before the trial) share."""
    full = cfg.full_shift_m
    n_out = max(int(round(cfg.ramp_out_s * rate_hz)), 1)
    out_start = release_sample - n_out
    i = np.arange(n_samples)[None, :]
    start = decided[:, None] + 1
    frac_in = np.minimum((i - start + 1) / cfg.steps, 1.0)
    frac_out = np.where(i < out_start, 1.0, np.maximum((release_sample - i) / n_out, 0.0))
    frac = np.minimum(frac_in, frac_out)
    frac[(i < start) | (i >= release_sample) | (start >= release_sample)] = 0.0
    return frac[:, :, None] * full[None, None, :]


def recovery_envelope(cfg: RecoveryConfig, release_sample: int, n_samples: int,
                      rate_hz: float) -> np.ndarray:
    """Every shift profile a live recovery can apply to a trial, (D, n_samples, 3) (x, y, z m):
    one per sample the failure may be decided at (``recovery_profile``), whatever the
    prediction, the decision filter and ``latest_decision_s`` end up doing (a superset: the
    envelope is known before the trial starts, so the plan can be checked with it). Empty
    (0, n_samples, 3) when no decision can still ramp in before the release."""
    decided = np.arange(0, max(int(release_sample) - 1, 0))
    if not len(decided):
        return np.zeros((0, n_samples, 3))
    return _ramps(cfg, decided, release_sample, n_samples, rate_hz)
