"""TwinSim: the MuJoCo model and data of the twin, stepping, wrist driving, receptor readings and
the compact per-trial state log that the outcome judge reads.

Time is an integer count of physics steps (``t_s = steps * timestep``), so the same seed and the
same commands give bit-identical results on the same machine. The wrist follows a piecewise-linear
target in joint space (x, y, z, yaw, pitch, roll) with velocity feed-forward; ``set_wrist_segment``
is one servo command. Receptor forces come from MuJoCo ``touch`` sensors on 32 sites; bending is
the nearby finger joint's angle from its (per-trial) rest angle.

Imports MuJoCo, numpy and scipy; nothing from the core beyond ``teachtool.types``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from teachtool.rig.twin.scene import (
    DEFAULT_HAND, DEFAULT_SCENE, WRIST_JOINTS, HandParams, SceneParams, build_mjcf,
    object_rest_z, receptor_layout,
)
from teachtool.types import DEFAULT_OBJECT, N_CHANNELS, ObjectSpec

#: Order of the object-contact partners in the log (columns of ``TrialLog.touch``/``force``).
PARTNERS = ("table", "plate", "dowel", "thumb", "index", "middle", "palm")
#: Log period in physics steps' worth of seconds (the judge's time resolution).
LOG_PERIOD_S = 0.01
#: The judge needs one trial (about 22 s) of log; a long free-drive recording must not grow memory
#: without bound, so only the newest LOG_MAX_S of the log is kept (trimmed in chunks; ~1 MiB).
LOG_MAX_S = 60.0


def pose_to_joints(pose: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """UR tool pose (x, y, z m, rotation vector rad) -> wrist joint vector (x, y, z, yaw, pitch,
    roll), with R = Rz(yaw) Ry(pitch) Rx(roll). ``near``: joint vector whose angles the result is
    unwrapped towards (keeps a 2π jump out of a linear segment)."""
    pose = np.asarray(pose, dtype=float)
    ypr = Rotation.from_rotvec(pose[3:6]).as_euler("ZYX")
    q = np.concatenate([pose[:3], ypr])
    if near is not None:
        d = q[3:] - near[3:]
        q[3:] -= 2 * math.pi * np.round(d / (2 * math.pi))
    return q


def joints_to_pose(q: np.ndarray) -> np.ndarray:
    """Wrist joint vector -> UR tool pose (inverse of ``pose_to_joints``)."""
    rv = Rotation.from_euler("ZYX", q[3:6]).as_rotvec()
    return np.concatenate([np.asarray(q[:3], dtype=float), rv])


@dataclass
class TrialLog:
    """Physical state sampled every ``LOG_PERIOD_S`` during a trial (what the judge reads).

    ``t_s`` (n,); ``obj_pos_m`` (n, 3) object centre; ``touch`` (n, 7) bool, object in contact
    with each of ``PARTNERS``; ``force_n`` (n, 7) magnitude of the net contact force between the
    object and that partner (N); ``wrist_q`` (n, 6) wrist joint vector (m, rad);
    ``obj_rest_m`` (3,) where the object rested at the start.
    """

    t_s: np.ndarray
    obj_pos_m: np.ndarray
    touch: np.ndarray
    force_n: np.ndarray
    wrist_q: np.ndarray
    obj_rest_m: np.ndarray

    def col(self, partner: str) -> int:
        return PARTNERS.index(partner)


def posture_jitter(seed: int, hand: HandParams = DEFAULT_HAND) -> np.ndarray:
    """The per-trial offsets (rad) added to the finger rest angles for trial ``seed``, in
    ``TwinSim.finger_joints`` order (thumb, index, middle; proximal first). The real hand's
    starting posture varies with joint and tendon friction (paper, Methods); the twin draws it
    uniformly in ±``hand.rest_jitter_rad``. Exposed so that analyses (``benchmarks/info_probe.py``)
    can use the true starting state; the predictor never sees it."""
    n = sum(f.n_joints for f in hand.fingers)
    if hand.rest_jitter_rad <= 0:
        return np.zeros(n)
    rng = np.random.default_rng([int(seed), 0x7417])
    return rng.uniform(-hand.rest_jitter_rad, hand.rest_jitter_rad, n)


def load_jitter(seed: int, hand: HandParams = DEFAULT_HAND) -> tuple[np.ndarray, np.ndarray]:
    """The per-trial factors on each finger joint's stiffness (``TwinSim.finger_joints`` order)
    and on each finger's sliding friction (``hand.fingers`` order) for trial ``seed``: uniform in
    1 ± ``hand.stiffness_jitter_frac`` and 1 ± ``hand.friction_jitter_frac``. A stream of its
    own, so ``posture_jitter`` draws the same angles whether these are on or off."""
    n = sum(f.n_joints for f in hand.fingers)
    rng = np.random.default_rng([int(seed), 0x5717])
    k = 1.0 + rng.uniform(-1.0, 1.0, n) * hand.stiffness_jitter_frac
    mu = 1.0 + rng.uniform(-1.0, 1.0, len(hand.fingers)) * hand.friction_jitter_frac
    return k, mu


class TwinSim:
    """The twin's physics. Not thread-safe: one owner steps it (the fast clock, or the realtime
    device thread)."""

    def __init__(self, obj: ObjectSpec = DEFAULT_OBJECT, hand: HandParams = DEFAULT_HAND,
                 scene: SceneParams = DEFAULT_SCENE) -> None:
        self.obj, self.hand, self.scene = obj, hand, scene
        self.xml = build_mjcf(obj, hand, scene)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.dt = float(m.opt.timestep)
        self._log_every = max(1, int(round(LOG_PERIOD_S / self.dt)))
        self._wq = np.array([m.jnt_qposadr[m.joint(n).id] for n in WRIST_JOINTS])
        self._wv = np.array([m.jnt_dofadr[m.joint(n).id] for n in WRIST_JOINTS])
        self._hand_id = m.body("hand").id
        self._obj_q = m.jnt_qposadr[m.joint("object").id]
        self._obj_v = m.jnt_dofadr[m.joint("object").id]
        self.layout = receptor_layout(hand)
        assert len(self.layout) == N_CHANNELS
        self._site_ids = np.array([m.site(f"rx_{s['name']}").id for s in self.layout])
        self._sigma2 = np.array([2.0 * s["sigma_m"] ** 2 for s in self.layout])
        # Skin geoms: every geom of the hand body and the finger bodies (contype 2).
        self._skin_geom = np.zeros(m.ngeom, dtype=bool)
        self._skin_geom[np.asarray(m.geom_contype) == 2] = True
        self._f6 = np.zeros(6)
        self._oc_adr = np.array([m.sensor_adr[m.sensor(f"oc_{p}").id] for p in PARTNERS])
        # Receptor -> qpos address of its joint (or -1) and the sign of its bending.
        self._bend_q = np.array([m.jnt_qposadr[m.joint(s["joint"]).id] if s["joint"] else -1
                                 for s in self.layout])
        self._bend_sign = np.array([s["bend_sign"] if s["joint"] else 0 for s in self.layout],
                                   dtype=float)
        self.finger_joints = [f"{f.name}_j{j}" for f in hand.fingers for j in range(f.n_joints)]
        self._fq = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.finger_joints])
        self._spring_nominal = m.qpos_spring.copy()
        self._fj = np.array([m.joint(n).id for n in self.finger_joints])
        self._stiff_nominal = m.jnt_stiffness.copy()
        # Each finger's own geoms (its capsules), for the per-trial friction factor.
        self._finger_geoms = [np.array([g for g in range(m.ngeom)
                                        if m.body(int(m.geom_bodyid[g])).name.startswith(f.name)])
                              for f in hand.fingers]
        self._friction_nominal = m.geom_friction.copy()
        self.obj_rest_z = object_rest_z(obj, scene)
        self.steps = 0
        self._seg_end: int | None = None
        self._seg_q1 = np.zeros(6)
        self._log: list[np.ndarray] = []
        self._log_max = int(LOG_MAX_S / LOG_PERIOD_S)
        self._log_trim = max(1, self._log_max // 10)
        self.frame_period_s = 0.1
        self._frame_every = max(1, int(round(self.frame_period_s / self.dt)))
        self.on_frame: Callable[[float], None] | None = None
        self.reset(seed=None, wrist_pose=np.array([*scene.wrist_home_m, 0, 0, 0]))

    # ---- time ---------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.steps * self.dt

    def _steps_for(self, t_s: float) -> int:
        return int(math.ceil(t_s / self.dt - 1e-9))

    # ---- reset --------------------------------------------------------------------------
    def reset(self, seed: int | None, wrist_pose: np.ndarray, settle_s: float = 0.3) -> None:
        """Reset physics: object at rest in the recess, wrist at ``wrist_pose``, finger rest
        angles jittered from ``seed`` (None: nominal posture), time back to 0, log cleared."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        m.qpos_spring[:] = self._spring_nominal
        if seed is not None and self.hand.rest_jitter_rad > 0:
            jit = posture_jitter(int(seed), self.hand)
            m.qpos_spring[self._fq] = self._spring_nominal[self._fq] + jit
        m.jnt_stiffness[:] = self._stiff_nominal
        m.geom_friction[:] = self._friction_nominal
        if seed is not None and (self.hand.stiffness_jitter_frac > 0
                                 or self.hand.friction_jitter_frac > 0):
            k, mu = load_jitter(int(seed), self.hand)
            m.jnt_stiffness[self._fj] = self._stiff_nominal[self._fj] * k
            for gs, f in zip(self._finger_geoms, mu):
                m.geom_friction[gs, 0] = self._friction_nominal[gs, 0] * f
        d.qpos[self._fq] = m.qpos_spring[self._fq]
        q = pose_to_joints(wrist_pose)
        d.qpos[self._wq] = q
        d.qpos[self._obj_q:self._obj_q + 7] = [0, 0, self.obj_rest_z, 1, 0, 0, 0]
        self.steps = 0
        self.hold(q)
        mujoco.mj_forward(m, d)
        # Let the object settle into the recess before the clock starts.
        saved, self.on_frame = self.on_frame, None
        n = self._steps_for(settle_s)
        mujoco.mj_step(m, d, n)
        self.on_frame = saved
        d.time = 0.0
        self.steps = 0
        self.hold(q)
        self.obj_rest = d.qpos[self._obj_q:self._obj_q + 3].copy()
        self._log = []
        self._record()

    # ---- wrist --------------------------------------------------------------------------
    # The wrist target lives in the position actuators' activations (d.act[:6]), which integrate
    # the commanded velocity (d.ctrl). A segment sets ctrl = velocity until its end step, where
    # the activation is snapped to the exact end target and ctrl goes back to zero (hold).
    def hold(self, q: np.ndarray) -> None:
        """Hold the wrist joint target at ``q`` (no motion)."""
        d = self.data
        d.act[:6] = q
        d.ctrl[:] = 0.0
        self._seg_end = None
        self._seg_q1 = np.array(q, dtype=float)

    def wrist_target(self) -> np.ndarray:
        """The wrist joint target now (x, y, z m; yaw, pitch, roll rad)."""
        return self.data.act[:6].copy()

    def set_wrist_segment(self, q_to: np.ndarray, duration_s: float) -> None:
        """Move the wrist target linearly from where it is now to ``q_to`` (joint vector) over
        ``duration_s``, with the matching velocity fed forward; then hold."""
        d = self.data
        q0 = d.act[:6].copy()
        q_to = np.asarray(q_to, dtype=float)
        n = max(1, int(round(duration_s / self.dt)))
        v = (q_to - q0) / (n * self.dt)
        d.ctrl[:6] = v
        d.ctrl[6:12] = v
        self._seg_end = self.steps + n
        self._seg_q1 = q_to.copy()

    def _end_segment(self) -> None:
        d = self.data
        d.act[:6] = self._seg_q1
        d.ctrl[:] = 0.0
        self._seg_end = None

    def wrist_pose(self) -> np.ndarray:
        """Simulated tool pose (x, y, z m; rotation vector rad) in the world (= base) frame."""
        d = self.data
        R = d.xmat[self._hand_id].reshape(3, 3)
        return np.concatenate([d.xpos[self._hand_id].copy(), Rotation.from_matrix(R).as_rotvec()])

    def wrist_joints(self) -> np.ndarray:
        return self.data.qpos[self._wq].copy()

    # ---- stepping -----------------------------------------------------------------------
    def advance_to(self, t_s: float) -> None:
        """Step the physics until ``t_s`` (s); logs every ``LOG_PERIOD_S`` and calls
        ``on_frame(t)`` at every multiple of ``frame_period_s``."""
        m, d = self.model, self.data
        target = self._steps_for(t_s)
        log_every, frame_every = self._log_every, self._frame_every
        while self.steps < target:
            nxt = min(target, (self.steps // log_every + 1) * log_every)
            if self._seg_end is not None and self._seg_end < nxt:
                nxt = self._seg_end
            mujoco.mj_step(m, d, nxt - self.steps)
            self.steps = nxt
            if self._seg_end is not None and self.steps >= self._seg_end:
                self._end_segment()
            if self.steps % log_every == 0:
                self._record()
            if self.on_frame is not None and self.steps % frame_every == 0:
                self.on_frame(self.t_s)

    # ---- readings -----------------------------------------------------------------------
    #: Share of a contact's tangential (shear) force that squeezes a chamber like normal force.
    SHEAR_WEIGHT = 0.5

    def receptor_force(self) -> np.ndarray:
        """(32,) contact load felt by each receptor (N), CHANNEL_MAP order.

        Every contact of a skin geom (finger segments, palm) with anything contributes its normal
        force plus ``SHEAR_WEIGHT`` times its shear force, weighted by
        exp(-d²/2σ²) with d the distance from the contact point to the receptor site and σ the
        receptor's field width (``receptor_layout``): the silicone skin spreads a press over
        neighbouring chambers. Computed from MuJoCo's contact list when called (the skin frame
        rate, 10 Hz), not every physics step."""
        m, d = self.model, self.data
        n = d.ncon
        out = np.zeros(len(self.layout))
        if n == 0:
            return out
        pos, load = [], []
        f6 = self._f6
        for i in range(n):
            c = d.contact[i]
            if not (self._skin_geom[c.geom1] or self._skin_geom[c.geom2]):
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            fn = abs(f6[0])
            if fn <= 0.0:
                continue
            pos.append(c.pos.copy())
            load.append(fn + self.SHEAR_WEIGHT * math.hypot(f6[1], f6[2]))
        if not pos:
            return out
        P = np.asarray(pos)
        S = d.site_xpos[self._site_ids]
        d2 = ((P[:, None, :] - S[None, :, :]) ** 2).sum(axis=2)
        return np.asarray(load) @ np.exp(-d2 / self._sigma2[None, :])

    def receptor_bend(self) -> np.ndarray:
        """(32,) signed bending (rad) of the joint near each receptor from its rest angle (0 for
        fingertip and palm receptors). Positive = flexion felt as compression (palmar side)."""
        qp = self.data.qpos
        b = np.zeros(N_CHANNELS)
        mask = self._bend_q >= 0
        idx = self._bend_q[mask]
        b[mask] = (qp[idx] - self.model.qpos_spring[idx]) * self._bend_sign[mask]
        return b

    def finger_angles(self) -> np.ndarray:
        """Finger joint angles (rad), order ``finger_joints``."""
        return self.data.qpos[self._fq].copy()

    def rest_angles(self) -> np.ndarray:
        """This trial's finger rest angles (rad), order ``finger_joints``."""
        return self.model.qpos_spring[self._fq].copy()

    def object_pos(self) -> np.ndarray:
        return self.data.qpos[self._obj_q:self._obj_q + 3].copy()

    # ---- log ----------------------------------------------------------------------------
    def _record(self) -> None:
        d = self.data
        sd = d.sensordata
        oc = np.empty(1 + 3 + 14 + 6)
        oc[0] = self.t_s
        oc[1:4] = d.qpos[self._obj_q:self._obj_q + 3]
        for i, a in enumerate(self._oc_adr):
            oc[4 + i] = sd[a]
            oc[11 + i] = math.sqrt(sd[a + 1] ** 2 + sd[a + 2] ** 2 + sd[a + 3] ** 2)
        oc[18:24] = d.qpos[self._wq]
        self._log.append(oc)
        if len(self._log) > self._log_max + self._log_trim:
            del self._log[: self._log_trim]

    def trial_log(self) -> TrialLog:
        a = np.array(self._log) if self._log else np.zeros((0, 24))
        return TrialLog(t_s=a[:, 0], obj_pos_m=a[:, 1:4], touch=a[:, 4:11] > 0.5,
                        force_n=a[:, 11:18], wrist_q=a[:, 18:24], obj_rest_m=self.obj_rest.copy())
