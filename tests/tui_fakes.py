"""A small deterministic stand-in rig for the TUI tests (fast clock, scripted demo), used when
the MuJoCo twin is not built yet and for tests that must not depend on the physics."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from teachtool.rig.base import Arm, Clock, NotConnectedError, Rig, Skin
from teachtool.types import N_CHANNELS, PoseReading, SkinCounters, SkinFrame

HOME = np.array([0.40, 0.0, 0.20, 3.1416, 0.0, 0.0])


class FastClock(Clock):
    realtime = False

    def __init__(self, rig: "FakeRig") -> None:
        self.t = 0.0
        self._rig = rig

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        while self.t < t_s - 1e-12:
            self.t = min(t_s, self.t + 0.01)
            self._rig.step(self.t)


@dataclass
class Demo:
    duration_s: float
    phase_boundaries: dict = field(default_factory=dict)
    rate_hz: float = 10.0


class FakeArm(Arm):
    spec = "fake-arm"

    def __init__(self) -> None:
        self._conn = False
        self._fd = False
        self.pose = HOME.copy()
        self.t = 0.0
        self.fd_history: list[bool] = []

    def connect(self):
        self._conn = True

    def disconnect(self):
        self._fd = False
        self._conn = False

    @property
    def is_connected(self):
        return self._conn

    def start_free_drive(self):
        self._require()
        self._fd = True
        self.fd_history.append(True)

    def stop_free_drive(self):
        self._fd = False
        self.fd_history.append(False)

    @property
    def free_drive_active(self):
        return self._fd

    def latest_pose(self):
        self._require()
        return PoseReading(self.t, self.pose.copy())

    def servo(self, pose, duration_s):
        self.pose = np.asarray(pose, float).copy()
        return self.pose

    def stop(self):
        pass

    def jog(self, delta6):
        self.pose = self.pose + np.asarray(delta6, float)


class FakeSkin(Skin):
    spec = "fake-skin"

    def __init__(self, seed: int) -> None:
        self._conn = False
        self._lock = threading.Lock()
        self._frames: list[SkinFrame] = []
        self._latest = None
        self._seq = 0
        self._counters = SkinCounters()
        self.rng = np.random.default_rng(seed)
        self.rest = 30000 + np.arange(N_CHANNELS) * 10.0
        self.press = np.zeros(N_CHANNELS)

    def connect(self):
        self._conn = True

    def disconnect(self):
        self._conn = False

    @property
    def is_connected(self):
        return self._conn

    def start_stream(self):
        pass

    def stop_stream(self):
        pass

    def emit(self, t):
        counts = np.round(self.rest + self.press + self.rng.normal(0, 2, N_CHANNELS))
        f = SkinFrame(self._seq, t, counts.astype(int))
        self._seq += 1
        with self._lock:
            self._frames.append(f)
            self._latest = f
            self._counters.received += 1

    def read_frames(self):
        with self._lock:
            out, self._frames = self._frames, []
            return out

    def latest_frame(self):
        with self._lock:
            return self._latest

    @property
    def counters(self):
        with self._lock:
            c = self._counters
            return SkinCounters(c.received, c.dropped, c.bad)


class FakeRig(Rig):
    """Arm + skin on a fast clock; ``start_scripted_demo`` lowers the wrist, presses the
    fingers, lifts and releases over ``DEMO_S`` seconds."""

    DEMO_S = 12.0

    def __init__(self, seed: int = 0) -> None:
        arm, skin = FakeArm(), FakeSkin(seed)
        super().__init__(arm=arm, skin=skin, clock=None, kind="fake", info={"seed": seed})
        self.clock = FastClock(self)
        self._demo_t0 = None
        self._next_frame = 0.0

    def start_scripted_demo(self, seed: int):
        self._demo_t0 = self.clock.now()
        return Demo(self.DEMO_S, {"contact": 40, "lift": 70, "release": 100})

    def step(self, t):
        self.arm.t = t
        if self._demo_t0 is not None:
            u = (t - self._demo_t0) / self.DEMO_S
            if u <= 1.0:
                z = 0.20 - 0.1 * min(u / 0.35, 1.0) + 0.08 * max(0.0, min((u - 0.6) / 0.2, 1.0))
                x = 0.40 + 0.05 * max(0.0, min((u - 0.8) / 0.2, 1.0))
                self.arm.pose = np.array([x, 0.0, z, 3.1416, 0.0, 0.0])
                touch = 1.0 if 0.35 <= u <= 0.85 else 0.0
                self.skin.press = touch * np.linspace(400, 50, N_CHANNELS)
        if t >= self._next_frame - 1e-9:
            self.skin.emit(t)
            self._next_frame += 0.05


def fake_factory(seed: int = 0):
    made = []

    def build():
        r = FakeRig(seed)
        made.append(r)
        return r

    build.made = made
    return build
