"""The twin's outcome judge: a trial's outcome code from its physical state log alone, by the
paper's definitions (paper Table 3 and Figure 6B; the original lab's codes 0-4).

Input: a ``TrialLog`` (``sim.py``): every 10 ms the object's centre, and for each partner (table,
plate, dowel, thumb, index, middle, palm) whether it touches the object and the net contact force.
No knowledge of the trajectory, the perturbation or the skin is used. Times in the reasons and
details are **trajectory time** (seconds since the first replayed sample, the time base of every
figure) when the caller gives ``t_origin_s`` (the simulated time of that sample); otherwise
simulated seconds since the trial's reset. An event before the first sample (in the arm's
approach to the start pose) reads "during the approach" in a reason, not a negative time.

Definitions (heights relative to the object's rest height ``z0`` in the recess):

* support contact: the object touches the table or the plate (the recess ring is part of the
  plate). Hand contact: it touches the thumb, index, middle or palm.
* airborne: no support contact and the centre above ``z0 + LIFT_M`` (15 mm).
* lift ``t_lift``: the first time the object has been airborne with hand contact for ``HOLD_S``
  (0.5 s) without a gap longer than ``GAP_S`` (0.2 s) in hand contact.
* release ``t_dowel``: the first dowel contact after ``t_lift``.
* drop: after ``t_lift`` and before ``t_dowel``, the object is not airborne, or has had no hand
  contact for more than ``GAP_S``.
* left the recess ``t_out``: the first time the centre is more than ``EJECT_M`` (12 mm)
  horizontally from its rest position.
* trapped: the index or the middle finger presses the object with at least ``TRAP_N`` (0.5 N)
  while the object has support contact (it is squeezed between the finger and the table), for at
  least ``TRAP_S`` (0.2 s) in total before ``t_out``.
* stable thumb contact: the thumb presses the object with at least ``THUMB_N`` (0.2 N) without a
  break for at least ``THUMB_S`` (0.3 s).

Rules. They partition every log by construction (lifted or not; then disjoint tests), so no rule
depends on the order in which they are checked:

``S1`` (code 0) lifted, then touched the dowel with no drop in between: delivered.
``F2`` (code 2, grip) lifted, then dropped before the dowel.
``X``  (no lab code) lifted, not dropped, never reached the dowel (still held at the end).
``F1`` (code 1, rolling) never lifted; left the recess after being trapped under the index (or
       middle) against the table, with no stable thumb contact before leaving it: ejected
       before the thumb could take the grasp.
``F3`` (code 3, shift) never lifted; left the recess, but not as F1: pushed out of the recess by
       the hand without an index trap, or with the thumb already holding it.
``F4`` (code 4, miss) never lifted and never left the recess: the hand missed it.

Before schema 2 of the session format the twin's F3 meant "missed" and F4 "pushed out"
(``teachtool.types.label_for_schema`` reads old labels with their old meaning).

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
THUMB_N = 0.2
THUMB_S = 0.3

_PARTNERS = ("table", "plate", "dowel", "thumb", "index", "middle", "palm")
#: The codes this judge gives, with the original lab's numeric code (None: no lab code).
LAB_CODES = {"S1": 0, "F1": 1, "F2": 2, "F3": 3, "F4": 4, "X": None}


def _col(name: str) -> int:
    return _PARTNERS.index(name)


def _gapless(mask: np.ndarray, dt: float, gap_s: float) -> np.ndarray:
    """mask with interior gaps of at most gap_s filled."""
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


def first_run(mask: np.ndarray, need: int) -> int | None:
    """Index where the first run of at least ``need`` consecutive True values starts."""
    run = 0
    for i, v in enumerate(mask):
        run = run + 1 if v else 0
        if run >= need:
            return i - need + 1
    return None


def _when(t_s: float, prep: str = "at") -> str:
    """A time for a reason: ``"at 3.20 s"`` (or ``"from 3.20 s"``), and ``"during the
    approach"`` for a time before the first trajectory sample (the arm's move to the start pose
    runs before it, so trajectory time is negative there). ``details`` keep the numbers."""
    if t_s < -0.005:  # what would print as -0.01 s or less
        return "during the approach"
    return f"{prep} {max(t_s, 0.0):.2f} s"


def judge_log(log, t_origin_s: float = 0.0) -> tuple[str, str, dict]:
    """(code, reason, details) for a trial's ``TrialLog``. See the module docstring.

    ``t_origin_s``: simulated time of the first trajectory sample; reported times are relative
    to it (trajectory time)."""
    t = np.asarray(log.t_s, dtype=float) - float(t_origin_s)
    if len(t) < 3:
        return "X", "no physics was run (empty trial log)", {}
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
    horiz = np.hypot(pos[:, 0] - rest[0], pos[:, 1] - rest[1])
    details: dict = {"max_height_m": float(pos[:, 2].max() - z0),
                     "max_shift_m": float(horiz.max())}

    i_lift = first_run(held, int(round(HOLD_S / dt)))
    if i_lift is not None:
        t_lift = float(t[i_lift])
        details["t_lift_s"] = t_lift
        dowel = np.nonzero(touch[i_lift:, _col("dowel")])[0]
        i_dowel = i_lift + int(dowel[0]) if len(dowel) else None
        end = i_dowel if i_dowel is not None else len(t)
        lost = np.nonzero(~held[i_lift:end])[0]
        if i_dowel is not None:
            details["t_dowel_s"] = float(t[i_dowel])
        if len(lost):
            t_drop = float(t[i_lift + int(lost[0])])
            details["t_drop_s"] = t_drop
            return ("F2", f"lifted {_when(t_lift)} and dropped {_when(t_drop)}, before the "
                          "dowel", details)
        if i_dowel is not None:
            return ("S1", f"lifted {_when(t_lift)} and held until the dowel knocked it out "
                          f"{_when(t[i_dowel])}", details)
        return "X", f"lifted {_when(t_lift)} but never reached the dowel (still held)", details

    out = np.nonzero(horiz > EJECT_M)[0]
    if not len(out):
        return ("F4", f"never lifted and never left the recess (moved at most "
                      f"{horiz.max() * 1000:.1f} mm): missed", details)
    i_out = int(out[0])
    details["t_out_s"] = float(t[i_out])
    finger = np.maximum(force[:, _col("index")], force[:, _col("middle")])
    trap = support & (finger >= TRAP_N)
    trap_s = float(trap[:i_out].sum() * dt)
    details["trap_s"] = trap_s
    thumb_on = force[:, _col("thumb")] >= THUMB_N
    i_thumb = first_run(thumb_on[:i_out + 1], max(1, int(round(THUMB_S / dt))))
    if i_thumb is not None:
        details["t_thumb_s"] = float(t[i_thumb])
    who = max(("thumb", "index", "middle", "palm"), key=lambda p: force[:i_out + 1, _col(p)].max())
    if trap_s >= TRAP_S and i_thumb is None:
        i_trap = int(np.nonzero(trap)[0][0])
        details["t_trap_s"] = float(t[i_trap])
        return ("F1", f"trapped under the fingers {_when(t[i_trap], 'from')} ({trap_s:.2f} s "
                      f"pressed against the table) and ejected {_when(t[i_out])} with no "
                      "stable thumb contact", details)
    if trap_s >= TRAP_S:
        why = f"the thumb held it {_when(t[i_thumb], 'from')}"
    else:
        why = "without being trapped under the fingers"
    return ("F3", f"never lifted: pushed out of the recess {_when(t[i_out])} by the {who}, "
                  f"{why}", details)
