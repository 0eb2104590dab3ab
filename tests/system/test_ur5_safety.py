"""Safety limits: loading, refusal messages, rotation arithmetic, eased moves; and UR5Arm's
approach moves staying inside them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtde_standin import HOME_POSE, FakeController
from teachtool.errors import FileFormatError
from teachtool.rig.base import SafetyLimitError, WallClock
from teachtool.rig.safety import (MotionGuard, SafetyLimits, eased_steps, interpolate_pose,
                                  rotation_angle_between)
from teachtool.rig.ur5 import UR5Arm


def test_defaults_are_documented_and_positive():
    lim = SafetyLimits()
    assert lim.max_speed_m_s == 0.5 and lim.max_perturbation_m == 0.010
    assert lim.workspace_min_m[2] == 0.05
    d = lim.to_dict()
    assert SafetyLimits.from_dict(d) == lim


def test_toml_unknown_key_and_bad_values_name_the_file(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text("[safety]\nmax_sped_m_s = 0.2\n")
    with pytest.raises(FileFormatError, match=r"rig.toml \[safety\].*unknown safety limit.*"
                                              r"max_sped_m_s"):
        SafetyLimits.from_toml(f)
    f.write_text("[safety]\nmax_speed_m_s = -1\n")
    with pytest.raises(FileFormatError, match="max_speed_m_s must be a positive number"):
        SafetyLimits.from_toml(f)
    f.write_text("[safety]\nworkspace_min_m = [0, 0, 0.5]\nworkspace_max_m = [1, 1, 0.4]\n")
    with pytest.raises(FileFormatError, match="workspace z"):
        SafetyLimits.from_toml(f)
    f.write_text("[other]\n")
    assert SafetyLimits.from_toml(f) == SafetyLimits()
    f.write_text("not toml = = 1")
    with pytest.raises(FileFormatError, match="TOML syntax error"):
        SafetyLimits.from_toml(f)


def test_perturbation_and_recovery_shift_refused_with_values():
    lim = SafetyLimits()
    assert lim.check_perturbation(0.005) == 0.005
    with pytest.raises(SafetyLimitError, match=r"max_perturbation_m.*12\.00 mm exceeds 10\.00"):
        lim.check_perturbation(0.012)
    assert lim.check_recovery_shift([0.01, 0.01, 0]) == pytest.approx(math.sqrt(2) * 0.01)
    with pytest.raises(SafetyLimitError, match=r"max_recovery_shift_m.*25\.00 mm"):
        lim.check_recovery_shift([0.0, 0.025, 0.0])


def test_rotation_angle_across_the_pi_flip():
    # UR flips the rotation vector near pi: these two are 0.02 rad apart, not ~2 pi.
    a = np.array([0.0, 0.0, math.pi - 0.01])
    b = np.array([0.0, 0.0, -(math.pi - 0.01)])
    assert rotation_angle_between(a, b) == pytest.approx(0.02, abs=1e-9)
    assert rotation_angle_between(a, a) == pytest.approx(0.0, abs=1e-7)


def test_rotation_vector_roundtrip_near_pi():
    from teachtool.rig.safety import _matrix_to_rotvec, _rotvec_to_matrix

    rng = np.random.default_rng(0)
    for i in range(500):
        k = rng.normal(size=3)
        k /= np.linalg.norm(k)
        th = math.pi - 10 ** rng.uniform(-9, -0.3) if i % 2 else rng.uniform(0, math.pi)
        r = _rotvec_to_matrix(k * th)
        np.testing.assert_allclose(_rotvec_to_matrix(_matrix_to_rotvec(r)), r, atol=1e-12)


def test_guard_speed_is_from_the_previous_target_and_refusal_keeps_reference():
    g = MotionGuard(SafetyLimits(max_speed_m_s=0.1, max_accel_m_s2=100))
    p0 = np.array(HOME_POSE)
    g.reset(p0)
    p1 = p0.copy()
    p1[1] += 0.009
    g.check(p1, 0.1)
    p2 = p1.copy()
    p2[1] += 0.02
    with pytest.raises(SafetyLimitError, match=r"0\.200 m/s"):
        g.check(p2, 0.1)
    np.testing.assert_allclose(g.reference, p1)


def test_interpolate_and_eased_steps():
    a = np.array(HOME_POSE)
    b = a.copy()
    b[:3] += [0.1, 0.0, -0.05]
    b[3:] = [1.0, 1.2, -2.5]
    np.testing.assert_allclose(interpolate_pose(a, b, 0.0), a, atol=1e-9)
    np.testing.assert_allclose(interpolate_pose(a, b, 1.0)[:3], b[:3])
    assert rotation_angle_between(interpolate_pose(a, b, 1.0)[3:], b[3:]) < 1e-9
    half = rotation_angle_between(a[3:], interpolate_pose(a, b, 0.5)[3:])
    assert half == pytest.approx(rotation_angle_between(a[3:], b[3:]) / 2, rel=1e-6)
    poses, times = eased_steps(a, b, 1.0, 0.02)
    assert len(poses) == 50 and times[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(poses[-1], b)
    g = MotionGuard(SafetyLimits())
    g.reset(a)
    last = 0.0
    for p, t in zip(poses, times):  # the eased move passes the default limits
        g.check(p, t - last)
        last = t


def test_long_approach_is_eased_and_passes_the_limits():
    ctrl = FakeController()
    start = np.array(HOME_POSE)
    goal = start.copy()
    goal[:3] += [0.15, -0.05, 0.05]
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001) as arm:
        # One waypoint 1 s away, as the replay's approach does: a single servoL would need
        # a jump to ~0.17 m/s in one step.
        arm.move_waypoints(goal[None, :], np.array([1.0]), WallClock())
    sent = ctrl.args_of("servoL")
    assert len(sent) == 50
    assert all(a[3] == pytest.approx(0.02) for a in sent)
    np.testing.assert_allclose(sent[-1][0], goal)
    assert not ctrl.violations


def test_plan_leaving_the_box_is_refused_before_moving():
    ctrl = FakeController()
    goal = np.array(HOME_POSE)
    goal[0] = 0.95
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001) as arm:
        with pytest.raises(SafetyLimitError, match=r"x = 0\.9500 m is outside"):
            arm.move_waypoints(goal[None, :], np.array([1.0]), WallClock())
    assert ctrl.args_of("servoL") == []


def test_ur5_options_from_toml(tmp_path):
    from teachtool.rig.ur5 import load_ur5_options

    f = tmp_path / "rig.toml"
    f.write_text("[ur5]\nstale_timeout_s = 0.2\ngain = 500\n[ur5.safety]\nmax_speed_m_s = 0.25\n")
    opts = load_ur5_options(f)
    assert opts["stale_timeout_s"] == 0.2 and opts["limits"].max_speed_m_s == 0.25
    arm = UR5Arm("192.0.2.10", interfaces=FakeController().interfaces(), **opts)
    assert arm.gain == 500 and arm.limits.max_speed_m_s == 0.25
    f.write_text("[ur5]\nstale_timeout = 0.2\n")
    with pytest.raises(FileFormatError, match="unknown option.*stale_timeout"):
        load_ur5_options(f)
    f.write_text("[ur5\n")  # read through the one TOML reader: its message, with the line
    with pytest.raises(FileFormatError, match="TOML syntax error"):
        load_ur5_options(f)


def test_factory_builds_ur5_on_the_rig_clock(monkeypatch):
    import teachtool.rig.ur5.sdk as ur5_sdk
    from teachtool.rig.factory import RigOptions, make_rig

    ctrl = FakeController()
    monkeypatch.setattr(ur5_sdk, "INTERFACES_FACTORY", ctrl.interfaces)
    rig = make_rig(arm="ur5:192.0.2.10", skin="serial:/dev/null-skin",
                   options=RigOptions(extra={"ur5": {"stale_timeout_s": 0.3}}))
    assert isinstance(rig.arm, UR5Arm) and rig.arm.stale_timeout_s == 0.3
    assert rig.arm._clock is rig.clock and rig.skin._clock is rig.clock
    assert rig.kind == "ur5:192.0.2.10+serial:/dev/null-skin"


def test_a_plan_refused_for_speed_or_time_sends_no_servol():
    """The whole plan is checked before the first command (issue 12): a 1 s eased approach over
    0.6 m (peak 0.94 m/s) sent 9 servoL commands before the step-by-step check refused it, and
    a plan whose times go backwards sent 25. Now: none, and one clear error."""
    ctrl = FakeController()
    start = np.array(HOME_POSE)
    far = start.copy()
    far[1] += 0.6
    near = start.copy()
    near[2] += 0.01
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001) as arm:
        with pytest.raises(SafetyLimitError, match=r"ur5:192\.0\.2\.10: plan refused before any "
                           r"motion: waypoint 0, sub-step \d+ of 50 .*max_speed_m_s limit"):
            arm.move_waypoints(far[None, :], np.array([1.0]), WallClock())
        poses = np.array([near, start, near, start])
        with pytest.raises(SafetyLimitError, match=r"plan refused before any motion: waypoint 3: "
                           r"time goes backwards \(0\.200 s is not after waypoint 2 at 0\.300 s"):
            arm.move_waypoints(poses, np.array([0.1, 0.2, 0.3, 0.2]), WallClock())
        with pytest.raises(SafetyLimitError, match=r"waypoint 1: time nan s is not a finite"):
            arm.move_waypoints(poses[:2], np.array([0.1, np.nan]), WallClock())
    assert ctrl.args_of("servoL") == [] and not ctrl.violations


def test_a_plan_refused_for_acceleration_sends_no_servol():
    ctrl = FakeController()
    start = np.array(HOME_POSE)
    # short segments (no easing) that jump from rest to 0.3 m/s in one 0.1 s step: 3 m/s^2 is
    # the limit, so refused at the first step, before anything is sent
    poses = np.array([start + [0.03 * k, 0, 0, 0, 0, 0] for k in range(1, 4)])
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001,
                limits=SafetyLimits(max_accel_m_s2=2.0)) as arm:
        with pytest.raises(SafetyLimitError, match=r"waypoint 0 \(t = 0\.100 s\): max_accel_m_s2"):
            arm.move_waypoints(poses, np.array([0.1, 0.2, 0.3]), WallClock())
    assert ctrl.args_of("servoL") == []


def test_servo_step_time_has_an_upper_bound():
    """``servo(pose, 1e6)`` passed the check and was sent; now max_servo_step_s refuses it."""
    ctrl = FakeController()
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001) as arm:
        for dur in (1e6, 0.3, float("inf")):
            with pytest.raises(SafetyLimitError, match=r"step duration .* s (exceeds 0\.250 s|"
                                                       r"is below)"):
                arm.servo(np.array(HOME_POSE), dur)
        arm.servo(np.array(HOME_POSE), 0.25)  # the bound itself is allowed
    assert [a[3] for a in ctrl.args_of("servoL")] == [0.25] and not ctrl.violations


def test_max_servo_step_s_is_a_documented_limit_read_from_the_config(tmp_path):
    assert SafetyLimits().max_servo_step_s == 0.25
    f = tmp_path / "rig.toml"
    f.write_text("[ur5.safety]\nmax_servo_step_s = 0.15\n")
    assert SafetyLimits.from_toml(f, "ur5.safety").max_servo_step_s == 0.15
    f.write_text("[ur5.safety]\nmax_servo_step_s = 0.001\n")
    with pytest.raises(FileFormatError, match="min_step_s 0.002 s must be below max_servo_step_s"):
        SafetyLimits.from_toml(f, "ur5.safety")
    from pathlib import Path

    readme = (Path(__file__).parents[2] / "README.md").read_text()
    assert "| `max_servo_step_s` | 0.25 |" in readme


def test_a_long_segment_is_split_below_a_lower_max_servo_step_s():
    """A segment between ``max_servo_step_s`` and ``max_step_s`` is eased in sub-steps rather
    than sent as one step the limit would refuse."""
    ctrl = FakeController()
    goal = np.array(HOME_POSE)
    goal[2] += 0.01
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001,
                limits=SafetyLimits(max_servo_step_s=0.1)) as arm:
        arm.move_waypoints(goal[None, :], np.array([0.2]), WallClock())
    sent = ctrl.args_of("servoL")
    assert len(sent) == 10 and all(a[3] == pytest.approx(0.02) for a in sent)


def test_the_plan_check_and_the_per_command_guard_agree():
    """One rule: a plan passes ``check_plan`` exactly when every command of it passes the
    ``MotionGuard`` one after the other, and both name the same limit (seeded random plans,
    near the limits)."""
    from teachtool.rig.safety import check_plan

    rng = np.random.default_rng(12)
    lim = SafetyLimits(max_speed_m_s=0.3, max_accel_m_s2=2.0, max_angular_speed_rad_s=1.0,
                       max_angular_accel_rad_s2=8.0)
    outcomes = set()
    for _ in range(200):
        k = int(rng.integers(1, 8))
        start = np.array(HOME_POSE)
        steps = rng.normal(0, 0.012, (k, 6)) * [1, 1, 1, 4, 4, 4]
        poses = start + np.cumsum(steps, axis=0)
        durs = rng.choice([0.001, 0.02, 0.1, 0.1, 0.1, 0.3], size=k)
        try:
            check_plan(lim, start, poses, durs)
            plan_err = None
        except SafetyLimitError as e:
            plan_err = str(e).split(": ", 1)[1]
        g = MotionGuard(lim)
        g.reset(start)
        guard_err = None
        for p, d in zip(poses, durs):
            try:
                g.check(p, d)
            except SafetyLimitError as e:
                guard_err = str(e)
                break
        assert plan_err == guard_err
        outcomes.add(None if plan_err is None else plan_err.split(" ")[0])
    assert None in outcomes and len(outcomes) >= 4  # the cases cover passes and several limits


def test_the_recovery_envelope_is_checked_for_speed_too():
    from teachtool.rig.safety import check_plan

    start = np.array(HOME_POSE)
    poses = start + np.outer(np.arange(1, 11), [0.02, 0, 0, 0, 0, 0])  # 0.2 m/s in x
    durs = np.full(10, 0.1)
    ramp = np.zeros((2, 10, 3))
    ramp[1, 3:, 0] = np.minimum(np.arange(1, 8), 3) * 0.012  # +0.12 m/s for 3 steps
    lim = SafetyLimits(max_speed_m_s=0.3, max_accel_m_s2=10.0)
    check_plan(lim, start, poses, durs)  # as planned: fine
    with pytest.raises(SafetyLimitError, match=r"step 3 with shift 1: max_speed_m_s limit: "
                                               r"command needs 0\.320 m/s"):
        check_plan(lim, start, poses, durs, offsets=ramp, offset_name=lambda d: f"with shift {d}")


def test_a_waypoint_a_million_seconds_away_is_refused_before_it_is_planned():
    """``move_waypoints`` eases a long segment in 20 ms sub-steps: a waypoint at 1e6 s would be
    5e7 commands, built for minutes before anything happened. ``max_segment_s`` refuses it
    first, naming the waypoint; a segment at the bound is still eased and sent."""
    ctrl = FakeController()
    goal = np.array(HOME_POSE)
    goal[2] += 0.01
    with UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), poll_s=0.001,
                limits=SafetyLimits(max_segment_s=2.0)) as arm:
        with pytest.raises(SafetyLimitError, match=r"plan refused before any motion: waypoint 1: "
                           r"max_segment_s limit: 1000000\.000 s after the previous waypoint "
                           r"exceeds 2\.0 s"):
            arm.move_waypoints(np.array([goal, goal]), np.array([0.5, 1e6 + 0.5]), WallClock())
        assert ctrl.args_of("servoL") == []
        arm.move_waypoints(goal[None, :], np.array([2.0]), WallClock())
    assert len(ctrl.args_of("servoL")) == 100 and not ctrl.violations
    assert SafetyLimits().max_segment_s == 60.0
