"""UR5Arm at the ur_rtde boundary, against the stand-in in ``rtde_standin.py``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from rtde_standin import HOME_POSE, FakeControl, FakeController
from teachtool.rig.base import RigError, RigFault, SafetyLimitError, WallClock
from teachtool.rig.safety import SafetyLimits
from teachtool.rig.ur5 import UR5Arm

TESTS = Path(__file__).resolve().parent


def make_arm(ctrl: FakeController | None = None, **kw) -> tuple[UR5Arm, FakeController]:
    ctrl = ctrl or FakeController()
    kw.setdefault("poll_s", 0.001)
    # Generous staleness for tests that are not about it: two shared CPU cores can starve the
    # device thread for longer than the 0.1 s default.
    kw.setdefault("stale_timeout_s", 2.0)
    return UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), **kw), ctrl


def wait_for(pred, timeout_s=3.0):
    """Poll ``pred`` until true (no timing assertion: the deadline only stops a hung test)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.002)
    return pred()


def raises_fault(arm) -> bool:
    try:
        arm.latest_pose()
    except RigFault:
        return True
    return False


# ---------------------------------------------------------------------- pose stream
def test_pose_is_read_on_device_thread_and_timestamps_advance():
    arm, ctrl = make_arm()
    with arm:
        r1 = arm.latest_pose()
        np.testing.assert_allclose(r1.pose, HOME_POSE)
        ts1 = arm.controller_timestamp_s
        assert wait_for(lambda: arm.controller_timestamp_s > ts1)
        r2 = arm.latest_pose()
        assert r2.t_s > r1.t_s
        assert wait_for(lambda: arm.rate_hz is not None)
        assert 0 < arm.rate_hz <= 126
    assert not arm.is_connected


def test_frozen_timestamp_is_stale_never_fresh():
    arm, ctrl = make_arm(stale_timeout_s=0.05)
    with arm:
        arm.latest_pose()
        ctrl.freeze_timestamp()
        frozen = ctrl.timestamp()
        assert wait_for(lambda: arm.controller_timestamp_s == frozen)
        ctrl.pose = [v + 0.01 for v in HOME_POSE]  # a changed pose under a frozen timestamp
        assert wait_for(lambda: raises_fault(arm))
        with pytest.raises(RigFault, match="stale"):
            arm.latest_pose()
        # The frozen controller's pose was never taken as a new reading.
        with arm._lock:
            np.testing.assert_allclose(arm._pose, HOME_POSE)


def test_lost_link_is_a_fault_and_reconnect_rebuilds_interfaces():
    arm, ctrl = make_arm()
    with arm:
        ctrl.disconnect()
        assert wait_for(lambda: raises_fault(arm))
        with pytest.raises(RigFault, match="lost the RTDE link"):
            arm.latest_pose()
        ctrl.linked = True
        n_init = ctrl.names().count("__init__")
        arm.reconnect()
        assert ctrl.names().count("__init__") == n_init + 3  # receive, control, io rebuilt
        assert arm.latest_pose() is not None
        assert arm.fault is None


def test_unreachable_controller_is_a_clear_fault():
    ctrl = FakeController()
    arm = UR5Arm("unreachable", interfaces=ctrl.interfaces())
    with pytest.raises(RigFault, match="cannot connect to the UR controller"):
        arm.connect()
    assert not arm.is_connected
    arm.disconnect()  # idempotent on a never-opened arm


def test_emergency_stop_is_reported():
    arm, ctrl = make_arm()
    with arm:
        ctrl.emergency_stop()
        assert wait_for(lambda: raises_fault(arm))
        with pytest.raises(RigFault, match="emergency stop"):
            arm.servo(np.array(HOME_POSE), 0.1)


# ---------------------------------------------------------------------- free drive exit paths
def test_free_drive_on_off_normal():
    arm, ctrl = make_arm()
    with arm:
        arm.start_free_drive()
        assert arm.free_drive_active and ctrl.teach
        arm.stop_free_drive()
        arm.stop_free_drive()  # idempotent
        assert not arm.free_drive_active and not ctrl.teach
    assert ctrl.names("control").count("endTeachMode") == 1


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_free_drive_ends_on_exception_and_ctrl_c(exc):
    arm, ctrl = make_arm()
    with pytest.raises(type(exc)):
        with arm:
            arm.start_free_drive()
            raise exc
    names = ctrl.names("control")
    assert names.index("endTeachMode") > names.index("teachMode")
    assert names.index("endTeachMode") < names.index("disconnect")
    assert not arm.free_drive_active


