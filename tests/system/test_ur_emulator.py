"""teachtool's UR5 arm through the REAL ur_rtde client, against ``teachtool ur-emulator``.

One emulator process serves the whole test run on 127.0.0.1 (the ``emulator`` session fixture);
the ports are fixed, so these tests never run in parallel with another emulator. Every test
starts from ``reset`` (no program, no faults, tool at home) through the control channel.
No assertion is about timing: deadlines only stop a hung test.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rtde_control", reason="the ur-rtde wheel is not installed (pip install "
                                           "ur-rtde): these tests need the real client")

from teachtool.rig.base import RigError, RigFault, SafetyLimitError, WallClock  # noqa: E402
from teachtool.rig.ur5 import UR5Arm  # noqa: E402
from teachtool.rig.ur_emulator import HOME_POSE, ControlClient, EmulatorProcess  # noqa: E402

HOST = "127.0.0.1"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def emulator():
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    try:
        emu = EmulatorProcess(env=env)
    except RuntimeError as e:
        pytest.fail(f"{e} (ports 29999/30003/30004/29990 on {HOST} must be free)")
    try:
        yield emu
    finally:
        err = emu.close()
        # SIGTERM is a clean stop: the counts line is its last word.
        assert "ur-emulator: {" in err, err[-2000:]


@pytest.fixture
def emu(emulator):
    seq = emulator.call("reset")
    emulator.since = seq
    yield emulator
    emulator.call("reset")


def make_arm(**kw) -> UR5Arm:
    # Generous staleness: two shared CPU cores can starve the device thread.
    kw.setdefault("stale_timeout_s", 2.0)
    # Each ur_rtde interface takes ~0.5 s to close (client side): IO only where it matters.
    kw.setdefault("use_io", False)
    return UR5Arm(HOST, **kw)


def wait_for(pred, timeout_s=5.0):
    """Poll ``pred`` until true (the deadline only stops a hung test)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


def commands(emu, since=None, kinds=("script_cmd",)):
    return [e["name"] for e in emu.call("events", since=emu.since if since is None else since,
                                        kinds=list(kinds)) if "name" in e]


def offset(pose, dx=0.0, dz=0.0):
    p = np.array(pose, dtype=float)
    p[0] += dx
    p[2] += dz
    return p


# ---------------------------------------------------------------------- connection, check-rig
def test_banner_names_the_address_and_ports(emulator):
    assert emulator.banner.startswith(f"ur-emulator: {HOST} dashboard 29999, RTDE 30004, "
                                      "script 30003, control 29990")


