"""Safety limits for a real arm: a documented dataclass, loadable from a TOML section, and the
checks applied to every motion command before it is sent.

A command outside the limits is refused with ``SafetyLimitError`` naming the limit and the value;
nothing is ever clipped silently (a clipped trajectory is a different trajectory, and the operator
must know). Pure: imports numpy and the rig errors only (no ur_rtde, no serial).

Units: metres, radians, seconds. Poses are UR tool poses (x, y, z metres, rotation vector rx, ry,
rz radians, base frame).
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Callable

import numpy as np

from teachtool.errors import FileFormatError
from teachtool.rig.base import SafetyLimitError


@dataclass
class SafetyLimits:
    """What a UR5 carrying the hand may be commanded to do.

    The defaults suit the paper's cell (table plate in front of the base, demonstrations moving
    at up to ~0.3 m/s); set the workspace box for your own cell before the first replay.
    """

    #: Lower corner of the allowed tool-position box, base frame, metres (x, y, z). z_min keeps the
    #: hand above the table surface.
    workspace_min_m: tuple[float, float, float] = (-0.80, -0.80, 0.05)
    #: Upper corner of the allowed tool-position box, base frame, metres (x, y, z).
    workspace_max_m: tuple[float, float, float] = (0.80, 0.80, 0.80)
    #: Largest tool translational speed a command may ask for, metres per second (the recorded
    #: demonstrations peak near 0.3 m/s).
    max_speed_m_s: float = 0.50
    #: Largest tool rotational speed a command may ask for, radians per second.
    max_angular_speed_rad_s: float = 1.50
    #: Largest change of commanded translational speed per second between consecutive commands,
    #: metres per second squared (demonstrations peak near 1.8 m/s^2 at 10 Hz).
    max_accel_m_s2: float = 3.0
    #: Largest change of commanded rotational speed per second, radians per second squared.
    max_angular_accel_rad_s2: float = 10.0
    #: Largest planar perturbation a replay may add to a template, metres (the paper draws
    #: r ~ U(0, 5 mm); 10 mm leaves room for harder experiments).
    max_perturbation_m: float = 0.010
    #: Largest recovery shift a replay may apply, metres.
    max_recovery_shift_m: float = 0.020
    #: Shortest duration of one streamed step, seconds (guards against a zero or negative dt,
    #: which would mean an unbounded speed).
    min_step_s: float = 0.002
    #: Longest duration of one streamed step, seconds: 2.5 periods of the 10 Hz replay (recorded
    #: and replayed steps take 0.100-0.128 s). A longer step is a gap, e.g. a demonstration that
    #: lost samples or a wrong time argument (``servo(pose, 1e6)``): the controller would creep
    #: towards the target for that long with nothing checking the path, so it is refused.
    #: ``move_waypoints`` splits longer segments into eased sub-steps itself.
    max_servo_step_s: float = 0.25
    #: Longest time between two waypoints of a ``move_waypoints`` plan, seconds. Longer
    #: segments are eased in 20 ms sub-steps, so a wrong time argument (a waypoint at 1e6 s)
    #: would mean 5e7 commands, planned for minutes (and gigabytes) before the refusal or the
    #: first motion; no move of the cell takes a minute between two waypoints.
    max_segment_s: float = 60.0

    def __post_init__(self) -> None:
        for name in ("workspace_min_m", "workspace_max_m"):
            v = getattr(self, name)
            # A TOML string or a bare number is a wrong type: say which key, not "not iterable".
            ok = isinstance(v, (list, tuple, np.ndarray)) and len(v) == 3 and all(
                isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)
                for x in v)
            if not ok:
                raise ValueError(f"safety limit {name} must be 3 finite numbers (x, y, z "
                                 f"metres), got {v!r}")
            setattr(self, name, tuple(float(x) for x in v))
        for lo, hi, ax in zip(self.workspace_min_m, self.workspace_max_m, "xyz"):
            if not lo < hi:
                raise ValueError(f"workspace {ax}: min {lo} m must be below max {hi} m")
        for f in fields(self):
            if f.name.startswith("workspace"):
                continue
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"safety limit {f.name} must be a positive number, got {v!r}")
            setattr(self, f.name, float(v))
        if not self.min_step_s < self.max_servo_step_s:
            raise ValueError(f"min_step_s {self.min_step_s} s must be below max_servo_step_s "
                             f"{self.max_servo_step_s} s")

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> "SafetyLimits":
        """Build from a mapping of field names to values; unknown keys are an error (a typo would
        otherwise leave a limit at its default unnoticed)."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise FileFormatError(source, f"unknown safety limit(s) {', '.join(unknown)}; known: "
                                          f"{', '.join(sorted(known))}")
        try:
            return cls(**data)
        except (TypeError, ValueError) as e:
            raise FileFormatError(source, str(e)) from None

    @classmethod
    def from_toml(cls, path: str | os.PathLike, section: str = "safety", *,
                  missing: "SafetyLimits | None | str" = "defaults") -> "SafetyLimits | None":
        """Read the ``[section]`` table of a TOML file (dotted, e.g. ``rig.ur5.safety``); a file
        without it gives the defaults (or ``missing``, when given)."""
        from teachtool.files import read_toml

        doc = read_toml(path)
        table = doc
        for key in section.split("."):
            if not isinstance(table, dict) or key not in table:
                return cls() if missing == "defaults" else missing  # type: ignore[return-value]
            table = table[key]
        if not isinstance(table, dict):
            raise FileFormatError(path, f"[{section}] must be a table")
        return cls.from_dict(table, source=f"{path} [{section}]")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["workspace_min_m"] = list(self.workspace_min_m)
        d["workspace_max_m"] = list(self.workspace_max_m)
        return d

    # ------------------------------------------------------------------ checks
    def check_pose(self, pose: np.ndarray) -> np.ndarray:
        """The pose as a (6,) float array if it lies inside the workspace box; else refuse."""
        p = np.asarray(pose, dtype=float).reshape(-1)
        if p.shape != (6,) or not np.all(np.isfinite(p)):
            raise SafetyLimitError(f"pose must be 6 finite numbers (x, y, z m, rx, ry, rz rad), "
                                   f"got {np.asarray(pose).tolist()!r}")
        for i, ax in enumerate("xyz"):
            lo, hi = self.workspace_min_m[i], self.workspace_max_m[i]
            if not lo <= p[i] <= hi:
                raise SafetyLimitError(
                    f"workspace limit: {ax} = {p[i]:.4f} m is outside [{lo:.3f}, {hi:.3f}] m")
        return p

    def check_step_duration(self, duration_s) -> float:
        """The duration (s) of one streamed step if it lies in [min_step_s, max_servo_step_s];
        else refuse (a zero or negative step is an unbounded speed, a long one a gap)."""
        try:
            d = float(duration_s)
        except (TypeError, ValueError):
            raise SafetyLimitError(f"step duration must be a number of seconds, got "
                                   f"{duration_s!r}") from None
        if not (math.isfinite(d) and d >= self.min_step_s):
            raise SafetyLimitError(f"min_step_s limit: step duration {d!r} s is below "
                                   f"{self.min_step_s} s")
        if d > self.max_servo_step_s + 1e-9:
            raise SafetyLimitError(f"max_servo_step_s limit: step duration {d:.3f} s exceeds "
                                   f"{self.max_servo_step_s:.3f} s")
        return d

    def check_perturbation(self, r_m: float) -> float:
        """Refuse a planar perturbation larger than ``max_perturbation_m``."""
        if not (math.isfinite(r_m) and abs(r_m) <= self.max_perturbation_m):
            raise SafetyLimitError(f"max_perturbation_m limit: perturbation {abs(r_m) * 1000:.2f} "
                                   f"mm exceeds {self.max_perturbation_m * 1000:.2f} mm")
        return float(r_m)

    def check_recovery_shift(self, shift_m) -> float:
        """Refuse a recovery shift (scalar length or vector, metres) longer than
        ``max_recovery_shift_m``; returns its length."""
        n = float(np.linalg.norm(np.asarray(shift_m, dtype=float)))
        if not (math.isfinite(n) and n <= self.max_recovery_shift_m):
            raise SafetyLimitError(f"max_recovery_shift_m limit: recovery shift {n * 1000:.2f} mm "
                                   f"exceeds {self.max_recovery_shift_m * 1000:.2f} mm")
        return n


