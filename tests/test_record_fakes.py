"""A small fake rig for recorder tests: a simulated (or wall) clock, an arm whose pose is a
function of time, and a skin that emits frames at its own rate with controllable missing, late
and dropped frames. Imported by the record tests; holds no tests itself."""

from __future__ import annotations

import threading

import numpy as np

from teachtool.rig.base import Arm, Clock, Rig, Skin, WallClock
from teachtool.types import N_CHANNELS, PoseReading, SkinCounters, SkinFrame


class SimClock(Clock):
    """Simulated time: ``sleep_until`` jumps there and calls ``on_step(t)`` (the skin then
    emits every frame due by t)."""

    realtime = False

    def __init__(self) -> None:
        self.t = 0.0
        self.on_step = []

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        if t_s > self.t:
            self.t = t_s
        for cb in self.on_step:
            cb(self.t)


class FakeArm(Arm):
    spec = "fake-arm"

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self._conn = False
        self._fd = False
        self.free_drive_starts = 0
        self.free_drive_stops = 0

    def connect(self) -> None:
        self._conn = True

    def disconnect(self) -> None:
        self._conn = False

    @property
    def is_connected(self) -> bool:
        return self._conn

    def start_free_drive(self) -> None:
        self._require()
        self._fd = True
        self.free_drive_starts += 1

    def stop_free_drive(self) -> None:
        self._fd = False
        self.free_drive_stops += 1

    @property
    def free_drive_active(self) -> bool:
        return self._fd

    def latest_pose(self) -> PoseReading:
        self._require()
        t = self.clock.now()
        return PoseReading(t, np.array([-0.4 + 0.01 * t, -0.3, 0.3, 1.2, 1.0, -2.6]))

    def servo(self, pose, duration_s):
        return np.asarray(pose, float)

    def stop(self) -> None:
        pass


class FakeSkin(Skin):
    """Emits frame seq k at time ``k / rate_hz`` (+ ``offset_s``). ``missing``: seqs never
    delivered and not counted (a silent gap in time, as a stalled device); ``dropped``: seqs lost
    with a sequence gap (counted by the counters); ``late``: seq -> extra delay in s."""

    spec = "fake-skin"

    def __init__(self, clock: Clock, rate_hz: float = 10.0, offset_s: float = 0.0,
                 missing=(), dropped=(), late=None) -> None:
        self.clock = clock
        self.rate_hz = rate_hz
        self.offset_s = offset_s
        self.missing = set(missing)
        self.dropped = set(dropped)
        self.late = dict(late or {})
        self._conn = False
        self._q: list[SkinFrame] = []
        self._pending: list[SkinFrame] = []
        self._next = 0
        self._latest = None
        self._lock = threading.Lock()
        self._c = SkinCounters()
        self._last_seq = None
        self.streaming = False

    def connect(self) -> None:
        self._conn = True

    def disconnect(self) -> None:
        self._conn = False

    @property
    def is_connected(self) -> bool:
        return self._conn

    def start_stream(self) -> None:
        self.streaming = True

    def stop_stream(self) -> None:
        self.streaming = False

    def counts_for(self, seq: int) -> np.ndarray:
        return (6500 + (np.arange(N_CHANNELS) * 3 + seq) % 200).astype(np.int64)

    def produce(self, now: float) -> None:
        """Generate every frame due by ``now`` (called by the clock)."""
        with self._lock:
            while self._next / self.rate_hz + self.offset_s <= now + 1e-9:
                seq = self._next
                self._next += 1
                if seq in self.missing:
                    continue
                if seq in self.dropped:
                    continue
                t_arr = seq / self.rate_hz + self.offset_s + self.late.get(seq, 0.0)
                self._pending.append(SkinFrame(seq, t_arr, self.counts_for(seq)))
            ready = [f for f in self._pending if f.t_s <= now + 1e-9]
            self._pending = [f for f in self._pending if f.t_s > now + 1e-9]
            for f in sorted(ready, key=lambda f: f.seq):
                if self._last_seq is not None and f.seq > self._last_seq + 1:
                    gap = [s for s in range(self._last_seq + 1, f.seq) if s in self.dropped]
                    self._c.dropped += len(gap)
                self._last_seq = f.seq if self._last_seq is None else max(self._last_seq, f.seq)
                self._q.append(f)
                self._latest = f
                self._c.received += 1

    def read_frames(self):
        self.produce(self.clock.now())
        with self._lock:
            out, self._q = self._q, []
            return out

    def latest_frame(self):
        return self._latest

    @property
    def counters(self) -> SkinCounters:
        with self._lock:
            return SkinCounters(self._c.received, self._c.dropped, self._c.bad)


class ScriptedDemo:
    def __init__(self, duration_s=3.0, rate_hz=10.0):
        self.rate_hz = rate_hz
        self.duration_s = duration_s
        self.times_s = np.arange(0, duration_s + 1e-9, 1 / rate_hz)
        self.poses = np.zeros((len(self.times_s), 6))
        self.phase_boundaries = {"reach": 0, "grasp": 10, "release": 25}


class FakeRig(Rig):
    def start_scripted_demo(self, seed: int):
        self.demo_seed = seed
        return ScriptedDemo()


def make_fake_rig(realtime: bool = False, **skin_kw) -> FakeRig:
    clock = WallClock() if realtime else SimClock()
    arm = FakeArm(clock)
    skin = FakeSkin(clock, **skin_kw)
    if not realtime:
        clock.on_step.append(skin.produce)
    return FakeRig(arm=arm, skin=skin, clock=clock, kind="fake", info={"fake": True})
