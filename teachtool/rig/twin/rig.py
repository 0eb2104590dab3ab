"""The MuJoCo digital twin as a ``Rig``: ``TwinArm``, ``TwinSkin``, ``SimClock`` / realtime clock,
and ``make_twin_rig(opts)``.

Fast mode (default): ``SimClock.sleep_until(t)`` is where the physics advances, so a trial runs as
fast as the CPU allows and is bit-for-bit repeatable. Realtime mode (``--realtime``): a device
thread owns the simulation and steps it paced to the wall clock; every other call takes the
simulation's lock; ``disconnect`` stops and joins the thread with a timeout.

Clock time is monotonic across trials: ``prepare_trial`` resets the physics (simulated time back
to 0) but the rig clock keeps counting from where it was (an offset is kept).

Tool frame and base frame: see ``scene.py`` (base = world of the scene, tool = wrist at the back of
the hand, x towards the fingertips, z dorsal).

Imports MuJoCo through ``sim.py``; nothing in the core imports this module (the factory does,
lazily).
"""

from __future__ import annotations

import threading
import time

import numpy as np

from teachtool.rig.base import (
    Arm, Clock, FrameQueue, NotConnectedError, Rig, RigError, RigOptions, SafetyLimitError, Skin,
    WallClock,
)
from teachtool.rig.safety import TWIN_WORKSPACE_M, CheckedMoves, SafetyLimits, limits_for
from teachtool.rig.twin.demo import DEFAULT_PLAN, ScriptedDemo, scripted_demo
from teachtool.rig.twin.judge import judge_log
from teachtool.rig.twin.scene import DEFAULT_HAND, DEFAULT_SCENE, HandParams, SceneParams
from teachtool.rig.twin.sim import TwinSim, pose_to_joints
from teachtool.types import DEFAULT_OBJECT, N_CHANNELS, ObjectSpec, PoseReading, SkinFrame

#: Workspace the twin's arm accepts (m, base frame): a command outside is refused.
WORKSPACE_M = TWIN_WORKSPACE_M


class _TwinCore:
    """What the arm, the skin and the clock share: the simulation, its lock, the clock offset,
    the skin model and the scripted operator. The per-frame hook runs every 0.1 s of sim time."""

    def __init__(self, sim: TwinSim, skin_model, seed: int) -> None:
        self.sim = sim
        self.skin_model = skin_model
        self.seed = int(seed)
        self.lock = threading.RLock()
        self.offset_s = 0.0  # clock time at which the current trial's sim time was 0
        self.queue = FrameQueue()
        self.streaming = False
        self.seq = 0
        self.script: ScriptedDemo | None = None
        self.script_t0 = 0.0
        sim.on_frame = self._on_frame

    def now(self) -> float:
        return self.offset_s + self.sim.t_s

    def _on_frame(self, t_sim: float) -> None:
        t = self.offset_s + t_sim
        if self.script is not None:
            self._script_step(t)
        if self.streaming:
            counts = self.skin_model.step(self.sim.receptor_force(), self.sim.receptor_bend(), t)
            self.queue.push(SkinFrame(seq=self.seq, t_s=t,
                                      counts=np.asarray(counts, dtype=np.int64)))
            self.seq += 1

    def _script_step(self, t: float) -> None:
        """Servo the wrist towards where the scripted operator will be 0.1 s from now."""
        demo = self.script
        rel = t - self.script_t0 + 0.1
        if rel > demo.times_s[-1] + 1e-9:
            self.script = None
            return
        pose = np.array([np.interp(rel, demo.times_s, demo.poses[:, j]) for j in range(6)])
        q = pose_to_joints(pose, near=self.sim.wrist_target())
        self.sim.set_wrist_segment(q, 0.1)


class SimClock(Clock):
    """Simulated time (fast mode): ``sleep_until`` steps the physics."""

    realtime = False

    def __init__(self, core: _TwinCore) -> None:
        self._core = core

    def now(self) -> float:
        return self._core.now()

    def sleep_until(self, t_s: float) -> None:
        c = self._core
        with c.lock:
            c.sim.advance_to(t_s - c.offset_s)


class RealtimeTwinClock(WallClock):
    """Wall-clock time (``WallClock``); a device thread steps the simulation to keep up with
    it."""

    def __init__(self, core: _TwinCore) -> None:
        super().__init__()
        self._core = core
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.lag_s = 0.0  # how far the physics fell behind the wall clock at worst

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        with self._core.lock:
            # Sim time continues from the wall clock: align the offset.
            self._core.offset_s = self.now() - self._core.sim.t_s
        self._thread = threading.Thread(target=self._run, name="twin-physics", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)
            if self._thread.is_alive():
                raise RigError("twin physics thread did not stop within "
                               f"{timeout_s:.1f} s")
            self._thread = None

    def _run(self) -> None:
        c = self._core
        while not self._stop.is_set():
            with c.lock:
                target = self.now() - c.offset_s
                c.sim.advance_to(target)
                self.lag_s = max(self.lag_s, self.now() - c.offset_s - c.sim.t_s)
            time.sleep(0.001)


