"""``ur-emulator --twin``: the twin's wrist behind RTDE and the twin's skin on a pty, from one
simulation running in real time in the emulator's process.

``TwinWristArm`` has the ``KinematicArm`` interface the controller drives: servoL/moveL become
the twin arm's ``drive_to`` segments, stops hold the wrist, and the reported pose is the twin's
wrist pose (read once per controller cycle). Teach mode is hand-guiding: with
``demo="scripted"`` the twin's scripted operator performs a grasp from the moment teach mode
goes on (a new seed each time). ``LiveSkinSource`` feeds the twin's 10 Hz skin frames to
``SkinEmulator``.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np


class TwinWristArm:
    def __init__(self, rig, demo: str | None = None, seed: int = 0):
        self.rig = rig
        self.demo = demo
        self.seed = int(seed)
        self._mode = "idle"
        self._moving_until: float | None = None
        self.pose = [float(v) for v in rig.arm.latest_pose().pose]
        self.target = list(self.pose)
        self.speed = [0.0] * 6
        self.demos_started = 0
        self.lock = threading.Lock()

    # mode: entering teach/freedrive hands the wrist to the scripted operator
    @property
    def mode(self) -> str:
        return self._mode

    @mode.setter
    def mode(self, value: str) -> None:
        guided = ("teach", "freedrive")
        if value in guided and self._mode not in guided:
            self.rig.arm.start_free_drive()
            if self.demo == "scripted":
                self.rig.prepare_trial(self.seed)
                self.rig.start_scripted_demo(self.seed)
                self.seed += 1
                self.demos_started += 1
        elif value not in guided and self._mode in guided:
            self.rig.arm.stop_free_drive()
        self._mode = value

    def servo_to(self, now: float, target, duration: float) -> None:
        target = [float(v) for v in target]
        # The controller's own motion: its moveL lasts as long as its speed says, so not
        # through the client-side step bound of TwinArm.servo (max_servo_step_s).
        self.rig.arm.drive_to(np.asarray(target), max(float(duration), 1e-3))
        self.target = target
        self._mode = "servo"
        self._moving_until = now + float(duration)

    def move_to(self, now: float, target, v: float, a: float) -> float:
        d = math.dist(self.pose[:3], [float(x) for x in target[:3]])
        dur = max(d / max(float(v), 1e-6), 1e-3)
        self.servo_to(now, target, dur)
        self._mode = "move"
        return dur

    def decelerate(self, now: float, accel: float) -> float:
        self.stop()
        return 0.0

    def stop(self) -> None:
        self.rig.arm.stop()
        self._moving_until = None
        self.target = list(self.pose)
        if self._mode in ("servo", "move"):
            self._mode = "idle"

    def moving(self) -> bool:
        return self._moving_until is not None

    def place(self, pose) -> None:
        self.rig.prepare_trial(self.seed, np.asarray(pose, dtype=float))
        self.pose = [float(v) for v in pose]
        self.target = list(self.pose)

    def step(self, now: float, dt: float) -> None:
        new = [float(v) for v in self.rig.arm.latest_pose().pose]
        self.speed = [(n - o) / dt for n, o in zip(new, self.pose)] if dt > 0 else [0.0] * 6
        self.pose = new
        if self._moving_until is not None and now >= self._moving_until:
            self._moving_until = None
            if self._mode == "move":
                self._mode = "idle"


class LiveSkinSource:
    """The twin's skin frames as they come (10 Hz of the real-time simulation)."""

    def __init__(self, rig):
        self.rig = rig
        self._buf: list = []
        self._last = None
        rig.skin.start_stream()

    def next(self):
        end = time.monotonic() + 0.2
        while not self._buf and time.monotonic() < end:
            self._buf.extend(np.asarray(f.counts, dtype=np.int64)
                             for f in self.rig.skin.read_frames())
            if not self._buf:
                time.sleep(0.005)
        if self._buf:
            self._last = self._buf.pop(0)
        return self._last

    def close(self) -> None:
        pass


def make_twin(seed: int = 0, object_spec: str | None = None):
    """A connected real-time twin rig."""
    from teachtool.rig.factory import RigOptions, make_rig
    from teachtool.types import DEFAULT_OBJECT, ObjectSpec

    obj = ObjectSpec.parse(object_spec) if object_spec else DEFAULT_OBJECT
    rig = make_rig("twin", options=RigOptions(seed=int(seed), object=obj, realtime=True))
    rig.connect()
    return rig


def twin_ops(rig, arm: TwinWristArm, controller) -> dict:
    """Control-channel operations of the twin's operator (``--operator emulator:HOST``): judge
    the last grasp, reset the scene.

    ``judge {"ago_s": S?}`` -> ``{"label", "reason", "details"}``: ``ago_s``, how long ago (s)
    the trial's trajectory started, makes the judge report trajectory time (the client's clock
    has another origin); without it, times are since the last reset.
    ``prepare_trial {"seed": N, "pose": [6]?}``: a new trial's scene (wrist at ``pose``)."""
    from teachtool.files import toml_safe

    def judge(ago_s=None):
        with controller.lock:
            start = None if ago_s is None else rig.clock.now() - float(ago_s)
            v = rig.judge(trajectory_start_s=start)
        if v is None:
            return None
        code, reason, details = v
        return {"label": code, "reason": reason, "details": toml_safe(details)}

    def prepare_trial(seed: int = 0, pose=None):
        with controller.lock:
            arm.seed = int(seed)
            rig.prepare_trial(int(seed), None if pose is None else np.asarray(pose, dtype=float))
        controller.log("scene_reset", seed=int(seed))
        return True

    return {"judge": judge, "prepare_trial": prepare_trial}
