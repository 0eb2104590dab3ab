"""The session layout's names and bounds, and ``Recording``: the arrays of samples a demo.csv or
a trial's samples.csv holds."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator, Sequence

import numpy as np

from teachtool.types import N_CHANNELS, POSE_FIELDS, Sample


#: Version of the session layout written here; readers refuse newer ones. 2: outcome labels F3
#: and F4 follow the lab's order (F3 shift, F4 miss); sessions of schema 1 keep their own files
#: and are read and written with the old meaning (``types.label_for_schema``).
SCHEMA_VERSION = 2
#: Columns of demo.csv (and the first columns of a trial's samples.csv).
DEMO_COLUMNS: list[str] = ["n", "t", *POSE_FIELDS, *[f"s{i}" for i in range(N_CHANNELS)]]
SESSION_FILE = "session.toml"
DEMO_FILE = "demo.csv"
TEMPLATE_FILE = "template.toml"
TRIALS_DIR = "trials"
TRIAL_FILE = "trial.toml"
TRIAL_SAMPLES = "samples.csv"

#: Raw ADC counts are 16-bit unsigned.
COUNT_MIN, COUNT_MAX = 0.0, 65535.0
#: Pose sanity bound (metres / radians): a UR5 reaches < 1 m; a rotation vector's norm is <= pi,
#: but some drivers emit equivalent vectors slightly beyond, so allow a generous margin.
POSE_ABS_MAX = 10.0


@dataclass
class Recording:
    """Samples as arrays. ``n`` (N,) int sample index; ``t_s`` (N,) seconds since start;
    ``pose`` (N, 6) x, y, z metres and rx, ry, rz radians; ``skin`` (N, 32) float ADC counts,
    NaN where a row had no skin reading; ``extra`` named (N,) columns (trial files);
    ``warnings`` what the reader tolerated (torn last line, rows without skin)."""

    n: np.ndarray
    t_s: np.ndarray
    pose: np.ndarray
    skin: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.n.shape[0])

    def samples(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield Sample(int(self.n[i]), float(self.t_s[i]), self.pose[i].copy(),
                         self.skin[i].copy())

    @property
    def missing_skin(self) -> np.ndarray:
        """(N,) bool: rows with no skin reading."""
        return np.isnan(self.skin).any(axis=1) if len(self) else np.zeros(0, bool)

    @classmethod
    def empty(cls, extra_columns: Sequence[str] = ()) -> "Recording":
        return cls(np.zeros(0, int), np.zeros(0), np.zeros((0, 6)), np.zeros((0, N_CHANNELS)),
                   {c: np.zeros(0) for c in extra_columns}, [])

    @classmethod
    def from_samples(cls, samples: Sequence[Sample]) -> "Recording":
        if not samples:
            return cls.empty()
        return cls(
            np.array([s.n for s in samples], dtype=int),
            np.array([s.t_s for s in samples], dtype=float),
            np.array([np.asarray(s.pose, float) for s in samples]).reshape(-1, 6),
            np.array([skin_row(s.skin) for s in samples]).reshape(-1, N_CHANNELS),
        )


def skin_row(skin) -> np.ndarray:
    if skin is None:
        return np.full(N_CHANNELS, np.nan)
    a = np.asarray(skin, dtype=float).reshape(-1)
    if a.size == 0:
        return np.full(N_CHANNELS, np.nan)
    if a.size != N_CHANNELS:
        raise ValueError(f"skin reading has {a.size} values, expected {N_CHANNELS}")
    return a
