"""The skin side of keypoint proposal: a per-channel baseline that follows slow drift, a robust
noise scale, contact in noise units (``skin_activity``), and the sensor events (contact onsets
and releases per finger group, peaks of the aggregate activity)."""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np
from scipy import signal

from teachtool.keypoints.hysteresis import hysteresis_runs
from teachtool.keypoints.model import DEFAULT_SETTINGS, Event, ProposalSettings, SkinActivity
from teachtool.types import CHANNEL_GROUPS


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


def _rest_spread(res: np.ndarray, rest: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Per-channel robust spread (counts) of the deviation from baseline over rest samples: 1.4826
    MAD about the median. A channel whose level wanders slowly (1/f noise, small pressure
    changes in the chambers) has a spread larger than its sample-to-sample noise suggests, and
    its z must be measured against the spread it really has at rest. ``fallback`` where a
    channel has fewer than 10 rest samples."""
    out = np.array(fallback, dtype=float)
    for c in range(res.shape[1]):
        v = res[rest[:, c], c]
        if len(v) >= 10:
            out[c] = 1.4826 * float(np.median(np.abs(v - np.median(v))))
    return out


def skin_activity(t_s, skin, settings: ProposalSettings = DEFAULT_SETTINGS) -> SkinActivity:
    """Baseline, noise scale, standardised deviation and per-channel contact of a skin stream.

    Everything is estimated from the data: each channel's noise (the larger of its
    sample-to-sample noise and its spread about the baseline at rest), its drift (the
    baseline), and the resting level and spread of the summed deviation of all channels.
    Contact is hysteresis twice over: a channel is in contact over a run above ``contact_off``
    noise units that holds ``contact_on`` for ``min_contact_samples`` samples in a row, and
    only while the summed deviation is in a rise that reaches ``aggregate_on`` of its resting
    spreads above its resting level and has not fallen back below ``aggregate_off``.

    Rows containing NaN (no reading: legacy recordings start without skin values; a replay
    tick without a frame) are invalid: no baseline contribution, z = 0, no contact."""
    st = settings
    t = np.asarray(t_s, dtype=float).reshape(-1)
    s = np.asarray(skin, dtype=float)
    valid = np.all(np.isfinite(s), axis=1)
    base = np.full_like(s, np.nan)
    z = np.zeros_like(s)
    noise = np.full(s.shape[1], st.min_noise_counts)
    spread = noise.copy()
    if valid.sum() >= 2:
        tv, xv = t[valid], s[valid]
        noise = _robust_noise(xv, st.min_noise_counts)
        bv = _baseline(tv, xv, noise, st)
        base[valid] = bv
        res = xv - bv
        spread = _rest_spread(res, np.abs(res) < st.contact_off * noise[None, :], noise)
        noise = np.maximum(noise, spread)
        z[valid] = res / noise[None, :]
    a = np.abs(z)
    chan = hysteresis_runs(a >= st.contact_on, a >= st.contact_off, st.min_contact_samples)
    total = np.where(valid, a.sum(axis=1), 0.0)
    quiet = valid & ~(a >= st.contact_on).any(axis=1)
    ref = total[quiet] if quiet.sum() >= 10 else total[valid]
    if len(ref):
        rest_level = float(np.median(ref))
        rest_sp = max(1.4826 * float(np.median(np.abs(ref - rest_level))), 1.0)
    else:
        rest_level, rest_sp = 0.0, 1.0
    excess = (total - rest_level) / rest_sp
    rise = hysteresis_runs(valid & (excess >= st.aggregate_on),
                            valid & (excess >= st.aggregate_off), st.min_contact_samples)
    contact = chan & rise[:, None]
    agg = np.where(contact, a, 0.0).sum(axis=1)
    return SkinActivity(valid=valid, baseline=base, noise=noise, z=z, contact=contact,
                        aggregate=agg, total=total, total_rest=rest_level,
                        total_spread=rest_sp, rest_spread=spread)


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
            # Does contact go on around it (another group in contact just before an onset, or
            # just after a release)? Then a finger joins or leaves an ongoing contact.
            other = np.ones(act.contact.shape[1], dtype=bool)
            other[list(chans)] = False
            j = idx - 1 if kind == "contact_onset" else idx + 1
            within = 0 <= j < n and bool(act.contact[j, other].any())
            # What the joining (leaving) channels add to the summed deviation, in its resting
            # spreads: a finger pressing hard is a new interaction, a faint one is not.
            w0, w1 = (idx, min(n, idx + m + 1)) if kind == "contact_onset" else \
                (max(0, idx - m), idx + 1)
            share = float(np.abs(act.z[w0:w1, list(chans)]).sum(axis=1).max()) \
                / act.total_spread if chans else 0.0
            minor = within and share < st.aggregate_on
            peak_z = float(np.abs(act.z[idx:min(n, idx + m + 1), list(chans)]).max()) \
                if chans else 0.0
            exc = (act.total[idx] - act.total_rest) / act.total_spread \
                if act.total is not None else float("nan")
            why = (f" ({peak_z:.0f} noise units; summed deviation {exc:.1f} resting spreads "
                   "above rest)" if kind == "contact_onset" else "")
            tail = (" joins the contact" if kind == "contact_onset" else " leaves the contact") \
                if within else ""
            events.append(Event(idx, kind, f"{word}: " + ", ".join(parts) + tail + why, chans,
                                minor=minor))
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