#: The default limits (a UR5's, and the twin's): the one definition of every bound, e.g. of the
#: perturbation radius and the recovery shift, that the CLI, the UI, recovery and replay use.
DEFAULT_LIMITS = SafetyLimits()


#: The box the twin's simulated wrist can reach around its scene (m, per axis (lo, hi)); the
#: scene's object sits at the origin. Smaller than a UR5's default workspace: a plan that leaves
#: it is refused before the twin moves, like any other limit.
TWIN_WORKSPACE_M = ((-0.40, 0.40), (-0.40, 0.40), (0.0, 0.45))


def limits_for(arm_spec: str | None, extra: dict | None) -> SafetyLimits:
    """The limits of the arm kind ``arm_spec`` names (``twin``, ``ur5:HOST``) from the backend
    options ``extra`` (``RigOptions.extra``: ``{"ur5": {"limits": ...}, "twin": {...}}``). The
    twin and a UR5 share the same defaults, so what runs on the twin would run on the arm; the
    twin's workspace is further cut to the box its scene covers (``TWIN_WORKSPACE_M``), so a
    plan outside it is refused before the first command rather than mid-trial."""
    kind = (arm_spec or "twin").partition(":")[0].strip().lower()
    lim = (extra or {}).get(kind, {}).get("limits")
    if isinstance(lim, dict):
        lim = SafetyLimits.from_dict(lim, source=f"{kind} limits")
    lim = lim or SafetyLimits()
    if kind == "twin":
        lo = tuple(max(a, b[0]) for a, b in zip(lim.workspace_min_m, TWIN_WORKSPACE_M))
        hi = tuple(min(a, b[1]) for a, b in zip(lim.workspace_max_m, TWIN_WORKSPACE_M))
        if all(a < b for a, b in zip(lo, hi)):
            lim = replace(lim, workspace_min_m=lo, workspace_max_m=hi)
    return lim


