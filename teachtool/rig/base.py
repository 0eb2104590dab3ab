"""The rig interfaces: ``Arm`` (tool pose, free drive, motion), ``Skin`` (32-channel frame
stream), ``Clock`` (what "now" and "wait until" mean on this rig), and ``Rig`` (the three together).

Every backend (the MuJoCo twin, a UR5 through ur_rtde, a skin through pyserial) implements these;
nothing downstream knows which one it has. Must not import MuJoCo, ur_rtde, pyserial, torch or
Textual.

Threading model: a real backend's own device thread reads the hardware, keeps the newest pose
under a lock, and queues every skin frame; callers never block on I/O except in ``connect``.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from teachtool.types import (
    DEFAULT_OBJECT, N_CHANNELS, ObjectSpec, PoseReading, SkinCounters, SkinFrame,
)


class RigError(Exception):
    """Base of every error a rig raises. Its message is meant for the operator."""


class NotConnectedError(RigError):
    """A call that needs a connection was made before connect() or after disconnect()."""


class RigFault(RigError):
    """The hardware reported a fault (protective stop, emergency stop, lost link, unplugged)."""


class RigTimeout(RigError):
    """The hardware did not answer in time."""


class SafetyLimitError(RigError):
    """A motion command was outside the configured safety limits and was refused (never clipped
    silently)."""


class Clock(ABC):
    """Time on a rig. A real rig runs on the wall clock; the twin in fast mode runs on simulated
    time, and ``sleep_until`` is where the physics advances."""

    #: True when ``now`` follows the wall clock (a real rig, or the twin with --realtime).
    realtime: bool = True

    @abstractmethod
    def now(self) -> float:
        """Seconds since the clock started."""

    @abstractmethod
    def sleep_until(self, t_s: float) -> None:
        """Return once ``now() >= t_s``."""


class WallClock(Clock):
    """Monotonic wall clock starting at zero when created."""

    realtime = True

    def __init__(self) -> None:
        self._t0 = time.perf_counter()

    def now(self) -> float:
        return time.perf_counter() - self._t0

    def sleep_until(self, t_s: float) -> None:
        # Sleep most of the way, then spin the last ~1 ms: time.sleep alone overshoots by up to a
        # scheduler tick, which would show as recorder jitter.
        while True:
            left = t_s - self.now()
            if left <= 0:
                return
            if left > 0.002:
                time.sleep(left - 0.0015)
            else:
                time.sleep(0)


@dataclass
class RigOptions:
    """Options that apply to whichever backends are built (``rig.factory.make_rig``).

    seed: seeds every random process of the twin (posture variation, skin noise).
    object: the object on the plate (twin only).
    temperature_c: ambient temperature (°C) the twin's skin sees; offsets its readings.
    realtime: pace the twin like a real rig (wall clock) instead of as fast as it can.
    rig_config: path of the rig config TOML (``--rig-config``, for the CLI and the UI alike):
        ``[ur5]`` arm options with ``[ur5.safety]`` limits, ``[twin.safety]`` limits of the
        twin. The factory reads it into ``extra``.
    extra: backend-specific options, by backend (``{"ur5": {...}, "twin": {...}}``); set
        directly by tests, or read from ``rig_config``.
    operator: who resets the scene and judges a real rig's trials (``rig.operator``):
        ``person`` (None: the default) or ``emulator:HOST[:PORT]``. Not for the twin rig.
    """

    seed: int = 0
    object: ObjectSpec = DEFAULT_OBJECT
    temperature_c: float = 22.0
    realtime: bool = False
    rig_config: str | None = None
    extra: dict = field(default_factory=dict)
    operator: str | None = None


class _Connectable(ABC):
    """connect/disconnect with a context manager."""

    spec: str = "?"

    @abstractmethod
    def connect(self) -> None: ...

    @abstractmethod
    def disconnect(self) -> None:
        """Idempotent: safe to call twice, and on a half-open connection."""

    @property
    @abstractmethod
    def is_connected(self) -> bool: ...

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def _require(self) -> None:
        if not self.is_connected:
            raise NotConnectedError(f"{self.spec}: not connected (call connect() first)")


class Arm(_Connectable):
    """A robot arm carrying the hand. Poses are UR tool poses: x, y, z metres and rx, ry, rz
    rotation vector radians, base frame, as (6,) float arrays."""

    @abstractmethod
    def start_free_drive(self) -> None:
        """Let the operator move the arm by hand (UR teach mode; on the twin, jog keys or a
        scripted operator)."""

    @abstractmethod
    def stop_free_drive(self) -> None:
        """End free drive. Idempotent; called on every exit path."""

    @property
    @abstractmethod
    def free_drive_active(self) -> bool: ...

    @abstractmethod
    def latest_pose(self) -> PoseReading:
        """The newest tool pose and its timestamp (rig clock, s). Raises RigFault if the reading
        is stale (its timestamp stopped advancing)."""

    @abstractmethod
    def servo(self, pose: np.ndarray, duration_s: float) -> np.ndarray:
        """Command the tool to reach ``pose`` in ``duration_s`` seconds (one step of a streamed
        trajectory, e.g. 0.1 s at 10 Hz). Returns the pose actually sent. Raises SafetyLimitError
        if the command is outside the limits."""

    @abstractmethod
    def move_waypoints(self, poses: np.ndarray, times_s: np.ndarray, clock: Clock) -> None:
        """Move through (N, 6) ``poses`` reaching pose i at time ``times_s[i]`` (seconds from
        now). Blocking. The whole move is checked against the arm's limits before its first
        command, so a refused plan never starts moving (``safety.CheckedMoves`` does it for an
        arm that streams through ``servo``; ``UR5Arm`` has its own, through the same checker).
        """

    @abstractmethod
    def stop(self) -> None:
        """Stop all motion now (decelerate and hold). Idempotent."""


class Skin(_Connectable):
    """The 32-channel barometric skin."""

    n_channels: int = N_CHANNELS

    @abstractmethod
    def start_stream(self) -> None: ...

    @abstractmethod
    def stop_stream(self) -> None:
        """Idempotent."""

    @abstractmethod
    def read_frames(self) -> list[SkinFrame]:
        """Every frame received since the last call, oldest first (none skipped, none
        repeated)."""

    @abstractmethod
    def latest_frame(self) -> SkinFrame | None:
        """The newest frame, for displays; does not consume anything."""

    @property
    @abstractmethod
    def counters(self) -> SkinCounters:
        """Frames received, dropped and bad so far (a copy)."""


@dataclass
class Rig:
    """An arm, a skin, and the clock they run on. ``kind`` names the rig for session metadata
    (e.g. "twin", "ur5:192.168.1.10+serial:/dev/ttyACM0"). ``operator`` (``rig.operator``'s
    ``Operator``, optional): who resets the scene and judges the outcome on a real rig;
    ``prepare_trial`` and ``judge`` delegate to it."""

    arm: Arm
    skin: Skin
    clock: Clock
    kind: str = "twin"
    info: dict | None = None
    operator: object | None = None

    def connect(self) -> None:
        # The operator first: an unreachable one fails before the arm is touched.
        if self.operator is not None:
            self.operator.connect()
        try:
            self.arm.connect()
            try:
                self.skin.connect()
            except BaseException:
                self.arm.disconnect()
                raise
        except BaseException:
            if self.operator is not None:
                self.operator.disconnect()
            raise

    def disconnect(self) -> None:
        """Ends free drive, stops motion and streaming, then disconnects; never raises for a
        half-open rig."""
        errors: list[BaseException] = []
        steps = []
        if self.arm.is_connected:
            steps += [self.arm.stop_free_drive, self.arm.stop]
        if self.skin.is_connected:
            steps += [self.skin.stop_stream]
        steps += [self.skin.disconnect, self.arm.disconnect]
        if self.operator is not None:
            steps.append(self.operator.disconnect)
        for step in steps:
            try:
                step()
            except Exception as e:  # keep going: every step must get its chance
                errors.append(e)
        if errors:
            raise RigError("; ".join(str(e) for e in errors))

    def prepare_trial(self, seed: int, start_pose: np.ndarray | None = None) -> None:
        """Get ready for a new trial. A real rig's environment is self-resetting (the plate's
        recess re-centres the object), so nothing to do here (the replay moves the arm to the
        start pose through the safety limits); the twin resets its physics, re-places the object,
        puts the wrist at ``start_pose`` (default: its home pose) and draws the hand's posture
        variation and skin noise from ``seed``. With an operator, the operator does it (e.g.
        the emulator's twin resets its scene); if that moved the arm, this returns once the arm's
        reading is newer than the reset, so the approach starts from where the arm now is."""
        if self.operator is not None:
            self.operator.prepare_trial(seed, start_pose)
            if getattr(self.operator, "moves_arm", False) and self.arm.is_connected:
                self._await_fresh_pose()

    def _await_fresh_pose(self, margin_s: float = 0.02, timeout_s: float = 1.0) -> None:
        """Wait (at most ``timeout_s``) for a pose reading stamped ``margin_s`` after now: the
        readings a device thread keeps may predate a move made by someone else."""
        t_done = self.clock.now()
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.arm.latest_pose().t_s > t_done + margin_s:
                return
            time.sleep(0.002)

    def judge(self, trajectory_start_s: float | None = None):
        """The outcome of the trial just run, judged from the physics, as a
        ``(code, reason, details)`` tuple — or None on a real rig, where outcomes are labelled by
        the operator. ``trajectory_start_s``: rig-clock time of the first trajectory sample, so
        that the judge reports trajectory time. With an operator, the operator's verdict."""
        if self.operator is not None:
            return self.operator.judge(trajectory_start_s)
        return None

    def __enter__(self) -> "Rig":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()


class FrameQueue:
    """A thread-safe queue of skin frames with the newest one kept aside for displays.

    A backend's device thread calls ``push``; the recorder calls ``drain``. Bounded: if nobody
    drains for ``maxlen`` frames the oldest are dropped and counted, so a stalled consumer cannot
    grow memory without limit."""

    def __init__(self, maxlen: int = 10_000) -> None:
        self._lock = threading.Lock()
        self._frames: list[SkinFrame] = []
        self._latest: SkinFrame | None = None
        self._maxlen = maxlen
        self.counters = SkinCounters()
        self._last_seq: int | None = None

    def push(self, frame: SkinFrame) -> None:
        with self._lock:
            if self._last_seq is not None and frame.seq > self._last_seq + 1:
                self.counters.dropped += frame.seq - self._last_seq - 1
            self._last_seq = frame.seq
            self._frames.append(frame)
            self._latest = frame
            self.counters.received += 1
            if len(self._frames) > self._maxlen:
                over = len(self._frames) - self._maxlen
                del self._frames[:over]
                self.counters.dropped += over

    def count_bad(self, n: int = 1) -> None:
        with self._lock:
            self.counters.bad += n

    def drain(self) -> list[SkinFrame]:
        with self._lock:
            out, self._frames = self._frames, []
            return out

    def latest(self) -> SkinFrame | None:
        with self._lock:
            return self._latest

    def snapshot_counters(self) -> SkinCounters:
        with self._lock:
            c = self.counters
            return SkinCounters(c.received, c.dropped, c.bad)
