"""experiment.TrialRunner, the one trial loop: every check of the rig's limits before the first
motion of every trial (perturbation, recovery shift, the planned poses), one bound per quantity,
and the stop event. On the kinematic fake rig (no physics)."""

from __future__ import annotations

import re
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
    (SafetyLimits(max_speed_m_s=0.01), "open-loop", r"sample 1 .*max_speed_m_s"),
    # the demonstration's first step asks for ~0.17 m/s^2
    (SafetyLimits(max_accel_m_s2=0.1), "open-loop", r"sample 1 .*max_accel_m_s2"),
    # every 0.1 s step is beyond a 0.05 s bound
    (SafetyLimits(max_servo_step_s=0.05, min_step_s=0.001), "open-loop",
     r"sample 1 .*max_servo_step_s limit: step duration 0\.100 s exceeds 0\.050 s"),
    # the plan fits, but a recovery shift decided early would leave the box (the envelope)
    (SafetyLimits(workspace_max_m=(0.8, 0.8, 0.201)), "recover",
     r"with the recovery shift decided at sample 0: workspace limit: z"),
    (SafetyLimits(workspace_max_m=(0.8, 0.8, 0.201)), "alternate-blind",
     r"trial 1 .*with the recovery shift decided at sample 0"),
])
def test_every_limit_is_checked_before_the_first_motion(session, limits, mode, match):
    runner, rig = runner_for(session, limits, model_path="m.pt" if mode != "open-loop" else None,
                             recovery=RecoveryConfig(step_m=(0.0, 0.0, 0.002), steps=4))
    specs = trial_specs(3, 0, 0.005, mode)
    with pytest.raises(SafetyLimitError) as err:
        runner.run(session, specs)
    assert "refused before any motion: " in str(err.value)
    assert re.search(match, str(err.value)), str(err.value)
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


def test_a_gap_in_the_demonstration_is_refused_naming_its_sample(tmp_path):
    """A demonstration that lost samples (t jumps 0.6 s at sample 50) would ask for one 0.6 s
    servo step: the trial is refused before anything moves, naming the demo.csv sample."""
    from fakes import DEMO_N

    t = np.arange(DEMO_N) / 10.0
    t[50:] += 0.5
    session = make_session(tmp_path / "sessions", t_s=t)
    runner, rig = runner_for(session)
    with pytest.raises(SafetyLimitError, match=r"trial 0 refused before any motion: sample 50 "
                       r"\(t = 5\.500 s, demo.csv sample 50\): max_servo_step_s limit: step "
                       r"duration 0\.600 s exceeds 0\.250 s: the demonstration's t has a gap"):
        runner.run(session, trial_specs(2, 0, 0.005, "open-loop"))
    runner.close()
    assert rig.arm.servos == 0 and rig.trials == 0 and session.trial_indices() == []


def test_a_step_below_min_step_s_and_times_that_go_back_are_refused(session):
    from teachtool.experiment import check_trial
    from teachtool.replay import make_plan

    runner, rig = runner_for(session)
    spec = trial_specs(1, 0, 0.0, "open-loop")[0]
    plan = make_plan(runner.cfg.plan_inputs, spec.perturbation)
    plan.times_s[10] = plan.times_s[9] + 0.001
    with pytest.raises(SafetyLimitError, match=r"sample 10 .*min_step_s limit"):
        check_trial(DEFAULT_LIMITS, runner.cfg, spec, plan)
    plan.times_s[10] = plan.times_s[9] - 0.05
    with pytest.raises(SafetyLimitError, match=r"sample 10 .*time goes backwards"):
        check_trial(DEFAULT_LIMITS, runner.cfg, spec, plan)
    assert rig.arm.servos == 0


def test_the_recovery_envelope_covers_every_decision(session):
    from teachtool.recovery import recovery_envelope, recovery_profile

    cfg = RecoveryConfig()
    env = recovery_envelope(cfg, release_sample=20, n_samples=30, rate_hz=10.0)
    assert env.shape == (19, 30, 3)  # decisions at samples 0..18 can still ramp in
    for d in (0, 7, 18):
        np.testing.assert_allclose(env[d], recovery_profile(cfg, d, 20, 30, 10.0)[:, :3])
    assert recovery_envelope(cfg, 1, 30, 10.0).shape == (0, 30, 3)