def rotation_angle_between(rv_a: np.ndarray, rv_b: np.ndarray) -> float:
    """Angle (radians, 0..pi) of the rotation taking rotation vector ``rv_a`` to ``rv_b``.

    Differencing rotation vectors directly is wrong near pi, where UR flips the vector's sign
    (a recorded demo shows a naive "62 rad/s" there); this composes the rotations instead."""
    ra, rb = _rotvec_to_matrix(rv_a), _rotvec_to_matrix(rv_b)
    return float(np.linalg.norm(_matrix_to_rotvec(ra.T @ rb)))


def _rotvec_to_matrix(rv) -> np.ndarray:
    rv = np.asarray(rv, dtype=float)
    th = float(np.linalg.norm(rv))
    if th < 1e-12:
        return np.eye(3)
    k = rv / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * (kx @ kx)


def _matrix_to_rotvec(r: np.ndarray) -> np.ndarray:
    c = (np.trace(r) - 1.0) / 2.0
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])  # 2 sin(th) k
    th = math.atan2(float(np.linalg.norm(w)) / 2.0, c)  # better conditioned than acos
    if th < 1e-12:
        return np.zeros(3)
    if th > 2.5:
        # Near pi, sin(th) is small and w loses precision; the symmetric part
        # (R + R^T) / 2 = cos(th) I + (1 - cos(th)) k k^T gives the axis, w only its sign.
        kk = ((r + r.T) / 2.0 - c * np.eye(3)) / (1.0 - c)
        i = int(np.argmax(np.diag(kk)))
        k = kk[:, i] / math.sqrt(max(kk[i, i], 1e-300))
        k /= np.linalg.norm(k)
        if float(k @ w) < 0:
            k = -k
        return th * k
    return th * w / (2.0 * math.sin(th))