def test_check_rig_reports_the_emulated_controller(emu, capsys):
    from teachtool.cli import main

    rc = main(["check-rig", "--arm", f"ur5:{HOST}", "--seconds", "0.3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0, out
    arm = out["arm"]
    assert arm["controller_version"] == "5.11.1.108318"
    assert arm["robot_model"] == "UR5"
    assert arm["controller_kind"] == "e-Series (500 Hz)"
    assert arm["robot_mode"] == "RUNNING" and arm["safety_mode"] == "NORMAL"
    np.testing.assert_allclose(arm["tcp_pose"], HOME_POSE, atol=1e-6)
    # read-only: nothing was uploaded, no command ran
    assert commands(emu) == []


def test_check_rig_reports_a_protective_stop(emu, capsys):
    from teachtool.cli import main

    emu.call("protective_stop")
    rc = main(["check-rig", "--arm", f"ur5:{HOST}", "--seconds", "0.2"])
    assert rc == 1
    assert "PROTECTIVE_STOP" in capsys.readouterr().out


def test_pose_stream_and_controller_timestamps(emu):
    with make_arm() as arm:
        r = arm.latest_pose()
        np.testing.assert_allclose(r.pose, HOME_POSE, atol=1e-9)
        ts = arm.controller_timestamp_s
        assert wait_for(lambda: arm.controller_timestamp_s > ts)
        assert wait_for(lambda: arm.rate_hz is not None)
        assert arm.status()["safe_to_move"]
    st = emu.call("state")
    assert st["watchdog_hz"] == 2.0 or not st["program_running"]


def test_the_real_controller_test_passes_against_the_emulator(emu):
    """tests/test_ur5.py::test_against_real_controller, with motion allowed."""
    from teachtool.rig.ur5 import probe

    info = probe(HOST, seconds=0.3)
    assert info["rate_hz"] and info["rate_hz"] > 100
    with UR5Arm(HOST, stale_timeout_s=2.0) as arm:
        r = arm.latest_pose()
        assert r.pose.shape == (6,)
        arm.start_free_drive()
        arm.stop_free_drive()
        up = r.pose.copy()
        up[2] += 0.001
        arm.move_waypoints(np.array([up, r.pose]), np.array([0.5, 1.0]), WallClock())
    assert commands(emu)[:2] == ["SET_WATCHDOG", "TEACH_MODE"]


# ---------------------------------------------------------------------- free drive
def test_free_drive_is_hand_guided_and_motion_is_refused_in_teach_mode(emu):
    import rtde_control

    with make_arm() as arm:
        arm.start_free_drive()
        assert wait_for(lambda: emu.call("state")["mode"] == "teach")
        moved = offset(HOME_POSE, dx=0.01)
        emu.call("hand_guide", pose=moved.tolist())
        assert wait_for(lambda: np.allclose(arm.latest_pose().pose, moved, atol=1e-9))
        with pytest.raises(RigError, match="free drive is on"):
            arm.servo(moved, 0.1)
        arm.stop_free_drive()
        assert wait_for(lambda: emu.call("state")["mode"] == "idle")
    with pytest.raises(RuntimeError, match="not teach/freedrive"):
        emu.call("hand_guide", pose=list(HOME_POSE))
    # The controller itself refuses motion in teach mode (the raw client, past UR5Arm's guard).
    ctl = rtde_control.RTDEControlInterface(HOST, -1.0)
    try:
        assert ctl.teachMode()
        ctl.servoL(offset(moved, dx=0.005).tolist(), 0.0, 0.0, 0.1, 0.1, 300.0)
        assert wait_for(lambda: emu.call("events", since=emu.since, kinds=["cmd_refused"]))
        np.testing.assert_allclose(emu.call("state")["pose"], moved, atol=1e-9)
        assert ctl.endTeachMode()
    finally:
        ctl.disconnect()


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_free_drive_ends_on_exception_and_ctrl_c(emu, exc):
    with pytest.raises(type(exc)):
        with make_arm() as arm:
            arm.start_free_drive()
            assert wait_for(lambda: emu.call("state")["mode"] == "teach")
            raise exc
    names = commands(emu)
    assert "END_TEACH_MODE" in names
    assert names.index("END_TEACH_MODE") > names.index("TEACH_MODE")
    assert emu.call("state")["mode"] == "idle"


_CHILD = textwrap.dedent("""
    import signal, sys, time
    # Ctrl-C as a terminal's foreground process gets it, even when the test run was
    # started as a background job (which makes children inherit SIGINT ignored).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path.insert(0, {root!r})
    from teachtool.rig.ur5 import UR5Arm
    arm = UR5Arm("127.0.0.1", stale_timeout_s=2.0)
    arm.connect()
    arm.start_free_drive()
    print("ready", flush=True)
    if {mode!r} == "exit":
        sys.exit(0)          # no disconnect: only the atexit hook is left
    for _ in range(300):
        time.sleep(0.1)
""")


def _child(mode):
    code = _CHILD.format(root=str(ROOT), mode=mode)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGTERM, signal.SIGINT, None])
