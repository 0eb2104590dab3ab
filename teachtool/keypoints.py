"""Keypoint proposal: where to cut a demonstration D into the simplified trajectory R.

The paper subsamples a kinaesthetic demonstration into keypoints at interaction 'inflection'
points. Here they are proposed from the data instead of typed by hand:

- **Sensor events** (skin): contact onsets and releases per finger group, and peaks of the
  aggregate contact activity. Raw ADC counts are first made comparable across channels and over
  time: a per-channel baseline that follows slow drift (see ``skin_activity``) is subtracted and
  the difference is divided by a per-channel noise scale, so thresholds are in noise units.
- **Motion events** (wrist pose): the wrist starts, stops, pauses or slows down between two
  motions, or changes direction.
- **Geometry**: points that keep linear interpolation between keypoints (slerp for rotations)
  close to the demonstration.

``propose_keypoints`` picks ``k`` segments (k + 1 keypoints, first and last sample included: the
paper's "seven keypoints" of Figure 5B are 7 segments between 8 points), or, in automatic mode,
the fewest keypoints it finds such that interpolation stays within a position/rotation tolerance
while keeping every sensor event. Every keypoint says why it was chosen.

Interpolation is what the replay does: position linear in time between keypoints at the
recorded sample times, rotation by slerp on the shortest arc (not component-wise: UR rotation
vectors flip sign through 180 degrees, where component-wise interpolation would swing the hand
through a different orientation). The error is measured at the same times (the replayed sample i
against demo sample i) as distance (mm) and geodesic angle (degrees), so a hand-guided motion
that speeds up and slows down along a straight line still needs keypoints to be reproduced in
time.

Editing helpers (add, remove, nudge, set) validate a keypoint list for the UI and the CLI and
raise ``UserError`` with a message saying what is wrong.

Inputs are arrays: ``t_s (N,)`` seconds, ``pose (N, 6)`` (x, y, z metres; rotation vector
radians, robot base frame), ``skin (N, 32)`` raw ADC counts, NaN where a row has no reading.
Pure functions over numpy/scipy: must not import torch, MuJoCo or Textual.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Iterable, Sequence

import numpy as np
from scipy import ndimage, signal
from scipy.spatial.transform import Rotation

from teachtool.errors import UserError
from teachtool.types import CHANNEL_GROUPS, N_CHANNELS

FIRST_REASON = "first sample"
LAST_REASON = "last sample"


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
    #: Contact runs shorter than this many samples are noise, not contact.
    min_contact_samples: int = 2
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
    contact: (N, 32) bool, per-channel contact (hysteresis). aggregate: (N,) sum of |z| over
    channels in contact.
    """

    valid: np.ndarray
    baseline: np.ndarray
    noise: np.ndarray
    z: np.ndarray
    contact: np.ndarray
    aggregate: np.ndarray

    def group_contact(self) -> dict[str, np.ndarray]:
        """(N,) bool per finger group (``types.CHANNEL_GROUPS``): any channel of it in contact."""
        return {g: self.contact[:, list(ch)].any(axis=1) for g, ch in CHANNEL_GROUPS.items()}


@dataclass
class Motion:
    """Wrist motion from the pose: velocity (N, 3) m/s, linear speed (N,) m/s, angular speed (N,)
    rad/s, moving (N,) bool."""

    velocity: np.ndarray
    speed_m_s: np.ndarray
    ang_speed_rad_s: np.ndarray
    moving: np.ndarray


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
        raise UserError(f"sample times go backwards at sample {i} ({t[i - 1]:.3f} s -> {t[i]:.3f} s)")
    if skin is None:
        return t, p, None
    s = np.asarray(skin, dtype=float)
    if s.shape != (n, N_CHANNELS):
        raise UserError(f"skin must have shape ({n}, {N_CHANNELS}) (ADC counts), got {s.shape}")
    return t, p, s


# --------------------------------------------------------------------------- rotations


