"""Interaction-class suggestions for proposed keypoints: from the contact state at a keypoint and
the wrist motion that arrives at it, a (class, reason) pair for each (``suggest_classes``). The
thresholds are the fields of ``SuggestionSettings``.

Core module: numpy/scipy only; must not import torch, MuJoCo or Textual.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy import ndimage

from teachtool.interaction_classes import InteractionClass, builtin_classes
from teachtool.keypoints import FIRST_REASON, LAST_REASON, Motion, SkinActivity
from teachtool.types import CHANNEL_GROUPS


@dataclass(frozen=True)
class SuggestionSettings:
    """The thresholds of ``suggest_classes`` (lengths in metres or millimetres as named, speeds
    of the wrist as it arrives at the keypoint)."""

    #: Contact gaps up to this long are bridged into one episode, and a let-go counts for a
    #: keypoint when its episode ends up to this long after it, seconds.
    window_s: float = 1.0
    #: Contact within this many samples after a keypoint counts as contact at the keypoint.
    merge_samples: int = 3
    #: The arriving motion is measured over the segment from the previous keypoint, at most this
    #: long, seconds (a hand-guided move slows down before each keypoint).
    arrive_s: float = 5.0
    #: The wrist this far above its grasp's lowest point has lifted the object (a let-go ends
    #: the grasp; a keypoint there in motion is a carry), metres.
    lifted_m: float = 0.01
    #: Arriving faster than this moves toward the object (an approach says so), mm/s.
    moving_mm_s: float = 1.0
    #: Arriving rising faster than this, and ...
    rise_mm_s: float = 5.0
    #: ... with at least this share of the speed vertical, is a lift.
    rise_share: float = 0.7
    #: Arriving faster than this while lifted is a carry, mm/s.
    carry_mm_s: float = 5.0
    #: Arriving turning faster than this, deg/s, and ...
    turn_deg_s: float = 10.0
    #: ... moving slower than this, mm/s, is a reorient.
    turn_max_mm_s: float = 20.0
    #: Arriving descending faster than this is pressing (said in the contact's reason), mm/s.
    press_mm_s: float = 2.0


DEFAULT_SUGGESTION = SuggestionSettings()


def _runs(mask: np.ndarray, bridge: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) (inclusive) of the True runs of ``mask``, gaps of at most ``bridge`` samples
    bridged."""
    m = np.asarray(mask, dtype=bool)
    if bridge > 0 and m.any():
        lab, nl = ndimage.label(~m)
        if nl:
            sizes = np.bincount(lab.ravel(), minlength=nl + 1)
            gap = (sizes <= bridge)
            gap[0] = False
            for edge in (lab[0], lab[-1]):  # gaps at the ends are not between contacts
                if edge:
                    gap[edge] = False
            m = m | gap[lab]
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1


def suggest_classes(t_s, pose, indices: Sequence[int], activity: SkinActivity, motion: Motion,
                    settings: SuggestionSettings = DEFAULT_SUGGESTION,
                    classes: Mapping[str, InteractionClass] | None = None
                    ) -> list[tuple[str, str]]:
    """A (class, reason) suggestion for each keypoint, from the contact state at the keypoint
    (finger groups of ``types.CHANNEL_GROUPS`` in contact) and the wrist motion that *arrives* at
    it (the whole segment from the previous keypoint, at most ``settings.arrive_s``): a keypoint's
    class says how its pose adapts, and the pose is where that motion ended. (The whole segment, not
    its last second: a hand-guided move slows down before each keypoint.)

    Contact is read in *episodes*: runs of any contact, gaps up to ``window_s`` bridged (a
    flickering receptor does not end a grasp); the episodes from a grasp to its let-go form one
    grasp. Rules, first match wins:

    - first or last sample -> free;
    - an episode ends after the previous keypoint and by ``window_s`` after this one (each
      episode released once), and it is the last episode or the wrist ended it over 10 mm above
      its grasp's lowest point -> release;
    - no contact here: before the first episode -> approach; after the last -> free; after a
      release and before the next episode -> approach; otherwise (a light hold under the
      threshold) by motion: rising -> lift, moving over 10 mm above the grasp's lowest point ->
      carry, else approach;
    - in contact: arrived turning -> reorient; rising -> lift; moving over 10 mm above the
      grasp's lowest point -> carry; otherwise the newest group in contact decides: thumb ->
      thumb_contact, index/middle/palm -> finger_contact.

    Each reason ends with what the suggested class will follow when the template is adapted to
    another object (``InteractionClass.effect`` of ``classes``, default the built-in ones), so
    the operator sees which geometric quantity the keypoint is tied to before accepting it."""
    table = classes if classes is not None else builtin_classes()
    return [(c, f"{r}; adapts: {table[c].effect()}" if c in table else r)
            for c, r in _suggest(t_s, pose, indices, activity, motion, settings)]


