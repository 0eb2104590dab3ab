"""The outcome judge on constructed physical situations (no simulator needed)."""

from __future__ import annotations

import numpy as np
import pytest

from teachtool.rig.twin import judge
from teachtool.rig.twin.sim import PARTNERS, TrialLog

DT = 0.01
Z0 = 0.041


def _log(n=2000):
    t = np.arange(n) * DT
    pos = np.tile([0.0, 0.0, Z0], (n, 1))
    touch = np.zeros((n, len(PARTNERS)), dtype=bool)
    force = np.zeros((n, len(PARTNERS)))
    touch[:, PARTNERS.index("plate")] = True
    force[:, PARTNERS.index("plate")] = 0.33
    return t, pos, touch, force


def _mk(t, pos, touch, force):
    return TrialLog(t_s=t, obj_pos_m=pos, touch=touch, force_n=force,
                    wrist_q=np.zeros((len(t), 6)), obj_rest_m=np.array([0.0, 0.0, Z0]))


def _lift(pos, touch, i0, i1, height=0.05):
    pos[i0:i1, 2] = Z0 + height
    touch[i0:i1, PARTNERS.index("plate")] = False
    for p in ("thumb", "index", "middle"):
        touch[i0:i1, PARTNERS.index(p)] = True


def test_success_held_until_dowel():
    t, pos, touch, force = _log()
    _lift(pos, touch, 1000, 1600)
    touch[1500:1600, PARTNERS.index("dowel")] = True
    code, reason, det = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "S1", reason
    assert det["t_lift_s"] == 10.0 and det["t_dowel_s"] == 15.0


def test_brief_contact_gaps_do_not_count_as_drops():
    t, pos, touch, force = _log()
    _lift(pos, touch, 1000, 1600)
    touch[1200:1210, [PARTNERS.index(p) for p in ("thumb", "index", "middle")]] = False
    touch[1500:1600, PARTNERS.index("dowel")] = True
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "S1"


def test_drop_before_dowel_is_f2():
    t, pos, touch, force = _log()
    _lift(pos, touch, 1000, 1300)
    touch[1500:1600, PARTNERS.index("dowel")] = True  # the dowel touches it on the plate later
    code, reason, det = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F2", reason
    assert det["t_drop_s"] == 13.0


def _press(touch, force, partner, i0, i1, newtons):
    """``partner`` touches the object from sample i0 to i1 with ``newtons``."""
    c = PARTNERS.index(partner)
    touch[i0:i1, c] = True
    force[i0:i1, c] = newtons


def test_trapped_under_index_and_ejected_is_f1():
    t, pos, touch, force = _log()
    _press(touch, force, "index", 600, 900, 1.5)
    pos[900:, 0] = 0.05  # rolled out along the plate
    code, reason, det = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F1", reason
    assert det["t_trap_s"] == 6.0 and det["t_out_s"] == 9.0


def test_middle_finger_trap_counts_too():
    t, pos, touch, force = _log()
    _press(touch, force, "middle", 600, 900, 1.0)
    pos[900:, 1] = -0.05
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "F1"


@pytest.mark.parametrize("thumb_from,thumb_to,code", [
    (700, 900, "F3"),  # stable: 2 s at 0.5 N before the ejection -> the thumb held it
    (800, 820, "F1"),  # 0.2 s < THUMB_S: a brief touch is not stable contact
])
def test_stable_thumb_contact_before_the_ejection_rules_out_f1(thumb_from, thumb_to, code):
    t, pos, touch, force = _log()
    _press(touch, force, "index", 600, 900, 1.5)
    _press(touch, force, "thumb", thumb_from, thumb_to, 0.5)
    pos[900:, 0] = 0.05
    got, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert got == code, reason
    if code == "F3":
        assert "thumb held it from 7.00 s" in reason


def test_pushed_out_by_the_thumb_is_f3_shift():
    t, pos, touch, force = _log()
    _press(touch, force, "thumb", 600, 700, 2.0)
    pos[700:, 0] = -0.04
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F3" and "thumb" in reason, reason


def test_brushed_out_lightly_is_a_shift_too():
    t, pos, touch, force = _log()
    _press(touch, force, "index", 600, 620, 0.1)
    pos[650:, 0] = 0.03
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "F3"