def test_free_drive_ends_on_sighup_sigterm_ctrl_c_and_exit(emu, sig):
    p = _child("exit" if sig is None else "sleep")
    try:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
        assert wait_for(lambda: emu.call("state")["mode"] == "teach")
        if sig is not None:
            p.send_signal(sig)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    names = commands(emu)
    # Ended by the client's endTeachMode, not by the watchdog stopping the program.
    assert "END_TEACH_MODE" in names, (names, p.stderr.read())
    assert names.index("END_TEACH_MODE") > names.index("TEACH_MODE")


# ---------------------------------------------------------------------- replay and the kick race
def test_every_commanded_replay_sample_arrives(emu):
    """The kick race: a watchdog kick sent within a controller cycle after a servoL replaces it.
    With UR5Arm's kicks held back while servoL flows, every sample runs and none is lost.
    (Before that fix, 5 of 200 samples were lost in such a stream.)"""
    with make_arm(watchdog_hz=4.0) as arm:  # kicks every 62 ms: many chances to collide
        start = arm.latest_pose().pose
        n = 150
        poses = np.array([offset(start, dx=0.0005 * k) for k in range(1, n + 1)])
        sent = []
        servo = arm.servo
        arm.servo = lambda p, d: sent.append(p) or servo(p, d)
        mark = emu.call("state")["last_event"]
        arm.move_waypoints(poses, np.arange(1, n + 1) * 0.02, WallClock())
        ev = emu.call("events", since=mark, kinds=["script_cmd", "cmd_overwritten"])
        run = [e["pose"] for e in ev if e.get("name") == "SERVOL"]
        assert [e for e in ev if e["kind"] == "cmd_overwritten"] == []
        assert len(run) == len(sent) == n
        np.testing.assert_allclose(run, np.round(sent, 6), atol=1e-6)
        # servoStop comes as the last step is due: the arm stops at most a step short
        assert wait_for(lambda: np.allclose(arm.latest_pose().pose, poses[-1], atol=1e-3))
        assert "SERVO_STOP" in commands(emu, since=mark)


def test_protective_stop_during_replay_stops_the_arm_and_reconnect_after_unlock(emu):
    n = 100
    with make_arm() as arm:
        start = arm.latest_pose().pose
        poses = np.array([offset(start, dx=0.001 * k) for k in range(1, n + 1)])
        mark = emu.call("state")["last_event"]

        def inject():
            with ControlClient(HOST) as c2:
                wait_for(lambda: sum(1 for _ in c2.call("events", since=mark,
                                                        kinds=["script_cmd"])) >= 10)
                c2.call("protective_stop")

        t = threading.Thread(target=inject)
        t.start()
        with pytest.raises(RigFault, match="protective stop"):
            arm.move_waypoints(poses, np.arange(1, n + 1) * 0.05, WallClock())
        t.join()
        st = emu.call("state")
        assert not st["moving"] and st["safety_mode"] == 3 and not st["program_running"]
        stop = emu.call("events", since=mark, kinds=["protective_stop"])
        assert stop and stop[0]["was_moving"]
        with pytest.raises(RigFault, match="protective stop"):
            arm.latest_pose()
        # the operator unlocks it on the pendant; the batch goes on after a reconnect
        assert emu.call("unlock_protective_stop")
        arm.reconnect()
        assert arm.fault is None
        here = arm.latest_pose().pose
        arm.move_waypoints(np.array([offset(here, dz=0.002)]), np.array([0.1]), WallClock())
        # servoStop brakes as the step is due: at most the braking distance short
        assert wait_for(lambda: np.allclose(arm.latest_pose().pose, offset(here, dz=0.002),
                                            atol=5e-4))


def test_emergency_stop_is_reported_and_cleared_by_reconnect(emu):
    with make_arm() as arm:
        emu.call("emergency_stop")
        assert wait_for(lambda: arm.fault is not None)
        assert "emergency stop" in arm.fault
        with pytest.raises(RigFault, match="emergency stop"):
            arm.servo(arm._pose, 0.1)
        assert emu.call("state")["robot_mode"] == 3  # powered off
        emu.call("release_emergency_stop")
        arm.reconnect()
        assert arm.fault is None and arm.status()["safe_to_move"]