class TwinArm(CheckedMoves, Arm):
    """The twin's wrist. Poses are UR tool poses in the scene's base frame (see ``scene.py``).
    ``move_waypoints`` (``CheckedMoves``) checks a whole move before its first ``servo``."""

    spec = "twin"

    def __init__(self, core: _TwinCore, limits: SafetyLimits | None = None) -> None:
        self._core = core
        #: The limits a replay is checked against before it moves (the same defaults as a
        #: UR5's, so what runs on the twin would run on the arm; ``[twin.safety]`` of the rig
        #: config changes them).
        self.limits = limits or SafetyLimits()
        self._connected = False
        self._free_drive = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._free_drive = False
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def start_free_drive(self) -> None:
        self._require()
        self._free_drive = True

    def stop_free_drive(self) -> None:
        self._free_drive = False
        with self._core.lock:
            self._core.script = None

    @property
    def free_drive_active(self) -> bool:
        return self._free_drive

    def latest_pose(self) -> PoseReading:
        self._require()
        c = self._core
        with c.lock:
            return PoseReading(t_s=c.now(), pose=c.sim.wrist_pose())

    @staticmethod
    def _check(pose: np.ndarray) -> np.ndarray:
        pose = np.asarray(pose, dtype=float).reshape(-1)
        if pose.shape != (6,) or not np.all(np.isfinite(pose)):
            raise SafetyLimitError(f"twin arm: pose must be 6 finite numbers, got {pose!r}")
        for i, (lo, hi) in enumerate(WORKSPACE_M):
            if not lo <= pose[i] <= hi:
                raise SafetyLimitError(
                    f"twin arm: {'xyz'[i]} = {pose[i]:.3f} m is outside the twin workspace "
                    f"[{lo:.2f}, {hi:.2f}] m")
        return pose

    def servo(self, pose: np.ndarray, duration_s: float) -> np.ndarray:
        """Move the wrist target linearly from the current target to ``pose`` over
        ``duration_s`` (velocity fed forward), then hold. Returns the pose sent. A duration
        outside the limits' [``min_step_s``, ``max_servo_step_s``] is refused
        (``SafetyLimitError``), as a UR5 refuses it: a plan that would not run on the arm does
        not run on the twin either (``move_waypoints`` splits long segments)."""
        self._require()
        self._check(pose)
        self.limits.check_step_duration(duration_s)
        return self.drive_to(pose, duration_s)

    def drive_to(self, pose: np.ndarray, duration_s: float) -> np.ndarray:
        """The motion itself: the wrist target moves linearly to ``pose`` over ``duration_s``
        (s), workspace checked but no step-time bound. For a controller's own moves (the UR
        emulator's ``moveL`` takes as long as its speed says), not for a client's stream:
        teachtool's commands go through ``servo``."""
        self._require()
        pose = self._check(pose)
        c = self._core
        with c.lock:
            q = pose_to_joints(pose, near=c.sim.wrist_target())
            c.sim.set_wrist_segment(q, max(float(duration_s), c.sim.dt))
        return pose

    def jog(self, delta: np.ndarray, duration_s: float = 0.1) -> np.ndarray:
        """Free drive only: move the target by ``delta`` (6,) (m, rad, applied to the tool pose)
        over ``duration_s``. Returns the new target pose."""
        self._require()
        if not self._free_drive:
            raise RigError("twin arm: jog needs free drive (start_free_drive first)")
        c = self._core
        with c.lock:
            from teachtool.rig.twin.sim import joints_to_pose

            target = joints_to_pose(c.sim.wrist_target()) + np.asarray(delta, dtype=float)
        return self.servo(target, duration_s)

    def stop(self) -> None:
        if not self._connected:
            return
        c = self._core
        with c.lock:
            c.script = None
            c.sim.hold(c.sim.wrist_target())


class TwinSkin(Skin):
    """The twin's skin: a 10 Hz frame stream from the simulation through the skin model."""

    spec = "twin"

    def __init__(self, core: _TwinCore) -> None:
        self._core = core
        self._connected = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._core.streaming = False
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def start_stream(self) -> None:
        self._require()
        self._core.streaming = True

    def stop_stream(self) -> None:
        self._core.streaming = False

    def read_frames(self) -> list[SkinFrame]:
        self._require()
        return self._core.queue.drain()

    def latest_frame(self) -> SkinFrame | None:
        return self._core.queue.latest()

    @property
    def counters(self):
        return self._core.queue.snapshot_counters()


