"""The outcome judge on constructed physical situations (no simulator needed)."""

from __future__ import annotations

import numpy as np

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


def test_trapped_under_index_and_ejected_is_f1():
    t, pos, touch, force = _log()
    ix = PARTNERS.index("index")
    touch[600:900, ix] = True
    force[600:900, ix] = 1.5
    pos[900:, 0] = np.linspace(0, -0.3, len(pos) - 900)  # shot out along the plate
    code, reason, det = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F1", reason
    assert det["trap_s"] >= 2.9


def test_pressed_while_thumb_holds_is_not_trapping():
    t, pos, touch, force = _log()
    ix, th = PARTNERS.index("index"), PARTNERS.index("thumb")
    touch[600:900, ix] = touch[600:900, th] = True
    force[600:900, ix] = 1.5
    pos[900:, 0] = 0.05
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F4" and "index" in reason


def test_pushed_out_by_the_thumb_is_f4():
    t, pos, touch, force = _log()
    th = PARTNERS.index("thumb")
    touch[600:700, th] = True
    force[600:700, th] = 1.5
    pos[700:, 0] = 0.2
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F4" and "thumb" in reason


def test_brushed_away_lightly_is_missed():
    t, pos, touch, force = _log()
    th = PARTNERS.index("thumb")
    touch[600:700, th] = True
    force[600:700, th] = 0.2
    pos[700:, 0] = 0.05
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "F3"


def test_trapped_but_not_ejected_is_missed():
    t, pos, touch, force = _log()
    ix = PARTNERS.index("index")
    touch[600:900, ix] = True
    force[600:900, ix] = 1.5
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F3" and "trapped" in reason


def test_untouched_object_is_missed():
    t, pos, touch, force = _log()
    code, reason, _ = judge.judge_log(_mk(t, pos, touch, force))
    assert code == "F3" and "recess" in reason


def test_lifted_but_never_released_is_f4():
    t, pos, touch, force = _log()
    _lift(pos, touch, 1000, 2000)
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "F4"


def test_empty_log_is_f4():
    t, pos, touch, force = _log(1)
    assert judge.judge_log(_mk(t, pos, touch, force))[0] == "F4"
