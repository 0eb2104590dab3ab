"""The wrist side of keypoint proposal: velocity and speed of the wrist (``wrist_motion``) and
the motion events (starts, stops, pauses, slow-downs, direction changes)."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, signal
from scipy.spatial.transform import Rotation
from teachtool.keypoints.hysteresis import hysteresis_runs
from teachtool.keypoints.model import (
    DEFAULT_SETTINGS, Event, Motion, ProposalSettings, _check_inputs,
)
from teachtool.keypoints.rotations import angle_between, quaternions


def _speed_jitter(t: np.ndarray, x: np.ndarray) -> float:
    """The speed (unit of ``x`` per second) that the stream's own noise makes a still wrist seem
    to move at, from the data: the noise of ``x`` (N, 3) is estimated from second differences,
    where a smooth hand motion at 10 Hz adds little and noise adds sqrt(6) of its std per axis;
    their lower quartile (norm over the axes) keeps the faster parts of the motion out. A
    demonstration that never rests gives a low estimate: the settings' floors then decide."""
    if len(x) < 5:
        return 0.0
    d2 = np.linalg.norm(np.diff(x, 2, axis=0), axis=1)
    sigma = float(np.percentile(d2, 25)) / (1.1 * math.sqrt(6.0))
    dt = float(np.median(np.diff(t)))
    # Norm of a 3-axis central difference of white noise: about 1.54 * sigma * sqrt(2) / (2 dt).
    return 1.54 * sigma * math.sqrt(2.0) / (2.0 * max(dt, 1e-6))


def wrist_motion(t_s, pose, settings: ProposalSettings = DEFAULT_SETTINGS) -> Motion:
    """Velocity, linear and angular speed (central differences over the sample times) and a
    moving flag.

    Moving is hysteresis on the speed, with thresholds from the data where its jitter at rest
    is larger than the settings: motion starts once the wrist is faster than ``move_mm_s`` (or
    ``move_deg_s``; or 6x the speed its noise alone would show, whichever is larger) for two samples
    in a row, and extends before and after while it is faster than half that (or 3x the jitter), so
    a start or stop lands where the wrist really leaves or reaches rest rather than where it crosses
    one threshold. Stops shorter than ``min_still_samples`` are bridged."""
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
    v_on = st.move_mm_s / 1000.0
    w_on = math.radians(st.move_deg_s)
    jit_v = _speed_jitter(tt, p[:, :3])
    # The rotation's path as the running sum of the small rotations between samples (tool
    # frame): continuous like an unwrapped rotation vector, and vectorised.
    r = Rotation.from_quat(q)
    steps = (r[:-1].inv() * r[1:]).as_rotvec() if n > 1 else np.zeros((0, 3))
    jit_w = _speed_jitter(tt, np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)]))
    hi_v, hi_w = max(v_on, 6.0 * jit_v), max(w_on, 6.0 * jit_w)
    lo_v, lo_w = max(0.5 * hi_v, 3.0 * jit_v), max(0.5 * hi_w, 3.0 * jit_w)
    moving = hysteresis_runs((speed > hi_v) | (ang > hi_w), (speed > lo_v) | (ang > lo_w), 2)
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
    return Motion(velocity=vel, speed_m_s=speed, ang_speed_rad_s=ang, moving=moving,
                  move_m_s=hi_v, move_rad_s=hi_w)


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
    # The reason gives the speed the wrist reaches just after a start (just before a stop) and
    # the threshold that was crossed, so a start on a jittery pose stream can be judged.
    on = f"{mo.move_m_s * 1000:.0f} mm/s or {math.degrees(mo.move_rad_s):.0f}°/s"

    def peak(a, b):
        a, b = max(0, a), min(n, b)
        return (1000 * float(mo.speed_m_s[a:b].max()),
                math.degrees(float(mo.ang_speed_rad_s[a:b].max()))) \
            if b > a else (0.0, 0.0)

    ev = []
    for i in np.flatnonzero(d == 1):
        v, w = peak(i + 1, i + 4)
        ev.append(Event(int(i), "wrist_starts",
                        f"wrist starts (to {v:.0f} mm/s, {w:.0f}°/s within 3 samples; "
                        f"motion above {on})"))
    for i in np.flatnonzero(d == -1):
        v, w = peak(i - 2, i + 1)
        ev.append(Event(int(i) + 1, "wrist_stops",
                        f"wrist stops (from {v:.0f} mm/s, {w:.0f}°/s; motion above {on})"))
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