def test_pendant_stop_is_a_fault(emu):
    with make_arm() as arm:
        emu.call("pendant_stop")
        assert wait_for(lambda: arm.fault is not None)
        assert "control script" in arm.fault and "stopped" in arm.fault


def test_link_drop_is_a_fault_and_reconnect_rebuilds(emu):
    """With the IO interface too: closing an ur_rtde 1.6.5 RTDEIOInterface whose link is gone
    used to abort the process (std::terminate in its destructor)."""
    with make_arm(use_io=True) as arm:
        assert emu.call("drop_link", down_s=0.5) >= 1  # the cable is out for 0.5 s
        assert wait_for(lambda: arm.fault is not None)
        assert "link" in arm.fault or "stopped" in arm.fault
        with pytest.raises(RigFault):
            arm.latest_pose()

        def reconnected():
            try:
                arm.reconnect()
            except RigFault as e:
                assert "cannot connect" in str(e) or "no pose" in str(e)
                return False
            return True

        assert wait_for(reconnected, timeout_s=20)  # the operator retries once it is back
        assert arm.fault is None
        arm.latest_pose()


def test_stale_timestamps_are_never_fresh(emu):
    with make_arm(stale_timeout_s=0.3) as arm:
        arm.latest_pose()
        emu.call("freeze_timestamp", on=True)
        assert wait_for(lambda: _raises_stale(arm))
        emu.call("freeze_timestamp", on=False)
        assert wait_for(lambda: not _raises_stale(arm))


def _raises_stale(arm):
    try:
        arm.latest_pose()
    except RigFault as e:
        assert "stale" in str(e)
        return True
    return False


def test_dropped_input_packages_trip_the_watchdog(emu):
    with make_arm(watchdog_hz=5.0) as arm:
        arm.start_free_drive()
        emu.call("drop_inputs", on=True)
        assert wait_for(lambda: arm.fault is not None)
        assert "control script" in arm.fault
        why = [e["why"] for e in emu.call("events", since=emu.since, kinds=["script_stopped"])]
        assert any("watchdog (5 Hz) tripped" in w for w in why), why
        assert emu.call("state")["mode"] == "idle"  # the stopped program ended teach mode
        emu.call("drop_inputs", on=False)


def test_watchdog_trips_when_the_client_hangs(emu):
    """A frozen process (SIGSTOP) sends no kicks: the controller stops the program, ending
    teach mode, within the watchdog period."""
    p = _child("sleep")
    try:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
        assert wait_for(lambda: emu.call("state")["mode"] == "teach")
        p.send_signal(signal.SIGSTOP)
        assert wait_for(lambda: not emu.call("state")["program_running"], timeout_s=10)
        why = [e["why"] for e in emu.call("events", since=emu.since, kinds=["script_stopped"])]
        assert any("watchdog (2 Hz) tripped" in w for w in why), why
        assert emu.call("state")["mode"] == "idle"
    finally:
        p.kill()
        p.wait()