def interpolate_pose(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """The pose a fraction ``s`` (0..1) of the way from ``a`` to ``b``: straight line for the
    position, shortest rotation (slerp) for the orientation, as a UR rotation vector."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ra, rb = _rotvec_to_matrix(a[3:]), _rotvec_to_matrix(b[3:])
    rel = _matrix_to_rotvec(ra.T @ rb)
    r = ra @ _rotvec_to_matrix(s * rel)
    return np.concatenate([a[:3] + s * (b[:3] - a[:3]), _matrix_to_rotvec(r)])


def eased_steps(start: np.ndarray, goal: np.ndarray, duration_s: float,
                step_s: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Sub-steps of a move from rest to rest: (K, 6) poses and their (K,) times from the start,
    the last being ``goal`` at ``duration_s``. The profile is a cosine ease (peak speed pi/2 times
    the mean, peak acceleration pi^2/2 * distance / duration^2), so the first step does not ask
    for a jump in speed."""
    k = max(1, int(math.ceil(duration_s / step_s - 1e-9)))
    times = np.linspace(duration_s / k, duration_s, k)
    fr = 0.5 - 0.5 * np.cos(np.pi * times / duration_s)
    poses = np.array([interpolate_pose(start, goal, float(f)) for f in fr])
    poses[-1] = np.asarray(goal, dtype=float)
    return poses, times


def check_times(times_s, *, start_s: float = 0.0,
                name: Callable[[int], str] | None = None) -> np.ndarray:
    """The durations (s) between consecutive ``times_s`` (the first from ``start_s``), if the
    times are finite and strictly increasing; else refuse, naming the first bad one
    (``name(i)``, default "waypoint i"): a time that goes backwards is a negative step, which
    must not be quietly turned into a short one."""
    name = name or (lambda i: f"waypoint {i}")
    t = np.asarray(times_s, dtype=float).reshape(-1)
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise SafetyLimitError(f"{name(i)}: time {float(t[i])} s is not a finite number")
    prev = np.concatenate([[float(start_s)], t[:-1]])
    dt = t - prev
    bad = np.flatnonzero(dt <= 0)
    if len(bad):
        i = int(bad[0])
        before = "the start" if i == 0 else name(i - 1)
        raise SafetyLimitError(f"{name(i)}: time goes backwards ({t[i]:.3f} s is not after "
                               f"{before} at {prev[i]:.3f} s); times must increase")
    return dt


@dataclass
class Stream:
    """The servo commands a plan becomes: (K, 6) ``poses`` (m, rad), (K,) ``durations_s`` of the
    steps reaching them, (K,) ``times_s`` from the start, and for each step the waypoint it
    belongs to and its place among that waypoint's sub-steps (for messages)."""

    poses: np.ndarray
    durations_s: np.ndarray
    times_s: np.ndarray
    waypoint: np.ndarray
    sub: np.ndarray
    n_sub: np.ndarray

    def __len__(self) -> int:
        return len(self.durations_s)

    def name(self, i: int) -> str:
        wp, k, n = int(self.waypoint[i]), int(self.sub[i]), int(self.n_sub[i])
        where = f"waypoint {wp}" + (f", sub-step {k + 1} of {n}" if n > 1 else "")
        return f"{where} (t = {self.times_s[i]:.3f} s)"


def waypoint_stream(start_pose, poses, times_s, *, split_s: float,
                    substep_s: float = 0.02) -> Stream:
    """The servo steps of a move through (N, 6) ``poses`` reached at ``times_s`` (s from now)
    starting from ``start_pose`` at rest: a segment up to ``split_s`` long is one step; a longer
    one is split into cosine-eased sub-steps of ``substep_s`` from rest to rest
    (``eased_steps``), since one long step would ask for a jump in speed. Refuses times that
    are not finite or do not increase (``check_times``)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    times_s = np.asarray(times_s, dtype=float).reshape(-1)
    if len(poses) != len(times_s):
        raise SafetyLimitError(f"{len(poses)} poses but {len(times_s)} times")
    segs = check_times(times_s)
    out_p, out_t, wp, sub, nsub = [], [], [], [], []
    prev_pose, prev_t = np.asarray(start_pose, dtype=float).reshape(6), 0.0
    for j, (pose, seg) in enumerate(zip(poses, segs)):
        if seg > split_s + 1e-9:
            sp, st = eased_steps(prev_pose, pose, float(seg), substep_s)
        else:
            sp, st = pose[None, :], np.array([float(seg)])
        out_p.append(sp)
        out_t.append(prev_t + st)
        wp += [j] * len(st)
        sub += list(range(len(st)))
        nsub += [len(st)] * len(st)
        prev_pose, prev_t = pose, float(times_s[j])
    times = np.concatenate(out_t) if out_t else np.zeros(0)
    return Stream(poses=np.vstack(out_p) if out_p else np.zeros((0, 6)),
                  durations_s=np.diff(np.concatenate([[0.0], times])), times_s=times,
                  waypoint=np.array(wp, dtype=int), sub=np.array(sub, dtype=int),
                  n_sub=np.array(nsub, dtype=int))


def check_poses(limits: SafetyLimits, poses, *, name: Callable[[int], str] | None = None
                ) -> None:
    """Every (N, 6) pose inside the workspace (``check_pose``), or refuse naming the first one
    outside (``name(i)``, default "waypoint i")."""
    name = name or (lambda i: f"waypoint {i}")
    for i, p in enumerate(np.asarray(poses, dtype=float).reshape(-1, 6)):
        try:
            limits.check_pose(p)
        except SafetyLimitError as e:
            raise SafetyLimitError(f"{name(i)}: {e}") from None


def plan_waypoints(limits: SafetyLimits, start_pose, poses, times_s, *, split_s: float,
                   substep_s: float = 0.02) -> Stream:
    """The checked servo stream of a move through waypoints (what ``move_waypoints`` sends),
    from ``start_pose`` (the measured pose, at rest): the waypoints against the workspace and
    their times (``check_times``), then every step of the stream (``waypoint_stream``) against
    every limit (``check_plan``). Raises ``SafetyLimitError`` before anything is sent."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    check_poses(limits, poses)
    # Before the sub-steps are built: their number grows with the segment's length.
    segs = check_times(times_s)
    long = np.flatnonzero(segs > limits.max_segment_s)
    if len(long):
        i = int(long[0])
        raise SafetyLimitError(f"waypoint {i}: max_segment_s limit: {float(segs[i]):.3f} s "
                               f"after the previous waypoint exceeds {limits.max_segment_s:.1f} s")
    stream = waypoint_stream(start_pose, poses, times_s, split_s=split_s, substep_s=substep_s)
    check_plan(limits, start_pose, stream.poses, stream.durations_s, name=stream.name)
    return stream


class CheckedMoves:
    """``move_waypoints`` for an arm that streams through its own ``servo`` and has ``limits``
    (``SafetyLimits``; the defaults when it has none), ``latest_pose`` and ``spec``: segments
    longer than ``max_servo_step_s`` become cosine-eased 20 ms sub-steps, and the whole stream
    is checked (``plan_waypoints``) before the first command, so a refused plan never starts
    moving. Mixed into the twin's arm (and test arms) ahead of ``Arm``."""

    def move_waypoints(self, poses, times_s, clock) -> None:
        lim = getattr(self, "limits", None) or DEFAULT_LIMITS
        t0 = clock.now()
        start = np.asarray(self.latest_pose().pose, dtype=float)
        try:
            stream = plan_waypoints(lim, start, poses, times_s, split_s=lim.max_servo_step_s)
        except SafetyLimitError as e:
            raise SafetyLimitError(f"{self.spec}: plan refused before any motion: {e}") from None
        for pose, dur, t in zip(stream.poses, stream.durations_s, stream.times_s):
            self.servo(pose, float(dur))
            clock.sleep_until(t0 + float(t))


def _step_problem(lim: SafetyLimits, ref: np.ndarray, pose, duration_s, v0: float, w0: float,
                  w: float | None = None) -> tuple[str | None, np.ndarray | None, float, float]:
    """The one rule for one streamed step from ``ref`` (previous target, speeds ``v0`` m/s and
    ``w0`` rad/s) to ``pose`` in ``duration_s``: (what is wrong or None, the pose as a (6,)
    array, its translational and rotational speed). Checks, in this order: the pose (finite,
    workspace), the step duration, the speed, the angular speed, the acceleration, the angular
    acceleration. ``w``: the rotational speed when already known (the recovery envelope only
    shifts positions). Used by ``MotionGuard`` (each command) and ``check_plan`` (a whole plan
    before its first command), so both apply the same limits the same way."""
    try:
        p = lim.check_pose(pose)
        d = lim.check_step_duration(duration_s)
    except SafetyLimitError as e:
        return str(e), None, v0, w0
    v = float(np.linalg.norm(p[:3] - ref[:3])) / d
    if w is None:
        w = rotation_angle_between(ref[3:], p[3:]) / d
    if v > lim.max_speed_m_s:
        return (f"max_speed_m_s limit: command needs {v:.3f} m/s "
                f"(> {lim.max_speed_m_s:.3f} m/s)"), p, v, w
    if w > lim.max_angular_speed_rad_s:
        return (f"max_angular_speed_rad_s limit: command needs {w:.3f} rad/s "
                f"(> {lim.max_angular_speed_rad_s:.3f} rad/s)"), p, v, w
    a = abs(v - v0) / d
    alpha = abs(w - w0) / d
    if a > lim.max_accel_m_s2:
        return (f"max_accel_m_s2 limit: command needs {a:.3f} m/s^2 "
                f"(> {lim.max_accel_m_s2:.3f} m/s^2)"), p, v, w
    if alpha > lim.max_angular_accel_rad_s2:
        return (f"max_angular_accel_rad_s2 limit: command needs {alpha:.3f} rad/s^2 "
                f"(> {lim.max_angular_accel_rad_s2:.3f} rad/s^2)"), p, v, w
    return None, p, v, w


def check_plan(limits: SafetyLimits, start_pose, poses, durations_s, *,
               name: Callable[[int], str] | None = None, offsets=None,
               offset_name: Callable[[int], str] | None = None) -> None:
    """Check a whole plan before its first command: the (K, 6) ``poses`` reached in turn by
    steps of ``durations_s`` (s), starting from ``start_pose`` at rest, against every limit of
    one step (``_step_problem``: workspace, step duration, speed, acceleration, and their
    rotational counterparts). ``offsets``: (D, K, 3) position offsets (m) that may be added to
    the plan at run time (the envelope of a live recovery shift: one profile per possible
    decision); the plan with each of them must pass too. Raises ``SafetyLimitError`` naming the
    first bad step (``name(i)``, default "step i") and, for an offset, which one
    (``offset_name(d)``)."""
    lim = limits
    name = name or (lambda i: f"step {i}")
    P = np.asarray(poses, dtype=float).reshape(-1, 6)
    dt = np.asarray(durations_s, dtype=float).reshape(-1)
    if len(P) != len(dt):
        raise SafetyLimitError(f"{len(P)} poses but {len(dt)} step durations")
    start = np.asarray(start_pose, dtype=float).reshape(-1)
    if start.shape != (6,) or not np.all(np.isfinite(start)):
        raise SafetyLimitError(f"start pose must be 6 finite numbers, got {start.tolist()!r}")
    # The workspace of every pose first: a plan that leaves the box is reported as such, not
    # as the first step whose speed happens to be too high on the way out.
    check_poses(lim, P, name=name)
    ref, v, w = start, 0.0, 0.0
    ws = np.zeros(len(P))
    for i in range(len(P)):
        problem, p, v, w = _step_problem(lim, ref, P[i], dt[i], v, w)
        if problem:
            raise SafetyLimitError(f"{name(i)}: {problem}")
        ws[i] = w
        ref = p
    if offsets is None or len(P) == 0:
        return
    off = np.asarray(offsets, dtype=float).reshape(-1, len(P), 3)
    if not np.all(np.isfinite(off)):
        raise SafetyLimitError("recovery envelope: offsets must be finite")
    # Vectorised first pass over every offset (the rotation is the plan's, unchanged), then the
    # one rule above on the first offset that fails, for its message.
    pos = P[None, :, :3] + off
    prev = np.concatenate([np.broadcast_to(start[:3], (len(off), 1, 3)), pos[:, :-1]], axis=1)
    vel = np.linalg.norm(pos - prev, axis=2) / dt
    acc = np.abs(np.diff(np.concatenate([np.zeros((len(off), 1)), vel], axis=1), axis=1)) / dt
    lo, hi = np.asarray(lim.workspace_min_m), np.asarray(lim.workspace_max_m)
    bad = (np.any((pos < lo) | (pos > hi), axis=2) | (vel > lim.max_speed_m_s)
           | (acc > lim.max_accel_m_s2))
    for d in np.flatnonzero(bad.any(axis=1)):
        # The rule decides; the first pass only picks the offsets to look at (at a bound, its
        # rounding may differ from the rule's by an ulp).
        label = offset_name(int(d)) if offset_name else f"offset {int(d)}"
        ref, v, w = start, 0.0, 0.0
        for i in range(len(P)):
            pose = np.concatenate([pos[d, i], P[i, 3:]])
            problem, p, v, w = _step_problem(lim, ref, pose, dt[i], v, w, w=ws[i])
            if problem:
                raise SafetyLimitError(f"{name(i)} {label}: {problem}")
            ref = p


@dataclass
class MotionGuard:
    """Checks a stream of motion commands against ``limits`` (the same rule as ``check_plan``,
    one command at a time): workspace for every target, step duration, speed from the previous
    target, acceleration from the previous speed. The second line of defence behind a whole-
    plan check: it catches what a plan check cannot see (the measured start pose, a hook's
    shift).

    ``reset(pose)`` starts a new stream from the arm's measured pose at rest; each ``check`` that
    passes becomes the reference for the next. A refused command leaves the reference unchanged.
    """

    limits: SafetyLimits = field(default_factory=SafetyLimits)
    _last: np.ndarray | None = None
    _v: float = 0.0
    _w: float = 0.0

    def reset(self, pose: np.ndarray | None) -> None:
        self._last = None if pose is None else np.asarray(pose, dtype=float).copy()
        self._v = 0.0
        self._w = 0.0

    @property
    def reference(self) -> np.ndarray | None:
        return None if self._last is None else self._last.copy()

    def check(self, pose: np.ndarray, duration_s: float) -> np.ndarray:
        """The target as sent (a (6,) array), or SafetyLimitError naming the limit and value."""
        if self._last is None:
            self.limits.check_pose(pose)
            self.limits.check_step_duration(duration_s)
            raise SafetyLimitError("no reference pose: the speed of the first command cannot be "
                                   "checked (reset the guard from the measured pose first)")
        problem, p, v, w = _step_problem(self.limits, self._last, pose, duration_s, self._v,
                                         self._w)
        if problem:
            raise SafetyLimitError(problem)
        self._last, self._v, self._w = p.copy(), v, w
        return p
