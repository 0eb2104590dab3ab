"""A synthetic grasp demonstration with known phase boundaries and contacts (for tests and
``benchmarks/bench_keypoints.py``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from teachtool.types import CHANNEL_GROUPS, N_CHANNELS


@dataclass
class SyntheticDemo:
    """A demonstration with known ground truth (tests, benchmark, UI previews).

    boundaries: {phase name: sample index where it starts} (plus 'end'); contacts: {group:
    (onset sample, release sample)}."""

    t_s: np.ndarray
    pose: np.ndarray
    skin: np.ndarray
    boundaries: dict[str, int]
    contacts: dict[str, tuple[int, int]]


#: Phases of the synthetic grasp: name, share of the duration, wrist displacement (m) in base
#: x, y, z, rotation about base z (rad).
_SYNTH_PHASES = (
    ("rest", 0.06, (0.0, 0.0, 0.0), 0.0),
    ("approach", 0.14, (0.10, 0.05, -0.08), 0.0),
    ("descend", 0.10, (0.0, 0.0, -0.04), 0.0),
    ("press", 0.08, (0.015, 0.0, -0.01), 0.0),
    ("reorient", 0.10, (0.0, 0.0, 0.0), 0.5),
    ("lift", 0.10, (0.0, 0.0, 0.10), 0.0),
    ("carry", 0.14, (-0.12, 0.08, 0.0), 0.0),
    ("release", 0.08, (0.0, 0.03, -0.02), 0.0),
    ("retreat", 0.12, (0.0, 0.06, 0.05), 0.0),
    ("hold", 0.08, (0.0, 0.0, 0.0), 0.0),
)


def synthetic_demo(n: int = 250, rate_hz: float = 10.0, seed: int = 0, drift_counts: float = 40.0,
                   noise_counts: float = 3.0, skin_missing_rows: int = 0,
                   cycles: int = 1) -> SyntheticDemo:
    """A grasp of smooth straight moves with stops between phases, a tool orientation near 180
    degrees (rotation vectors flip sign there), and a skin with per-channel offsets (6300-7900
    counts), white noise, slow drift and four contacts: index+middle from the press to the
    release, thumb from the reorient to the release, palm during the lift. ``skin_missing_rows``
    leading rows have NaN skin (like legacy recordings). ``cycles`` > 1 repeats the grasp (each
    cycle returns to the start; names of later cycles get a ``#c`` suffix), e.g. a 10-minute
    demonstration of realistic speed for the benchmark."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz + 0.1 + rng.uniform(-0.003, 0.003, n)
    t.sort()
    cycles = max(1, int(cycles))
    back = -np.sum([ph[2] for ph in _SYNTH_PHASES], axis=0)
    phases = []
    for c in range(cycles):
        sfx = "" if c == 0 else f"#{c + 1}"
        for j, (name, share, dp, dyaw) in enumerate(_SYNTH_PHASES):
            if j == len(_SYNTH_PHASES) - 1 and c < cycles - 1:
                dp, dyaw = tuple(back), -sum(ph[3] for ph in _SYNTH_PHASES)
            phases.append((name + sfx, share, dp, dyaw))
    shares = np.array([ph[1] for ph in phases])
    starts = np.concatenate([[0], np.round(np.cumsum(shares) / shares.sum() * (n - 1))]).astype(int)
    boundaries = {ph[0]: int(starts[i]) for i, ph in enumerate(phases)}
    boundaries["end"] = n - 1
    pos = np.zeros((n, 3))
    yaw = np.zeros(n)
    cur = np.array([-0.45, -0.36, 0.30])
    cyaw = 0.0
    for i, (_, _, dp, dyaw) in enumerate(phases):
        a, b = starts[i], starts[i + 1]
        s = np.linspace(0.0, 1.0, b - a + 1)
        s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop, like a hand-guided motion
        pos[a:b + 1] = cur + s[:, None] * np.asarray(dp)
        yaw[a:b + 1] = cyaw + s * dyaw
        cur = cur + np.asarray(dp)
        cyaw += dyaw
    pos += rng.normal(0.0, 3e-5, pos.shape)
    # Tool pointing down (180 degrees about x), turned about base z: rotvec magnitude near pi.
    rot = Rotation.from_euler("z", yaw[:, None]) * Rotation.from_euler("x", math.pi - 0.05)
    pose = np.hstack([pos, rot.as_rotvec()])
    offsets = rng.uniform(6300, 7900, N_CHANNELS)
    tt = (t - t[0]) / max(t[-1] - t[0], 1e-9)
    drift = (drift_counts * (tt + 0.3 * np.sin(2 * np.pi * tt))[:, None]
             * rng.uniform(0.5, 1.0, N_CHANNELS))
    skin = offsets + drift + rng.normal(0.0, noise_counts, (n, N_CHANNELS))
    contacts = {}
    for c in range(cycles):
        sfx = "" if c == 0 else f"#{c + 1}"
        b = {k: boundaries[k + sfx] for k in ("press", "release", "reorient", "lift", "carry")}
        contacts["index" + sfx] = (b["press"], b["release"])
        contacts["middle" + sfx] = (b["press"], b["release"])
        contacts["thumb" + sfx] = (b["reorient"], b["release"])
        contacts["palm" + sfx] = (b["lift"], b["carry"])
    for key, (on, off) in contacts.items():
        g = key.split("#")[0]
        chs = list(CHANNEL_GROUPS[g])[:4] if g != "palm" else list(CHANNEL_GROUPS[g])
        amp = rng.uniform(80, 300, len(chs)) * rng.choice([-1.0, 1.0], len(chs))
        ramp = np.clip((np.arange(n) - on + 1) / 2.0, 0.0, 1.0) * (np.arange(n) <= off)
        skin[:, chs] += ramp[:, None] * amp[None, :]
    skin = np.round(skin)
    if skin_missing_rows:
        skin[:skin_missing_rows] = np.nan
    return SyntheticDemo(t, pose, skin, boundaries, contacts)