def test_protective_stop_mid_trial_aborts_it_keeps_it_and_exits_3(emu, tmp_path, capsys):
    """``teachtool trials`` through the real client: a protective stop injected mid-trial stops
    the arm, keeps the trial as aborted and ends the batch with exit 3 and one line."""
    import shutil

    from teachtool.cli import main
    from teachtool.session import Session

    root = tmp_path / "sessions"
    shutil.copytree(ROOT / "sessions" / "sample", root / "s")
    # The arm waits near the taught start pose (the sample was taught on the twin, whose frame
    # this is), as the operator leaves it before a batch.
    start = np.asarray(Session.open(root / "s").load_demo().pose)[0]
    emu.call("set_pose", pose=offset(start, dz=0.01).tolist())

    def run_with_a_stop_after(n_cmds):
        mark = emu.call("state")["last_event"]

        def inject():
            with ControlClient(HOST) as c2:
                if wait_for(lambda: len(c2.call("events", since=mark, kinds=["script_cmd"]))
                            >= n_cmds, timeout_s=60):
                    c2.call("protective_stop")

        t = threading.Thread(target=inject)
        t.start()
        try:
            return main(["--sessions-dir", str(root), "trials", "s", "--arm", f"ur5:{HOST}",
                         "--skin", "twin", "--n", "3", "--seed", "1"])
        finally:
            t.join()

    rc = run_with_a_stop_after(60)
    err = capsys.readouterr().err
    assert rc == 3, err
    msg = [ln for ln in err.splitlines() if ln.startswith("teachtool: rig error:")]
    assert len(msg) == 1 and "protective stop" in msg[0], err
    st = emu.call("state")
    assert not st["moving"] and st["safety_mode"] == 3
    s = Session.open(root / "s")
    assert s.trial_indices() == [0]
    trial = s.load_trial(0)
    assert trial.meta["status"] == "aborted" and "protective stop" in trial.meta["abort_reason"]
    assert len(trial.recording) > 0
    # after the unlock the batch continues (here stopped again, to keep the test short)
    assert emu.call("unlock_protective_stop")
    assert run_with_a_stop_after(80) == 3
    s = Session.open(root / "s")
    assert s.trial_indices() == [0, 1]
    assert s.load_trial(1).meta["status"] == "aborted" and len(s.load_trial(1).recording) > 0


# ---------------------------------------------------------------------- limits, reach, IO
def test_limits_refuse_a_plan_before_any_motion(emu):
    with make_arm() as arm:
        start = arm.latest_pose().pose
        bad = offset(start, dz=-1.0)  # below the table
        mark = emu.call("state")["last_event"]
        with pytest.raises(SafetyLimitError):
            arm.move_waypoints(np.array([offset(start, dz=0.001), bad]), np.array([0.1, 0.2]),
                               WallClock())
        with pytest.raises(SafetyLimitError):
            arm.servo(offset(start, dx=0.2), 0.01)  # far too fast
        assert "SERVOL" not in commands(emu, since=mark)
        assert not emu.call("state")["moving"]


#: Every command of the control script that moves the arm (or would, refused in teach mode).
MOTION_NAMES = {"MOVEJ", "MOVEJ_IK", "MOVEL", "MOVEL_FK", "SPEEDJ", "SPEEDL", "SERVOJ", "SERVOC",
                "SERVOL", "FORCE_MODE"}


def motion_commands(emu, mark):
    """What the emulator received after event ``mark`` that moves the arm: run or refused."""
    ev = emu.call("events", since=mark, kinds=["script_cmd", "cmd_refused"])
    return [e["name"] for e in ev if e.get("name") in MOTION_NAMES]


def _far(start):
    p = offset(start)
    p[1] += 0.6 if p[1] < 0 else -0.6
    return p


