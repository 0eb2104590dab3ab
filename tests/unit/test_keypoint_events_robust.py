"""Event detection on a real-like skin and pose stream: per-channel noise from the data,
hysteresis onsets, the summed deviation's gate, the aggregate peak, motion start/stop on a
jittery pose, ``until``; and the hand-picked real recordings when present."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from teachtool.keypoints import (
    compare_keypoints, propose_keypoints, sensor_events, skin_activity, wrist_motion,
)
from teachtool.keypoints.hysteresis import hysteresis_runs
from teachtool.legacy import read_legacy_csv

from fakes import REAL_DATA, REPO

N = 200


def _rest_skin(seed=0, noise=3.0):
    rng = np.random.default_rng(seed)
    base = rng.uniform(6400, 6700, 32)
    return base[None, :] + rng.normal(0.0, noise, (N, 32))


def test_hysteresis_needs_a_held_rise_and_lasts_until_the_low_level():
    hi = np.array([0, 1, 0, 0, 1, 1, 0, 0, 0, 0], bool)
    lo = np.array([0, 1, 1, 1, 1, 1, 1, 0, 1, 1], bool)
    # One high sample is not enough with min 2; two in a row start the run 1..6 (the low run).
    assert hysteresis_runs(hi, lo, 2).tolist() == [0, 1, 1, 1, 1, 1, 1, 0, 0, 0]
    assert hysteresis_runs(hi, lo, 3).tolist() == [0] * 10
    # Columns are independent.
    two = hysteresis_runs(np.c_[hi, np.zeros(10, bool)], np.c_[lo, lo], 2)
    assert two[:, 1].sum() == 0 and two[:, 0].sum() == 6


def test_one_channel_stepping_a_few_noise_units_is_no_contact():
    # The false onset: one channel moves by ~10 noise units for a second while the
    # summed deviation of the skin stays at its resting level.
    t = np.arange(N) * 0.1
    s = _rest_skin(1)
    s[80:90, 16] += 30.0  # 10 x 3 counts
    ev = sensor_events(t, s)
    assert not [e for e in ev if e.kind == "contact_onset"], [(e.index, e.reason) for e in ev]


def test_a_firm_single_channel_press_is_contact_with_its_reason():
    t = np.arange(N) * 0.1
    s = _rest_skin(2)
    s[80:100, 16] += np.linspace(120, 200, 20)  # 40-65 noise units
    ev = sensor_events(t, s)
    on = [e for e in ev if e.kind == "contact_onset"]
    assert len(on) == 1 and abs(on[0].index - 80) <= 1
    assert "ch 16" in on[0].reason and "resting spreads above rest" in on[0].reason
    peaks = [e for e in ev if e.kind == "activity_peak"]
    assert peaks and 95 <= peaks[0].index <= 99


def test_a_one_sample_spike_is_not_contact():
    t = np.arange(N) * 0.1
    s = _rest_skin(3)
    s[100, :8] += 300.0  # a garbled frame: one sample, many channels
    assert not [e for e in sensor_events(t, s) if e.kind == "contact_onset"]


def test_noise_scale_covers_slow_wander_the_frame_to_frame_noise_misses():
    # A channel that wanders slowly (1/f-like) has small sample-to-sample changes but a large
    # spread at rest; its noise scale must be that spread, or its wander reads as contact.
    rng = np.random.default_rng(7)
    t = np.arange(N) * 0.1
    s = _rest_skin(4, noise=1.0)
    wander = np.cumsum(rng.normal(0, 1.0, N))
    wander = np.convolve(wander - wander.mean(), np.ones(5) / 5, mode="same") * 1.5
    s[:, 3] += wander
    act = skin_activity(t, s)
    assert act.noise[3] >= 0.8 * act.rest_spread[3]
    assert act.noise[3] > 2.0 * np.median(act.noise)
    assert not act.contact[:, 3].any()


def test_motion_start_on_a_jittery_pose_stream():
    rng = np.random.default_rng(8)
    t = np.arange(N) * 0.1
    pose = np.zeros((N, 6))
    pose[:, 3] = np.pi * 0.9
    u = np.clip((np.arange(N) - 60) / 40.0, 0, 1)
    pose[:, 2] = 0.3 - 0.15 * (u ** 3 * (10 - 15 * u + 6 * u ** 2))
    # 1 mm of jitter per axis: ~10 mm/s of apparent speed at rest, above the 5 mm/s setting.
    noisy = pose.copy()
    noisy[:, :3] += rng.normal(0, 0.001, (N, 3))
    mo = wrist_motion(t, noisy)
    assert mo.move_m_s > 0.005  # the threshold followed the jitter
    lab = np.flatnonzero(np.diff(mo.moving.astype(int)) == 1)
    assert len(lab) == 1 and 58 <= lab[0] <= 70, lab  # one start, within 1 s of the real one (60)
    assert not mo.moving[:50].any() and not mo.moving[110:].any()


def test_until_proposes_over_0_to_b_with_b_last():
    t = np.arange(N) * 0.1
    pose = np.zeros((N, 6))
    pose[:, 0] = np.interp(np.arange(N), [0, 40, 80, 120, 160, 199], [0, 0, .1, .1, .2, .3])
    pose[:, 1] = np.interp(np.arange(N), [0, 40, 80, 120, 160, 199], [0, 0, 0, .1, .1, .1])
    pose[:, 3] = np.pi * 0.9
    pr = propose_keypoints(t, pose, None, k=3, until=120)
    assert pr.indices[0] == 0 and pr.indices[-1] == 120 and len(pr.indices) == 4
    assert "end of the keyframed part (until 120)" in pr.keypoints[-1].reason
    assert all(e.index <= 120 for e in pr.events)
    assert len(pr.motion.speed_m_s) == N  # the analysis still covers the whole demo
    with pytest.raises(Exception, match="until must be a sample index within 1..199"):
        propose_keypoints(t, pose, None, k=3, until=200)


@pytest.mark.parametrize("stem", ["test_1629809747", "test_1650898122"])
def test_real_recordings_meet_the_hand_pick_target(stem):
    path = REAL_DATA / f"{stem}_data.csv"
    if not path.exists():
        pytest.skip(f"real recording {path} not present (it ships only with the project's data)")
    spec = tomllib.loads((REPO / "benchmarks" / "keypoint_picks" / f"{stem}.toml").read_text())
    rec = read_legacy_csv(path).recording
    until = int(spec["until"])
    pr = propose_keypoints(rec.t_s, rec.pose, rec.skin, k=int(spec["k"]),
                           until=until if until < len(rec.t_s) - 1 else None)
    c = compare_keypoints(pr.indices, [p["index"] for p in spec["pick"]], last=until)
    assert c["of"] == 6 and c["matched"] >= 5, c
    assert all(kp.reason for kp in pr.keypoints)
