"""experiment.TrialRunner, the one trial loop: every check of the rig's limits before the first
motion of every trial (perturbation, recovery shift, the planned poses), one bound per quantity,
and the stop event. On the kinematic fake rig (no physics)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from teachtool.experiment import BatchConfig, TrialEvents, TrialRunner, trial_specs
from teachtool.recovery import RecoveryConfig
from teachtool.replay import plan_inputs_from_session
from teachtool.rig.base import SafetyLimitError
from teachtool.rig.safety import DEFAULT_LIMITS, SafetyLimits

from fakes import OUTCOMES, ReplayFakeRig, make_session


@pytest.fixture
def session(tmp_path):
    return make_session(tmp_path / "sessions")


def runner_for(session, limits=None, **cfg_kw):
    rig = ReplayFakeRig()
    if limits is not None:
        rig.arm.limits = limits
    cfg = BatchConfig(plan_inputs=plan_inputs_from_session(session), **cfg_kw)
    return TrialRunner(cfg, rig_factory=lambda: rig), rig


def test_a_batch_within_the_limits_runs_and_releases_its_rig(session):
    runner, rig = runner_for(session)
    ticks = []
    try:
        summary = runner.run(session, trial_specs(2, 0, 0.005, "open-loop"),
                             events=TrialEvents(tick=lambda i, s, e: ticks.append(i)))
    finally:
        runner.close()
    assert summary.n_done == 2 and session.trial_indices() == [0, 1]
    n = len(runner.plan(trial_specs(1, 0, 0.0, "open-loop")[0]))
    assert len(ticks) == 2 * n and rig.disconnected_count == 1


@pytest.mark.parametrize("limits, mode, match", [
    (SafetyLimits(max_perturbation_m=0.002), "open-loop", "max_perturbation_m"),
    (SafetyLimits(max_recovery_shift_m=0.004), "recover", "max_recovery_shift_m"),
    (SafetyLimits(workspace_max_m=(0.8, 0.8, 0.15)), "open-loop", "workspace limit: z"),
    (SafetyLimits(max_speed_m_s=0.01), "open-loop", "max_speed_m_s"),
])
def test_every_limit_is_checked_before_the_first_motion(session, limits, mode, match):
    runner, rig = runner_for(session, limits, model_path="m.pt" if mode != "open-loop" else None)
    specs = trial_specs(3, 0, 0.005, mode)
    with pytest.raises(SafetyLimitError, match=f"refused before any motion: {match}"):
        runner.run(session, specs)
    runner.close()
    assert rig.arm.servos == 0 and rig.trials == 0 and rig.connected_count == 0
    assert session.trial_indices() == []


def test_one_bound_per_quantity_comes_from_the_safety_limits():
    assert RecoveryConfig().max_shift_m == DEFAULT_LIMITS.max_recovery_shift_m
    import inspect

    from teachtool.replay import run_trial

    assert inspect.signature(run_trial).parameters["max_shift_m"].default is None


def test_the_stop_event_keeps_the_trial_in_progress_as_aborted(session):
    runner, rig = runner_for(session)
    stop = threading.Event()

    def tick(i, sample, extra):
        if i == 5:
            stop.set()

    summary = runner.run(session, trial_specs(3, 0, 0.005, "open-loop"), stop_event=stop,
                         events=TrialEvents(tick=tick, stop_note=lambda: "stopped: test"))
    runner.close()
    assert summary.interrupted and summary.n_done == 0
    t = session.load_trial(0)
    assert t.meta["status"] == "aborted" and "stopped: test" in str(t.meta)
    assert np.isfinite(t.recording.pose).all() and len(t.recording) == 6


def test_fake_rig_plays_back_a_seeded_trial():
    a, b = ReplayFakeRig(), ReplayFakeRig()
    for r in (a, b):
        r.connect()
        r.prepare_trial(7)
        r.clock.sleep_until(3.0)
    fa, fb = a.skin.read_frames(), b.skin.read_frames()
    assert len(fa) == 1 and np.array_equal(fa[0].counts, fb[0].counts)
    assert a.judge()[0] == OUTCOMES[7 % len(OUTCOMES)]
