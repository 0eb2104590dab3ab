"""The twin as a Rig: interfaces, clocks, skin frames, safety, free drive, scripted demo,
determinism, and one full replay of the scripted demonstration judged by the physics."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("mujoco")

from teachtool.rig.base import Arm, Clock, NotConnectedError, RigError, SafetyLimitError, Skin  # noqa: E402
from teachtool.rig.factory import RigOptions, make_rig  # noqa: E402
from teachtool.rig.twin.demo import PHASES, keypoint_replay, scripted_demo  # noqa: E402
from teachtool.rig.twin.rig import SimClock, TwinRig, make_twin_rig  # noqa: E402
from teachtool.rig.twin.sim import PARTNERS  # noqa: E402


class RecordingSkin:
    """Test stand-in for the skin model: counts = 6500 + 100 * force, and it keeps its inputs."""

    def __init__(self):
        self.calls = []

    def reset(self, seed):
        self.seed = seed

    def step(self, force_n, bend_rad, t_s):
        self.calls.append((np.array(force_n), np.array(bend_rad), t_s))
        return (6500 + np.round(100 * np.asarray(force_n))).astype(np.int64)


@pytest.fixture()
def rig():
    r = make_twin_rig(RigOptions(seed=3), skin_model=RecordingSkin())
    r.connect()
    yield r
    r.disconnect()


def test_interfaces_and_info(rig):
    assert isinstance(rig, TwinRig) and rig.kind == "twin"
    assert isinstance(rig.arm, Arm) and isinstance(rig.skin, Skin)
    assert isinstance(rig.clock, SimClock) and isinstance(rig.clock, Clock)
    assert rig.clock.realtime is False
    for key in ("object", "timestep_s", "hand", "temperature_c"):
        assert key in rig.info
    assert rig.info["object"] == "sphere:60:34"


def test_not_connected_raises():
    r = make_twin_rig(RigOptions(), skin_model=RecordingSkin())
    with pytest.raises(NotConnectedError):
        r.arm.latest_pose()
    with pytest.raises(NotConnectedError):
        r.skin.read_frames()


def test_servo_and_clock(rig):
    rig.prepare_trial(1)
    home = rig.home_pose()
    r0 = rig.arm.latest_pose()
    assert np.allclose(r0.pose[:3], home[:3], atol=1e-3)
    target = home + np.array([0.02, 0.01, -0.03, 0, 0, 0])
    t0 = rig.clock.now()
    sent = rig.arm.servo(target, 0.25)
    assert np.array_equal(sent, target)
    rig.clock.sleep_until(t0 + 0.7)
    r1 = rig.arm.latest_pose()
    assert r1.t_s == pytest.approx(t0 + 0.7, abs=1e-9)
    assert np.allclose(r1.pose[:3], target[:3], atol=3e-4)


def test_safety_limits(rig):
    bad = rig.home_pose()
    bad[2] = -0.05
    with pytest.raises(SafetyLimitError):
        rig.arm.servo(bad, 0.1)
    with pytest.raises(SafetyLimitError):
        rig.arm.servo(np.array([0, 0, np.nan, 0, 0, 0]), 0.1)
    # the step time is bounded as on a UR5 (max_servo_step_s), both ways
    for dur in (1e6, 0.3, 0.0, -0.1, float("nan")):
        with pytest.raises(SafetyLimitError, match="max_servo_step_s|min_step_s"):
            rig.arm.servo(rig.home_pose(), dur)


def test_move_waypoints_is_checked_whole_and_split(rig):
    """The twin's approach (the base class's move_waypoints): a 1 s segment in eased 20 ms
    steps; a plan beyond the limits refused before its first command."""
    rig.prepare_trial(1)
    home = rig.home_pose()
    target = home + np.array([0.02, 0.0, -0.02, 0, 0, 0])
    rig.arm.move_waypoints(target[None, :], np.array([1.0]), rig.clock)
    assert np.allclose(rig.arm.latest_pose().pose[:3], target[:3], atol=1e-3)
    sent = []
    real = rig.arm.servo
    rig.arm.servo = lambda p, d: sent.append(d) or real(p, d)
    with pytest.raises(SafetyLimitError, match=r"twin: plan refused before any motion: "
                                               r"waypoint 1: time goes backwards"):
        rig.arm.move_waypoints(np.array([home, target]), np.array([0.2, 0.1]), rig.clock)
    far = home + np.array([0.3, 0.0, 0.0, 0, 0, 0])
    with pytest.raises(SafetyLimitError, match=r"sub-step 2 of 25 .*max_accel_m_s2"):
        rig.arm.move_waypoints(far[None, :], np.array([0.5]), rig.clock)
    assert sent == []


def test_skin_frames_at_10hz(rig):
    rig.prepare_trial(2)
    model = rig._core.skin_model
    model.calls.clear()
    rig.skin.start_stream()
    t0 = rig.clock.now()
    rig.clock.sleep_until(t0 + 1.0)
    frames = rig.skin.read_frames()
    assert len(frames) == 10
    seqs = [f.seq for f in frames]
    assert seqs == list(range(seqs[0], seqs[0] + 10))
    assert np.allclose(np.diff([f.t_s for f in frames]), 0.1)
    assert all(f.counts.shape == (32,) and f.counts.dtype == np.int64 for f in frames)
    assert rig.skin.latest_frame() is frames[-1]
    assert rig.skin.read_frames() == []
    assert len(model.calls) == 10 and model.calls[0][0].shape == (32,)
    assert rig.skin.counters.received >= 10 and rig.skin.counters.dropped == 0
    rig.skin.stop_stream()
    rig.clock.sleep_until(rig.clock.now() + 0.5)
    assert rig.skin.read_frames() == []


def test_clock_is_monotonic_across_trials(rig):
    rig.prepare_trial(1)
    rig.clock.sleep_until(rig.clock.now() + 0.3)
    t = rig.clock.now()
    rig.prepare_trial(2)
    assert rig.clock.now() >= t
    assert rig.sim.t_s == 0.0


def test_free_drive_jog_and_stop(rig):
    rig.prepare_trial(1)
    with pytest.raises(RigError):
        rig.arm.jog(np.array([0.01, 0, 0, 0, 0, 0]))
    rig.arm.start_free_drive()
    assert rig.arm.free_drive_active
    p0 = rig.arm.latest_pose().pose
    rig.arm.jog(np.array([0.01, 0, 0, 0, 0, 0]))
    rig.clock.sleep_until(rig.clock.now() + 0.4)
    p1 = rig.arm.latest_pose().pose
    assert p1[0] - p0[0] == pytest.approx(0.01, abs=3e-4)
    rig.arm.stop()
    rig.arm.stop_free_drive()
    assert not rig.arm.free_drive_active


def test_shipped_sample_is_the_scripted_demonstration_of_todays_plan():
    """sessions/sample is make_shipped.sh's recording of operator seed 1 on the current
    ``DemoPlan``: its wrist positions follow ``scripted_demo(1)`` to a fraction of a millimetre
    (the recorder reads the twin's wrist, which tracks the plan). A change of the taught pose
    without a remake (the figures in BENCHMARKS.md come from the remade files) fails here: the
    1 mm y step of 2026-12-25 moves every sample by 0.8-1.0 mm."""
    import csv
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "sessions" / "sample" / "demo.csv"
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    col = {name: i for i, name in enumerate(rows[0])}
    xyz = np.array([[float(r[col[k]]) for k in ("x", "y", "z")] for r in rows[1:]])
    plan = scripted_demo(1).poses[:, :3]
    assert len(xyz) == len(plan)
    assert np.abs(xyz - plan).max() < 0.0005


def test_shipped_model_was_trained_on_trials_of_the_shipped_template():
    """models/sample.toml names the plan (``replay.plan_fingerprint``: the keypoints, classes,
    poses and demo times as replayed) of every batch its training trials came from; it is the
    plan of sessions/sample's template. A template edited or re-keypointed without retraining
    (the accuracy and experiment figures in BENCHMARKS.md are this model's) fails here."""
    import tomllib
    from pathlib import Path

    from teachtool.replay import plan_fingerprint, plan_inputs_from_session
    from teachtool.session import Session

    root = Path(__file__).resolve().parents[2]
    card = tomllib.loads((root / "models" / "sample.toml").read_text())
    plan = plan_fingerprint(plan_inputs_from_session(Session.open(root / "sessions" / "sample"),
                                                     on_twin=True))
    entries = card["training"]["sessions"]
    assert sum(e["trials"] for e in entries) == 5200
    assert all(e["plans"] == [plan[:12]] and e["trials_without_plan"] == 0 for e in entries)


def test_scripted_demo_shape():
    d = scripted_demo(0)
    assert d.rate_hz == 10.0 and d.duration_s >= 15.0
    assert d.poses.shape == (len(d.times_s), 6)
    assert np.allclose(np.diff(d.times_s), 0.1)
    b = d.boundary_indices
    assert list(d.phase_boundaries) == list(PHASES) and len(b) == 8
    assert b[0] == 0 and b[-1] == len(d.times_s) - 1 and all(np.diff(b) > 0)
    # paper timing: the lift starts after ~9 s
    assert d.times_s[d.phase_boundaries["close"]] >= 9.0
    assert np.array_equal(scripted_demo(0).poses, d.poses)
    assert not np.array_equal(scripted_demo(1).poses, d.poses)
    # smooth: no jump larger than ~3 cm per sample
    assert np.abs(np.diff(d.poses[:, :3], axis=0)).max() < 0.03


def test_scripted_operator_drives_the_wrist(rig):
    rig.prepare_trial(0)
    rig.arm.start_free_drive()
    demo = rig.start_scripted_demo(0)
    t0 = rig.clock.now()
    i = demo.phase_boundaries["approach"]
    rig.clock.sleep_until(t0 + demo.times_s[i] + 0.1)
    got = rig.arm.latest_pose().pose
    assert np.allclose(got[:3], demo.poses[i, :3], atol=2e-3)
    rig.arm.stop_free_drive()


def test_second_scripted_demo_on_one_connection_starts_on_a_reset_scene(tmp_path):
    """The UI keeps the twin connected between recordings: a second scripted demonstration must
    start with the sphere back in its recess (not where the dowel knocked the first one), and
    be judged on its own log, so the same seed teaches the same demonstration again."""
    from teachtool.record import judge_demonstration, record_demo
    from teachtool.session import Session

    r = make_twin_rig(RigOptions(seed=1))
    r.connect()
    try:
        demos, verdicts = [], []
        for name in ("first", "second"):
            sess = Session.create(tmp_path, name, {"rig": "twin"})
            if name == "second":  # the first one left the sphere off the plate
                assert np.linalg.norm(r.sim.object_pos()[:2]) > 0.05
            st = record_demo(r, sess, scripted_seed=1)
            log = r.sim.trial_log()
            # the judge's log is this demonstration's alone (20 s), from the sphere in its recess
            assert log.t_s[-1] - log.t_s[0] < 21.0
            assert np.linalg.norm(log.obj_pos_m[0][:2]) < 1e-3
            verdicts.append(judge_demonstration(r, sess, st)[0])
            demos.append(Session.open(tmp_path / name).load_demo())
    finally:
        r.disconnect()
    assert verdicts == ["S1", "S1"]
    np.testing.assert_allclose(demos[1].pose, demos[0].pose, atol=1e-9)
    assert Session.open(tmp_path / "second").meta["demo_outcome"]["label"] == "S1"


def _short_trial(seed):
    r = make_twin_rig(RigOptions(seed=seed), skin_model=RecordingSkin())
    r.connect()
    r.prepare_trial(seed)
    r.skin.start_stream()
    demo = scripted_demo(0)
    t0 = r.clock.now()
    poses = []
    for i in range(1, 70):
        r.arm.servo(demo.poses[i], 0.1)
        r.clock.sleep_until(t0 + demo.times_s[i])
        poses.append(r.arm.latest_pose().pose)
    frames = np.array([f.counts for f in r.skin.read_frames()])
    log = r.sim.trial_log()
    r.disconnect()
    return np.array(poses), frames, log.obj_pos_m, r.sim.rest_angles()


def test_short_trial_is_bit_identical_for_the_same_seed():
    a = _short_trial(5)
    b = _short_trial(5)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)
    c = _short_trial(6)
    assert not np.array_equal(a[3], c[3])  # posture variation differs


def _replay(rig, trial_seed, shift_xy=(0.0, 0.0), recovery=None):
    """The tuning replay (benchmarks/tune_twin.py): demo 0's keypoints, linear interpolation,
    1 s hold at the start; ``recovery`` = (dx, dy, t_s) ramped in over 4 samples from t_s and out
    over the 4 samples before the 'carry' keypoint."""
    demo = scripted_demo(0)
    times, poses = keypoint_replay(demo, shift_xy)
    if recovery is not None:
        sx, sy, t_dec = recovery
        i0 = int(round(t_dec * demo.rate_hz))
        i_out = demo.phase_boundaries["carry"]
        ramp = np.array([min(np.clip((i - i0 + 1) / 4, 0, 1), np.clip((i_out - i) / 4, 0, 1))
                         for i in range(len(times))])
        poses = poses.copy()
        poses[:, 0] += ramp * sx
        poses[:, 1] += ramp * sy
    rig.prepare_trial(trial_seed, start_pose=poses[0])
    rig.arm.move_waypoints(poses[:1], np.array([1.0]), rig.clock)  # as run_trial's approach
    t0 = rig.clock.now()
    for i in range(1, len(times)):
        rig.arm.servo(poses[i], times[i] - times[i - 1])
        rig.clock.sleep_until(t0 + times[i])
    return rig.judge()


def test_scripted_demo_replay_succeeds_unperturbed(rig):
    """The demonstration, replayed without perturbation with trial seed 1 (posture variation
    drawn from 1), is one of the successes (seed 3 unperturbed is one of the F1 trials)."""
    code, reason, details = _replay(rig, 1)
    assert code == "S1", reason
    assert 9.0 < details["t_lift_s"] < details["t_dowel_s"]


def test_recovery_shift_relieves_the_trapped_sphere(rig):
    """Trial seed 3 unperturbed is an F1 (the index traps the sphere against the plate and it is
    ejected with no stable thumb contact); the recommended recovery shift (+10 mm x from 7.0 s,
    ``RecoveryConfig``'s default, BENCHMARKS.md) turns that same trial into a success: the outcome
    changes because of what the shift does to the contact."""
    code, reason, _ = _replay(rig, 3)
    assert code == "F1", reason
    code, reason, _ = _replay(rig, 3, recovery=(0.010, 0.0, 7.0))
    assert code == "S1", reason


def test_recovery_shift_spoils_a_grasp_that_was_going_to_succeed(rig):
    """The other side of the shift (issue 10, item 5): trial seed 9 unperturbed succeeds, and the
    same +10 mm from 7.0 s pushes the sphere that was rolling into the thumb on and out of the
    recess (F3). On the stiffer-fingered twin since 2026-12-24 (afternoon) a blind shift spoils
    about half the would-be successes (BENCHMARKS.md), so it cannot stand in for the
    prediction."""
    code, reason, _ = _replay(rig, 9)
    assert code == "S1", reason
    code, reason, _ = _replay(rig, 9, recovery=(0.010, 0.0, 7.0))
    assert code == "F3", reason


def _first_run(mask, n):
    run = 0
    for i, v in enumerate(mask):
        run = run + 1 if v else 0
        if run >= n:
            return i - n + 1
    return None


# The recovery tests' shift (+10 mm x from 7.0 s), for the one case that needs it.
_RECOVER = (0.010, 0.0, 7.0)


@pytest.mark.parametrize("seed,shift_mm,recovery,code", [
    (1, (0, 0), None, "S1"), (2, (0, 0), None, "S1"),
    (4, (0, 0), None, "F1"), (0, (-3, 0), None, "F1"),
    (1, (2, 4), None, "F3"),
    (3, (-3, 0), None, "F4"), (0, (-5, 0), None, "F4"),
    # Since the grasp is taught 3 mm along +y (2026-12-25) no trial seed of 0-39 drops the
    # sphere at the repin script's shifts; seed 14 does with the recovery shift (its "+10 mm @
    # 7 s" column): lifted, then lost before the dowel, which is all F2 asks.
    (14, (0, 0), _RECOVER, "F2"),
])
def test_real_twin_trials_meet_their_label_definitions(rig, seed, shift_mm, recovery, code):
    """Real twin trials, one or two fixed seeds per mode: the judge's label, and the definition
    of that label checked directly on the physical log (judge.py's module docstring)."""
    from teachtool.rig.twin import judge as J

    got, reason, det = _replay(rig, seed, (shift_mm[0] / 1000, shift_mm[1] / 1000), recovery)
    assert got == code, reason
    log = rig.sim.trial_log()
    col = {p: i for i, p in enumerate(PARTNERS)}
    dt = float(np.median(np.diff(log.t_s)))
    support = log.touch[:, col["table"]] | log.touch[:, col["plate"]]
    z = log.obj_pos_m[:, 2] - log.obj_rest_m[2]
    horiz = np.hypot(*(log.obj_pos_m[:, :2] - log.obj_rest_m[:2]).T)
    airborne = ~support & (z > J.LIFT_M)
    if code == "S1":
        # lifted, then delivered: the dowel touched it while it was still held
        assert airborne.sum() * dt > J.HOLD_S
        i_dowel = np.nonzero(log.touch[:, col["dowel"]] & airborne)[0]
        assert len(i_dowel)
        return
    if code == "F2":
        # lifted, then out of the hand or back down before any dowel contact, and not held at
        # the end (the first break in the hold comes before the dowel; the judge also forgives
        # breaks shorter than GAP_S, so this is the looser, necessary side of its rule)
        assert airborne.sum() * dt > J.HOLD_S
        hand = log.touch[:, [col[p] for p in ("thumb", "index", "middle", "palm")]].any(axis=1)
        held = airborne & hand
        after = np.arange(len(held)) >= int(np.nonzero(held)[0][0])
        i_lost = int(np.nonzero(after & ~held)[0][0])
        i_dowel = np.nonzero(log.touch[:, col["dowel"]] & after)[0]
        assert not len(i_dowel) or i_dowel[0] > i_lost
        assert not held[-1]
        return
    assert airborne.sum() * dt < J.HOLD_S  # never lifted
    out = np.nonzero(horiz > J.EJECT_M)[0]
    if code == "F4":
        assert not len(out)  # never left the recess
        return
    i_out = int(out[0])
    finger = np.maximum(log.force_n[:, col["index"]], log.force_n[:, col["middle"]])
    trapped_s = (support & (finger >= J.TRAP_N))[:i_out].sum() * dt
    thumb_stable = _first_run(log.force_n[:i_out + 1, col["thumb"]] >= J.THUMB_N,
                              int(round(J.THUMB_S / dt)))
    if code == "F1":
        assert trapped_s >= J.TRAP_S and thumb_stable is None
    else:  # F3: out of the recess, but not trapped-then-ejected without the thumb
        assert trapped_s < J.TRAP_S or thumb_stable is not None


def test_keypoint_replay_perturbation_tapers():
    demo = scripted_demo(0)
    times, poses = keypoint_replay(demo, (0.004, -0.002))
    _, base = keypoint_replay(demo)
    n = len(demo.times_s)
    assert np.allclose(poses[:n, 0] - base[:n, 0], 0.004)
    assert np.allclose(poses[-1, :2], base[-1, :2])
    assert len(times) == n + 10


def test_realtime_mode_paces_the_wall_clock():
    r = make_twin_rig(RigOptions(realtime=True), skin_model=RecordingSkin())
    assert r.clock.realtime
    r.connect()
    try:
        r.skin.start_stream()
        target = r.clock.now() + 0.5
        r.clock.sleep_until(target)
        assert r.clock.now() >= target
        deadline = time.perf_counter() + 5.0
        while r.sim.t_s < 0.3 and time.perf_counter() < deadline:
            time.sleep(0.01)  # the device thread, not this one, steps the physics
        assert r.sim.t_s >= 0.3
        frames = r.skin.read_frames()
        assert len(frames) >= 1
    finally:
        r.disconnect()
    assert r.clock._thread is None


def test_factory_builds_the_twin_with_the_real_skin_model():
    r = make_rig("twin", options=RigOptions(seed=1))
    assert isinstance(r, TwinRig)
    r.connect()
    try:
        r.prepare_trial(1)
        r.skin.start_stream()
        r.clock.sleep_until(r.clock.now() + 0.3)
        frames = r.skin.read_frames()
        assert len(frames) == 3
        assert 5000 < np.median(frames[-1].counts) < 8000
    finally:
        r.disconnect()


def test_judge_log_is_bounded_for_long_free_drive(rig):
    # A long free-drive recording must not grow the judge's state log without bound.
    sim = rig.sim if hasattr(rig, "sim") else rig._core.sim
    sim._log_max, sim._log_trim = 50, 10
    rig.clock.sleep_until(rig.clock.now() + 2.0)  # 200 log entries at 10 ms
    assert len(sim._log) <= 60
    log = sim.trial_log()
    assert log.t_s[-1] - log.t_s[0] < 0.7  # the newest part is what is kept
