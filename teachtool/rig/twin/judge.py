"""The twin's outcome judge: a trial's outcome code from its physical state log alone.

Input: a ``TrialLog`` (``sim.py``): every 10 ms the object's centre, and for each partner (table,
plate, dowel, thumb, index, middle, palm) whether it touches the object and the net contact force.
No knowledge of the trajectory, the perturbation or the skin is used. Times in the reasons and
details are simulated seconds since ``prepare_trial`` (a replay's 1 s approach included).

Definitions (heights relative to the object's rest height ``z0`` in the recess):

* support contact: the object touches the table or the plate (the recess ring is part of the
  plate).
* hand contact: the object touches the thumb, index, middle or palm.
* airborne: no support contact and the centre above ``z0 + LIFT_M`` (15 mm).
* lift time ``t_lift``: the first time the object has been airborne with hand contact for
  ``HOLD_S`` (0.5 s) without a gap longer than ``GAP_S`` (0.2 s) in hand contact.
* release time ``t_dowel``: the first dowel contact after ``t_lift``.
* drop: after ``t_lift``, the object is not airborne, or has had no hand contact for more than
  ``GAP_S``, before ``t_dowel``.
* trapped under the index: the index presses the object with at least ``TRAP_N`` (0.5 N) while
  the object has support contact and the thumb does not touch it, for at least ``TRAP_S`` (0.2 s)
  in total.
* ejected: the object's centre moves more than ``EJECT_M`` (12 mm) horizontally from its rest
  position while it still has support contact (rolled or squeezed out along the plate).

Rules, first match wins:

``S1`` a lift happened, the object then touched the dowel, and it was not dropped in between.
``F2`` a lift happened and the object was dropped before it touched the dowel.
``F1`` no lift; the object was trapped under the index and then ejected.
``F3`` no lift and not F1: missed. The object stayed in the recess (never displaced more than
       ``EJECT_M``), or was only brushed out of it (no hand part ever pressed it with
       ``TRAP_N``).
``F4`` anything else: lifted but never released by the dowel (still held at the end), or pushed
       out of the recess by a hand part pressing it with at least ``TRAP_N`` without the index
       trap (e.g. the thumb landing on the object and shoving it away).

The judge is deliberately simple and is not tuned to make the twin look good: the twin is tuned,
not the judge. Imports numpy only.
"""

from __future__ import annotations

import numpy as np

LIFT_M = 0.015
HOLD_S = 0.5
GAP_S = 0.2
TRAP_N = 0.5
TRAP_S = 0.2
EJECT_M = 0.012

_PARTNERS = ("table", "plate", "dowel", "thumb", "index", "middle", "palm")


def _col(name: str) -> int:
    return _PARTNERS.index(name)


def _gapless(mask: np.ndarray, dt: float, gap_s: float) -> np.ndarray:
    """mask with gaps of at most gap_s filled."""
    out = mask.copy()
    n = len(mask)
    max_gap = int(round(gap_s / dt))
    i = 0
    while i < n:
        if not mask[i]:
            j = i
            while j < n and not mask[j]:
                j += 1
            if 0 < i and j < n and (j - i) <= max_gap:
                out[i:j] = True
            i = j
        else:
            i += 1
    return out


def judge_log(log) -> tuple[str, str, dict]:
    """(code, reason, details) for a trial's ``TrialLog``. See the module docstring."""
    t = np.asarray(log.t_s)
    if len(t) < 3:
        return "F4", "no physics was run (empty trial log)", {}
    dt = float(np.median(np.diff(t)))
    pos = np.asarray(log.obj_pos_m)
    touch = np.asarray(log.touch, dtype=bool)
    force = np.asarray(log.force_n)
    rest = np.asarray(log.obj_rest_m)
    z0 = rest[2]
    support = touch[:, _col("table")] | touch[:, _col("plate")]
    hand = touch[:, [_col("thumb"), _col("index"), _col("middle"), _col("palm")]].any(axis=1)
    hand_f = _gapless(hand, dt, GAP_S)
    airborne = (~support) & (pos[:, 2] > z0 + LIFT_M)
    held = airborne & hand_f
    details: dict = {"max_height_m": float(pos[:, 2].max() - z0)}

    # Lift: held continuously for HOLD_S.
    need = int(round(HOLD_S / dt))
    t_lift_i = None
    run = 0
    for i, h in enumerate(held):
        run = run + 1 if h else 0
        if run >= need:
            t_lift_i = i - need + 1
            break
    dowel = touch[:, _col("dowel")]
    if t_lift_i is not None:
        details["t_lift_s"] = float(t[t_lift_i])
        after = np.nonzero(dowel[t_lift_i:])[0]
        t_dowel_i = t_lift_i + int(after[0]) if len(after) else None
        end = t_dowel_i if t_dowel_i is not None else len(t)
        lost = np.nonzero(~held[t_lift_i:end])[0]
        if t_dowel_i is not None:
            details["t_dowel_s"] = float(t[t_dowel_i])
        if len(lost):
            t_drop = float(t[t_lift_i + int(lost[0])])
            details["t_drop_s"] = t_drop
            return ("F2", f"dropped at {t_drop:.2f} s after lifting at {t[t_lift_i]:.2f} s, "
                          "before reaching the dowel", details)
        if t_dowel_i is not None:
            return ("S1", f"lifted at {t[t_lift_i]:.2f} s and held until the dowel knocked it "
                          f"at {t[t_dowel_i]:.2f} s", details)
        return "F4", "lifted but never reached the dowel (still held at the end)", details

    # Never lifted: trapped under the index and ejected (F1), or missed (F3).
    thumb = touch[:, _col("thumb")]
    trap = support & (force[:, _col("index")] >= TRAP_N) & ~thumb
    trap_s = float(trap.sum() * dt)
    horiz = np.hypot(pos[:, 0] - rest[0], pos[:, 1] - rest[1])
    details["trap_s"] = trap_s
    details["max_shift_m"] = float(horiz.max())
    if trap_s >= TRAP_S:
        first_trap = int(np.nonzero(trap)[0][0])
        ej = np.nonzero((horiz > EJECT_M) & support)[0]
        ej = ej[ej >= first_trap]
        if len(ej):
            t_ej = float(t[ej[0]])
            details["t_eject_s"] = t_ej
            return ("F1", f"trapped under the index from {t[first_trap]:.2f} s ({trap_s:.2f} s "
                          f"pressed) and ejected at {t_ej:.2f} s", details)
    ej_any = np.nonzero((horiz > EJECT_M) & support)[0]
    hand_cols = [_col("thumb"), _col("index"), _col("middle"), _col("palm")]
    pressed = bool((force[:, hand_cols] >= TRAP_N).any())
    details["max_hand_force_n"] = float(force[:, hand_cols].max())
    if not len(ej_any):
        if trap_s >= TRAP_S:
            return ("F3", f"never lifted: trapped under the index for {trap_s:.2f} s but never "
                          "ejected; the object stayed in the recess", details)
        return "F3", "never lifted: the object stayed in the recess (missed)", details
    if not pressed:
        return ("F3", f"never lifted: brushed {horiz.max() * 1000:.0f} mm out of the recess "
                      "(missed)", details)
    who = max(("thumb", "index", "middle", "palm"), key=lambda p: force[:, _col(p)].max())
    return ("F4", f"never lifted: pushed {horiz.max() * 1000:.0f} mm out of the recess by the "
                  f"{who} without being trapped under the index", details)
