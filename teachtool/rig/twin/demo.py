"""The scripted demonstration: the twin's stand-in for kinesthetic teaching.

``scripted_demo(seed, obj)`` returns a 6-DoF wrist trajectory sampled at 10 Hz (~20 s) that grasps
the object the way the paper's demonstration does: approach from above and behind, contact (the
thumb and the index/middle reach the object and press it against the plate), close (the wrist
keeps pressing down so the tips slide round the object, which is squeezed between index and thumb),
lift, carry to the dowel, release (push the object into the dowel, which knocks it out of the
hand), retreat. Between keypoints the operator moves with minimum-jerk timing; a seeded jitter
moves every keypoint by a fraction of a millimetre / degree and shifts its time, and a small
seeded tremor rides on top, so two demonstrations are never identical.

``phase_boundaries`` are the sample indices of the 8 keypoints (first and last sample included):
the ground truth for keypoint-proposal scoring. Timing: the approach keypoint at 4.8 s (94 mm
above the object's centre), first index/middle contact on the sphere just before it (~4.7 s),
slow pressing until 7.8 s while the wrist comes down 16 mm, harder pressing/closing 7.8-9.3 s,
lift 9.3-11.8 s, carry to the dowel by 15 s, pushed into the dowel (release) by 17.5 s, retreat
by 20 s.

How the grasp is decided (BENCHMARKS.md, "Twin outcomes"): the index and middle land on the
sphere's upper flanks at ~4.7 s, and where they land decides what the pressing does. Their pads
(friction 0.22) slide rather than carry it: landing well beyond the top (towards +x, away from
the thumb) rolls the sphere back along the plate into the thumb from the landing on, and the
thumb and the index pinch it (S1; the thumb is touched at ~6.5-7.5 s). Landing nearer the top
traps it under the fingers against the plate in its recess; the pressure builds as the wrist
comes down until it is ejected, at ~8-9 s, with no stable thumb contact (F1). A recovery shift of
the wrist towards +x before ~8 s moves the index beyond the top and the thumb up to the sphere,
and rescues most traps; the same shift spoils many successes (the sphere already rolling into the
thumb is pushed on, out of the pinch). The nominal wrist x offset (-124.25 mm from the object
centre) is on the trap side of the boundary along x, and 3 mm along +y puts the grasp in a narrow
S1 strip with index traps on both sides in y, so the paper's perturbation gives ~32 %
successes and ~50 % index traps, and the unperturbed replay ~46 % successes (the hand's posture
and stiffness vary per trial; BENCHMARKS.md, "The grasp taught 1 mm further along +y"); further
back the sphere is pressed into the recess and never leaves it (F4), further forward the thumb
pushes it out of the recess (F3).

Imports numpy, scipy and the twin's scene parameters (no MuJoCo).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from teachtool.rig.twin.scene import DEFAULT_SCENE, DEG, SceneParams, object_rest_z
from teachtool.types import DEFAULT_OBJECT, ObjectSpec

#: Phase names, one per keypoint (the segment after keypoint i is named by keypoint i+1).
PHASES = ("start", "approach", "contact", "close", "lift", "carry", "release", "retreat")


@dataclass(frozen=True)
class DemoPlan:
    """The nominal demonstration, relative to the object's rest position (m, s, rad).

    Each keypoint: time (s), wrist x offset from the object centre (m), wrist y (m), wrist height
    above the object centre (m), pitch (rad, rotation about world y: positive tips the fingers
    down), roll and yaw (rad). ``jitter_*`` are the per-keypoint 1-sigma jitters; ``tremor_m`` the
    1-sigma of the smoothed hand tremor. The grasp is taught 2 mm along +y (towards the index's
    side, ``y_m``) since 2026-12-24: that is the S1 strip between index traps on both sides in y
    (BENCHMARKS.md, "The taught pose moved into the S1 strip along y"), so the unperturbed replay
    succeeds more often than the perturbed one while the index trap stays the main failure.
    Since 2026-12-24 (evening) it is also taught 0.35 mm further back along x (``dx_m``): on the
    stiffer-fingered twin the open-loop replay succeeded at the top of the paper's 20-40 % band
    (above it on 4 of 14 batches, which left one experiment seed short of 2x); 0.35 mm back
    lowers it to ~33 %, the gated recovery still succeeds ~76 % of the time, and the unperturbed
    replay still succeeds a little more often than the perturbed one, by about one standard
    error (0.5 mm back did not; BENCHMARKS.md, "The twin since 2026-12-24 (evening)").
    Since 2026-12-25 it is taught 3 mm along +y, 1 mm further (every keypoint alike): nearer the
    middle of the strip, the unperturbed replay succeeds ~46 % of the time against ~32 %
    perturbed, where at 2 mm the two were within a standard error (BENCHMARKS.md, "The grasp
    taught 1 mm further along +y").
    """

    times_s: tuple[float, ...] = (0.0, 4.8, 7.8, 9.3, 11.8, 15.0, 17.5, 20.0)
    dx_m: tuple[float, ...] = (-0.12725, -0.12425, -0.12425, -0.12425, -0.12425, -0.12425,
                               -0.12425, -0.12725)
    y_m: tuple[float, ...] = (0.003, 0.003, 0.003, 0.003, 0.003, 0.025, 0.088, 0.088)
    dz_m: tuple[float, ...] = (0.158, 0.094, 0.0784, 0.0484, 0.108, 0.108, 0.108, 0.158)
    pitch_rad: tuple[float, ...] = tuple(a * DEG for a in (0, 0, 0, 0, 0, 0, 0, 0))
    roll_rad: tuple[float, ...] = tuple(a * DEG for a in (0, 0, 0, 0, 0, 0, 0, 0))
    yaw_rad: tuple[float, ...] = tuple(a * DEG for a in (0, 0, 0, 0, 0, 0, 0, 0))
    jitter_pos_m: float = 0.0005
    jitter_rot_rad: float = 0.3 * DEG
    jitter_time_s: float = 0.12
    tremor_m: float = 0.0002

    def shifted(self, dx_m: float = 0.0, dy_m: float = 0.0) -> "DemoPlan":
        """The same demonstration taught ``dx_m`` further along world x (towards the fingertips)
        and ``dy_m`` along y, every keypoint moved alike (m)."""
        if not (dx_m or dy_m):
            return self
        return replace(self, dx_m=tuple(v + dx_m for v in self.dx_m),
                       y_m=tuple(v + dy_m for v in self.y_m))

    def keypoint_poses(self, obj: ObjectSpec = DEFAULT_OBJECT,
                       scene: SceneParams = DEFAULT_SCENE) -> np.ndarray:
        """(8, 6) nominal keypoint tool poses (UR convention) for ``obj``."""
        zc = object_rest_z(obj, scene)
        # A bigger object is grasped with the wrist further back by the change in radius, so the
        # index lands at the same place on its far side.
        dr = obj.radius_m - DEFAULT_OBJECT.radius_m
        out = []
        for i in range(len(self.times_s)):
            R = Rotation.from_euler("ZYX", [self.yaw_rad[i], self.pitch_rad[i], self.roll_rad[i]])
            out.append([self.dx_m[i] - dr, self.y_m[i], zc + self.dz_m[i], *R.as_rotvec()])
        return np.array(out)


DEFAULT_PLAN = DemoPlan()


@dataclass
class ScriptedDemo:
    """A demonstration: ``times_s`` (N,), ``poses`` (N, 6) UR tool poses, ``phase_boundaries``
    (phase name -> sample index), ``rate_hz``, ``duration_s``."""

    times_s: np.ndarray
    poses: np.ndarray
    phase_boundaries: dict[str, int]
    rate_hz: float
    duration_s: float
    keypoint_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    @property
    def boundary_indices(self) -> list[int]:
        return [self.phase_boundaries[p] for p in PHASES]


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def scripted_demo(seed: int, obj: ObjectSpec = DEFAULT_OBJECT, rate_hz: float = 10.0,
                  plan: DemoPlan = DEFAULT_PLAN,
                  scene: SceneParams = DEFAULT_SCENE) -> ScriptedDemo:
    """The scripted operator's demonstration for ``obj``, jittered from ``seed``."""
    rng = np.random.default_rng([int(seed), 0xDE30])
    kp = plan.keypoint_poses(obj, scene)
    n_kp = len(kp)
    # Jitter every keypoint except the first (the start pose is where the arm is).
    kp[1:, :3] += rng.normal(0.0, plan.jitter_pos_m, (n_kp - 1, 3))
    kp[1:, 3:] += rng.normal(0.0, plan.jitter_rot_rad, (n_kp - 1, 3))
    t_kp = np.array(plan.times_s, dtype=float)
    t_kp[1:] += rng.uniform(-plan.jitter_time_s, plan.jitter_time_s, n_kp - 1)
    dt = 1.0 / rate_hz
    # Keypoints fall on samples: the demo is recorded at rate_hz.
    idx = np.round(t_kp / dt).astype(int)
    idx[0] = 0
    for i in range(1, n_kp):
        idx[i] = max(idx[i], idx[i - 1] + 5)
    n = idx[-1] + 1
    times = np.arange(n) * dt
    poses = np.empty((n, 6))
    for i in range(n_kp - 1):
        a, b = idx[i], idx[i + 1]
        s = _min_jerk((np.arange(a, b + 1) - a) / (b - a))
        poses[a:b + 1] = kp[i] + (kp[i + 1] - kp[i]) * s[:, None]
    # Tremor: white noise smoothed over ~0.5 s, zero at the keypoints so they stay exact.
    if plan.tremor_m > 0:
        raw = rng.normal(0.0, plan.tremor_m, (n + 10, 3))
        k = np.hanning(7)
        k /= k.sum()
        sm = np.stack([np.convolve(raw[:, j], k, mode="same") for j in range(3)], axis=1)
        sm = sm[5:n + 5] * math.sqrt(len(k) / 2.0)
        w = np.ones(n)
        w[idx] = 0.0
        poses[:, :3] += sm * w[:, None]
    bounds = {name: int(i) for name, i in zip(PHASES, idx)}
    return ScriptedDemo(times_s=times, poses=poses, phase_boundaries=bounds, rate_hz=rate_hz,
                        duration_s=float(times[-1]), keypoint_poses=kp)


def keypoint_replay(demo: ScriptedDemo, shift_xy_m: tuple[float, float] = (0.0, 0.0),
                    hold_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The replay model used to tune the twin (the lead's ``replay`` module does the same):
    linear interpolation between the demo's keypoint poses at the demo's sample times, a constant
    planar shift added up to the last keypoint and tapered linearly to zero over ``hold_s`` while
    the final pose is held. Returns (times_s (M,), poses (M, 6))."""
    bi = demo.boundary_indices
    kt = demo.times_s[bi]
    kp = demo.poses[bi]
    dt = 1.0 / demo.rate_hz
    n_hold = int(round(hold_s / dt))
    times = np.concatenate([demo.times_s, demo.times_s[-1] + dt * np.arange(1, n_hold + 1)])
    poses = np.stack([np.interp(np.minimum(times, kt[-1]), kt, kp[:, j]) for j in range(6)], 1)
    t_end = kt[-1]
    taper = np.clip(1.0 - (times - t_end) / hold_s, 0.0, 1.0)
    poses[:, 0] += shift_xy_m[0] * taper
    poses[:, 1] += shift_xy_m[1] * taper
    return times, poses