_CHILD = textwrap.dedent("""
    import signal, sys, time
    # Ctrl-C as a terminal's foreground process gets it, even when the test run was
    # started as a background job (which makes children inherit SIGINT ignored).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path.insert(0, {tests!r})
    from rtde_standin import FakeController
    from teachtool.rig.ur5 import UR5Arm
    ctrl = FakeController(journal_path={journal!r})
    arm = UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), watchdog_hz=1.0)
    arm.connect()
    arm.start_free_drive()
    print("ready", flush=True)
    if {mode!r} == "exit":
        sys.exit(0)          # no disconnect: only the atexit hook is left
    def idle():  # short sleeps, like a command's loop: a signal taken by another thread
        for _ in range(300):  # only runs its Python handler when the main thread wakes
            time.sleep(0.1)
    if {mode!r} == "unwind":
        try:
            idle()
        finally:
            arm.disconnect()
    idle()
""")


@pytest.mark.parametrize("mode,sig", [("sleep", signal.SIGHUP), ("unwind", signal.SIGHUP),
                                      ("sleep", signal.SIGTERM), ("sleep", signal.SIGINT),
                                      ("exit", None)])
def test_free_drive_ends_on_sighup_sigterm_and_exit(tmp_path, mode, sig):
    journal = tmp_path / "calls.txt"
    code = _CHILD.format(tests=str(TESTS), journal=str(journal), mode=mode)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
        if sig is not None:
            p.send_signal(sig)
        rc = p.wait(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    err = p.stderr.read()
    calls = journal.read_text().split()
    assert "control.teachMode" in calls, err
    assert "control.endTeachMode" in calls, (calls, rc, err)
    assert calls.index("control.endTeachMode") > calls.index("control.teachMode")
    if sig == signal.SIGINT:  # Ctrl-C: an uncaught KeyboardInterrupt; atexit ends free drive
        assert rc in (-signal.SIGINT, 128 + signal.SIGINT, 1), (rc, err)
    else:
        assert rc == (0 if sig is None else 128 + sig), (rc, err)


# ---------------------------------------------------------------------- servo and limits
def _step(pose, dx=0.0, dz=0.0):
    p = np.array(pose, dtype=float)
    p[0] += dx
    p[2] += dz
    return p


def test_servo_sends_servoL_in_metres_and_returns_what_was_sent():
    arm, ctrl = make_arm(lookahead_time_s=0.1, gain=300)
    with arm:
        target = _step(HOME_POSE, dx=0.005)
        sent = arm.servo(target, 0.1)
        np.testing.assert_allclose(sent, target)
        (pose, speed, acc, t, la, gain), = ctrl.args_of("servoL")
        np.testing.assert_allclose(pose, target)
        assert (t, la, gain) == (0.1, 0.1, 300)
        arm.stop()
        assert ctrl.names("control")[-1] == "servoStop"
        assert not ctrl.violations


def test_back_to_back_servo_steps_wait_a_controller_cycle_so_none_is_overwritten_unread():
    """A stream that fell behind sends its late steps back to back; the controller reads the
    command registers once a cycle, so each servoL must wait out min_command_gap_s after the
    last (the emulator showed the second of two quick servoLs replacing the first unread)."""
    arm, ctrl = make_arm(min_command_gap_s=0.008)
    with arm:
        t_sent = []
        p = np.array(HOME_POSE, dtype=float)
        for k in range(1, 6):
            arm.servo(_step(p, dx=0.0002 * k), 0.02)
            t_sent.append(time.monotonic())
        gaps = np.diff(t_sent)
        assert (gaps >= 0.0075).all(), gaps
        assert len(ctrl.args_of("servoL")) == 5
        arm.stop()
        assert not ctrl.violations


def test_min_command_gap_out_of_range_is_refused():
    with pytest.raises(ValueError, match="min_command_gap_s"):
        make_arm(min_command_gap_s=0.5)


@pytest.mark.parametrize("target_fn,dur,limit", [
    (lambda: _step(HOME_POSE, dz=-0.25), 5.0, "workspace limit: z"),
    (lambda: _step(HOME_POSE, dx=0.06), 0.1, "max_speed_m_s"),
    (lambda: _step(HOME_POSE, dx=0.04), 0.1, "max_accel_m_s2"),
    (lambda: np.array(HOME_POSE[:3] + (0.0, 0.0, 0.0)), 0.1, "max_angular_speed_rad_s"),
    (lambda: _step(HOME_POSE, dx=0.001), 0.0, "min_step_s"),
])
def test_commands_outside_limits_are_refused_not_clipped(target_fn, dur, limit):
    arm, ctrl = make_arm()
    with arm:
        with pytest.raises(SafetyLimitError, match=limit) as ei:
            arm.servo(target_fn(), dur)
        assert any(ch.isdigit() for ch in str(ei.value))  # the value is named
        assert ctrl.args_of("servoL") == []  # nothing sent
        np.testing.assert_allclose(ctrl.pose, HOME_POSE)


def test_limits_from_toml_apply(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text("[ur5.safety]\nworkspace_min_m = [-0.6, -0.6, 0.30]\nmax_speed_m_s = 0.2\n")
    lim = SafetyLimits.from_toml(f, section="ur5.safety")
    assert lim.max_speed_m_s == 0.2 and lim.workspace_min_m[2] == 0.30
    arm, ctrl = make_arm(limits=lim.to_dict())
    with arm:
        with pytest.raises(SafetyLimitError, match=r"z = 0\.2860 m is outside \[0\.300"):
            arm.servo(np.array(HOME_POSE), 0.1)


def test_servo_refused_during_free_drive_and_free_drive_leaves_servo_first():
    arm, ctrl = make_arm()
    with arm:
        arm.servo(_step(HOME_POSE, dx=0.002), 0.1)
        arm.start_free_drive()  # the stand-in rejects teachMode while servoing
        names = ctrl.names("control")
        assert names.index("servoStop") < names.index("teachMode")
        with pytest.raises(RigError, match="free drive is on"):
            arm.servo(np.array(HOME_POSE), 0.1)
        assert not ctrl.violations


class _TriggerClock(WallClock):
    """Wall clock that runs ``action`` at the k-th sleep_until (fault injection mid-stream)."""

    def __init__(self, k, action):
        super().__init__()
        self.k, self.action, self.n = k, action, 0

    def sleep_until(self, t_s):
        self.n += 1
        if self.n == self.k:
            self.action()
        super().sleep_until(t_s)


def _plan(n=20, dt=0.01, accel=1.0):
    """n waypoints every dt seconds, accelerating from rest at ``accel`` m/s^2 along x."""
    times = np.arange(1, n + 1) * dt
    poses = np.array([_step(HOME_POSE, dx=0.5 * accel * t * t) for t in times])
    return poses, times


def test_streamed_replay_reaches_every_waypoint():
    arm, ctrl = make_arm()
    poses, times = _plan()
    with arm:
        arm.move_waypoints(poses, times, WallClock())
    sent = np.array([a[0] for a in ctrl.args_of("servoL")])
    np.testing.assert_allclose(sent, poses)
    assert [a[3] for a in ctrl.args_of("servoL")] == pytest.approx([0.01] * 20)
    assert "servoStop" in ctrl.names("control")
    assert not ctrl.violations


def test_protective_stop_during_streamed_replay_is_a_fault():
    arm, ctrl = make_arm()
    poses, times = _plan()
    clock = _TriggerClock(5, ctrl.protective_stop)
    with arm:
        with pytest.raises(RigFault, match="protective stop"):
            arm.move_waypoints(poses, times, clock)
        assert 5 <= len(ctrl.args_of("servoL")) < 20
        with pytest.raises(RigFault, match="protective stop"):
            arm.latest_pose()
        # Sticky until the operator clears it and the arm reconnects.
        ctrl.protective, ctrl.safety_mode = False, 1
        with pytest.raises(RigFault):
            arm.servo(np.array(ctrl.pose), 0.1)
        arm.reconnect()
        assert arm.fault is None
        arm.servo(np.array(ctrl.pose), 0.1)


def test_refused_plan_never_starts_moving():
    arm, ctrl = make_arm()
    poses, times = _plan()
    poses[-1, 2] = 2.0  # last waypoint far above the workspace
    with arm:
        with pytest.raises(SafetyLimitError, match="workspace"):
            arm.move_waypoints(poses, times, WallClock())
    assert ctrl.args_of("servoL") == []


def test_watchdog_set_at_connect_kicked_and_stall_stops_the_arm():
    arm, ctrl = make_arm(stall_timeout_s=0.05, watchdog_hz=5.0)
    with arm:
        names = ctrl.names("control")
        assert names[:2] == ["__init__", "setWatchdog"] and ctrl.watchdog_hz == 5.0
        assert wait_for(lambda: ctrl.kicks > 0)
        arm.servo(_step(HOME_POSE, dx=0.0001), 0.01)
        assert wait_for(lambda: arm.fault is not None)
        assert "no servo command" in arm.fault
        assert "servoStop" in ctrl.names("control")
        assert not ctrl.servoing


def test_a_frozen_process_trips_the_watchdog_and_is_reported(monkeypatch):
    """If teachtool stops kicking (here: the kick is disabled, as in a frozen process), the
    controller-side watchdog stops the script; the arm reports it instead of sending into the
    void."""
    arm, ctrl = make_arm(watchdog_hz=5.0)
    with arm:
        arm.start_free_drive()
        kicks = ctrl.kicks
        assert wait_for(lambda: ctrl.kicks > kicks + 3)  # kept alive while idle in free drive
        assert not ctrl.watchdog_tripped
        monkeypatch.setattr(FakeControl, "kickWatchdog",
                            lambda self: True)  # kicks no longer reach the controller
        assert wait_for(lambda: arm.fault is not None)
        assert ctrl.watchdog_tripped and not ctrl.teach
        assert "control script on the controller stopped" in arm.fault
        with pytest.raises(RigFault, match="control script"):
            arm.latest_pose()


def test_digital_out_through_io():
    arm, ctrl = make_arm()
    with arm:
        arm.set_digital_out(0, True)
        with pytest.raises(ValueError):
            arm.set_digital_out(9, True)
    assert ctrl.args_of("setStandardDigitalOut") == [(0, True)]


# ---------------------------------------------------------------------- check-rig
def test_check_rig_json_reads_without_moving(monkeypatch, capsys):
    import teachtool.rig.ur5.sdk as ur5_sdk
    from teachtool.cli import main

    ctrl = FakeController(rate_hz=500.0)
    monkeypatch.setattr(ur5_sdk, "INTERFACES_FACTORY", ctrl.interfaces)
    rc = main(["check-rig", "--arm", "ur5:192.0.2.10", "--json", "--seconds", "0.2"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    arm = out["arm"]
    assert arm["controller_version"].startswith("URSoftware 3.15")
    assert arm["robot_mode"] == "RUNNING" and arm["safety_mode"] == "NORMAL"
    assert 100 < arm["rate_hz"] <= 501 and arm["controller_kind"].startswith("e-Series")
    assert "control" not in ctrl.names() and ctrl.names("control") == []  # no script uploaded


def test_the_interfaces_factory_is_replaced_where_it_lives():
    """The package re-exports names, not the hook: patching ``teachtool.rig.ur5`` itself would
    not reach the arm, so it has no ``INTERFACES_FACTORY`` to patch (monkeypatch fails loudly)."""
    import teachtool.rig.ur5 as ur5
    import teachtool.rig.ur5.sdk as ur5_sdk

    assert not hasattr(ur5, "INTERFACES_FACTORY")
    assert ur5_sdk.INTERFACES_FACTORY is ur5.sdk_interfaces


def test_check_rig_reports_a_protective_stop(monkeypatch, capsys):
    import teachtool.rig.ur5.sdk as ur5_sdk
    from teachtool.cli import main

    ctrl = FakeController()
    ctrl.protective_stop()
    monkeypatch.setattr(ur5_sdk, "INTERFACES_FACTORY", ctrl.interfaces)
    rc = main(["check-rig", "--arm", "ur5:192.0.2.10", "--seconds", "0.1"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "PROTECTIVE_STOP" in text


# ---------------------------------------------------------------------- real controller
@pytest.mark.skipif(not os.environ.get("TEACHTOOL_UR_HOST"),
                    reason="set TEACHTOOL_UR_HOST to a URSim or real controller to run")
def test_against_real_controller():
    """Reads, toggles free drive; moves only with TEACHTOOL_UR_ALLOW_MOTION=1 (1 mm up and
    back)."""
    host = os.environ["TEACHTOOL_UR_HOST"]
    from teachtool.rig.ur5 import probe

    info = probe(host, seconds=0.5)
    assert info["rate_hz"] and info["rate_hz"] > 100
    with UR5Arm(host) as arm:
        r = arm.latest_pose()
        assert r.pose.shape == (6,)
        arm.start_free_drive()
        arm.stop_free_drive()
        if os.environ.get("TEACHTOOL_UR_ALLOW_MOTION") == "1":
            up = r.pose.copy()
            up[2] += 0.001
            arm.move_waypoints(np.array([up, r.pose]), np.array([0.5, 1.0]), WallClock())


def test_signal_handler_chains_to_a_commands_own_handler_and_reinstalls():
    """A CLI command's graceful-stop handler still runs (after free drive ends), and a command
    that restored its old handlers in between does not leave free drive unguarded."""
    import teachtool.rig.ur5.arm as ur5_arm

    seen = []
    old = signal.signal(signal.SIGHUP, lambda s, f: seen.append(s))
    try:
        arm, ctrl = make_arm()
        with arm:
            arm.start_free_drive()
            assert signal.getsignal(signal.SIGHUP) is ur5_arm._on_signal
            os.kill(os.getpid(), signal.SIGHUP)
            assert wait_for(lambda: seen == [signal.SIGHUP])
            assert not ctrl.teach and not arm.free_drive_active
            signal.signal(signal.SIGHUP, lambda s, f: seen.append(-s))  # a command restores
            arm.start_free_drive()
            assert signal.getsignal(signal.SIGHUP) is ur5_arm._on_signal
            os.kill(os.getpid(), signal.SIGHUP)
            assert wait_for(lambda: seen == [signal.SIGHUP, -signal.SIGHUP])
            assert not ctrl.teach
    finally:
        signal.signal(signal.SIGHUP, old)
