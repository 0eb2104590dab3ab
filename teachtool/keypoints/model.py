"""What keypoint proposal works with: its settings, events, keypoints, the skin activity and
wrist motion it derives, and the proposal it returns; the input checks every entry point uses."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from teachtool.errors import UserError
from teachtool.types import CHANNEL_GROUPS, N_CHANNELS


FIRST_REASON = "first sample"
LAST_REASON = "last sample"
#: Reason of the last keypoint with ``until`` B (the full text names B): after it the
#: demonstration is replayed as recorded.
UNTIL_REASON = "end of the keyframed part"


@dataclass(frozen=True)
class ProposalSettings:
    """Thresholds of the proposal. Skin thresholds are in units of each channel's noise scale
    (robust standard deviation of its sample-to-sample change, ADC counts)."""

    #: Position tolerance of automatic mode: max distance between the demonstration and the
    #: interpolated keypoints, millimetres.
    tol_mm: float = 2.0
    #: Rotation tolerance of automatic mode: max geodesic angle, degrees.
    tol_deg: float = 2.0
    #: A channel is in contact once its deviation from baseline exceeds this many noise units...
    contact_on: float = 8.0
    #: ...and stays in contact until the deviation falls below this (hysteresis).
    contact_off: float = 4.0
    #: Contact needs this many consecutive samples at or above ``contact_on`` (a one-sample
    #: spike is noise, not contact).
    min_contact_samples: int = 2
    #: ...and the summed deviation of all channels (sum of |z|) must rise this many of its own
    #: resting spreads above its resting level (a single channel drifting or stepping by a few
    #: noise units while the skin as a whole is at rest is no contact)...
    aggregate_on: float = 4.0
    #: ...and the contact lasts while it stays above this many spreads (hysteresis).
    aggregate_off: float = 2.0
    #: Width of the bins of the drift-following baseline, seconds.
    baseline_window_s: float = 10.0
    #: Start (and end) of the demonstration assumed at rest for the first baseline pass, seconds.
    rest_window_s: float = 2.0
    #: Noise floor of a channel, ADC counts (integer ADCs can have zero sample-to-sample MAD).
    min_noise_counts: float = 1.0
    #: An aggregate-activity peak must rise by this fraction of the demonstration's largest
    #: aggregate activity above its surroundings (scipy ``find_peaks`` prominence).
    peak_prominence: float = 0.3
    #: The wrist is moving above this linear speed, mm/s ...
    move_mm_s: float = 5.0
    #: ... or above this angular speed, degrees/s.
    move_deg_s: float = 3.0
    #: A stop must last at least this many samples (shorter dips are not stops).
    min_still_samples: int = 2
    #: A still spell between two motions lasting this long (seconds) is a hold: both its ends
    #: are candidates of k mode (one keypoint in the middle would let the replay drift through
    #: the hold instead of stopping), a shorter one gives one candidate.
    hold_s: float = 2.0
    #: Turning angle of the wrist's path that counts as a direction change, degrees.
    turn_deg: float = 45.0
    #: Events this close (samples) are merged into one; a geometric pick snaps to an event this
    #: close.
    merge_samples: int = 3


DEFAULT_SETTINGS = ProposalSettings()


@dataclass(frozen=True)
class Event:
    """Something that happened at a sample: ``kind`` is one of contact_onset, contact_release,
    activity_peak (sensor events) or wrist_starts, wrist_stops, wrist_pauses, wrist_slows,
    direction_change (motion)."""

    index: int
    kind: str
    reason: str
    channels: tuple[int, ...] = ()
    #: A finger group joining or leaving a contact that goes on (another group stays in
    #: contact) without a clear change of the summed deviation: a lesser boundary than the
    #: contact's own onset, peak and release.
    minor: bool = False

    @property
    def sensor(self) -> bool:
        return self.kind in ("contact_onset", "contact_release", "activity_peak")


@dataclass(frozen=True)
class Keypoint:
    """A proposed keypoint: sample index into the demonstration and why it was chosen."""

    index: int
    reason: str


@dataclass
class SkinActivity:
    """The skin stream made comparable across channels and time.

    valid: (N,) rows with a full skin reading. baseline: (N, 32) counts. noise: (32,) counts.
    z: (N, 32) signed deviation from baseline in noise units (0 on invalid rows).
    contact: (N, 32) bool, per-channel contact (hysteresis, inside a rise of the summed
    deviation). aggregate: (N,) sum of |z| over channels in contact. total: (N,) sum of |z|
    over all channels; total_rest, total_spread: its resting level and robust spread (noise
    units), estimated from the samples with no channel above ``contact_on``; rest_spread:
    (32,) robust spread of each channel about its baseline at rest, counts (``noise`` is the
    larger of it and the sample-to-sample noise).
    """

    valid: np.ndarray
    baseline: np.ndarray
    noise: np.ndarray
    z: np.ndarray
    contact: np.ndarray
    aggregate: np.ndarray
    total: np.ndarray | None = None
    total_rest: float = 0.0
    total_spread: float = 1.0
    rest_spread: np.ndarray | None = None

    def group_contact(self) -> dict[str, np.ndarray]:
        """(N,) bool per finger group (``types.CHANNEL_GROUPS``): any channel of it in contact."""
        return {g: self.contact[:, list(ch)].any(axis=1) for g, ch in CHANNEL_GROUPS.items()}


@dataclass
class Motion:
    """Wrist motion from the pose: velocity (N, 3) m/s, linear speed (N,) m/s, angular speed (N,)
    rad/s, moving (N,) bool; move_m_s / move_rad_s: the speeds above which motion starts (the
    settings', or more where the pose jitters more at rest)."""

    velocity: np.ndarray
    speed_m_s: np.ndarray
    ang_speed_rad_s: np.ndarray
    moving: np.ndarray
    move_m_s: float = 0.005
    move_rad_s: float = 0.05236


@dataclass
class Proposal:
    """Result of ``propose_keypoints``: the keypoints, the interpolation error they leave (mm,
    degrees), every event found, and the skin/motion analysis (for class suggestions and plots)."""

    keypoints: list[Keypoint]
    max_error_mm: float
    max_error_deg: float
    events: list[Event]
    activity: SkinActivity
    motion: Motion
    settings: ProposalSettings = field(default_factory=ProposalSettings)

    @property
    def indices(self) -> list[int]:
        return [kp.index for kp in self.keypoints]


# --------------------------------------------------------------------------- input checks


def _check_inputs(t_s, pose, skin=None):
    t = np.asarray(t_s, dtype=float).reshape(-1)
    p = np.asarray(pose, dtype=float)
    n = len(t)
    if n < 2:
        raise UserError(f"a demonstration needs at least 2 samples, got {n}")
    if p.shape != (n, 6):
        raise UserError(f"pose must have shape ({n}, 6) (x, y, z m, rx, ry, rz rad), got {p.shape}")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(p)):
        raise UserError("sample times and poses must be finite (no NaN)")
    if np.any(np.diff(t) < 0):
        i = int(np.argmax(np.diff(t) < 0)) + 1
        raise UserError(
            f"sample times go backwards at sample {i} ({t[i - 1]:.3f} s -> {t[i]:.3f} s)")
    if skin is None:
        return t, p, None
    s = np.asarray(skin, dtype=float)
    if s.shape != (n, N_CHANNELS):
        raise UserError(f"skin must have shape ({n}, {N_CHANNELS}) (ADC counts), got {s.shape}")
    return t, p, s
