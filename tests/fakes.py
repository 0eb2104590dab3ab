"""The one module of test fakes and builders, for every layer of tests.

- Recorder rig (``make_fake_rig``): a simulated (or wall) clock, an arm whose pose is a function
  of time, a skin emitting frames at its own rate with controllable missing, late and dropped
  frames.
- Tick rig (``make_tick_rig``): ideal tracking, one counted skin frame per tick; for the replay
  loop itself.
- Replay rig (``ReplayFakeRig``, ``replay_factory``): a kinematic arm and a skin playing back a
  seeded synthetic trial (``teachtool.predict.synthetic``) whose judge returns that trial's
  outcome, so the predictor has something real to predict and every run is the same. Used
  instead of the MuJoCo twin to keep the UI and experiment tests fast.
- Builders: a session with a demonstration and a template (``make_session``), a small trained
  model (``train_tiny_model``), scripted live hooks (``scripted_hooks``), legacy CSV rows.
- A refusing disk (``FakeDisk``): writes fail with ENOSPC, EROFS or EACCES from the first byte or
  after a budget of bytes, the way a full, read-only or forbidden file system fails them.
- Paths: ``REPO``, and ``REAL_DATA``, the real recordings in ``../shared/data/sensing_hand``;
  ``load_bench(name)`` imports ``benchmarks/<name>.py`` as a module for its tests.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

from teachtool.legacy import LEGACY_HEADER
from teachtool.rig.base import Arm, Clock, FrameQueue, Rig, Skin, WallClock
from teachtool.rig.safety import CheckedMoves
from teachtool.types import N_CHANNELS, PoseReading, Sample, SkinCounters, SkinFrame

#: The repository, and the real recordings of the original rig beside it (may be absent).
REPO = Path(__file__).resolve().parents[1]
REAL_DATA = REPO.parent / "shared" / "data" / "sensing_hand"


def load_bench(name: str):
    """``benchmarks/<name>.py`` as a fresh module (benchmarks are scripts, not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"{name}_under_test",
                                                  REPO / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# =========================================================================== recorder rig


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


class FakeArm(CheckedMoves, Arm):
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
    def start_scripted_demo(self, seed: int, offset_m=(0.0, 0.0)):
        self.demo_seed = seed
        self.demo_offset_m = tuple(offset_m)
        return ScriptedDemo()


def make_fake_rig(realtime: bool = False, **skin_kw) -> FakeRig:
    clock = WallClock() if realtime else SimClock()
    arm = FakeArm(clock)
    skin = FakeSkin(clock, **skin_kw)
    if not realtime:
        clock.on_step.append(skin.produce)
    return FakeRig(arm=arm, skin=skin, clock=clock, kind="fake", info={"fake": True})


# =========================================================================== tick rig


class TickClock(Clock):
    """Simulated time: ``sleep_until`` calls ``on_advance(t_from, t_to)`` first."""

    realtime = False

    def __init__(self, on_advance):
        self.t = 0.0
        self.on_advance = on_advance

    def now(self):
        return self.t

    def sleep_until(self, t_s):
        if t_s > self.t:
            self.on_advance(self.t, t_s)
            self.t = t_s


class TrackingArm(Arm):
    """Ideal tracking: the pose becomes the last target at the next tick; ``sent`` keeps
    every target."""

    spec = "fake-arm"

    def __init__(self):
        self.connected = False
        self.pose = np.zeros(6)
        self.target = np.zeros(6)
        self.sent = []
        self.fd = False

    def connect(self):
        self.connected = True

    def disconnect(self):
        self.connected = False

    @property
    def is_connected(self):
        return self.connected

    def start_free_drive(self):
        self.fd = True

    def stop_free_drive(self):
        self.fd = False

    @property
    def free_drive_active(self):
        return self.fd

    def latest_pose(self):
        return PoseReading(0.0, self.pose.copy())

    def servo(self, pose, duration_s):
        self.target = np.asarray(pose, float).copy()
        self.sent.append(self.target.copy())
        return self.target

    def move_waypoints(self, poses, times_s, clock):
        """An ideal arm: one command and one tick per waypoint (the tests built on this rig
        count ticks: tick 0 is the approach). The checked, split stream of the base class is
        tested on its own (test_trial_runner)."""
        t0 = clock.now()
        for pose, t in zip(np.asarray(poses, float).reshape(-1, 6), np.ravel(times_s)):
            self.servo(pose, float(t))
            clock.sleep_until(t0 + float(t))

    def stop(self):
        self.target = self.pose.copy()


class CountingSkin(Skin):
    """One frame per tick, counts 6500 + tick; ticks in ``skip_ticks`` get none."""

    spec = "fake-skin"

    def __init__(self, skip_ticks=()):
        self.q = FrameQueue()
        self.connected = False
        self.seq = 0
        self.skip = set(skip_ticks)
        self.tick = 0

    def connect(self):
        self.connected = True

    def disconnect(self):
        self.connected = False

    @property
    def is_connected(self):
        return self.connected

    def start_stream(self):
        pass

    def stop_stream(self):
        pass

    def produce(self, t):
        if self.tick not in self.skip:
            self.q.push(SkinFrame(self.seq, t, np.full(32, 6500 + self.tick)))
            self.seq += 1
        self.tick += 1

    def read_frames(self):
        return self.q.drain()

    def latest_frame(self):
        return self.q.latest()

    @property
    def counters(self):
        return self.q.snapshot_counters()


def make_tick_rig(skip_ticks=()):
    """A connected rig of ``TrackingArm``, ``CountingSkin`` and ``TickClock``."""
    arm, skin = TrackingArm(), CountingSkin(skip_ticks)

    def advance(t_from, t_to):
        arm.pose = arm.target.copy()  # ideal tracking
        skin.produce(t_to)

    rig = Rig(arm=arm, skin=skin, clock=TickClock(advance), kind="fake")
    rig.connect()
    return rig


# =========================================================================== replay rig

HOME = np.array([0.40, 0.0, 0.20, 3.1416, 0.0, 0.0])
DEMO_N = 120  # samples (12 s at 10 Hz)
OUTCOMES = ("S1", "F1", "S1", "F2", "S1", "F1")


class StepClock(Clock):
    """Simulated time: ``sleep_until`` advances it and lets the rig produce what happened."""

    realtime = False

    def __init__(self, rig: "ReplayFakeRig") -> None:
        self.t = 0.0
        self._rig = rig

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        if t_s > self.t:
            self.t = t_s
            self._rig.step(self.t)


class RealtimeClock(WallClock):
    """The wall clock, producing the rig's frames as time passes (for the jitter benchmark)."""

    def __init__(self, rig: "ReplayFakeRig") -> None:
        super().__init__()
        self._rig = rig

    def sleep_until(self, t_s: float) -> None:
        super().sleep_until(t_s)
        self._rig.step(self.now())


class KinArm(CheckedMoves, Arm):
    spec = "fake-arm"

    def __init__(self) -> None:
        self._conn = False
        self._fd = False
        self.pose = HOME.copy()
        self.target = HOME.copy()
        self.stops = 0
        self.servos = 0

    def connect(self):
        self._conn = True

    def disconnect(self):
        self._fd = False
        self._conn = False

    @property
    def is_connected(self):
        return self._conn

    def start_free_drive(self):
        self._fd = True

    def stop_free_drive(self):
        self._fd = False

    @property
    def free_drive_active(self):
        return self._fd

    def latest_pose(self):
        self._require()
        return PoseReading(0.0, self.pose.copy())

    def servo(self, pose, duration_s):
        self._require()
        self.target = np.asarray(pose, float).copy()
        self.servos += 1
        return self.target

    def stop(self):
        self.stops += 1
        self.target = self.pose.copy()


class PlaybackSkin(Skin):
    spec = "fake-skin"

    def __init__(self) -> None:
        self._conn = False
        self._frames: list[SkinFrame] = []
        self._latest = None
        self._seq = 0
        self._c = SkinCounters()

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

    def push(self, t: float, counts: np.ndarray) -> None:
        f = SkinFrame(self._seq, t, np.asarray(counts, float).round().astype(int))
        self._seq += 1
        self._frames.append(f)
        self._latest = f
        self._c.received += 1

    def read_frames(self):
        out, self._frames = self._frames, []
        return out

    def latest_frame(self):
        return self._latest

    @property
    def counters(self):
        return SkinCounters(self._c.received, self._c.dropped, self._c.bad)


class ReplayFakeRig(Rig):
    """Kinematic arm (ideal tracking) + a skin playing back a synthetic trial whose outcome is
    set by the trial seed; ``judge`` returns that outcome like the twin's judge."""

    def __init__(self, kind: str = "twin", realtime: bool = False) -> None:
        super().__init__(arm=KinArm(), skin=PlaybackSkin(), clock=None, kind=kind)
        self.clock = RealtimeClock(self) if realtime else StepClock(self)
        self._seq = None
        self._t0 = 0.0
        self._label = None
        self.trials = 0
        self.connected_count = 0
        self.disconnected_count = 0

    def connect(self) -> None:
        super().connect()
        self.connected_count += 1

    def disconnect(self) -> None:
        super().disconnect()
        self.disconnected_count += 1

    def prepare_trial(self, seed: int, start_pose=None) -> None:
        from teachtool.predict.synthetic import synthetic_sequence

        rng = np.random.default_rng(int(seed))
        self._label = OUTCOMES[int(seed) % len(OUTCOMES)]
        self._seq = synthetic_sequence(self._label, rng, duration_s=25.0)
        self._t0 = self.clock.now() + 1.0  # the replay's 1 s approach comes first
        self.trials += 1
        if start_pose is not None:
            self.arm.pose = np.asarray(start_pose, float).copy()

    def step(self, t: float) -> None:
        self.arm.pose = self.arm.target.copy()
        if self._seq is None:
            return
        k = int(round((t - self._t0) * 10.0))
        k = max(0, min(k, len(self._seq.skin) - 1))
        self.skin.push(t, self._seq.skin[k])

    def judge(self, trajectory_start_s=None):
        if self._label is None or self.kind != "twin":  # a real rig has no judge
            return None
        return self._label, "fake judge: the scripted outcome", {"outcome": self._label}


def replay_factory(kind: str = "twin", realtime: bool = False, pace_s: float = 0.0):
    """``factory(object_spec) -> rig``, keeping every rig made in ``factory.made``. ``pace_s``:
    a real pause at every sample, so a UI test's event loop runs between samples."""
    made: list[ReplayFakeRig] = []

    def build(object_spec: str):
        r = ReplayFakeRig(kind=kind, realtime=realtime)
        if pace_s > 0:
            inner = r.clock.sleep_until

            def sleep_until(t):
                time.sleep(pace_s)
                inner(t)

            r.clock.sleep_until = sleep_until
        made.append(r)
        return r

    build.made = made
    return build


def make_session(root, name: str = "s1", object_spec: str = "sphere:60:34", t_s=None,
                 turn_rad: float = 0.0):
    """A session with a 12 s demonstration (reach, grasp, lift, release) and a 5-keypoint
    template, written the way the recorder and the Author screen write them. ``t_s``: the
    demonstration's sample times instead of every 0.1 s (e.g. with a gap); ``turn_rad``: a
    wrist turn about the rotation vector's z over the demonstration (rad)."""
    from teachtool.keypoints import set_keypoints
    from teachtool.session import Session
    from teachtool.template import make_template, template_to_dict

    s = Session.create(root, name, {"rig": "twin", "object": object_spec, "seed": 0,
                                    "created": "2026-12-13T09:30:00+00:00"})
    t = np.arange(DEMO_N) / 10.0
    u = t / t[-1]
    if t_s is not None:
        t = np.asarray(t_s, dtype=float)
    pose = np.tile(HOME, (DEMO_N, 1))
    pose[:, 2] = 0.20 - 0.08 * np.clip(u / 0.4, 0, 1) + 0.06 * np.clip((u - 0.6) / 0.2, 0, 1)
    pose[:, 0] = 0.40 + 0.03 * np.clip((u - 0.8) / 0.2, 0, 1)
    pose[:, 5] = turn_rad * u
    rng = np.random.default_rng(0)
    with s.demo_writer() as w:
        for i in range(DEMO_N):
            skin = 6500 + rng.normal(0, 3, N_CHANNELS)
            w.append(Sample(i, float(t[i]), pose[i], skin))
    s.meta.update(samples=DEMO_N, duration_s=float(t[-1]), status="complete")
    s.save_meta()
    kps = set_keypoints([0, 40, 60, 90, DEMO_N - 1], DEMO_N)
    tpl = make_template(kps, pose)
    d = template_to_dict(tpl)
    for e, cls in zip(d["keypoints"], ("free", "free", "free", "free", "free")):
        e["class"] = cls
    s.save_template(d)
    return Session.open(s.path)


def train_tiny_model(path, seed: int = 0, n: int = 30):
    """A small predictor (LSTM 12/6) trained for 10 short epochs on synthetic trials (about 1 s),
    saved with its card. Imports torch."""
    from teachtool.predict.card import card_path, write_card
    from teachtool.predict.config import ModelConfig, TrainConfig
    from teachtool.predict.io import save_model
    from teachtool.predict.synthetic import synthetic_dataset
    from teachtool.predict.train import train_model

    cfg = TrainConfig(model=ModelConfig(hidden1=12, hidden2=6), epochs=10, augment_factor=10,
                      clips_per_draw=10, held_out=6, threads=1, lr=1e-2)
    pred, card = train_model(synthetic_dataset(n, seed=seed, duration_s=25.0), cfg, seed=seed)
    save_model(pred, path)
    write_card(card, card_path(path))
    return path


class ScriptedPredictor:
    """Z = 0.05 throughout, or (``failing``) 1.0 from sample 20 on, so the decision comes at the
    end of the warm-up and the recovery fires at a known sample."""

    def __init__(self, failing: bool) -> None:
        self.failing = failing
        self.i = 0

    def reset(self) -> None:
        self.i = 0

    def step(self, skin) -> float:
        self.i += 1
        return 1.0 if (self.failing and self.i > 20) else 0.05


def scripted_hooks(warmup: int = 30):
    """``hook_factory(cfg, arm)`` with the real LiveHook and DecisionFilter around a scripted
    predictor: intervention trials fail (Z → 1), baseline ones succeed (Z → 0)."""
    from teachtool.live import LiveHook
    from teachtool.predict.decision import DecisionFilter

    def make(cfg, arm):
        if arm == "open-loop":
            return None
        return LiveHook(ScriptedPredictor(failing=(arm == "intervention")),
                        # the band rule, so the scripted Z's ramp decides a few samples
                        # after the warm-up (the tests' decision times were written for it)
                        DecisionFilter(rule="lab", warmup_samples=warmup), cfg.recovery,
                        intervene=(arm == "intervention"))

    return make


# =========================================================================== legacy rows


HDR = ",".join(LEGACY_HEADER)


def legacy_row(k, skin=True):
    f = [str(k), repr(0.1 * (k + 1) + 1e-6 * k), "-0.467298", "-0.358411",
         repr(0.285962 + k * 1e-4), "1.2822", "1.02656", "-2.6574"] + ["0"] * 6
    if skin:
        f += [f"{6500 + j + k:.1f}" for j in range(32)]
    return ",".join(f)


class _CountingFile:
    """A real file whose writes draw on a ``FakeDisk``'s byte budget."""

    def __init__(self, f, disk: "FakeDisk") -> None:
        self._f = f
        self._disk = disk

    def write(self, data):
        self._disk.spend(len(data))
        return self._f.write(data)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()

    def __iter__(self):
        return iter(self._f)

    def __getattr__(self, name):
        return getattr(self._f, name)


class FakeDisk:
    """Make teachtool's writers meet a refusing file system (``install(monkeypatch)``).

    ``err``: errno.ENOSPC (full: new files can be made, their bytes fail once ``budget`` bytes
    are spent; 0 = already full), errno.EROFS or errno.EACCES (read-only / forbidden: creating
    or opening any file for writing fails at once). Like a real file system the byte error
    carries no file name (``write`` and ``fsync`` do not know it). Reads are untouched.
    ``refused`` counts refusals, to show a test did hit the disk. Removing a writer's space
    reserve (``files.SpaceReserve``) gives its bytes back; the probe's page is not given back,
    as if another program took it at once (the disk filling between the probe and the write)."""

    def __init__(self, err: int, budget: int = 0) -> None:
        import errno as _errno
        import os as _os

        self.err = err
        self.budget = budget
        self.refused = 0
        self.full = err == _errno.ENOSPC
        self._strerror = _os.strerror(err)

    def _refuse(self, path=None):
        self.refused += 1
        if path is None:
            return OSError(self.err, self._strerror)
        return OSError(self.err, self._strerror, str(path))

    def spend(self, n: int) -> None:
        if self.full:
            if n > self.budget:
                self.budget = 0
                raise self._refuse()
            self.budget -= n

    def install(self, monkeypatch) -> "FakeDisk":
        import builtins
        import os as _os

        import teachtool.files
        import teachtool.session.writer

        real_open, real_os_open, real_os_write = builtins.open, _os.open, _os.write
        real_mkdir, real_os_close, real_unlink = _os.mkdir, _os.close, _os.unlink
        writing = _os.O_WRONLY | _os.O_RDWR | _os.O_CREAT
        disk = self

        def fake_open(file, mode="r", *a, **kw):
            if any(c in mode for c in "wxa+"):
                if not disk.full:
                    raise disk._refuse(file)
                return _CountingFile(real_open(file, mode, *a, **kw), disk)
            return real_open(file, mode, *a, **kw)

        # descriptors of files opened for writing (not pipes) -> path; bytes written per path
        # by os.write (a file removed gives its bytes back, like the space reserve's)
        files_fds: dict[int, str] = {}
        written: dict[str, int] = {}

        def fake_os_open(path, flags, *a, **kw):
            if flags & writing and not disk.full:
                raise disk._refuse(path)
            fd = real_os_open(path, flags, *a, **kw)
            if flags & writing:
                files_fds[fd] = _os.path.realpath(path)
            return fd

        def fake_os_close(fd):
            files_fds.pop(fd, None)
            return real_os_close(fd)

        def fake_unlink(path, *a, **kw):
            real_unlink(path, *a, **kw)
            if disk.full and _os.path.basename(path).startswith(".teachtool-reserve"):
                disk.budget += written.pop(_os.path.realpath(path), 0)

        def fake_mkdir(path, *a, **kw):
            if not disk.full:
                if _os.path.isdir(path):
                    raise FileExistsError(17, "File exists", str(path))
                raise disk._refuse(path)
            return real_mkdir(path, *a, **kw)

        def fake_os_write(fd, data):
            if fd in files_fds:
                disk.spend(len(data))
                written[files_fds[fd]] = written.get(files_fds[fd], 0) + len(data)
            return real_os_write(fd, data)

        for mod in (teachtool.files, teachtool.session.writer):
            monkeypatch.setattr(mod, "open", fake_open, raising=False)
        monkeypatch.setattr(_os, "open", fake_os_open)
        monkeypatch.setattr(_os, "write", fake_os_write)
        monkeypatch.setattr(_os, "mkdir", fake_mkdir)
        monkeypatch.setattr(_os, "close", fake_os_close)
        monkeypatch.setattr(_os, "unlink", fake_unlink)
        return self


def sample_row(k: int) -> Sample:
    """Sample k of a tiny made-up recording: a fixed pose, skin counts 6500 + k (10 Hz)."""
    return Sample(k, round(0.1 * k, 6), np.array([0.4, 0.0, 0.2, 3.14, 0.0, 0.0]),
                  np.full(32, 6500.0 + k))


def trial_meta(seed: int, r_m: float = 0.003) -> dict:
    """A trial.toml's metadata for an open-loop trial of ``seed`` shifted by ``r_m`` (m) at
    1 rad (what the writers need; no physics behind it)."""
    import math

    return {"seed": seed, "perturbation": {"r_m": r_m, "theta_rad": 1.0 if r_m else 0.0,
                                           "dx_m": round(r_m * math.cos(1.0), 4) if r_m else 0.0,
                                           "dy_m": round(r_m * math.sin(1.0), 4) if r_m else 0.0},
            "object": "sphere:60:34", "mode": "open-loop"}


def clone_session(root, name: str, tmp_path):
    """A copy of session ``name`` under ``root`` in a new sessions folder under ``tmp_path``
    (module fixtures build a session once; each test works on its own copy)."""
    import shutil

    dst = tmp_path / "sessions"
    shutil.copytree(root / name, dst / name)
    return dst
