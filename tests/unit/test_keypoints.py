"""Keypoint proposal on synthetic demos with known events (drift, offsets, noise, missing skin
rows), rotation interpolation through 180 degrees, editing validation, and the real legacy
recordings when present."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from teachtool.errors import UserError
from teachtool.keypoints import (
    FIRST_REASON, LAST_REASON, Keypoint, ProposalSettings, add_keypoint, interpolate,
    interpolation_error, max_error, motion_events, nudge_keypoint, propose_keypoints,
    remove_keypoint, score_keypoints, sensor_events, set_keypoints, skin_activity,
    validate_indices,
)
from teachtool.synthetic_demo import synthetic_demo
from teachtool.types import CHANNEL_GROUPS, N_CHANNELS

from fakes import REAL_DATA

REAL = REAL_DATA


@pytest.fixture(scope="module")
def demo():
    return synthetic_demo(250, seed=3, drift_counts=60.0, skin_missing_rows=5)


# --------------------------------------------------------------------------- sensor events


def test_sensor_events_find_the_known_contacts(demo):
    ev = sensor_events(demo.t_s, demo.skin)
    onsets = [e for e in ev if e.kind == "contact_onset"]
    releases = [e for e in ev if e.kind == "contact_release"]
    for g, (on, off) in demo.contacts.items():
        hits = [e for e in onsets if abs(e.index - on) <= 2 and f"{g} (ch" in e.reason]
        assert hits, f"no onset of {g} near sample {on}: {[(e.index, e.reason) for e in onsets]}"
        hits = [e for e in releases if abs(e.index - off) <= 2 and f"{g} (ch" in e.reason]
        assert hits, f"no release of {g} near sample {off}"
    # Nothing before the first contact: drift, offsets and the missing rows raise no event.
    first = min(on for on, _ in demo.contacts.values())
    assert all(e.index >= first - 2 for e in ev), [(e.index, e.reason) for e in ev]
    # The reason names the channels that fired, within the group's channels.
    idx_onset = next(e for e in onsets if "index (ch" in e.reason)
    assert set(idx_onset.channels) & set(CHANNEL_GROUPS["index"])


def test_drift_and_offsets_alone_are_not_contact():
    rng = np.random.default_rng(5)
    n = 600
    t = np.arange(n) * 0.1
    offsets = rng.uniform(6000, 8000, N_CHANNELS)
    # 300 counts of slow drift (100x the noise) over a minute, different per channel.
    drift = np.outer(np.sin(np.linspace(0, 2.5, n)), rng.uniform(-300, 300, N_CHANNELS))
    skin = np.round(offsets + drift + rng.normal(0, 3.0, (n, N_CHANNELS)))
    act = skin_activity(t, skin)
    assert not act.contact.any()
    assert sensor_events(t, skin) == []
    # A real contact on top of the drift is still found.
    skin[300:340, 12] += 150
    ev = sensor_events(t, skin)
    assert [e.index for e in ev if e.kind == "contact_onset"] == [300]
    assert any(e.kind == "contact_release" and abs(e.index - 339) <= 1 for e in ev)


def test_long_contact_does_not_become_baseline():
    # A hold lasting 70% of the demo must stay "in contact" (the baseline follows rest only).
    rng = np.random.default_rng(2)
    n = 300
    t = np.arange(n) * 0.1
    skin = 7000 + rng.normal(0, 3.0, (n, N_CHANNELS))
    skin[40:250, 20:24] -= 200
    act = skin_activity(t, skin)
    assert act.contact[45:245, 20:24].all()
    assert not act.contact[:35].any() and not act.contact[255:].any()


def test_missing_rows_and_contact_at_stream_start_are_no_onset():
    rng = np.random.default_rng(1)
    n = 120
    t = np.arange(n) * 0.1
    skin = 6500 + rng.normal(0, 3.0, (n, N_CHANNELS))
    skin[:7] = np.nan
    act = skin_activity(t, skin)
    assert not act.valid[:7].any() and act.valid[7:].all()
    assert (act.z[:7] == 0).all()
    ev = sensor_events(t, skin)
    assert ev == []


def test_repeated_frames_do_not_shrink_the_noise_scale():
    rng = np.random.default_rng(4)
    n = 200
    x = 7000 + rng.normal(0, 4.0, (n, N_CHANNELS))
    rep = np.repeat(x[::3], 3, axis=0)[:n]  # every frame taken three times
    a1 = skin_activity(np.arange(n) * 0.1, x)
    a2 = skin_activity(np.arange(n) * 0.1, rep)
    assert np.median(a2.noise) > 0.6 * np.median(a1.noise)


# --------------------------------------------------------------------------- motion


def test_motion_events_starts_and_stops():
    n = 100
    t = np.arange(n) * 0.1
    x = np.zeros(n)
    x[20:40] = np.linspace(0, 0.1, 20)  # moves 20..39, still after
    x[40:] = 0.1
    pose = np.zeros((n, 6))
    pose[:, 0] = x
    pose[:, 3] = 0.1
    ev = motion_events(t, pose)
    kinds = [(e.kind, e.index) for e in ev]
    assert ("wrist_starts", 19) in kinds or ("wrist_starts", 20) in kinds, kinds
    assert any(k == "wrist_stops" and abs(i - 40) <= 1 for k, i in kinds), kinds


def test_direction_change_found():
    n = 60
    t = np.arange(n) * 0.1
    pose = np.zeros((n, 6))
    pose[:30, 0] = np.linspace(0, 0.1, 30)
    pose[30:, 0] = 0.1
    pose[30:, 1] = np.linspace(0, 0.1, 31)[1:]
    ev = motion_events(t, pose)
    dc = [e for e in ev if e.kind == "direction_change"]
    assert dc and abs(dc[0].index - 29) <= 1
    assert "direction change (" in dc[0].reason


# --------------------------------------------------------------------------- proposal


def test_k_mode_gives_k_plus_one_keypoints_with_reasons(demo):
    pr = propose_keypoints(demo.t_s, demo.pose, demo.skin, k=7)
    assert len(pr.indices) == 8
    assert pr.indices[0] == 0 and pr.indices[-1] == len(demo.t_s) - 1
    assert pr.indices == sorted(set(pr.indices))
    assert pr.keypoints[0].reason == FIRST_REASON and pr.keypoints[-1].reason == LAST_REASON
    assert all(kp.reason for kp in pr.keypoints)
    assert score_keypoints(pr.indices, demo.boundaries.values()) >= 6


def test_more_segments_fit_better(demo):
    errs = [propose_keypoints(demo.t_s, demo.pose, demo.skin, k=k).max_error_mm
            for k in (3, 7, 15)]
    assert errs[0] > errs[1] > errs[2]


@pytest.mark.parametrize("tol", [(2.0, 2.0), (5.0, 1.0), (0.5, 5.0)])
def test_auto_mode_stays_within_tolerance_and_keeps_sensor_events(demo, tol):
    st = ProposalSettings(tol_mm=tol[0], tol_deg=tol[1])
    pr = propose_keypoints(demo.t_s, demo.pose, demo.skin, settings=st)
    mm, deg = max_error(demo.t_s, demo.pose, pr.indices)
    assert mm <= tol[0] + 1e-9 and deg <= tol[1] + 1e-9
    assert abs(mm - pr.max_error_mm) < 1e-9
    sensor = {e.index for e in pr.events if e.sensor}
    assert sensor and sensor <= set(pr.indices)
    for kp in pr.keypoints:
        if kp.index in sensor:
            assert "contact" in kp.reason or "peak" in kp.reason


def test_auto_mode_tighter_tolerance_needs_more_keypoints(demo):
    loose = propose_keypoints(demo.t_s, demo.pose, demo.skin,
                              settings=ProposalSettings(tol_mm=10, tol_deg=10))
    tight = propose_keypoints(demo.t_s, demo.pose, demo.skin,
                              settings=ProposalSettings(tol_mm=1, tol_deg=1))
    assert len(tight.indices) > len(loose.indices)


def test_auto_on_a_straight_line_is_just_the_ends():
    n = 50
    t = np.arange(n) * 0.1
    pose = np.zeros((n, 6))
    pose[:, 0] = np.linspace(0, 0.2, n)
    pr = propose_keypoints(t, pose, None)
    assert pr.indices == [0, n - 1]
    assert pr.max_error_mm < 1e-9


def test_propose_rejects_bad_input(demo):
    with pytest.raises(UserError, match="k="):
        propose_keypoints(demo.t_s[:5], demo.pose[:5], demo.skin[:5], k=10)
    with pytest.raises(UserError, match="k must be"):
        propose_keypoints(demo.t_s, demo.pose, demo.skin, k=0)
    with pytest.raises(UserError, match="pose must have shape"):
        propose_keypoints(demo.t_s, demo.pose[:, :3], demo.skin)
    with pytest.raises(UserError, match="skin must have shape"):
        propose_keypoints(demo.t_s, demo.pose, demo.skin[:, :10])
    t = demo.t_s.copy()
    t[10] = t[8]
    with pytest.raises(UserError, match="backwards"):
        propose_keypoints(t, demo.pose, demo.skin)


# --------------------------------------------------------------------------- rotations


def test_rotation_interpolation_goes_through_180_degrees():
    # Constant-rate turn about x from 170 to 190 degrees: the rotation vector flips sign at 180,
    # so component-wise interpolation would swing through identity. Slerp between the ends
    # reproduces every intermediate pose.
    n = 21
    t = np.arange(n) * 0.1
    ang = np.radians(np.linspace(170, 190, n))
    rv = Rotation.from_euler("x", ang[:, None]).as_rotvec()
    assert np.sign(rv[0, 0]) != np.sign(rv[-1, 0])  # the flip really is in the data
    pose = np.hstack([np.zeros((n, 3)), rv])
    pe, re = interpolation_error(t, pose, [0, n - 1])
    assert np.degrees(re.max()) < 1e-6
    out = interpolate(t, pose, [0, n - 1])
    # Interpolated rotation vectors are continuous (no jump of ~2 pi at the flip).
    assert np.abs(np.diff(out[:, 3:], axis=0)).max() < 0.1
    got = Rotation.from_rotvec(out[:, 3:])
    assert np.degrees((got * Rotation.from_rotvec(rv).inv()).magnitude().max()) < 1e-6


def test_rotation_error_is_the_geodesic_angle():
    n = 3
    t = np.arange(n) * 0.1
    rv = np.zeros((n, 3))
    rv[1] = [0, 0, math.radians(30)]  # the middle sample turned 30 degrees off the path
    pose = np.hstack([np.zeros((n, 3)), rv])
    _, re = interpolation_error(t, pose, [0, 2])
    assert np.degrees(re[1]) == pytest.approx(30.0, abs=1e-9)


def test_position_interpolation_uses_sample_times():
    t = np.array([0.0, 0.1, 1.0])  # the middle sample is 10% of the way in time
    pose = np.zeros((3, 6))
    pose[:, 0] = [0.0, 0.01, 0.1]
    out = interpolate(t, pose, [0, 2])
    assert out[1, 0] == pytest.approx(0.01)


# --------------------------------------------------------------------------- editing


def test_validate_indices_errors():
    assert validate_indices([0, 5, 9], 10) == [0, 5, 9]
    with pytest.raises(UserError, match="increasing order"):
        validate_indices([0, 6, 5, 9], 10)
    with pytest.raises(UserError, match="listed twice"):
        validate_indices([0, 5, 5, 9], 10)
    with pytest.raises(UserError, match="outside the demonstration"):
        validate_indices([0, 5, 10], 10)
    with pytest.raises(UserError, match="outside"):
        validate_indices([-1, 5, 9], 10)
    with pytest.raises(UserError, match="first keypoint must be"):
        validate_indices([1, 5, 9], 10)
    with pytest.raises(UserError, match="last keypoint must be"):
        validate_indices([0, 5, 8], 10)
    with pytest.raises(UserError, match="not a whole sample index"):
        validate_indices([0, 2.5, 9], 10)
    with pytest.raises(UserError, match="not a sample index"):
        validate_indices([0, "x", 9], 10)
    with pytest.raises(UserError, match="empty"):
        validate_indices([], 10)


def test_editing_operations():
    kps = set_keypoints([0, 4, 9], 10)
    assert [k.reason for k in kps] == ["set by operator"] * 3
    kps = [Keypoint(0, FIRST_REASON), Keypoint(4, "wrist stops"), Keypoint(9, LAST_REASON)]
    added = add_keypoint(kps, 6, 10)
    assert [k.index for k in added] == [0, 4, 6, 9] and added[2].reason == "added by operator"
    with pytest.raises(UserError, match="already keypoint 1"):
        add_keypoint(kps, 4, 10)
    with pytest.raises(UserError, match="outside"):
        add_keypoint(kps, 12, 10)
    assert [k.index for k in remove_keypoint(added, 2, 10)] == [0, 4, 9]
    with pytest.raises(UserError, match="first keypoint"):
        remove_keypoint(kps, 0, 10)
    with pytest.raises(UserError, match="last keypoint"):
        remove_keypoint(kps, 2, 10)
    with pytest.raises(UserError, match="no keypoint 7"):
        remove_keypoint(kps, 7, 10)
    moved = nudge_keypoint(kps, 1, +1, 10)
    assert moved[1].index == 5 and "moved by operator" in moved[1].reason
    assert "wrist stops" in moved[1].reason
    moved = nudge_keypoint(moved, 1, -2, 10)
    assert moved[1].index == 3
    with pytest.raises(UserError, match="between its neighbours"):
        nudge_keypoint(kps, 1, -4, 10)
    with pytest.raises(UserError, match="cannot be moved"):
        nudge_keypoint(kps, 0, 1, 10)
    kept = set_keypoints([0, 4, 7, 9], 10, previous=kps)
    assert kept[1].reason == "wrist stops" and kept[2].reason == "set by operator"


def test_score_keypoints():
    assert score_keypoints([0, 10, 20, 33], [0, 13, 24, 30]) == 3
    assert score_keypoints([0, 10], []) == 0


# --------------------------------------------------------------------------- real recordings


def _load_legacy(path: Path):
    """Minimal reader of the legacy layout: n, t, pose(6), 6 F/T, 32 skin (short rows: none)."""
    t, pose, skin = [], [], []
    with open(path) as f:
        next(f)
        for line in f:
            v = [float(x) for x in line.strip().split(",") if x != ""]
            t.append(v[1])
            pose.append(v[2:8])
            skin.append(v[14:46] if len(v) >= 46 else [np.nan] * N_CHANNELS)
    return np.array(t), np.array(pose), np.array(skin)


@pytest.mark.parametrize("stem", ["test_1650898122", "test_1629809747"])
def test_real_recordings(stem):
    path = REAL / f"{stem}_data.csv"
    if not path.exists():
        pytest.skip(f"real recording {path} not present (it ships only with the project's data)")
    t, pose, skin = _load_legacy(path)
    pr = propose_keypoints(t, pose, skin)
    assert pr.max_error_mm <= 2.0 + 1e-9 and pr.max_error_deg <= 2.0 + 1e-9
    assert all(kp.reason for kp in pr.keypoints)
    pr7 = propose_keypoints(t, pose, skin, k=7)
    assert len(pr7.indices) == 8
    if stem == "test_1650898122":
        # The grasp: index fingertip channels 16/17 rise by ~200 counts around samples 93-108.
        on = [e for e in pr.events if e.kind == "contact_onset" and "index" in e.reason]
        assert on and 85 <= on[0].index <= 100
        assert 16 in on[0].channels
    else:
        # The first 7 rows have no skin: no event there.
        assert all(e.index >= 7 for e in pr.events if e.sensor)


# --------------------------------------------------------------------------- scripted twin demo


def test_k7_on_the_twins_scripted_demo_finds_its_phase_boundaries():
    # The scripted operator's trajectory (numpy only; the MuJoCo twin is not needed): 8 phase
    # boundaries, the ground truth for the paper's 7-segment template.
    import teachtool.rig.twin.demo as demo_mod
    scores = []
    for seed in range(4):
        d = demo_mod.scripted_demo(seed)
        pr = propose_keypoints(d.times_s, d.poses, None, k=7)
        assert len(pr.indices) == 8
        scores.append(score_keypoints(pr.indices, d.boundary_indices))
    assert min(scores) >= 6, scores
    assert sum(scores) >= 28, scores


def test_pauses_between_motions_are_events():
    n = 80
    t = np.arange(n) * 0.1
    pose = np.zeros((n, 6))
    s = np.clip((np.arange(n) - 5) / 30.0, 0, 1)
    s2 = np.clip((np.arange(n) - 40) / 30.0, 0, 1)
    mj = lambda u: u ** 3 * (10 - 15 * u + 6 * u ** 2)  # noqa: E731 (minimum-jerk profile)
    pose[:, 2] = -0.1 * mj(s) - 0.05 * mj(s2)  # down, stop at ~35-40, further down
    ev = motion_events(t, pose)
    pauses = [e.index for e in ev if e.kind == "wrist_pauses"]
    assert any(33 <= i <= 42 for i in pauses), [(e.index, e.kind) for e in ev]
    pr = propose_keypoints(t, pose, None, k=2)
    assert 33 <= pr.indices[1] <= 42 and "pause" in pr.keypoints[1].reason
