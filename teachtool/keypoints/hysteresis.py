"""Two-threshold (hysteresis) detection shared by the skin and the wrist: an event needs a clear
rise held for a minimum time to start, and lasts until the signal falls back below a lower level,
so noise around a single threshold cannot chatter it on and off."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def hysteresis_runs(high: np.ndarray, low: np.ndarray, min_high: int) -> np.ndarray:
    """Per column: the runs (in time) where ``low`` holds that contain at least ``min_high``
    consecutive samples where ``high`` holds too. (N,) or (N, C) boolean arrays."""
    one = high.ndim == 1
    hi = (high[:, None] if one else high) & (low[:, None] if one else low)
    lo = low[:, None] if one else low
    cols = np.array([[0, 1, 0]] * 3)  # connect along time only, never across channels
    lab_lo, n_lo = ndimage.label(lo, structure=cols)
    keep = np.zeros(n_lo + 1, dtype=bool)
    lab_hi, _ = ndimage.label(hi, structure=cols)
    for sl in ndimage.find_objects(lab_hi):
        if sl is not None and sl[0].stop - sl[0].start >= max(1, min_high):
            keep[lab_lo[sl[0].start, sl[1].start]] = True
    keep[0] = False
    out = keep[lab_lo]
    return out[:, 0] if one else out