@pytest.mark.parametrize("case", ["speed", "backwards", "segment 1e6 s", "servo 1e6 s"])
def test_a_refused_plan_sends_no_motion_command_to_the_controller(emu, case):
    """Issue 12: a plan is checked whole before its first command, through the real client too.
    (a) a 1 s eased approach over 0.6 m peaks at 0.94 m/s; (b) times that go backwards; (c) a
    step of 1e6 s, as a waypoint that far away and as ``servo(pose, 1e6)``. Each is one clear
    SafetyLimitError, and the controller records no motion command and does not move."""
    with make_arm() as arm:
        start = arm.latest_pose().pose
        near = offset(start, dz=0.01)
        mark = emu.call("state")["last_event"]
        before = emu.call("stats")
        if case == "speed":
            with pytest.raises(SafetyLimitError, match=r"ur5:127\.0\.0\.1: plan refused before "
                               r"any motion: waypoint 0, sub-step \d+ of 50 .*max_speed_m_s limit"):
                arm.move_waypoints(_far(start)[None, :], np.array([1.0]), WallClock())
        elif case == "backwards":
            with pytest.raises(SafetyLimitError, match=r"plan refused before any motion: "
                               r"waypoint 3: time goes backwards \(0\.200 s is not after "
                               r"waypoint 2 at 0\.300 s"):
                arm.move_waypoints(np.array([near, start, near, start]),
                                   np.array([0.1, 0.2, 0.3, 0.2]), WallClock())
        elif case == "segment 1e6 s":
            with pytest.raises(SafetyLimitError, match=r"plan refused before any motion: "
                               r"waypoint 0: max_segment_s limit: 1000000\.000 s"):
                arm.move_waypoints(near[None, :], np.array([1e6]), WallClock())
        else:
            with pytest.raises(SafetyLimitError, match=r"max_servo_step_s limit: step duration "
                               r"1000000\.000 s exceeds 0\.250 s"):
                arm.servo(near, 1e6)
        assert motion_commands(emu, mark) == []
        after = emu.call("stats")
        moved = {k: v for k, v in after.items()
                 if k[:4] == "cmd." and k[4:] in MOTION_NAMES and v != before.get(k)}
        assert moved == {}, (before, after)
        st = emu.call("state")
        assert not st["moving"]
        np.testing.assert_allclose(st["pose"], start, atol=1e-9)
        # the same arm still moves when asked for a plan inside the limits (the test can fail)
        arm.move_waypoints(near[None, :], np.array([0.2]), WallClock())
        assert motion_commands(emu, mark) == ["SERVOL"]


