"""A kinematic UR5 tool point: servoL / moveL / stops move the TCP pose along straight lines at a
limited speed. No dynamics, no lookahead filtering, no joint-space paths (see the README).

Reachability is the UR5's cheap envelope: a target farther than ``REACH_M`` from the shoulder, or
within ``INNER_RADIUS_M`` of the base axis (the wrist-over-base singularity), has no inverse
kinematics, and the command fails as on a controller (the emulated program stops with a
runtime error). All six UR5 joints turn +-360 deg, so the joint limits never bind for a tool pose.
"""

from __future__ import annotations

import math

#: UR5 shoulder height above the base (m), reach from the shoulder (m), and the radius around
#: the base axis the tool cannot enter.
SHOULDER_Z_M = 0.089159
REACH_M = 0.85
INNER_RADIUS_M = 0.10
#: Speed limits of the emulated tool (m/s, rad/s).
MAX_LINEAR_M_S = 1.0
MAX_ANGULAR_RAD_S = 3.14


def unreachable(pose) -> str | None:
    """Why ``pose`` has no inverse kinematics on a UR5, or None."""
    x, y, z = (float(v) for v in pose[:3])
    if not all(math.isfinite(float(v)) for v in pose[:6]):
        return "pose is not finite"
    r = math.dist((x, y, z), (0.0, 0.0, SHOULDER_Z_M))
    if r > REACH_M:
        return f"target is {r:.3f} m from the shoulder (UR5 reach {REACH_M} m)"
    if math.hypot(x, y) < INNER_RADIUS_M:
        return f"target is within {INNER_RADIUS_M} m of the base axis"
    return None


class KinematicArm:
    """The TCP pose and what it is doing (``mode``: idle | servo | move | teach | freedrive).
    Not thread-safe on its own: the controller's lock guards it."""

    def __init__(self, pose):
        self.pose = [float(v) for v in pose]
        self.target = list(self.pose)
        self.speed = [0.0] * 6
        self.mode = "idle"
        self._seg = None  # (t0, duration, start, end)

    @staticmethod
    def _min_duration(p0, p1) -> float:
        lin = math.dist(p0[:3], p1[:3]) / MAX_LINEAR_M_S
        ang = max(abs(a - b) for a, b in zip(p0[3:], p1[3:])) / MAX_ANGULAR_RAD_S
        return max(lin, ang)

    def servo_to(self, now: float, target, duration: float) -> None:
        """servoL: be at ``target`` after ``duration`` s (longer if that is too fast)."""
        target = [float(v) for v in target]
        dur = max(float(duration), self._min_duration(self.pose, target), 1e-3)
        self.mode = "servo"
        self.target = target
        self._seg = (now, dur, list(self.pose), target)

    def move_to(self, now: float, target, v: float, a: float) -> float:
        """moveL: trapezoidal speed profile along the straight line; returns its duration."""
        target = [float(x) for x in target]
        d = math.dist(self.pose[:3], target[:3])
        v = min(max(float(v), 1e-6), MAX_LINEAR_M_S)
        a = max(float(a), 1e-6)
        t_acc = v / a
        dur = 2 * t_acc + (d - v * t_acc) / v if d > v * t_acc else 2 * math.sqrt(d / a)
        dur = max(dur, self._min_duration(self.pose, target), 1e-3)
        self.mode = "move"
        self.target = target
        self._seg = (now, dur, list(self.pose), target)
        return dur

    def stop(self) -> None:
        self._seg = None
        self.speed = [0.0] * 6
        self.target = list(self.pose)
        if self.mode in ("servo", "move"):
            self.mode = "idle"

    def decelerate(self, now: float, accel: float) -> float:
        """servoStop / stopL(a): brake at ``accel`` m/s^2 along the current path (never past its
        target); returns the time to rest."""
        v = math.sqrt(sum(x * x for x in self.speed[:3]))
        if self._seg is None or v <= 1e-9:
            self.stop()
            return 0.0
        a = max(float(accel), 1e-6)
        _, _, _, end = self._seg
        d_left = math.dist(self.pose[:3], end[:3])
        d = min(v * v / (2 * a), d_left)
        if d <= 1e-9:
            self.stop()
            return 0.0
        s = d / d_left
        stop_at = [p + (e - p) * s for p, e in zip(self.pose, end)]
        dur = 2 * d / v
        self._seg = (now, dur, list(self.pose), stop_at)
        self.target = stop_at
        self.mode = "move"  # ends in idle when at rest
        return dur

    def moving(self) -> bool:
        return self._seg is not None

    def place(self, pose) -> None:
        """Put the tool at ``pose`` (hand-guiding, a twin step, a test)."""
        self.pose = [float(v) for v in pose]
        self.target = list(self.pose)

    def step(self, now: float, dt: float) -> None:
        if self._seg is None:
            self.speed = [0.0] * 6
            return
        t0, dur, p0, p1 = self._seg
        s = min(1.0, max(0.0, (now - t0) / dur))
        new = [a + (b - a) * s for a, b in zip(p0, p1)]
        self.speed = [(n - o) / dt for n, o in zip(new, self.pose)] if dt > 0 else [0.0] * 6
        self.pose = new
        if s >= 1.0:
            self._seg = None
            if self.mode == "move":
                self.mode = "idle"
