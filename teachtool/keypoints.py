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


def _segment_errors(t, pos, q, a, b):
    """Position error (m) and rotation error (rad) of samples a..b against the straight
    interpolation between a and b."""
    s = _fractions(t, a, b)
    lin = pos[a] + s[:, None] * (pos[b] - pos[a])
    perr = np.linalg.norm(lin - pos[a:b + 1], axis=1)
    rerr = angle_between(slerp(q[a], q[b], s), q[a:b + 1])
    return perr, rerr


def interpolation_error(t_s, pose, indices: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample error of interpolating between keypoints, over samples
    ``indices[0]..indices[-1]``: (position error metres (M,), rotation error radians (M,),
    geodesic angle)."""
    t, p, _ = _check_inputs(t_s, pose)
    idx = validate_indices(indices, len(t), require_ends=False)
    q = quaternions(p[:, 3:])
    pe = np.zeros(idx[-1] - idx[0] + 1)
    re = np.zeros_like(pe)
    for a, b in zip(idx[:-1], idx[1:]):
        e1, e2 = _segment_errors(t, p[:, :3], q, a, b)
        pe[a - idx[0]:b - idx[0] + 1] = np.maximum(pe[a - idx[0]:b - idx[0] + 1], e1)
        re[a - idx[0]:b - idx[0] + 1] = np.maximum(re[a - idx[0]:b - idx[0] + 1], e2)
    return pe, re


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
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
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
    cols = np.arange(xv.shape[1])
    for _ in range(2):
        rest = np.abs(xv - base) < st.contact_off * noise[None, :]
        rb = np.concatenate([rest, np.zeros((pad, xv.shape[1]), bool)]).reshape(nb, L, -1)
        srt = np.where(rb, xb, np.inf)
        srt.sort(axis=1)
        nr = rb.sum(axis=1)  # (nb, channels)
        lo = np.maximum((nr - 1) // 2, 0)
        hi = np.maximum(nr // 2, 0)
        bi = np.arange(nb)[:, None]
        med = 0.5 * (srt[bi, lo, cols[None, :]] + srt[bi, hi, cols[None, :]])
        with np.errstate(invalid="ignore", divide="ignore"):
            # Each knot sits at the mean time of the rest samples it summarises (per channel):
            # at the bin centre it would be biased wherever drift is steep and rest is lopsided.
            mt = (rb * tb[:, :, None]).sum(axis=1) / nr
        enough = nr >= np.maximum(3, 0.2 * cnt_b)[:, None]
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


class _Segments:
    """Keypoints with cached per-segment worst normalised error, for greedy insertion."""

    def __init__(self, t, pos, q, tol_m, tol_rad, idx):
        self.t, self.pos, self.q = t, pos, q
        self.tol_m, self.tol_rad = tol_m, tol_rad
        self.idx = sorted(set(idx))
        self.cache: dict[tuple[int, int], tuple[float, int, np.ndarray]] = {}

    def seg(self, a, b):
        key = (a, b)
        if key not in self.cache:
            pe, re = _segment_errors(self.t, self.pos, self.q, a, b)
            e = np.maximum(pe / self.tol_m, re / self.tol_rad)
            j = int(np.argmax(e))
            self.cache[key] = (float(e[j]), a + j, e)
        return self.cache[key]

    def worst(self):
        best = (-1.0, -1, -1, -1)
        for a, b in zip(self.idx[:-1], self.idx[1:]):
            e, j, _ = self.seg(a, b)
            if e > best[0]:
                best = (e, j, a, b)
        return best

    def insert(self, i):
        import bisect

        bisect.insort(self.idx, i)


def _snap(j, a, b, cand: np.ndarray, e: np.ndarray, m: int) -> int:
    """A candidate event within ``m`` samples of the geometric pick ``j`` (strictly inside the
    segment a..b) if one exists and carries at least half the pick's error; else ``j``."""
    near = cand[(cand > a) & (cand < b) & (np.abs(cand - j) <= m)]
    if len(near):
        c = int(near[np.argmin(np.abs(near - j))])
        if e[c - a] >= 0.5 * e[j - a]:
            return c
    return j


def _sse(segs: "_Segments", a: int, b: int) -> float:
    """Sum over the samples of a..b of the squared normalised error (position / tol, rotation /
    tol): how much of the demonstration the segment misses, not only its worst sample."""
    key = ("sse", a, b)
    if key not in segs.cache:
        pe, re = _segment_errors(segs.t, segs.pos, segs.q, a, b)
        segs.cache[key] = float(np.sum((pe / segs.tol_m) ** 2 + (re / segs.tol_rad) ** 2))
    return segs.cache[key]


def _best_event_split(segs: "_Segments", cand: np.ndarray) -> int | None:
    """The event whose insertion removes the most squared error over the whole demonstration
    (None when no event lies strictly inside a segment)."""
    best, best_gain = None, -1.0
    idx = segs.idx
    for a, b in zip(idx[:-1], idx[1:]):
        inside = cand[(cand > a) & (cand < b)]
        if not len(inside):
            continue
        whole = _sse(segs, a, b)
        for c in inside:
            c = int(c)
            gain = whole - _sse(segs, a, c) - _sse(segs, c, b)
            if gain > best_gain:
                best, best_gain = c, gain
    return best


def _k_candidates(t, mo: Motion, events: list[Event], n: int, st: ProposalSettings):
    """Candidate keypoints of k mode in order of trust: (1) one per pause of the wrist (a still
    spell between two motions: its slowest pause event, else its slowest sample; both ends of a
    hold longer than 2 s), (2)
    skin events, (3) every other motion event. Returns (tiers, still-spell labels (N,), extra
    pause events {index: reason} for spells that had no pause event)."""
    still_lab, nl = ndimage.label(~mo.moving)
    sn = np.maximum(mo.speed_m_s / (st.move_mm_s / 1000.0),
                    mo.ang_speed_rad_s / math.radians(st.move_deg_s))
    pauses = {e.index for e in events if e.kind == "wrist_pauses"}
    tier1, extra = [], {}
    for lab in range(1, nl + 1):
        run = np.flatnonzero(still_lab == lab)
        a, b = int(run[0]), int(run[-1])
        if a == 0 or b == n - 1:
            continue  # rest before the first or after the last motion: the ends cover it
        if t[b] - t[a] > 2.0:
            tier1 += [a, b]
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
    return tiers, still_lab, {i: r for i, r in extra.items() if 0 < i < n - 1}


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

    ``k`` None (automatic): every sensor event is a keypoint; points are then added as above until
    the interpolation error is within both tolerances, and finally every added point whose removal
    keeps its merged segment within tolerance is dropped again (greedy-then-prune: few keypoints,
    not a proven minimum).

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
    pos = p[:, :3]
    segs = _Segments(t, pos, q, st.tol_mm / 1000.0, math.radians(st.tol_deg), [0, n - 1])
    mandatory = {0, n - 1}
    if k is None:
        mandatory |= {e.index for e in sev}
        segs.idx = sorted(mandatory)
    cand = np.array(sorted({e.index for e in events if 0 < e.index < n - 1}), dtype=int)
    extra: dict[int, str] = {}
    if k is not None:
        tiers, still_lab, extra = _k_candidates(t, mo, events, n, st)
    while True:
        if k is not None and len(segs.idx) >= k + 1:
            break
        if k is not None:
            # k segments: the events (pauses, stops, contacts, turns) are where interactions
            # change, so pick among them by the squared error they remove; a max-error pick
            # would chase the speed profile of each motion rather than its boundaries. One
            # keypoint per stop: the other events of the same still spell (its start, pause and
            # end) and those within merge_samples leave the pool.
            c = None
            for tier in tiers:
                c = _best_event_split(segs, tier)
                if c is not None:
                    break
            if c is not None:
                segs.insert(c)
                for ti, tier in enumerate(tiers):
                    drop = np.abs(tier - c) <= st.merge_samples
                    if still_lab[c]:
                        drop |= still_lab[tier] == still_lab[c]
                    tiers[ti] = tier[~drop]
                continue
        e, j, a, b = segs.worst()
        if k is None and e <= 1.0:
            break
        if j <= a or j >= b:  # worst segment has no interior sample (error 0 everywhere)
            if k is None:
                break
            gaps = [(bb - aa, aa, bb) for aa, bb in zip(segs.idx[:-1], segs.idx[1:]) if bb - aa > 1]
            _, a, b = max(gaps)
            j = (a + b) // 2
        else:
            j = _snap(j, a, b, cand, segs.seg(a, b)[2], st.merge_samples)
        segs.insert(j)
    if k is None:
        _prune(segs, mandatory)
    idx = segs.idx
    have = {e.index for e in events}
    events += [Event(i, "wrist_pauses", extra[i]) for i in idx if i in extra and i not in have]
    events.sort(key=lambda e: (e.index, e.kind))
    by_index: dict[int, list[Event]] = {}
    for ev in events:
        by_index.setdefault(ev.index, []).append(ev)
    kps = []
    for i in idx:
        kps.append(Keypoint(i, _reason(i, n, by_index, segs)))
    pe, re = interpolation_error(t, p, idx)
    return Proposal(kps, float(pe.max() * 1000.0), float(np.degrees(re.max())), events, act, mo,
                    st)


def _prune(segs: _Segments, mandatory: set[int]) -> None:
    changed = True
    while changed:
        changed = False
        idx = segs.idx
        for pos_ in range(1, len(idx) - 1):
            i = idx[pos_]
            if i in mandatory:
                continue
            e, _, _ = segs.seg(idx[pos_ - 1], idx[pos_ + 1])
            if e <= 1.0:
                del idx[pos_]
                changed = True
                break


def _reason(i: int, n: int, by_index: dict[int, list[Event]], segs: _Segments) -> str:
    parts = []
    if i == 0:
        parts.append(FIRST_REASON)
    if i == n - 1:
        parts.append(LAST_REASON)
    evs = by_index.get(i, [])
    # Sensor reasons first: they name the interaction.
    parts += [e.reason for e in sorted(evs, key=lambda e: (not e.sensor, e.kind))]
    if not parts:
        pos_ = segs.idx.index(i)
        a, b = segs.idx[pos_ - 1], segs.idx[pos_ + 1]
        pe, re = _segment_errors(segs.t, segs.pos, segs.q, a, b)
        j = i - a
        parts.append(f"largest deviation from a straight path ({pe[j] * 1000:.1f} mm, "
                     f"{math.degrees(re[j]):.1f}°)")
    return "; ".join(parts)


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
                   noise_counts: float = 3.0, skin_missing_rows: int = 0) -> SyntheticDemo:
    """A piecewise-linear grasp with stops between phases, a tool orientation near 180 degrees
    (rotation vectors flip sign there), and a skin with per-channel offsets (6300-7900 counts),
    white noise, slow drift and three contacts: index+middle from the press to the release, thumb
    from the reorient to the release, palm during the lift. ``skin_missing_rows`` leading rows
    have NaN skin (like legacy recordings)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz + 0.1 + rng.uniform(-0.003, 0.003, n)
    t.sort()
    shares = np.array([ph[1] for ph in _SYNTH_PHASES])
    starts = np.concatenate([[0], np.round(np.cumsum(shares) / shares.sum() * (n - 1))]).astype(int)
    boundaries = {ph[0]: int(starts[i]) for i, ph in enumerate(_SYNTH_PHASES)}
    boundaries["end"] = n - 1
    pos = np.zeros((n, 3))
    yaw = np.zeros(n)
    cur = np.array([-0.45, -0.36, 0.30])
    cyaw = 0.0
    for i, (_, _, dp, dyaw) in enumerate(_SYNTH_PHASES):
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
    contacts = {
        "index": (boundaries["press"], boundaries["release"]),
        "middle": (boundaries["press"], boundaries["release"]),
        "thumb": (boundaries["reorient"], boundaries["release"]),
        "palm": (boundaries["lift"], boundaries["carry"]),
    }
    for g, (on, off) in contacts.items():
        chs = list(CHANNEL_GROUPS[g])[:4] if g != "palm" else list(CHANNEL_GROUPS[g])
        amp = rng.uniform(80, 300, len(chs)) * rng.choice([-1.0, 1.0], len(chs))
        ramp = np.clip((np.arange(n) - on + 1) / 2.0, 0.0, 1.0) * (np.arange(n) <= off)
        skin[:, chs] += ramp[:, None] * amp[None, :]
    skin = np.round(skin)
    if skin_missing_rows:
        skin[:skin_missing_rows] = np.nan
    return SyntheticDemo(t, pose, skin, boundaries, contacts)