def test_trials_refused_for_a_limit_exits_2_and_sends_nothing_to_the_controller(
        emu, tmp_path, capsys):
    """``teachtool trials --arm ur5:HOST`` with a plan beyond a limit of the arm's own
    ``[ur5.safety]``: one line, exit 2, no trial written, and the controller never receives a
    motion command (the batch is checked before the rig is built)."""
    import re
    import shutil

    from teachtool.cli import main
    from teachtool.session import Session

    root = tmp_path / "sessions"
    shutil.copytree(ROOT / "sessions" / "sample", root / "s")
    start = np.asarray(Session.open(root / "s").load_demo().pose)[0]
    emu.call("set_pose", pose=offset(start, dz=0.01).tolist())
    cfg = tmp_path / "cell.toml"
    cfg.write_text("[ur5.safety]\nmax_speed_m_s = 0.01\n")
    mark = emu.call("state")["last_event"]
    capsys.readouterr()
    rc = main(["--sessions-dir", str(root), "trials", "s", "--arm", f"ur5:{HOST}", "--skin",
               "twin", "--n", "2", "--seed", "1", "--rig-config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("teachtool: error: ") and err.count("\n") == 1, err
    assert re.search(r"trial 0 refused before any motion: sample \d+ .*max_speed_m_s limit", err)
    assert motion_commands(emu, mark) == []
    assert not emu.call("state")["moving"]
    assert Session.open(root / "s").trial_indices() == []


def test_an_unreachable_target_fails_as_on_a_controller(emu):
    """Inside teachtool's workspace box but beyond a UR5's 0.85 m reach: the arm moves up to the
    edge, then the program stops with an inverse-kinematics error and the arm reports it."""
    from teachtool.rig.ur_emulator.arm import unreachable

    far = np.array([HOME_POSE[0] * 1.45, HOME_POSE[1] * 1.45, *HOME_POSE[2:]])
    assert unreachable(far) and unreachable(HOME_POSE) is None
    with make_arm() as arm:
        with pytest.raises(RigFault):
            arm.move_waypoints(np.array([far]), np.array([2.0]), WallClock())
        why = [e["why"] for e in emu.call("events", since=emu.since, kinds=["script_stopped"])]
        assert any("servoL: inverse kinematics failed" in w for w in why), why
        st = emu.call("state")
        assert not st["program_running"] and not st["moving"]
        assert unreachable(st["pose"]) is None  # it stopped at the last reachable target


def test_digital_out_through_the_io_interface(emu):
    with make_arm(use_io=True) as arm:
        arm.set_digital_out(3, True)
        assert wait_for(lambda: emu.call("state")["digital_out"] & (1 << 3))
        arm.set_digital_out(3, False)
        assert wait_for(lambda: not emu.call("state")["digital_out"] & (1 << 3))


# ---------------------------------------------------------------------- the emulator itself
def test_raw_client_moveL_stopL_freedrive_and_a_second_client_reuploads(emu):
    """The command loop beyond what UR5Arm uses, with the real RTDEControlInterface."""
    import rtde_control

    ctl = rtde_control.RTDEControlInterface(HOST, -1.0)
    try:
        target = offset(HOME_POSE, dx=0.02, dz=0.01).tolist()
        assert ctl.moveL(target, 0.25, 1.2)  # blocking: returns at the target
        np.testing.assert_allclose(emu.call("state")["pose"], target, atol=1e-6)
        assert ctl.moveL(list(HOME_POSE), 0.1, 1.0, True)  # asynchronous
        assert wait_for(lambda: emu.call("state")["moving"])
        ctl.stopL(2.0)
        assert wait_for(lambda: not emu.call("state")["moving"])
        assert not np.allclose(emu.call("state")["pose"], HOME_POSE, atol=1e-4)  # stopped short
        assert ctl.freedriveMode()
        assert emu.call("state")["mode"] == "freedrive"
        assert ctl.endFreedriveMode()
        assert emu.call("state")["mode"] == "idle"
        # a second client finds the program running: stop script, dashboard stop, re-upload
        mark = emu.call("state")["last_event"]
        ctl2 = rtde_control.RTDEControlInterface(HOST, -1.0)
        try:
            assert ctl2.isProgramRunning()
            kinds = [e["kind"] for e in emu.call("events", since=mark,
                                                 kinds=["script_stopped", "script_upload"])]
            assert kinds == ["script_stopped", "script_upload"], kinds
        finally:
            ctl2.disconnect()
    finally:
        ctl.disconnect()


def test_other_urscript_is_refused_never_run(emu):
    with socket.create_connection((HOST, 30003), timeout=5) as s:
        s.sendall(b"def evil():\n  movej([0,0,0,0,0,0])\nend\n")
    assert wait_for(lambda: emu.call("events", since=emu.since, kinds=["script_refused"]))
    ev = emu.call("events", since=emu.since, kinds=["script_refused"])[0]
    assert ev["program"] == "evil" and "never runs URScript" in ev["why"]
    assert not emu.call("state")["program_running"]


def test_dashboard_queries(emu):
    import dashboard_client

    db = dashboard_client.DashboardClient(HOST)
    db.connect()
    try:
        assert db.getRobotModel() == "UR5"
        assert "RUNNING" in db.robotmode()
        emu.call("protective_stop")
        assert "PROTECTIVE_STOP" in db.safetystatus()
        db.unlockProtectiveStop()
        assert wait_for(lambda: emu.call("state")["safety_mode"] == 1)
    finally:
        db.disconnect()


def test_a_second_emulator_on_the_same_ports_is_a_clear_error(emulator, capsys):
    from teachtool.cli import main

    assert main(["ur-emulator", "--control-port", "29991"]) == 2
    assert "cannot serve on 127.0.0.1" in capsys.readouterr().err


def test_cb3_controller_model():
    from teachtool.rig.ur_emulator import Controller

    c = Controller(cb3=True)
    assert c.freq == 125.0 and c.version[0] == 3
    c.tick()
    assert c.now() == pytest.approx(1 / 125)


def test_an_interface_that_cannot_be_closed_is_kept_not_destroyed():
    from teachtool.rig.ur5 import sdk

    class DeadIO:
        def disconnect(self):
            raise RuntimeError("write: Broken pipe")

        def reconnect(self):
            raise RuntimeError("Could not connect")

    obj = DeadIO()
    sdk._close_after_lost_link(obj, "test")
    assert sdk._UNCLOSABLE[-1] is obj
