"""The live replay hook: stream every sample into a predictor, filter its output, decide, and
(in intervention trials) apply the recovery shift when failure is decided early enough.

The predictor is any object with ``reset()`` and ``step(skin_counts (32,)) -> float`` (the LSTM
in ``teachtool.predict.stream`` is one; it is passed in so this module never imports torch).

Core module: numpy only.
"""

from __future__ import annotations

import numpy as np

from teachtool.recovery import RecoveryConfig, recovery_profile
from teachtool.replay import ReplayPlan


class LiveHook:
    """Predict every sample; decide with the decision filter (``predict.decision``, whichever
    rule it was made with); recover if allowed.

    intervene: False for baseline trials (predict, never act), True for intervention trials.
    blind_at_s: the blind control group: apply the recovery at this trajectory time (s) whatever
        the prediction (the predictor still runs and its decision is stored, but never acts).
    """

    #: Stored per sample: the network output Z, the filtered Zf and its per-sample derivative,
    #: and the decision (−1 none yet, 0 success, 1 failure). "pred_" keeps them apart from the
    #: pose column z.
    extra_columns = ("pred_z", "pred_zf", "pred_dzf", "decision")

    def __init__(self, predictor, decision_filter, recovery: RecoveryConfig | None = None,
                 intervene: bool = False, blind_at_s: float | None = None) -> None:
        if intervene and blind_at_s is not None:
            raise ValueError("a trial is either gated (intervene) or blind, not both")
        self.predictor = predictor
        self.blind_at_s = blind_at_s
        self.filter = decision_filter
        self.recovery = recovery or RecoveryConfig()
        self.intervene = intervene
        self._plan: ReplayPlan | None = None
        self._profile: np.ndarray | None = None
        self._decision: dict | None = None
        self._recovery_meta: dict = {"fired": False}

    def start(self, plan: ReplayPlan) -> None:
        self._plan = plan
        self.predictor.reset()
        self.filter.reset()
        self._profile = None
        self._decision = None
        self._recovery_meta = {"fired": False}

    def step(self, i: int, sample) -> tuple[np.ndarray | None, dict[str, float]]:
        z = float(self.predictor.step(sample.skin))
        zf, dzf, decision = self.filter.step(z)
        if decision is not None and self._decision is None:
            self._decision = {"value": int(decision), "sample": int(i), "t_s": float(sample.t_s)}
            if decision == 1 and self.intervene:
                self._maybe_recover(i, sample.t_s)
        if (self.blind_at_s is not None and self._profile is None
                and not self._recovery_meta.get("why_not")
                and sample.t_s >= self.blind_at_s - 1e-9):
            self._maybe_recover(i, sample.t_s, blind=True)
        shift = None
        if self._profile is not None and i + 1 < len(self._profile):
            shift = self._profile[i + 1]
        extra = {"pred_z": z, "pred_zf": float(zf), "pred_dzf": float(dzf),
                 "decision": float(-1 if decision is None else decision)}
        return shift, extra

    def _maybe_recover(self, i: int, t_s: float, blind: bool = False) -> None:
        plan = self._plan
        late = self.recovery.latest_decision_s
        if not blind and late is not None and t_s > late:
            self._recovery_meta = {"fired": False, "why_not": f"decided at {t_s:.1f} s > {late} s"}
            return
        if i + 1 >= plan.release_sample:
            self._recovery_meta = {"fired": False, "why_not": "decided after the release began"}
            return
        self._profile = recovery_profile(self.recovery, i, plan.release_sample, len(plan),
                                         plan.rate_hz)
        peak = self._profile[:, :3][np.argmax(np.linalg.norm(self._profile[:, :3], axis=1))]
        self._recovery_meta = {"fired": True, "at_sample": int(i), "t_s": float(t_s),
                               "peak_shift_m": [float(v) for v in peak], "blind": blind}

    def finish(self) -> dict:
        return {
            "intervene": self.intervene,
            **({} if self.blind_at_s is None else {"blind_at_s": float(self.blind_at_s)}),
            "decision": self._decision or {"value": -1},
            "recovery": self._recovery_meta,
        }
