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
from dataclasses import asdict, dataclass, field, fields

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


def limits_for(arm_spec: str | None, extra: dict | None) -> SafetyLimits:
    """The limits of the arm kind ``arm_spec`` names (``twin``, ``ur5:HOST``) from the backend
    options ``extra`` (``RigOptions.extra``: ``{"ur5": {"limits": ...}, "twin": {...}}``). The
    twin and a UR5 share the same defaults, so what runs on the twin would run on the arm."""
    kind = (arm_spec or "twin").partition(":")[0].strip().lower()
    lim = (extra or {}).get(kind, {}).get("limits")
    if isinstance(lim, dict):
        lim = SafetyLimits.from_dict(lim, source=f"{kind} limits")
    return lim or SafetyLimits()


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


@dataclass
class MotionGuard:
    """Checks a stream of motion commands against ``limits``: workspace for every target, speed
    from the previous target, acceleration from the previous speed.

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
        lim = self.limits
        p = lim.check_pose(pose)
        if not (math.isfinite(duration_s) and duration_s >= lim.min_step_s):
            raise SafetyLimitError(f"min_step_s limit: step duration {duration_s!r} s is below "
                                   f"{lim.min_step_s} s")
        if self._last is None:
            raise SafetyLimitError("no reference pose: the speed of the first command cannot be "
                                   "checked (reset the guard from the measured pose first)")
        v = float(np.linalg.norm(p[:3] - self._last[:3])) / duration_s
        w = rotation_angle_between(self._last[3:], p[3:]) / duration_s
        if v > lim.max_speed_m_s:
            raise SafetyLimitError(f"max_speed_m_s limit: command needs {v:.3f} m/s "
                                   f"(> {lim.max_speed_m_s:.3f} m/s)")
        if w > lim.max_angular_speed_rad_s:
            raise SafetyLimitError(f"max_angular_speed_rad_s limit: command needs {w:.3f} rad/s "
                                   f"(> {lim.max_angular_speed_rad_s:.3f} rad/s)")
        a = abs(v - self._v) / duration_s
        alpha = abs(w - self._w) / duration_s
        if a > lim.max_accel_m_s2:
            raise SafetyLimitError(f"max_accel_m_s2 limit: command needs {a:.3f} m/s^2 "
                                   f"(> {lim.max_accel_m_s2:.3f} m/s^2)")
        if alpha > lim.max_angular_accel_rad_s2:
            raise SafetyLimitError(f"max_angular_accel_rad_s2 limit: command needs {alpha:.3f} "
                                   f"rad/s^2 (> {lim.max_angular_accel_rad_s2:.3f} rad/s^2)")
        self._last, self._v, self._w = p.copy(), v, w
        return p
