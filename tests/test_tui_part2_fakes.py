"""Fixtures for the part-2 UI tests (Replay, Label, Train, Results): a session with a
demonstration and a template, a small trained model, and a kinematic replay rig whose skin plays
back a seeded synthetic trial (``teachtool.predict.synthetic``) and whose judge returns that
trial's outcome — so the predictor has something real to predict and every run is the same.

Used instead of the MuJoCo twin when it is not available (and to keep the tests fast)."""

from __future__ import annotations

import numpy as np

from teachtool.rig.base import Arm, Clock, Rig, Skin, WallClock
from teachtool.types import N_CHANNELS, PoseReading, Sample, SkinCounters, SkinFrame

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


class KinArm(Arm):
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

    def judge(self):
        if self._label is None or self.kind != "twin":  # a real rig has no judge
            return None
        return self._label, "fake judge: the scripted outcome", {"outcome": self._label}


def replay_factory(kind: str = "twin", realtime: bool = False):
    """``factory(object_spec) -> rig``, keeping every rig made in ``factory.made``."""
    made: list[ReplayFakeRig] = []

    def build(object_spec: str):
        r = ReplayFakeRig(kind=kind, realtime=realtime)
        made.append(r)
        return r

    build.made = made
    return build


def make_session(root, name: str = "s1", object_spec: str = "sphere:60:34"):
    """A session with a 12 s demonstration (reach, grasp, lift, release) and a 5-keypoint
    template, written the way the recorder and the Author screen write them."""
    from teachtool.keypoints import set_keypoints
    from teachtool.session import Session
    from teachtool.template import make_template, template_to_dict

    s = Session.create(root, name, {"rig": "twin", "object": object_spec, "seed": 0,
                                    "created": "2026-12-13T09:30:00+00:00"})
    t = np.arange(DEMO_N) / 10.0
    u = t / t[-1]
    pose = np.tile(HOME, (DEMO_N, 1))
    pose[:, 2] = 0.20 - 0.08 * np.clip(u / 0.4, 0, 1) + 0.06 * np.clip((u - 0.6) / 0.2, 0, 1)
    pose[:, 0] = 0.40 + 0.03 * np.clip((u - 0.8) / 0.2, 0, 1)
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


def test_fake_rig_plays_back_a_seeded_trial():
    a, b = ReplayFakeRig(), ReplayFakeRig()
    for r in (a, b):
        r.connect()
        r.prepare_trial(7)
        r.clock.sleep_until(3.0)
    fa, fb = a.skin.read_frames(), b.skin.read_frames()
    assert len(fa) == 1 and np.array_equal(fa[0].counts, fb[0].counts)
    assert a.judge()[0] == OUTCOMES[7 % len(OUTCOMES)]