def _suggest(t_s, pose, indices, activity, motion, settings) -> list[tuple[str, str]]:
    st = settings
    window_s, merge_samples, arrive_s = st.window_s, st.merge_samples, st.arrive_s
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(pose, dtype=float)
    n = len(t)
    idx = list(indices)
    gc = activity.group_contact()
    anyc = activity.contact.any(axis=1)
    rate = 1.0 / max(float(np.median(np.diff(t))), 1e-3) if n > 1 else 10.0
    ep_s, ep_e = _runs(anyc, bridge=int(round(window_s * rate)))
    # Per group, the start of the contact run each sample is in (for "which group is newest").
    run_start = {}
    for g, m_ in gc.items():
        rs = np.full(n, -1)
        for a_, b_ in zip(*_runs(m_)):
            rs[a_:b_ + 1] = a_
        run_start[g] = rs
    # Episodes from one grasp to its let-go belong together (a light hold can drop under the
    # threshold and come back): gs[k] is where episode k's grasp began. An episode ends in a
    # let-go when it is the last one or the wrist ends it over 10 mm above the lowest point of
    # its grasp (the object was lifted).
    released = np.zeros(len(ep_e), dtype=bool)
    gs = np.zeros(len(ep_e), dtype=int)
    start = int(ep_s[0]) if len(ep_s) else 0
    for k_ in range(len(ep_e)):
        gs[k_] = start
        released[k_] = (k_ == len(ep_e) - 1
                        or p[ep_e[k_], 2] - p[start:ep_e[k_] + 1, 2].min() > st.lifted_m)
        if released[k_] and k_ + 1 < len(ep_s):
            start = int(ep_s[k_ + 1])
    claimed = np.zeros(len(ep_e), dtype=bool)
    m = merge_samples
    ang_cs = np.concatenate([[0.0], np.cumsum(motion.ang_speed_rad_s)])
    out = []
    for j, i in enumerate(idx):
        if i == 0:
            out.append(("free", f"{FIRST_REASON}: the start pose is kept as taught"))
            continue
        if i == n - 1:
            out.append(("free", f"{LAST_REASON}: the end pose is kept as taught"))
            continue
        now = [g for g in CHANNEL_GROUPS if gc[g][i:min(n, i + m + 1)].any()]
        prev = idx[j - 1] if j > 0 else 0
        a = max(prev, int(np.searchsorted(t, t[i] - arrive_s)))
        a = min(a, i - 1)
        dt = max(t[i] - t[a], 1e-6)
        v = (p[i, :3] - p[a, :3]) / dt
        ang = float(np.degrees((ang_cs[i + 1] - ang_cs[a]) / (i + 1 - a)))
        lin = float(np.linalg.norm(v) * 1000.0)
        vz = float(v[2] * 1000.0)
        groups = "+".join(now)
        j_end = int(np.searchsorted(t, t[i] + window_s, side="right")) - 1
        # An episode that ends after the previous keypoint and by window_s after this one, and
        # whose release no earlier keypoint took.
        ending = np.flatnonzero((ep_e > prev) & (ep_e <= j_end) & (ep_s < i) & ~claimed)
        if len(ending):
            # A let-go, not a light hold dropping under the threshold: the last contact of the
            # demonstration, or one that ends with the wrist higher than where it began.
            if not released[ending[-1]]:
                ending = ending[:0]
        if len(ending):
            claimed[ending[-1]] = True
            e_end = int(ep_e[ending[-1]])
            when = ("on the way here" if e_end <= i else
                    f"{t[e_end] - t[i]:.1f} s after this keypoint")
            out.append(("release", f"contact ends {when} (sample {e_end}): the object is let go"))
            continue
        cur = np.flatnonzero((ep_s <= i + m) & (ep_e >= i))
        before = np.flatnonzero(ep_e < i)
        after = np.flatnonzero(ep_s > i + m)
        if not now and not len(cur):
            if not len(before):
                out.append(("approach", "no contact yet; the wrist moves toward the object"
                            if lin > st.moving_mm_s else "no contact yet; before the object"))
            elif not len(after):
                out.append(("free", "after the last contact: moving away, kept as taught"))
            elif released[before[-1]]:
                out.append(("approach", "after a release, before the next contact"))
            else:
                z0 = p[gs[before[-1]]:i + 1, 2].min()
                if vz > st.rise_mm_s and vz > st.rise_share * lin:
                    out.append(("lift", f"between contacts (none sensed here); the wrist arrived "
                                f"rising ({vz:.0f} mm/s)"))
                elif p[i, 2] - z0 > st.lifted_m and lin > st.carry_mm_s:
                    out.append(("carry", f"between contacts (none sensed here), "
                                f"{1000 * (p[i, 2] - z0):.0f} mm above the grasp's lowest point; "
                                f"the wrist arrived moving ({lin:.0f} mm/s)"))
                else:
                    out.append(("approach", "between contacts: no contact at this keypoint"))
            continue
        if not now:  # inside a bridged episode, no receptor above threshold right here
            now = [g for g in CHANNEL_GROUPS if gc[g][max(0, i - m):i + m + 1].any()] or ["palm"]
            groups = "+".join(now)
        # The grasp's lowest point so far; an episode that begins inside the look-ahead after
        # this keypoint has no grasp before it yet (its slice would be empty).
        z0 = p[min(int(gs[cur[0]]), i):i + 1, 2].min() if len(cur) else p[i, 2]
        if ang > st.turn_deg_s and lin < st.turn_max_mm_s:
            out.append(("reorient", f"{groups} in contact; the wrist arrived turning "
                        f"({ang:.0f}°/s, {lin:.0f} mm/s)"))
        elif vz > st.rise_mm_s and vz > st.rise_share * lin:
            out.append(("lift", f"{groups} in contact; the wrist arrived rising ({vz:.0f} mm/s)"))
        elif p[i, 2] - z0 > st.lifted_m and lin > st.carry_mm_s:
            out.append(("carry", f"{groups} in contact, {1000 * (p[i, 2] - z0):.0f} mm above "
                        f"the grasp's lowest point; the wrist arrived moving ({lin:.0f} mm/s)"))
        else:
            # The newest group in contact names the interaction.
            def onset(g):
                w = run_start[g][i:min(n, i + m + 1)]
                w = w[w >= 0]
                return int(w[0]) if len(w) else -1

            newest = max(now, key=lambda g: (onset(g), g == "thumb"))
            pressing = vz < -st.press_mm_s
            how = f"pressing (descending {-vz:.0f} mm/s)" if pressing else "contact"
            if newest == "thumb":
                out.append(("thumb_contact", f"thumb {how}; in contact: {groups}"))
            else:
                out.append(("finger_contact", f"{newest} {how}; in contact: {groups}"))
    return out