def quaternions(rotvec: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (x, y, z, w) of (N, 3) rotation vectors, signs made continuous
    (q and -q are the same rotation; flipping keeps neighbours on the same hemisphere)."""
    q = Rotation.from_rotvec(np.asarray(rotvec, dtype=float).reshape(-1, 3)).as_quat()
    if len(q) > 1:
        flip = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
        sign = np.concatenate([[1.0], np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)])
        q = q * sign[:, None]
    return q


def slerp(qa: np.ndarray, qb: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(M, 4) quaternions on the shortest arc from ``qa`` to ``qb`` at fractions ``s`` (M,)."""
    s = np.asarray(s, dtype=float)
    d = float(np.dot(qa, qb))
    if d < 0.0:
        qb, d = -qb, -d
    if d > 0.9999995:  # nearly the same rotation: normalised lerp is exact to float precision
        q = qa[None, :] * (1.0 - s)[:, None] + qb[None, :] * s[:, None]
    else:
        om = math.acos(d)
        so = math.sin(om)
        q = (np.sin((1.0 - s) * om)[:, None] * qa + np.sin(s * om)[:, None] * qb) / so
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def angle_between(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) between rows of two quaternion arrays (..., 4)."""
    # |qa - qb| = 2 sin(theta / 4) on the same hemisphere: accurate for small angles, where
    # 2 acos(|qa . qb|) loses half the float digits.
    sign = np.where(np.sum(qa * qb, axis=-1) < 0, -1.0, 1.0)[..., None]
    chord = np.linalg.norm(qa - sign * qb, axis=-1)
    return 4.0 * np.arcsin(np.clip(chord / 2.0, 0.0, 1.0))


def continuous_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors of quaternions (N, 4), each chosen among its equivalents (rv and
    rv - 2*pi*rv/|rv|) to be closest to the previous one, so that a path through 180 degrees does
    not jump in rotation-vector space (a UR controller interpolating component-wise would spin)."""
    rv = Rotation.from_quat(q).as_rotvec()
    for i in range(1, len(rv)):
        a = np.linalg.norm(rv[i])
        if a < 1e-9:
            continue
        alt = rv[i] * (1.0 - 2.0 * math.pi / a)
        if np.linalg.norm(alt - rv[i - 1]) < np.linalg.norm(rv[i] - rv[i - 1]):
            rv[i] = alt
    return rv


# --------------------------------------------------------------------------- interpolation


def _fractions(t: np.ndarray, a: int, b: int) -> np.ndarray:
    dt = t[b] - t[a]
    if dt > 0:
        return (t[a:b + 1] - t[a]) / dt
    return np.linspace(0.0, 1.0, b - a + 1)  # repeated timestamps: fall back to sample count


def interpolate(t_s, pose, indices: Sequence[int]) -> np.ndarray:
    """Poses (M, 6) at samples ``indices[0]..indices[-1]`` by interpolating between the
    demonstration's poses at the keypoints (see ``interpolate_between``)."""
    t, p, _ = _check_inputs(t_s, pose)
    idx = validate_indices(indices, len(t), require_ends=False)
    return interpolate_between(t, idx, p[idx])


def interpolate_between(t_s, indices: Sequence[int], keypoint_poses) -> np.ndarray:
    """Poses (M, 6) at the sample times ``t_s[indices[0]..indices[-1]]`` passing through
    ``keypoint_poses`` (K, 6) at the keypoints: position linearly in time, rotation by slerp on
    the shortest arc (rotation vectors are not linear: a path through 180 degrees flips sign).
    Rotation vectors come out continuous from sample to sample."""
    t = np.asarray(t_s, dtype=float).reshape(-1)
    idx = validate_indices(indices, len(t), require_ends=False)
    kp = np.asarray(keypoint_poses, dtype=float)
    if kp.shape != (len(idx), 6):
        raise UserError(f"keypoint poses must have shape ({len(idx)}, 6), got {kp.shape}")
    q = Rotation.from_rotvec(kp[:, 3:]).as_quat()
    pos_out, q_out = [], []
    for j, (a, b) in enumerate(zip(idx[:-1], idx[1:])):
        s = _fractions(t, a, b)
        pos = kp[j, :3] + s[:, None] * (kp[j + 1, :3] - kp[j, :3])
        qq = slerp(q[j], q[j + 1], s)
        keep = slice(0, None) if not pos_out else slice(1, None)
        pos_out.append(pos[keep])
        q_out.append(qq[keep])
    if not pos_out:  # a single keypoint
        return kp[:1].copy()
    out = np.hstack([np.concatenate(pos_out), continuous_rotvec(np.concatenate(q_out))])
    # Keep the keypoints' own rotation vector at the first sample (continuity starts there).
    if np.linalg.norm(out[0, 3:] - kp[0, 3:]) > 1e-9:
        out[:, 3:] = _align_rotvec_start(out[:, 3:], kp[0, 3:])
    return out


def _align_rotvec_start(rv: np.ndarray, start: np.ndarray) -> np.ndarray:
    rv = rv.copy()
    rv[0] = start
    for i in range(1, len(rv)):
        a = np.linalg.norm(rv[i])
        if a < 1e-9:
            continue
        alt = rv[i] * (1.0 - 2.0 * math.pi / a)
        if np.linalg.norm(alt - rv[i - 1]) < np.linalg.norm(rv[i] - rv[i - 1]):
            rv[i] = alt
    return rv


def interpolation_error(t_s, pose, indices: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample error of interpolating between keypoints, over samples
    ``indices[0]..indices[-1]``: (position error metres (M,), rotation error radians (M,),
    geodesic angle)."""
    t, p, _ = _check_inputs(t_s, pose)
    idx = validate_indices(indices, len(t), require_ends=False)
    return _errors_of(_Track(t, p[:, :3], quaternions(p[:, 3:]), 1.0, 1.0), idx)


def max_error(t_s, pose, indices) -> tuple[float, float]:
    """(max position error mm, max rotation error degrees) of interpolating between keypoints."""
    pe, re = interpolation_error(t_s, pose, indices)
    return float(pe.max() * 1000.0), float(np.degrees(re.max()))


# --------------------------------------------------------------------------- skin


def _robust_noise(x: np.ndarray, floor: float) -> np.ndarray:
    """Per-channel noise scale (counts): MAD of sample-to-sample changes / sqrt(2). Changes, not
    levels, so offsets, drift and contact plateaus do not inflate it; the median ignores the few
    large steps at contact onsets."""
    d = np.diff(x, axis=0)
    # A repeated frame (every channel unchanged: the legacy recorder re-took the newest line when
    # none had arrived) is not a noise sample; counting its zero changes would shrink the scale.
    d = d[np.any(d != 0, axis=1)]
    if len(d) < 2:
        return np.full(x.shape[1], floor)
    # Median absolute change about zero: drift moves a channel by a small fraction of its noise
    # per sample, so centring on the median change first (a second median) buys nothing.
    mad = np.median(np.abs(d), axis=0)
    return np.maximum(1.4826 * mad / math.sqrt(2.0), floor)


def _anchor_medians(tv, xv, mask, t0, t1):
    """Per-channel median of the samples in [t0, t1] where ``mask`` holds (NaN where none).
    Sort-based: np.nanmedian goes through masked arrays and is ten times slower."""
    lo_i = int(np.searchsorted(tv, t0, side="left"))  # tv is sorted: a slice, no copy
    hi_i = int(np.searchsorted(tv, t1, side="right"))
    if hi_i <= lo_i:
        return None
    mk = mask[lo_i:hi_i]
    block = np.where(mk, xv[lo_i:hi_i], np.inf)
    block.sort(axis=0)
    cnt = mk.sum(axis=0)
    cols = np.arange(block.shape[1])
    lo = np.maximum((cnt - 1) // 2, 0)
    hi = np.maximum(cnt // 2, 0)
    med = 0.5 * (block[lo, cols] + block[hi, cols])
    return np.where(cnt > 0, med, np.nan)


def _baseline(tv, xv, noise, st: ProposalSettings):
    """Per-channel drift-following baseline (counts) at the valid samples.

    Pass 0 separates drift from contact by speed: drift changes a channel by a fraction of its
    noise per sample, a contact onset or release by many noise units within a sample or two. The
    pass-0 baseline integrates the sample-to-sample changes clipped to ``contact_off`` noise
    units, so it follows drift and noise but not steps, and is aligned to the median of the
    first ``rest_window_s`` (demonstrations start at rest, at the home pose).
    Passes 1-2: samples within ``contact_off`` noise units of the current baseline are 'rest';
    per-channel medians of the rest samples in ``baseline_window_s`` bins, each placed at the
    mean time of its samples, plus anchors at the start and the end (the demonstration ends
    at rest, after the release) are interpolated in time. Contact samples never pull the
    baseline, however long the contact lasts, as long as some rest remains on either side."""
    m = len(tv)
    allm = np.ones_like(xv, dtype=bool)
    w = st.rest_window_s
    a0 = _anchor_medians(tv, xv, allm, tv[0], tv[0] + w)
    a1 = _anchor_medians(tv, xv, allm, tv[-1] - w, tv[-1])
    c0 = min(tv[0] + w / 2, tv[-1])
    c1 = max(tv[-1] - w / 2, tv[0])
    c = st.contact_off * noise[None, :]
    d = np.clip(np.diff(xv, axis=0), -c, c)
    base = np.vstack([np.zeros((1, xv.shape[1])), np.cumsum(d, axis=0)])
    early = tv <= tv[0] + w
    base += np.median(xv[early] - base[early], axis=0)[None, :]
    span = tv[-1] - tv[0]
    nb = max(1, int(math.ceil(span / st.baseline_window_s)))
    # Bins of equal sample count (the rate is steady), padded to a (nb, L, channels) block so
    # that one sort gives every bin's masked median.
    L = int(math.ceil(m / nb))
    pad = nb * L - m
    xb = np.concatenate([xv, np.zeros((pad, xv.shape[1]))]).reshape(nb, L, -1)
    tb = np.concatenate([tv, np.full(pad, tv[-1])]).reshape(nb, L)
    valid_b = np.concatenate([np.ones(m, bool), np.zeros(pad, bool)]).reshape(nb, L)
    cnt_b = valid_b.sum(axis=1)
    # Bin medians from every other sample once bins are long: the median of 50+ rest samples
    # hardly moves, and the sort is most of the baseline's cost.
    step = 2 if L >= 64 else 1
    cols = np.arange(xv.shape[1])
    for _ in range(2):
        rest = np.abs(xv - base) < st.contact_off * noise[None, :]
        rb = np.concatenate([rest, np.zeros((pad, xv.shape[1]), bool)]).reshape(nb, L, -1)
        rb = rb[:, ::step]
        srt = np.where(rb, xb[:, ::step], np.inf)
        srt.sort(axis=1)
        nr = rb.sum(axis=1)  # (nb, channels)
        lo = np.maximum((nr - 1) // 2, 0)
        hi = np.maximum(nr // 2, 0)
        bi = np.arange(nb)[:, None]
        med = 0.5 * (srt[bi, lo, cols[None, :]] + srt[bi, hi, cols[None, :]])
        with np.errstate(invalid="ignore", divide="ignore"):
            # Each knot sits at the mean time of the rest samples it summarises (per channel):
            # at the bin centre it would be biased wherever drift is steep and rest is lopsided.
            mt = (rb * tb[:, ::step, None]).sum(axis=1) / nr
        enough = nr >= np.maximum(3, 0.2 * cnt_b / step)[:, None]
        med = np.where(enough, med, np.nan)
        k0 = _masked_or(_anchor_medians(tv, xv, rest, tv[0], tv[0] + w), a0)
        k1 = _masked_or(_anchor_medians(tv, xv, rest, tv[-1] - w, tv[-1]), a1)
        kt = np.vstack([np.full(xv.shape[1], c0), mt, np.full(xv.shape[1], c1)])
        kv = np.vstack([k0, med, k1])
        new = np.empty_like(base)
        for c in range(xv.shape[1]):
            ok = np.isfinite(kv[:, c]) & np.isfinite(kt[:, c])
            if not ok.any():
                new[:, c] = base[:, c]
                continue
            order = np.argsort(kt[ok, c], kind="stable")
            new[:, c] = np.interp(tv, kt[ok, c][order], kv[ok, c][order])
        base = new
    return base


def _masked_or(v, fallback):
    if v is None:
        return fallback
    return np.where(np.isfinite(v), v, fallback)


def skin_activity(t_s, skin, settings: ProposalSettings = DEFAULT_SETTINGS) -> SkinActivity:
    """Baseline, noise scale, standardised deviation and per-channel contact of a skin stream.

    Rows containing NaN (no reading: legacy recordings start without skin values; a replay
    tick without a frame) are invalid: no baseline contribution, z = 0, no contact."""
    st = settings
    t = np.asarray(t_s, dtype=float).reshape(-1)
    s = np.asarray(skin, dtype=float)
    n = len(t)
    valid = np.all(np.isfinite(s), axis=1)
    base = np.full_like(s, np.nan)
    z = np.zeros_like(s)
    noise = np.full(s.shape[1], st.min_noise_counts)
    if valid.sum() >= 2:
        tv, xv = t[valid], s[valid]
        noise = _robust_noise(xv, st.min_noise_counts)
        bv = _baseline(tv, xv, noise, st)
        base[valid] = bv
        z[valid] = (xv - bv) / noise[None, :]
    a = np.abs(z)
    # Hysteresis per channel: runs above contact_off (in time) that reach contact_on somewhere.
    above = a >= st.contact_off
    labels, nlab = ndimage.label(above, structure=np.array([[0, 1, 0]] * 3))
    contact = np.zeros_like(above)
    if nlab:
        seeds = np.unique(labels[(a >= st.contact_on) & above])
        seeds = seeds[seeds > 0]
        sizes = np.bincount(labels.ravel(), minlength=nlab + 1)
        keep = np.zeros(nlab + 1, dtype=bool)
        keep[seeds] = True
        keep &= sizes >= st.min_contact_samples
        keep[0] = False
        contact = keep[labels]
    agg = np.where(contact, a, 0.0).sum(axis=1)
    return SkinActivity(valid=valid, baseline=base, noise=noise, z=z, contact=contact,
                        aggregate=agg)


def _channels_text(chs: Iterable[int]) -> str:
    return ",".join(str(c) for c in sorted(chs))


def sensor_events(t_s, skin, settings: ProposalSettings = DEFAULT_SETTINGS,
                  activity: SkinActivity | None = None) -> list[Event]:
    """Contact onsets and releases per finger group and peaks of aggregate activity, sorted by
    sample. Onsets of several groups within ``merge_samples`` become one event."""
    st = settings
    act = activity if activity is not None else skin_activity(t_s, skin, st)
    n = len(act.valid)
    m = st.merge_samples
    raw: list[tuple[int, str, str, tuple[int, ...]]] = []
    for g, chs in CHANNEL_GROUPS.items():
        cc = act.contact[:, list(chs)]
        gc = cc.any(axis=1)
        d = np.diff(gc.astype(np.int8))
        # Contact already present when the stream starts (after rows without skin) is no onset.
        d[(d == 1) & ~act.valid[:-1]] = 0
        for i in np.flatnonzero(d == 1) + 1:
            w = cc[i:min(n, i + m + 1)].any(axis=0)
            raw.append((int(i), "contact_onset", g, tuple(int(chs[j]) for j in np.flatnonzero(w))))
        for i in np.flatnonzero(d == -1):
            # The last contact sample: the pose where the interaction ends.
            w = cc[max(0, i - m):i + 1].any(axis=0)
            raw.append((int(i), "contact_release", g,
                        tuple(int(chs[j]) for j in np.flatnonzero(w))))
    events: list[Event] = []
    for kind in ("contact_onset", "contact_release"):
        items = sorted((r for r in raw if r[1] == kind), key=lambda r: r[0])
        groups: list[list] = []
        for r in items:
            if groups and r[0] - groups[-1][-1][0] <= m:
                groups[-1].append(r)
            else:
                groups.append([r])
        word = "contact onset" if kind == "contact_onset" else "contact release"
        for grp in groups:
            idx = grp[0][0]
            parts = [f"{r[2]} (ch {_channels_text(r[3])})" for r in grp]
            chans = tuple(sorted({c for r in grp for c in r[3]}))
            events.append(Event(idx, kind, f"{word}: " + ", ".join(parts), chans))
    agg = act.aggregate
    top = float(agg.max()) if len(agg) else 0.0
    if top > 0:
        peaks, _ = signal.find_peaks(agg, prominence=max(st.contact_on, st.peak_prominence * top),
                                     distance=max(1, m))
        for i in peaks:
            chs = np.flatnonzero(act.contact[i])
            strongest = chs[np.argsort(-np.abs(act.z[i, chs]))][:3]
            events.append(Event(int(i), "activity_peak",
                                f"peak of aggregate activity (ch {_channels_text(strongest)})",
                                tuple(int(c) for c in chs)))
    events.sort(key=lambda e: (e.index, e.kind))
    return events


# --------------------------------------------------------------------------- motion


def wrist_motion(t_s, pose, settings: ProposalSettings = DEFAULT_SETTINGS) -> Motion:
    """Velocity, linear and angular speed (central differences over the sample times) and a
    moving flag (above ``move_mm_s`` or ``move_deg_s``; stops shorter than
    ``min_still_samples`` are bridged)."""
    st = settings
    t, p, _ = _check_inputs(t_s, pose)
    n = len(t)
    tt = t.copy()
    if np.any(np.diff(tt) <= 0):  # repeated timestamps: spread them so gradients stay finite
        tt = tt + np.arange(n) * 1e-6
    vel = np.gradient(p[:, :3], tt, axis=0)
    q = quaternions(p[:, 3:])
    ang = np.zeros(n)
    if n >= 3:
        ang[1:-1] = angle_between(q[2:], q[:-2]) / (tt[2:] - tt[:-2])
    ang[0] = angle_between(q[1], q[0]) / (tt[1] - tt[0])
    ang[-1] = angle_between(q[-1], q[-2]) / (tt[-1] - tt[-2])
    speed = np.linalg.norm(vel, axis=1)
    moving = (speed > st.move_mm_s / 1000.0) | (ang > math.radians(st.move_deg_s))
    # Bridge short still runs (a single slow sample inside a motion is not a stop).
    still = ~moving
    lab, nl = ndimage.label(still)
    if nl:
        sizes = np.bincount(lab.ravel(), minlength=nl + 1)
        short = sizes < st.min_still_samples
        short[0] = False
        # Still runs at the very start/end are kept whatever their length (rest at home).
        for edge in (lab[0], lab[-1]):
            if edge:
                short[edge] = False
        moving = moving | short[lab]
    return Motion(velocity=vel, speed_m_s=speed, ang_speed_rad_s=ang, moving=moving)


def _times(t_s, n: int) -> np.ndarray:
    t = np.asarray(t_s, dtype=float).reshape(-1)
    return t if len(t) == n and n > 1 else np.arange(max(n, 2)) * 0.1


def motion_events(t_s, pose, settings: ProposalSettings = DEFAULT_SETTINGS,
                  motion: Motion | None = None) -> list[Event]:
    """Wrist starts (last still sample before motion), stops (first still sample), pauses and
    slow-downs (speed minima below 30 % of the motion within 2 s on both sides) and direction
    changes (local maxima of the turning angle of the path above ``turn_deg``)."""
    st = settings
    mo = motion if motion is not None else wrist_motion(t_s, pose, st)
    mv = mo.moving
    n = len(mv)
    d = np.diff(mv.astype(np.int8))
    ev = [Event(int(i), "wrist_starts", "wrist starts") for i in np.flatnonzero(d == 1)]
    ev += [Event(int(i) + 1, "wrist_stops", "wrist stops") for i in np.flatnonzero(d == -1)]
    # Pauses and slow-downs: minima of the wrist's speed (in units of the moving thresholds)
    # well below the motion on both sides. A hand-guided or scripted operator slows down or
    # stops between interactions, so these are the likeliest phase boundaries, and they sit in
    # the middle of a stop where the start/stop threshold crossings bracket it.
    sn = np.maximum(mo.speed_m_s / (st.move_mm_s / 1000.0),
                    mo.ang_speed_rad_s / math.radians(st.move_deg_s))
    if n >= 5:
        sm = np.convolve(np.pad(sn, 1, mode="edge"), np.ones(3) / 3.0, mode="valid")
        win = max(2, int(round(2.0 / max(float(np.median(np.diff(_times(t_s, n)))), 1e-3))))
        mins, _ = signal.find_peaks(-sm, distance=max(1, st.merge_samples))
        for i in mins:
            before = sm[max(0, i - win):i]
            after = sm[i + 1:i + 1 + win]
            if len(before) == 0 or len(after) == 0:
                continue
            ref = min(before.max(), after.max())
            if ref < 2.0 or sm[i] > 0.3 * ref:
                continue  # not a real slow-down between two motions
            if sm[i] < 1.0:
                ev.append(Event(int(i), "wrist_pauses", "wrist pauses"))
            else:
                v_mm = mo.speed_m_s[i] * 1000.0
                ev.append(Event(int(i), "wrist_slows", f"wrist slows ({v_mm:.0f} mm/s)"))
    # Direction changes: angle between the mean velocity over the w samples before and after.
    w = 2
    if n > 2 * w + 1:
        v = mo.velocity
        cs = np.vstack([np.zeros((1, 3)), np.cumsum(v, axis=0)])
        i = np.arange(w, n - w)
        before = cs[i] - cs[i - w]
        after = cs[i + w + 1] - cs[i + 1]
        nb = np.linalg.norm(before, axis=1)
        na = np.linalg.norm(after, axis=1)
        fast = st.move_mm_s / 1000.0 * w
        ok = (nb > fast) & (na > fast)
        cosang = np.einsum("ij,ij->i", before, after) / np.maximum(nb * na, 1e-12)
        turn = np.where(ok, np.degrees(np.arccos(np.clip(cosang, -1, 1))), 0.0)
        full = np.zeros(n)
        full[i] = turn
        peaks, _ = signal.find_peaks(np.concatenate([[0.0], full, [0.0]]), height=st.turn_deg,
                                     distance=max(1, st.merge_samples))
        for pk in peaks - 1:
            ev.append(Event(int(pk), "direction_change", f"direction change ({full[pk]:.0f}°)"))
    ev.sort(key=lambda e: e.index)
    return ev


# --------------------------------------------------------------------------- selection


class _Track:
    """The demonstration prepared for batched segment errors. Every segment question (the worst
    sample of many segments, their squared errors, the error a split leaves) is answered for all
    segments in one vectorised pass: a Python loop per segment would cost ~30 µs each, and a
    10-minute demonstration needs a thousand keypoints at 2 mm."""

    def __init__(self, t, pos, q, tol_m: float, tol_rad: float):
        self.t, self.pos, self.q = t, pos, q
        self.tol_m, self.tol_rad = tol_m, tol_rad

    def batch(self, a, b, max_samples: int | None = None):
        """Errors of segments a[k]..b[k] (a < b; they may overlap).

        Returns (emax (S,) worst normalised error, argmax (S,) its sample, sse (S,) sum of
        squared normalised errors, flat) where flat = (starts, samp, perr m, rerr rad) over the
        evaluated samples, segment k occupying flat[starts[k]:starts[k] + its count]. With
        ``max_samples`` each segment is evaluated at no more than that many evenly spread samples
        (its sse scaled to the full length): for ranking splits, never for tolerance checks."""
        a = np.asarray(a, dtype=int).reshape(-1)
        b = np.asarray(b, dtype=int).reshape(-1)
        S = len(a)
        if S == 0:
            z = np.zeros(0)
            return z, np.zeros(0, dtype=int), z, (np.zeros(0, dtype=int), np.zeros(0, dtype=int),
                                                   z, z)
        t, pos, q = self.t, self.pos, self.q
        L = b - a + 1
        M = np.minimum(L, max_samples) if max_samples else L
        starts = np.concatenate([[0], np.cumsum(M)[:-1]])
        T = int(M.sum())
        seg = np.repeat(np.arange(S), M)
        kk = np.arange(T) - starts[seg]
        if max_samples:
            off = np.rint(kk * (L[seg] - 1) / np.maximum(M[seg] - 1, 1)).astype(int)
        else:
            off = kk
        samp = a[seg] + off
        dt = t[b] - t[a]
        timed = dt > 0
        s = np.where(timed[seg], (t[samp] - t[a][seg]) / np.where(timed, dt, 1.0)[seg],
                     off / np.maximum(L - 1, 1)[seg])  # repeated timestamps: by sample count
        pa, pb = pos[a], pos[b]
        lin = pa[seg] + s[:, None] * (pb - pa)[seg]
        perr = np.linalg.norm(lin - pos[samp], axis=1)
        qa, qb = q[a], q[b].copy()
        d = np.einsum("ij,ij->i", qa, qb)
        qb[d < 0] *= -1.0
        om = np.arccos(np.clip(np.abs(d), 0.0, 1.0))
        so = np.sin(om)
        near = so < 1e-6  # the same rotation: normalised lerp is exact
        oms, sos, nears = om[seg], np.where(near, 1.0, so)[seg], near[seg]
        w1 = np.where(nears, 1.0 - s, np.sin((1.0 - s) * oms) / sos)
        w2 = np.where(nears, s, np.sin(s * oms) / sos)
        qi = w1[:, None] * qa[seg] + w2[:, None] * qb[seg]
        qi /= np.linalg.norm(qi, axis=1, keepdims=True)
        rerr = angle_between(qi, q[samp])
        en_p, en_r = perr / self.tol_m, rerr / self.tol_rad
        e = np.maximum(en_p, en_r)
        emax = np.maximum.reduceat(e, starts)
        sse = np.add.reduceat(en_p ** 2 + en_r ** 2, starts) * (L / M)
        hit = np.flatnonzero(e >= emax[seg])
        first = hit[np.searchsorted(seg[hit], np.arange(S))]
        return emax, samp[first], sse, (starts, samp, perr, rerr)


def _segments_of(idx: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(idx, dtype=int)
    return arr[:-1], arr[1:]


def _snap_batch(j, a, b, e_at, cand: np.ndarray, m: int) -> np.ndarray:
    """For each geometric pick j (inside a..b), the nearest candidate event within ``m`` samples,
    strictly inside the segment and carrying at least half the pick's error; else j."""
    if not len(cand) or not len(j):
        return j
    p = np.searchsorted(cand, j)
    lo = cand[np.clip(p - 1, 0, len(cand) - 1)]
    hi = cand[np.clip(p, 0, len(cand) - 1)]
    c = np.where(np.abs(lo - j) <= np.abs(hi - j), lo, hi)
    ok = (np.abs(c - j) <= m) & (c > a) & (c < b)
    if ok.any():
        ok[ok] &= e_at(np.flatnonzero(ok), c[ok]) >= 0.5 * e_at(np.flatnonzero(ok), j[ok])
    return np.where(ok, c, j)


def _k_candidates(t, mo: Motion, events: list[Event], n: int, st: ProposalSettings):
    """Candidate keypoints of k mode in order of trust: (1) one per pause of the wrist (a still
    spell between two motions: its slowest pause event, else its slowest sample; both ends of a
    hold longer than 2 s), (2) skin events, (3) every other motion event. Returns (tiers,
    still-spell labels (N,; 0 outside spells and on holds) that group candidates of which only
    one may be picked, extra pause events {index: reason} for spells that had no pause event)."""
    still_lab, nl = ndimage.label(~mo.moving)
    sn = np.maximum(mo.speed_m_s / (st.move_mm_s / 1000.0),
                    mo.ang_speed_rad_s / math.radians(st.move_deg_s))
    pauses = {e.index for e in events if e.kind == "wrist_pauses"}
    tier1, extra = [], {}
    objs = ndimage.find_objects(still_lab)
    group = still_lab.copy()
    for sl in objs:
        if sl is None:
            continue
        a, b = sl[0].start, sl[0].stop - 1
        if a == 0 or b == n - 1:
            continue  # rest before the first or after the last motion: the ends cover it
        if t[b] - t[a] > 2.0:
            tier1 += [a, b]
            group[a:b + 1] = 0  # a hold: both ends are keypoints, not one per spell
            continue
        inside = sorted(p for p in pauses if a <= p <= b)
        if inside:
            tier1.append(min(inside, key=lambda p: sn[p]))
        else:
            i = a + int(np.argmin(sn[a:b + 1]))
            tier1.append(i)
            extra[i] = "wrist pauses"
    tier2 = sorted({e.index for e in events if e.sensor})
    used = set(tier1) | set(tier2)
    tier3 = sorted({e.index for e in events if not e.sensor} - used)
    tiers = [np.array([i for i in tr if 0 < i < n - 1], dtype=int)
             for tr in (sorted(set(tier1)), tier2, tier3)]
    return tiers, group, {i: r for i, r in extra.items() if 0 < i < n - 1}


def _best_event_split(trk: _Track, idx: list[int], cand: np.ndarray,
                      cache: dict[int, tuple[int, int, float]]) -> int | None:
    """The candidate whose insertion removes the most squared error over the whole
    demonstration (None when no candidate lies strictly inside a segment). Squared errors are
    estimated on at most 32 samples per segment (ranking only); ``cache`` keeps each
    candidate's gain until its segment is split."""
    arr = np.asarray(idx, dtype=int)
    cand = cand[~np.isin(cand, arr)]
    if not len(cand):
        return None
    pos_ = np.searchsorted(arr, cand)
    a, b = arr[pos_ - 1], arr[pos_]
    stale = np.array([cache.get(int(c), (-1, -1, 0.0))[:2] != (int(aa), int(bb))
                      for c, aa, bb in zip(cand, a, b)], dtype=bool)
    if stale.any():
        cs, as_, bs = cand[stale], a[stale], b[stale]
        _, _, sse, _ = trk.batch(np.concatenate([as_, as_, cs]), np.concatenate([bs, cs, bs]),
                                 max_samples=32)
        m = len(cs)
        gain = sse[:m] - sse[m:2 * m] - sse[2 * m:]
        for c, aa, bb, g in zip(cs, as_, bs, gain):
            cache[int(c)] = (int(aa), int(bb), float(g))
    gains = np.array([cache[int(c)][2] for c in cand])
    return int(cand[int(np.argmax(gains))])


def _auto_select(trk: _Track, n: int, mandatory: set[int], cand: np.ndarray,
                 m: int) -> list[int]:
    """Split every segment whose worst sample is out of tolerance at that sample (snapped to a
    nearby event), until none is: the recursive Ramer-Douglas-Peucker order, done a level at a
    time for all segments together."""
    idx = set(mandatory)
    A, B = _segments_of(sorted(idx))
    keep = B - A > 1
    A, B = A[keep], B[keep]
    while len(A):
        emax, amax, _, (starts, _, perr, rerr) = trk.batch(A, B)
        bad = (emax > 1.0) & (amax > A) & (amax < B)
        if not bad.any():
            break
        sidx = np.flatnonzero(bad)
        a, b, j = A[bad], B[bad], amax[bad]

        def e_at(rows, samples, sidx=sidx, a=a, starts=starts, perr=perr, rerr=rerr):
            f = starts[sidx[rows]] + (samples - a[rows])
            return np.maximum(perr[f] / trk.tol_m, rerr[f] / trk.tol_rad)

        j = _snap_batch(j, a, b, e_at, cand, m)
        idx.update(int(x) for x in j)
        A = np.concatenate([a, j])
        B = np.concatenate([j, b])
        keep = B - A > 1
        A, B = A[keep], B[keep]
    return sorted(idx)


def _prune(trk: _Track, idx: list[int], mandatory: set[int]) -> list[int]:
    """Drop every keypoint whose removal keeps the merged segment within tolerance. Alternate
    positions are tried together (removing non-neighbours never changes each other's merged
    segment); after the first pass only the neighbours of removed keypoints are tried again,
    until nothing more can go."""
    arr = np.asarray(idx, dtype=int)
    dirty = np.ones(len(arr), dtype=bool)  # per position: worth trying (again)
    for _ in range(400):
        removed = False
        for parity in (1, 0):
            mand = np.isin(arr, list(mandatory))
            posn = np.arange(1, len(arr) - 1)
            posn = posn[(posn % 2 == parity) & ~mand[posn] & dirty[posn]]
            if not len(posn):
                continue
            emax, _, _, _ = trk.batch(arr[posn - 1], arr[posn + 1])
            dirty[posn] = False
            drop = posn[emax <= 1.0]
            if len(drop):
                # The neighbours of a removed keypoint get a longer merged segment to test.
                nb = np.zeros(len(arr), dtype=bool)
                nb[drop - 1] = True
                nb[np.minimum(drop + 1, len(arr) - 1)] = True
                dirty |= nb
                keep = np.ones(len(arr), dtype=bool)
                keep[drop] = False
                arr, dirty = arr[keep], dirty[keep]
                removed = True
        if not removed:
            break
    return [int(x) for x in arr]


def propose_keypoints(t_s, pose, skin=None, k: int | None = None,
                      settings: ProposalSettings = DEFAULT_SETTINGS) -> Proposal:
    """Propose keypoints for a demonstration.

    ``k`` given: exactly ``k`` segments, i.e. ``k + 1`` keypoints including the first and last
    sample (the paper's seven keypoints = ``k=7`` gives 8 indices). Keypoints are added one at a
    time, each the event that removes the most squared interpolation error (position in units of
    ``tol_mm``, rotation in units of ``tol_deg``), drawing first on pauses of the wrist (one per
    still spell between motions: operators stop between interactions), then on skin events, then
    on the other motion events; when no event is left inside any segment, at the sample where
    interpolation deviates most. A pause, not a contact onset, comes first because contact
    usually begins mid-motion while the phase changes where the wrist stops.

    ``k`` None (automatic): every sensor event is a keypoint; every segment whose worst sample
    is out of tolerance is then split there (snapped to a motion or sensor event within
    ``merge_samples``), recursively, and finally every added point whose removal keeps its
    merged segment within tolerance is dropped again (split-then-prune: few keypoints, not a
    proven minimum).

    ``skin`` None or all-NaN: motion and geometry only.
    """
    st = settings
    t, p, s = _check_inputs(t_s, pose, skin)
    n = len(t)
    if s is None:
        s = np.full((n, N_CHANNELS), np.nan)
    if k is not None:
        if int(k) != k or k < 1:
            raise UserError(f"k must be a whole number of segments >= 1, got {k}")
        k = int(k)
        if k > n - 1:
            raise UserError(f"k={k} segments need at least {k + 1} samples; the demonstration has {n}")
    if st.tol_mm <= 0 or st.tol_deg <= 0:
        raise UserError("tolerances must be positive (--tol-mm, --tol-deg)")
    act = skin_activity(t, s, st)
    mo = wrist_motion(t, p, st)
    sev = sensor_events(t, s, st, act)
    mev = motion_events(t, p, st, mo)
    events = sorted(sev + mev, key=lambda e: (e.index, e.kind))
    q = quaternions(p[:, 3:])
    trk = _Track(t, p[:, :3], q, st.tol_mm / 1000.0, math.radians(st.tol_deg))
    cand = np.array(sorted({e.index for e in events if 0 < e.index < n - 1}), dtype=int)
    extra: dict[int, str] = {}
    if k is None:
        mandatory = {0, n - 1} | {e.index for e in sev}
        idx = _prune(trk, _auto_select(trk, n, mandatory, cand, st.merge_samples), mandatory)
    else:
        tiers, still_lab, extra = _k_candidates(t, mo, events, n, st)
        idx = [0, n - 1]
        gains: dict[int, tuple[int, int, float]] = {}
        while len(idx) < k + 1:
            # The events (pauses, stops, contacts, turns) are where interactions change, so
            # pick among them by the squared error they remove; a max-error pick would chase the
            # speed profile of each motion rather than its boundaries. One keypoint per stop:
            # the other events of its still spell and those within merge_samples leave the pool.
            c = None
            for tier in tiers:
                c = _best_event_split(trk, idx, tier, gains)
                if c is not None:
                    break
            if c is None:
                A, B = _segments_of(idx)
                emax, amax, _, _ = trk.batch(A, B)
                w = int(np.argmax(emax))
                c = int(amax[w])
                if not A[w] < c < B[w]:  # no deviation anywhere: halve the longest segment
                    w = int(np.argmax(B - A))
                    c = int((A[w] + B[w]) // 2)
            else:
                for ti, tier in enumerate(tiers):
                    drop = np.abs(tier - c) <= st.merge_samples
                    if still_lab[c]:
                        drop |= still_lab[tier] == still_lab[c]
                    tiers[ti] = tier[~drop]
            idx = sorted(set(idx) | {c})
    have = {e.index for e in events}
    events += [Event(i, "wrist_pauses", extra[i]) for i in idx if i in extra and i not in have]
    events.sort(key=lambda e: (e.index, e.kind))
    kps = _with_reasons(trk, idx, n, events, st.merge_samples)
    pe, re = _errors_of(trk, idx)
    return Proposal(kps, float(pe.max() * 1000.0), float(np.degrees(re.max())), events, act, mo,
                    st)


def _errors_of(trk: _Track, idx: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample (position m, rotation rad) errors over samples idx[0]..idx[-1]."""
    A, B = _segments_of(idx)
    pe = np.zeros(int(idx[-1]) - int(idx[0]) + 1)
    re = np.zeros_like(pe)
    if len(A):
        _, _, _, (_, samp, perr, rerr) = trk.batch(A, B)
        np.maximum.at(pe, samp - idx[0], perr)
        np.maximum.at(re, samp - idx[0], rerr)
    return pe, re


def _with_reasons(trk: _Track, idx: list[int], n: int, events: list[Event],
                  merge: int = 3) -> list[Keypoint]:
    idx_set = set(idx)
    near: dict[int, list[str]] = {}
    by_index: dict[int, list[Event]] = {}
    for ev in events:
        by_index.setdefault(ev.index, []).append(ev)
    # Samples with a skin event within merge samples (so most keypoints skip the neighbour scan).
    smask = np.zeros(n + 2 * merge + 1)
    for ev in events:
        if ev.sensor:
            smask[ev.index:ev.index + 2 * merge + 1] = 1.0
    near_sensor = smask[merge:merge + n] > 0
    parts_of: list[list[str]] = []
    plain = []
    for j, i in enumerate(idx):
        parts = []
        if i == 0:
            parts.append(FIRST_REASON)
        if i == n - 1:
            parts.append(LAST_REASON)
        # Sensor reasons first: they name the interaction.
        evs = sorted(by_index.get(i, []), key=lambda e: (not e.sensor, e.kind))
        parts += [e.reason for e in evs]
        if not parts:
            plain.append(j)
        parts_of.append(parts)
        if not near_sensor[i]:
            continue
        # Skin events just beside a keypoint (not keypoints themselves) say what it is near.
        for d in range(1, merge + 1):
            for jj in (i - d, i + d):
                if jj in idx_set:
                    continue
                for e in by_index.get(jj, []):
                    if e.sensor:
                        when = f"{d} sample{'s' if d > 1 else ''} {'later' if jj > i else 'earlier'}"
                        near.setdefault(j, []).append(f"{e.reason} {when}")
    if plain:
        pj = np.asarray(plain)
        arr = np.asarray(idx)
        a, b, c = arr[pj - 1], arr[pj + 1], arr[pj]
        _, _, _, (starts, _, perr, rerr) = trk.batch(a, b)
        f = starts + (c - a)
        for j, pe_, re_ in zip(plain, perr[f], rerr[f]):
            parts_of[j].append(f"largest deviation from a straight path ({pe_ * 1000:.1f} mm, "
                               f"{math.degrees(re_):.1f}°)")
    for j, extra in near.items():
        parts_of[j] += extra[:2]
    return [Keypoint(i, "; ".join(parts)) for i, parts in zip(idx, parts_of)]


# --------------------------------------------------------------------------- scoring


def score_keypoints(indices: Sequence[int], boundaries: Iterable[int], tol_samples: int = 3) -> int:
    """How many proposed keypoints lie within ``tol_samples`` samples of a ground-truth boundary
    (e.g. a scripted twin demo's ``phase_boundaries``)."""
    b = np.asarray(sorted(int(x) for x in boundaries), dtype=int)
    if len(b) == 0:
        return 0
    return int(sum(np.min(np.abs(b - int(i))) <= tol_samples for i in indices))


# --------------------------------------------------------------------------- editing


def validate_indices(indices: Sequence[int], n: int, require_ends: bool = True) -> list[int]:
    """Check a keypoint list against a demonstration of ``n`` samples: whole numbers, strictly
    increasing (sorted, no duplicates), within 0..n-1, and (``require_ends``) starting at 0 and
    ending at n-1. Returns it as a list of ints; raises UserError saying what is wrong."""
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
    for pos_ in range(1, len(out)):
        if out[pos_] == out[pos_ - 1]:
            raise UserError(f"keypoint {pos_}: sample {out[pos_]} is listed twice")
        if out[pos_] < out[pos_ - 1]:
            raise UserError(f"keypoints must be in increasing order: keypoint {pos_} (sample "
                            f"{out[pos_]}) comes after sample {out[pos_ - 1]}")
    if require_ends:
        if out[0] != 0:
            raise UserError(f"the first keypoint must be the first sample (0), got {out[0]}")
        if out[-1] != n - 1:
            raise UserError(f"the last keypoint must be the last sample ({n - 1}), got {out[-1]}")
    return out


def set_keypoints(indices: Sequence[int], n: int,
                  previous: Sequence[Keypoint] = ()) -> list[Keypoint]:
    """A whole new keypoint list (validated). Indices that were already keypoints keep their
    reasons; new ones are 'set by operator'."""
    idx = validate_indices(indices, n)
    old = {kp.index: kp.reason for kp in previous}
    return [Keypoint(i, old.get(i, "set by operator")) for i in idx]


def add_keypoint(keypoints: Sequence[Keypoint], index: int, n: int,
                 reason: str = "added by operator") -> list[Keypoint]:
    """Insert a keypoint at sample ``index`` (kept in order). A sample that is already a keypoint
    is an error."""
    idx = [kp.index for kp in keypoints]
    validate_indices(idx, n)
    i = validate_indices([index], n, require_ends=False)[0]
    if i in idx:
        raise UserError(f"sample {i} is already keypoint {idx.index(i)}")
    out = list(keypoints) + [Keypoint(i, reason)]
    return sorted(out, key=lambda kp: kp.index)


def remove_keypoint(keypoints: Sequence[Keypoint], position: int, n: int) -> list[Keypoint]:
    """Remove the keypoint at ``position`` in the list (0-based). The first and last keypoints
    (first and last sample) cannot be removed."""
    idx = [kp.index for kp in keypoints]
    validate_indices(idx, n)
    _check_position(position, len(idx))
    if position in (0, len(idx) - 1):
        which = "first" if position == 0 else "last"
        raise UserError(f"the {which} keypoint (sample {idx[position]}) cannot be removed: a "
                        "template always starts at the first sample and ends at the last")
    return [kp for j, kp in enumerate(keypoints) if j != position]


def nudge_keypoint(keypoints: Sequence[Keypoint], position: int, delta: int,
                   n: int) -> list[Keypoint]:
    """Move the keypoint at ``position`` by ``delta`` samples (the UI's ±1). It may not pass or
    land on a neighbour; the first and last keypoints stay where they are."""
    idx = [kp.index for kp in keypoints]
    validate_indices(idx, n)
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


# --------------------------------------------------------------------------- synthetic demo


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
    drift = drift_counts * (tt + 0.3 * np.sin(2 * np.pi * tt))[:, None] * rng.uniform(0.5, 1.0, N_CHANNELS)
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