class TwinRig(Rig):
    """The twin: arm, skin and clock over one simulation, plus trial reset, the scripted
    operator and the outcome judge."""

    def __init__(self, core: _TwinCore, clock: Clock, info: dict,
                 limits: SafetyLimits | None = None) -> None:
        super().__init__(arm=TwinArm(core, limits), skin=TwinSkin(core), clock=clock,
                         kind="twin", info=info)
        self._core = core

    @property
    def sim(self) -> TwinSim:
        return self._core.sim

    def connect(self) -> None:
        super().connect()
        if isinstance(self.clock, RealtimeTwinClock):
            self.clock.start()

    def disconnect(self) -> None:
        errors = []
        if isinstance(self.clock, RealtimeTwinClock):
            try:
                self.clock.stop()
            except RigError as e:
                errors.append(e)
        try:
            super().disconnect()
        except RigError as e:
            errors.append(e)
        if errors:
            raise RigError("; ".join(str(e) for e in errors))

    def home_pose(self) -> np.ndarray:
        """The scripted demo's first pose (default start of a trial)."""
        return scripted_demo(0, self.sim.obj).poses[0].copy()

    def prepare_trial(self, seed: int, start_pose: np.ndarray | None = None) -> None:
        c = self._core
        pose = self.home_pose() if start_pose is None else np.asarray(start_pose, dtype=float)
        TwinArm._check(pose)
        with c.lock:
            now = c.now() if not isinstance(self.clock, RealtimeTwinClock) else self.clock.now()
            c.script = None
            c.sim.reset(int(seed), pose)
            c.offset_s = now
            c.skin_model.reset(int(seed))
            c.queue.drain()

    def start_scripted_demo(self, seed: int,
                            offset_m: tuple[float, float] = (0.0, 0.0)) -> ScriptedDemo:
        """The wrist follows the scripted operator from ``clock.now()`` on (free drive).
        ``offset_m``: (x, y) m that the operator teaches away from its nominal demonstration."""
        c = self._core
        plan = DEFAULT_PLAN.shifted(float(offset_m[0]), float(offset_m[1]))
        demo = scripted_demo(int(seed), self.sim.obj, plan=plan)
        with c.lock:
            c.script = demo
            c.script_t0 = self.clock.now()
            q = pose_to_joints(demo.poses[0], near=c.sim.wrist_target())
            c.sim.set_wrist_segment(q, 0.1)
        return demo

    def judge(self, trajectory_start_s: float | None = None):
        """The judge's verdict on the trial since ``prepare_trial``; times in trajectory time
        when ``trajectory_start_s`` (rig clock) is given, else simulated time since the reset."""
        with self._core.lock:
            c = self._core
            origin = 0.0 if trajectory_start_s is None else float(trajectory_start_s) - c.offset_s
            return judge_log(c.sim.trial_log(), t_origin_s=origin)


def make_twin_rig(opts=None, *, hand: HandParams = DEFAULT_HAND,
                  scene: SceneParams = DEFAULT_SCENE, skin_model=None) -> TwinRig:
    """Build (not connect) the twin from ``RigOptions``. ``skin_model``: an object with the
    ``SkinModel`` interface (default: ``skin_model.SkinModel(seed, temperature_c)``)."""
    opts = opts or RigOptions()
    obj: ObjectSpec = opts.object or DEFAULT_OBJECT
    sim = TwinSim(obj, hand, scene)
    if skin_model is None:
        from teachtool.rig.twin.skin_model import SkinModel

        skin_model = SkinModel(int(opts.seed), temperature_c=float(opts.temperature_c),
                               n_channels=N_CHANNELS)
    core = _TwinCore(sim, skin_model, opts.seed)
    clock: Clock = RealtimeTwinClock(core) if opts.realtime else SimClock(core)
    info = {
        "object": obj.spec,
        "timestep_s": sim.dt,
        "integrator": scene.integrator,
        "temperature_c": float(opts.temperature_c),
        "seed": int(opts.seed),
        "hand": hand.summary(),
        "dowel_pos_m": list(scene.dowel_pos_m),
        "tool_frame": "wrist at the back of the hand; x to fingertips, z dorsal",
        # "Toward the thumb" in the tool frame, for template adaptation: the object sits between
        # the thumb (behind it, −x) and the index/middle tips (+x).
        "thumb_axis": [-1.0, 0.0, 0.0],
    }
    rig = TwinRig(core, clock, info, limits=limits_for("twin", opts.extra))
    sim.reset(int(opts.seed), rig.home_pose())
    return rig


__all__ = ["TwinRig", "TwinArm", "TwinSkin", "SimClock", "RealtimeTwinClock", "make_twin_rig",
           "NotConnectedError"]
