"""Editing a keypoint list for the UI and the CLI (set, add, remove, nudge), each validated with
a ``UserError`` saying what is wrong."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

import numpy as np

from teachtool.errors import UserError
from teachtool.keypoints.model import Keypoint


def validate_indices(indices: Sequence[int], n: int, require_ends: bool = True,
                     last: int | None = None) -> list[int]:
    """Check a keypoint list against a demonstration of ``n`` samples: whole numbers, strictly
    increasing (sorted, no duplicates), within 0..last (``last`` defaults to n-1; B with
    ``--until B``: the samples after B replay as recorded), and (``require_ends``) starting at 0
    and ending at ``last``. Returns it as a list of ints; raises UserError saying what is
    wrong."""
    end = n - 1 if last is None else int(last)
    if not 0 < end <= n - 1:
        raise UserError(f"the keyframed part must end within 1..{n - 1}, got {end}")
    out = []
    for pos_, v in enumerate(indices):
        try:
            fv = float(v)
        except (TypeError, ValueError):
            raise UserError(f"keypoint {pos_}: {v!r} is not a sample index") from None
        if isinstance(v, bool) or not math.isfinite(fv) or fv != int(fv):
            raise UserError(f"keypoint {pos_}: {v!r} is not a whole sample index")
        out.append(int(fv))
    if not out:
        raise UserError("the keypoint list is empty")
    for pos_, v in enumerate(out):
        if v < 0 or v >= n:
            raise UserError(f"keypoint {pos_}: sample {v} is outside the demonstration "
                            f"(0..{n - 1})")
        if v > end:
            raise UserError(f"keypoint {pos_}: sample {v} is after the end of the keyframed part "
                            f"(0..{end}; --until {end})")
    for pos_ in range(1, len(out)):
        if out[pos_] == out[pos_ - 1]:
            raise UserError(f"keypoint {pos_}: sample {out[pos_]} is listed twice")
        if out[pos_] < out[pos_ - 1]:
            raise UserError(f"keypoints must be in increasing order: keypoint {pos_} (sample "
                            f"{out[pos_]}) comes after sample {out[pos_ - 1]}")
    if require_ends:
        if out[0] != 0:
            raise UserError(f"the first keypoint must be the first sample (0), got {out[0]}")
        if out[-1] != end:
            what = "the last sample" if end == n - 1 else "the end of the keyframed part"
            raise UserError(f"the last keypoint must be {what} ({end}), got {out[-1]}")
    return out


def set_keypoints(indices: Sequence[int], n: int,
                  previous: Sequence[Keypoint] = (), last: int | None = None) -> list[Keypoint]:
    """A whole new keypoint list (validated; ``last``: see ``validate_indices``). Indices that
    were already keypoints keep their reasons; new ones are 'set by operator'."""
    idx = validate_indices(indices, n, last=last)
    old = {kp.index: kp.reason for kp in previous}
    return [Keypoint(i, old.get(i, "set by operator")) for i in idx]


def add_keypoint(keypoints: Sequence[Keypoint], index: int, n: int,
                 reason: str = "added by operator", last: int | None = None) -> list[Keypoint]:
    """Insert a keypoint at sample ``index`` (kept in order), within 0..last (``last``: see
    ``validate_indices``). A sample that is already a keypoint is an error."""
    idx = [kp.index for kp in keypoints]
    validate_indices(idx, n, last=last)
    i = validate_indices([index], n, require_ends=False, last=last)[0]
    if i in idx:
        raise UserError(f"sample {i} is already keypoint {idx.index(i)}")
    out = list(keypoints) + [Keypoint(i, reason)]
    return sorted(out, key=lambda kp: kp.index)


def remove_keypoint(keypoints: Sequence[Keypoint], position: int, n: int,
                    last: int | None = None) -> list[Keypoint]:
    """Remove the keypoint at ``position`` in the list (0-based). The first and last keypoints
    (first and last sample) cannot be removed."""
    idx = [kp.index for kp in keypoints]
    validate_indices(idx, n, last=last)
    _check_position(position, len(idx))
    if position in (0, len(idx) - 1):
        which = "first" if position == 0 else "last"
        raise UserError(f"the {which} keypoint (sample {idx[position]}) cannot be removed: a "
                        "template always starts at the first sample and ends at the last")
    return [kp for j, kp in enumerate(keypoints) if j != position]


def nudge_keypoint(keypoints: Sequence[Keypoint], position: int, delta: int,
                   n: int, last: int | None = None) -> list[Keypoint]:
    """Move the keypoint at ``position`` by ``delta`` samples (the UI's ±1). It may not pass or
    land on a neighbour; the first and last keypoints stay where they are."""
    idx = [kp.index for kp in keypoints]
    validate_indices(idx, n, last=last)
    _check_position(position, len(idx))
    if position in (0, len(idx) - 1):
        which = "first" if position == 0 else "last"
        raise UserError(f"the {which} keypoint cannot be moved: it is the {which} sample")
    new = idx[position] + int(delta)
    if new <= idx[position - 1] or new >= idx[position + 1]:
        raise UserError(f"keypoint {position} cannot move to sample {new}: it must stay between "
                        f"its neighbours (samples {idx[position - 1]} and {idx[position + 1]})")
    out = list(keypoints)
    kp = out[position]
    reason = kp.reason if kp.reason.startswith("moved by operator") else \
        f"moved by operator (proposed at {kp.index}: {kp.reason})"
    out[position] = replace(kp, index=new, reason=reason)
    return out


def _check_position(position: int, count: int) -> None:
    if not isinstance(position, (int, np.integer)) or position < 0 or position >= count:
        raise UserError(f"no keypoint {position!r}: the list has keypoints 0..{count - 1}")
