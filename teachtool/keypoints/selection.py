"""Choosing the keypoints: ``propose_keypoints`` (k segments, or the fewest within a tolerance
that keep every sensor event), the pruning of points that are not needed, the reason each
keypoint carries, and the score against known phase boundaries."""

from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
from scipy import ndimage

from teachtool.errors import UserError
from teachtool.keypoints.fit import _Track, _errors_of, _segments_of
from teachtool.keypoints.model import (
    DEFAULT_SETTINGS, Event, FIRST_REASON, Keypoint, LAST_REASON, Motion, Proposal,
    ProposalSettings, UNTIL_REASON, _check_inputs,
)
from teachtool.keypoints.motion import motion_events, wrist_motion
from teachtool.keypoints.rotations import quaternions
from teachtool.keypoints.skin import sensor_events, skin_activity
from teachtool.types import N_CHANNELS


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
    hold of ``hold_s`` or longer), (2) skin events, (3) every other motion event. Returns (tiers,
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
        if a == 0 and b == n - 1:
            continue  # no motion at all
        if a == 0:
            # Rest before the first motion: the first sample covers the rest, but where the
            # wrist leaves it is where the demonstration starts to matter (the approach).
            tier1.append(b)
            group[a:b + 1] = 0
            continue
        if b == n - 1:
            continue  # rest after the last motion: the last sample covers it
        if t[b] - t[a] >= st.hold_s:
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
    # A finger joining or leaving a contact that goes on, with no clear change of the summed
    # deviation, is a lesser boundary than the contact's own onset, peak and release: it
    # competes with the other motion events.
    tier2 = sorted({e.index for e in events if e.sensor and not e.minor})
    used = set(tier1) | set(tier2)
    tier3 = sorted({e.index for e in events if not e.sensor or e.minor} - used)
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
                      settings: ProposalSettings = DEFAULT_SETTINGS,
                      until: int | None = None) -> Proposal:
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

    ``until`` B (a sample index): keypoints over samples 0..B only, with 0 and B the first and
    last (the lab keyframed the approach, contact, press, grasp and lift start and replayed the
    rest as recorded). Skin baseline, noise and wrist motion are still estimated on the whole
    demonstration (its end at rest anchors the baseline), and only events up to B are used.
    """
    st = settings
    t, p, s = _check_inputs(t_s, pose, skin)
    n_all = len(t)
    if s is None:
        s = np.full((n_all, N_CHANNELS), np.nan)
    if until is not None:
        if int(until) != until or not 1 <= until <= n_all - 1:
            raise UserError(f"until must be a sample index within 1..{n_all - 1}, got {until}")
        until = int(until)
    n = n_all if until is None else until + 1
    if k is not None:
        if int(k) != k or k < 1:
            raise UserError(f"k must be a whole number of segments >= 1, got {k}")
        k = int(k)
        if k > n - 1:
            raise UserError(
                f"k={k} segments need at least {k + 1} samples; the demonstration has {n}")
    if st.tol_mm <= 0 or st.tol_deg <= 0:
        raise UserError("tolerances must be positive (--tol-mm, --tol-deg)")
    act = skin_activity(t, s, st)
    mo_all = wrist_motion(t, p, st)
    sev = [e for e in sensor_events(t, s, st, act) if e.index < n]
    mev = [e for e in motion_events(t, p, st, mo_all) if e.index < n]
    events = sorted(sev + mev, key=lambda e: (e.index, e.kind))
    # Selection sees samples 0..n-1 only (n = B + 1 with until B).
    mo = mo_all if n == n_all else Motion(
        mo_all.velocity[:n], mo_all.speed_m_s[:n], mo_all.ang_speed_rad_s[:n], mo_all.moving[:n],
        mo_all.move_m_s, mo_all.move_rad_s)
    t, p = t[:n], p[:n]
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
    kps = _with_reasons(trk, idx, n, events, st.merge_samples,
                        last_reason=LAST_REASON if n == n_all else
                        f"{UNTIL_REASON} (until {n - 1}): later samples replay as recorded")
    pe, re = _errors_of(trk, idx)
    return Proposal(kps, float(pe.max() * 1000.0), float(np.degrees(re.max())), events, act,
                    mo_all, st)


def _with_reasons(trk: _Track, idx: list[int], n: int, events: list[Event],
                  merge: int = 3, last_reason: str = LAST_REASON) -> list[Keypoint]:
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
            parts.append(last_reason)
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
                        when = (f"{d} sample{'s' if d > 1 else ''} "
                                f"{'later' if jj > i else 'earlier'}")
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


def compare_keypoints(proposed: Sequence[int], picks: Sequence[int], last: int,
                      tol_samples: int = 3) -> dict:
    """Score a proposal against a hand-picked list (an expert's keypoints of the same range).

    Only interior keypoints count: the first (0) and the last (``last``: the final sample, or
    B of ``--until B``) are forced on every proposal, so matching them says nothing. Matching
    is one-to-one: each pick pairs with at most one proposed keypoint within ``tol_samples``
    samples and vice versa, so two proposals near one pick count once. On a line with a
    tolerance window, matching greedily in sorted order (each pick takes the earliest free
    proposal that is not too early) gives the largest number of pairs.

    Returns ``matched`` (count), ``of`` (interior picks), ``pairs`` [[pick, proposed], ...],
    ``missed`` (picks without a match), ``extra`` (interior proposals without one) and
    ``tol_samples``."""
    if tol_samples < 0:
        raise UserError(f"tolerance must be >= 0 samples, got {tol_samples}")
    inner_p = sorted({int(i) for i in proposed if 0 < int(i) < last})
    inner_h = sorted({int(i) for i in picks if 0 < int(i) < last})
    pairs: list[list[int]] = []
    used = set()
    j = 0
    for h in inner_h:
        while j < len(inner_p) and inner_p[j] < h - tol_samples:
            j += 1
        if j < len(inner_p) and inner_p[j] <= h + tol_samples:
            pairs.append([h, inner_p[j]])
            used.add(inner_p[j])
            j += 1
    matched_h = {h for h, _ in pairs}
    return {"matched": len(pairs), "of": len(inner_h), "pairs": pairs,
            "missed": [h for h in inner_h if h not in matched_h],
            "extra": [p for p in inner_p if p not in used], "tol_samples": int(tol_samples)}