def test_the_default_shift_on_the_shipped_template_fits_the_arms_limits():
    """The default recovery (+10 mm in one 0.1 s sample) on the shipped template, every possible
    decision sample, passes the default limits of a UR5; an arm configured just slower than the
    step needs on top of the trajectory refuses it, by the envelope, not by the plan."""
    from pathlib import Path

    from teachtool.experiment import check_trial
    from teachtool.replay import make_plan
    from teachtool.session import Session

    sample = Session.open(Path(__file__).resolve().parents[2] / "sessions" / "sample")
    cfg = BatchConfig(plan_inputs=plan_inputs_from_session(sample), model_path="m.pt")
    assert cfg.recovery.steps == 1 and cfg.recovery.full_shift_m.tolist() == [0.01, 0.0, 0.0]
    for spec in trial_specs(6, 0, 0.005, "alternate-blind"):
        plan = make_plan(cfg.plan_inputs, spec.perturbation)
        check_trial(DEFAULT_LIMITS, cfg, spec, plan)
    spec = next(s for s in trial_specs(3, 0, 0.005, "alternate-blind") if s.group == "blind")
    plan = make_plan(cfg.plan_inputs, spec.perturbation)
    v_plan = float(np.max(np.linalg.norm(np.diff(plan.poses[:, :3], axis=0), axis=1)
                          / np.diff(plan.times_s)))
    slow = SafetyLimits(max_speed_m_s=v_plan + 0.05)  # the plan fits, +0.1 m/s does not
    with pytest.raises(SafetyLimitError, match=r"with the recovery shift decided at sample "
                       r"\d+: max_speed_m_s limit"):
        check_trial(slow, cfg, spec, plan)
    open_loop = trial_specs(1, 0, 0.005, "open-loop")[0]
    check_trial(slow, cfg, open_loop, make_plan(cfg.plan_inputs, open_loop.perturbation))


def test_the_base_arm_checks_a_whole_move_before_its_first_command():
    """``safety.CheckedMoves`` (the twin's move_waypoints, and the fakes'): long segments eased
    in sub-steps, and a plan beyond a limit refused before the first ``servo``."""
    rig = ReplayFakeRig()
    rig.connect()
    arm = rig.arm
    start = arm.latest_pose().pose
    goal = start.copy()
    goal[0] -= 0.1
    arm.move_waypoints(goal[None, :], np.array([1.0]), rig.clock)
    assert arm.servos == 50  # 20 ms eased sub-steps, none longer than max_servo_step_s
    np.testing.assert_allclose(arm.target, goal)
    far = start.copy()
    far[0] -= 0.6  # 0.6 m in 1 s, eased: peaks at 0.94 m/s
    for poses, times, match in ((far[None, :], [1.0],
                                 r"waypoint 0, sub-step \d+ of 50 .*max_speed_m_s"),
                                (np.array([goal, start]), [0.5, 0.3],
                                 r"waypoint 1: time goes backwards")):
        before = arm.servos
        with pytest.raises(SafetyLimitError, match=r"plan refused before any motion: " + match):
            arm.move_waypoints(poses, np.array(times), rig.clock)
        assert arm.servos == before


def test_trials_on_the_twin_record_the_twin_registration_they_used(session):
    """A registered session's trials on the twin keep, in trial.toml, the registration their
    plan was mapped through, marked assumed-not-measured as in session.toml; a re-registration
    later does not change them; a real arm's trials (no mapping) have none."""
    from teachtool import twin_registration as tr
    from teachtool.session import Session

    demo = session.load_demo()
    pose = np.asarray(demo.pose, dtype=float)
    reg = tr.estimate(pose, 5, pose[5], "test: the demo's own pose, an identity")
    session.meta[tr.META_KEY] = reg.to_meta()
    session.save_meta()
    session = Session.open(session.path)
    for on_twin in (True, False):
        cfg = BatchConfig(plan_inputs=plan_inputs_from_session(session, on_twin=on_twin))
        runner = TrialRunner(cfg, rig_factory=lambda: ReplayFakeRig())
        try:
            assert runner.run(session, trial_specs(1, 0, 0.0, "open-loop")).n_done == 1
        finally:
            runner.close()
    twin, real = (session.load_trial(i).meta for i in session.trial_indices())
    assert twin["twin_registration"]["at_sample"] == 5
    assert twin["twin_registration"]["how"].startswith("test:")
    assert "assumed, not measured" in twin["twin_registration"]["note"]
    assert twin["twin_registration"] == session.meta[tr.META_KEY]
    assert "twin_registration" not in real
    session.meta[tr.META_KEY] = tr.estimate(pose, 7, pose[7], "again").to_meta()
    session.save_meta()
    assert Session.open(session.path).load_trial(0).meta["twin_registration"]["at_sample"] == 5