def test_trapped_but_never_left_the_recess_is_a_miss():
    t, pos, touch, force = _log()
    _press(touch, force, "index", 600, 900, 1.5)
    pos[600:900, 0] = 0.004  # pressed, rocked a little, never out
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F4" and "missed" in reason


def test_untouched_object_is_a_miss():
    t, pos, touch, force = _log()
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "F4"


def test_lifted_but_never_released_is_x():
    t, pos, touch, force = _log()
    _lift(pos, touch, 1000, 2000)
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "X" and "never reached the dowel" in reason


def test_empty_log_is_x():
    t = np.zeros(0)
    log = TrialLog(t_s=t, obj_pos_m=np.zeros((0, 3)), touch=np.zeros((0, 7), bool),
                   force_n=np.zeros((0, 7)), wrist_q=np.zeros((0, 6)), obj_rest_m=np.zeros(3))
    assert judge.judge_log(log)[0] == "X"


def test_times_are_reported_from_the_trajectory_origin():
    t, pos, touch, force = _log()
    _lift(pos, touch, 1000, 1600)
    touch[1500:1600, PARTNERS.index("dowel")] = True
    code, reason, det = judge.judge_log(_mk(t, pos, touch, force), t_origin_s=1.0)
    assert det["t_lift_s"] == 9.0 and "lifted at 9.00 s" in reason


def test_the_rules_partition_random_logs():
    """Every log gets exactly one code, and the code agrees with the definitions, whatever the
    order the judge checks things in."""
    rng = np.random.default_rng(0)
    ix, th = PARTNERS.index("index"), PARTNERS.index("thumb")
    for _ in range(200):
        t, pos, touch, force = _log(600)
        a, b = sorted(rng.integers(0, 600, 2))
        if rng.random() < 0.5:
            touch[a:b, ix] = True
            force[a:b, ix] = rng.uniform(0, 2)
        if rng.random() < 0.5:
            c, d = sorted(rng.integers(0, 600, 2))
            touch[c:d, th] = True
            force[c:d, th] = rng.uniform(0, 1)
        if rng.random() < 0.5:
            pos[rng.integers(0, 600):, 0] = rng.uniform(0, 0.03)
        if rng.random() < 0.3:
            _lift(pos, touch, *sorted(rng.integers(0, 600, 2)))
        code, _, det = judge.judge_log(_mk(t, pos, touch, force))
        lifted = "t_lift_s" in det
        assert code in judge.LAB_CODES
        assert lifted == (code in ("S1", "F2", "X"))
        if not lifted:
            assert (code == "F4") == (det["max_shift_m"] <= judge.EJECT_M)
        if code == "F1":
            assert det["trap_s"] >= judge.TRAP_S and "t_thumb_s" not in det


def test_events_in_the_approach_say_so_not_a_negative_time():
    """Trajectory time starts at the first replayed sample, after the 1 s approach to the start
    pose: an event in the approach reads "during the approach" in the reason (the details keep
    the negative number); events after it keep their times."""
    t, pos, touch, force = _log()
    _press(touch, force, "index", 60, 300, 1.5)  # trapped from 0.60 s in simulated time
    pos[300:, 0] = 0.05  # ejected at 3.00 s
    code, reason, det = judge.judge_log(_mk(t, pos, touch, force), t_origin_s=1.0)
    assert code == "F1", reason
    assert det["t_trap_s"] == pytest.approx(-0.4) and det["t_out_s"] == pytest.approx(2.0)
    assert "trapped under the fingers during the approach" in reason
    assert "ejected at 2.00 s" in reason and "-" not in reason
    # pushed out during the approach, with the thumb holding it from before the first sample
    t, pos, touch, force = _log()
    _press(touch, force, "index", 0, 60, 1.5)
    _press(touch, force, "thumb", 0, 60, 0.5)
    pos[60:, 0] = 0.05
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force), t_origin_s=1.0)
    assert code == "F3", reason
    assert reason == ("never lifted: pushed out of the recess during the approach by the index, "
                      "the thumb held it during the approach")
    # a time that rounds to zero is 0.00 s, never -0.00 s
    assert judge._when(-0.004) == "at 0.00 s" and judge._when(-0.006) == "during the approach"
