"""``--until B``: keypoints over 0..B, the template records B, the replay interpolates up to B and
plays the samples after B as recorded with the perturbation tapered over the next second; the
editing rules and the Author model keep B."""

from __future__ import annotations

import numpy as np
import pytest

from teachtool.commands.keypoints import parse_until
from teachtool.errors import FileFormatError, UserError
from teachtool.keypoints import (
    add_keypoint, nudge_keypoint, propose_keypoints, remove_keypoint, validate_indices,
)
from teachtool.replay import make_plan, replay_trajectory
from teachtool.synthetic_demo import synthetic_demo
from teachtool.template import adapt, make_template, template_from_dict, template_to_dict
from teachtool.tui.author_model import AuthorModel
from teachtool.types import ObjectSpec, Perturbation

S60 = ObjectSpec.parse("sphere:60:34")
N = 200
B = 120


@pytest.fixture(scope="module")
def demo():
    return synthetic_demo(N, seed=5)


def _tpl(demo, k=5, until=B):
    pr = propose_keypoints(demo.t_s, demo.pose, demo.skin, k=k, until=until)
    return make_template(pr.keypoints, demo.pose, until=until)


def test_parse_until_index_and_seconds(demo):
    t = demo.t_s
    assert parse_until("108", t) == 108
    sec = float(t[108] - t[0])
    assert parse_until(f"{sec:.3f}s", t) == 108
    for bad, msg in (("0", "outside 1..199"), ("200", "outside 1..199"), ("x", "expected a sample"),
                     ("1e9s", "outside the demonstration"), ("nans", "expected a sample"),
                     ("-1s", "outside the demonstration")):
        with pytest.raises(UserError, match=msg):
            parse_until(bad, t)


def test_indices_validated_against_b():
    assert validate_indices([0, 50, 120], 200, last=120) == [0, 50, 120]
    with pytest.raises(UserError, match="after the end of the keyframed part"):
        validate_indices([0, 130, 199], 200, last=120)
    with pytest.raises(UserError, match="the end of the keyframed part \\(120\\)"):
        validate_indices([0, 50, 110], 200, last=120)
    kps = propose_keypoints(np.arange(200) * 0.1, np.c_[np.linspace(0, .2, 200), np.zeros((200, 2)),
                                                          np.full(200, 3.0), np.zeros((200, 2))],
                            k=3, until=120).keypoints
    with pytest.raises(UserError, match="after the end of the keyframed part"):
        add_keypoint(kps, 150, 200, last=120)
    assert len(add_keypoint(kps, 7, 200, last=120)) == 5
    with pytest.raises(UserError, match="cannot be removed"):
        remove_keypoint(kps, len(kps) - 1, 200, last=120)
    with pytest.raises(UserError, match="cannot be moved"):
        nudge_keypoint(kps, len(kps) - 1, 1, 200, last=120)


def test_template_records_b_and_checks_it(demo):
    tpl = _tpl(demo)
    assert tpl.until == B and tpl.indices[-1] == B and tpl.last == B
    d = template_to_dict(tpl)
    assert d["until"] == B
    back = template_from_dict(d, demo_pose=demo.pose)
    assert back.until == B and back.indices == tpl.indices
    whole = make_template(propose_keypoints(demo.t_s, demo.pose, demo.skin, k=5).keypoints,
                          demo.pose)
    assert whole.until is None and "until" not in template_to_dict(whole)
    for val, msg in ((0, "within 1..199"), (200, "within 1..199"), ("x", "within 1..199"),
                     (B - 1, "the end of the keyframed part")):
        bad = dict(d, until=val)
        with pytest.raises(FileFormatError, match=msg):
            template_from_dict(bad, demo_pose=demo.pose, source="template.toml")


def test_replay_keyframes_to_b_then_the_recording(demo):
    tpl = _tpl(demo)
    kp = adapt(tpl, S60, S60)
    pert = Perturbation(r_m=0.004, theta_rad=0.7)
    shift = np.array([pert.dx_m, pert.dy_m])
    times, poses = replay_trajectory(tpl, demo.t_s, kp, pert, taper_s=1.0, demo_pose=demo.pose)
    # One sample per demonstration sample: the time base does not move.
    assert len(times) == N
    np.testing.assert_allclose(times, demo.t_s - demo.t_s[0])
    # Keypoints up to B, shifted.
    for i, p in zip(tpl.indices, kp):
        np.testing.assert_allclose(poses[i, :2], p[:2] + shift, atol=1e-12)
    # After B: the recording, plus the shift tapering to zero over the next second.
    after = times[B + 1:] - times[B]
    gain = np.clip(1 - after / 1.0, 0, 1)
    np.testing.assert_allclose(poses[B + 1:, :2], demo.pose[B + 1:, :2] + gain[:, None] * shift,
                               atol=1e-12)
    np.testing.assert_allclose(poses[B + 1:, 2:], demo.pose[B + 1:, 2:], atol=1e-12)
    assert gain[0] > 0.8 and np.all(gain[after >= 1.0] == 0)
    # Without the demonstration's poses the as-recorded part cannot be built.
    with pytest.raises(UserError, match="needs the demonstration's poses"):
        replay_trajectory(tpl, demo.t_s, kp, pert)


def test_replay_moves_the_recorded_part_with_an_adapted_b(demo):
    tpl = _tpl(demo)
    kp = np.array(adapt(tpl, S60, S60))
    kp[-1, :3] += [0.01, -0.02, 0.005]  # B adapted: the recorded tail follows it
    _, poses = replay_trajectory(tpl, demo.t_s, kp, Perturbation(), demo_pose=demo.pose)
    np.testing.assert_allclose(poses[B + 1:, :3] - demo.pose[B + 1:, :3],
                               np.repeat([[0.01, -0.02, 0.005]], N - B - 1, axis=0), atol=1e-12)


def test_make_plan_with_until(demo):
    tpl = _tpl(demo)
    inputs = {"template": tpl, "t_s": list(demo.t_s), "keypoint_poses": adapt(tpl, S60, S60),
              "rate_hz": 10.0, "taper_s": 1.0, "demo_pose": demo.pose.tolist()}
    plan = make_plan(inputs, Perturbation(r_m=0.003, theta_rad=1.0))
    assert len(plan) == N and plan.keypoint_samples[-1] == B
    assert plan.release_sample <= B  # a recovery shift is gone before the as-recorded part


def test_author_model_sets_and_keeps_b(demo):
    m = AuthorModel(np.asarray(demo.t_s), np.asarray(demo.pose), np.asarray(demo.skin))
    m._analyse()
    from teachtool.interaction_classes import load_classes
    m.class_table = load_classes(None)
    m.propose(7)
    m.cursor = B
    assert m.set_until() == B
    assert m.keypoints[-1].index == B and all(kp.index <= B for kp in m.keypoints)
    assert "until 120" in m.keypoints[-1].reason
    d = m.to_dict()
    assert d["until"] == B
    m.propose(4)  # a re-proposal stays within 0..B
    assert m.keypoints[-1].index == B and len(m.keypoints) == 5
    m.cursor = 150
    with pytest.raises(UserError, match="after the end of the keyframed part"):
        m.add()
    m.cursor = 150
    assert m.set_until() == 150 and B in [kp.index for kp in m.keypoints]
    m.cursor = N - 1
    assert m.set_until() is None and m.keypoints[-1].index == N - 1
    assert "until" not in m.to_dict()
