"""Replay: run a planned trajectory on a rig at its sample rate, record every sample, and let a
live hook (predictor + decision filter + recovery) add a shift to the rest of the trajectory.

The same loop serves the twin (fast or real time) and a real rig: it only talks to the ``Rig``
interface. Sample i of every trial is the same phase of the motion because the plan keeps the
demonstration's sample times (the predictor depends on it).

Core module: must not import MuJoCo, torch or Textual.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Callable, Protocol, Sequence

import numpy as np

from teachtool.errors import UserError
from teachtool.keypoints import interpolate_between
from teachtool.files import toml_safe
from teachtool.rig.safety import DEFAULT_LIMITS
from teachtool.template import Template
from teachtool.types import N_CHANNELS, Perturbation, Sample

#: Extra per-sample columns every trial file has: the commanded wrist pose actually sent
#: (after perturbation and recovery; m, rad) and the recovery shift in x, y (m).
REPLAY_COLUMNS: tuple[str, ...] = (
    "cmd_x", "cmd_y", "cmd_z", "cmd_rx", "cmd_ry", "cmd_rz", "shift_x", "shift_y",
)


@dataclass
class ReplayPlan:
    """What one trial will command.

    times_s: (M,) sample times from trial start, s (the demonstration's timing, then the tail).
    poses: (M, 6) commanded poses including the perturbation (m, rad).
    keypoint_samples: sample index of each keypoint within the plan.
    release_sample: the sample where the push into the dowel begins (a recovery shift must be
        gone by then).
    rate_hz: nominal sample rate.
    """

    times_s: np.ndarray
    poses: np.ndarray
    keypoint_samples: np.ndarray
    release_sample: int
    rate_hz: float = 10.0
    #: demo.csv row of each plan sample (-1 for the tail after the last keypoint), for messages.
    demo_index: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.times_s)

    def sample_name(self, i: int) -> str:
        """Plan sample ``i`` as a message names it, with the demo.csv row it was planned from."""
        row = None if self.demo_index is None else int(self.demo_index[i])
        src = "" if row is None else (", after the last keypoint" if row < 0
                                      else f", demo.csv sample {row}")
        return f"sample {i} (t = {float(self.times_s[i]):.3f} s{src})"

    def keypoint_at(self, i: int) -> int:
        """Index of the keypoint segment sample i is in (0 = before/at the first keypoint)."""
        return int(np.searchsorted(self.keypoint_samples, i, side="right") - 1)


class ReplayHook(Protocol):
    """Live processing of a trial's samples (the predictor plugs in here).

    ``extra_columns`` are stored per sample. ``step`` gets each new sample and returns the total
    shift (6,) to add to every later command (or None to keep the current one) and the extra
    values for this sample; ``finish`` returns trial metadata to store."""

    extra_columns: Sequence[str]

    def start(self, plan: ReplayPlan) -> None: ...

    def step(self, i: int, sample: Sample) -> tuple[np.ndarray | None, dict[str, float]]: ...

    def finish(self) -> dict: ...


@dataclass
class TrialData:
    """Everything a trial produced, before it is written to disk."""

    samples: list[Sample] = field(default_factory=list)
    extras: list[dict[str, float]] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    missing_frames: int = 0
    completed: bool = False


class StopRequested(Exception):
    """The operator asked to stop (stop key, Ctrl-C, lost terminal)."""


def _pair_skin(frames):
    """The skin reading for one tick: the newest frame that arrived since the last tick.

    Returns (counts (32,) float, missing: bool). A tick without a new frame gets NaN counts and is
    counted as missing, never a silent repeat of the previous frame."""
    if frames:
        return np.asarray(frames[-1].counts, dtype=float), False
    return np.full(N_CHANNELS, np.nan), True


def run_trial(rig, plan: ReplayPlan, *, seed: int, hook: ReplayHook | None = None,
              writer=None, stop_event: threading.Event | None = None,
              approach_s: float = 1.0, on_tick: Callable[[int, Sample, dict], None] | None = None,
              max_shift_m: float | None = None) -> TrialData:
    """Run one trial of ``plan`` on a connected ``rig``.

    - ``rig.prepare_trial(seed, start_pose)`` resets the twin (no-op on a real rig); the arm then
      moves to the start pose over ``approach_s`` seconds (through the arm's safety limits).
    - Each sample: command pose i (+ the hook's shift) to be reached at ``times_s[i]``, wait for
      it on the rig's clock, read the pose and the skin frames, hand the sample to the hook.
    - ``writer`` (a session TrialWriter, optional) gets every row as it is taken, so a crash or a
      stop keeps what was sampled.
    - ``stop_event`` set: the arm stops at once and StopRequested is raised after the data so far
      has been written.
    A shift from the hook larger than ``max_shift_m`` (default: the safety limits'
    ``max_recovery_shift_m``; ``TrialRunner`` passes the rig's) is refused (the hook is buggy).
    """
    if max_shift_m is None:
        max_shift_m = DEFAULT_LIMITS.max_recovery_shift_m
    arm, skin, clock = rig.arm, rig.skin, rig.clock
    rig.prepare_trial(seed, start_pose=plan.poses[0])
    t_start = None
    data = TrialData()
    if hook is not None:
        hook.start(plan)
    skin.start_stream()
    try:
        if approach_s > 0:
            arm.move_waypoints(plan.poses[:1], np.array([approach_s]), clock)
        # No drain here: sample 0 takes the newest frame that arrived during the approach.
        shift = np.zeros(6)
        t0 = clock.now()
        t_start = t0
        prev_t = 0.0
        for i in range(len(plan)):
            if stop_event is not None and stop_event.is_set():
                arm.stop()
                raise StopRequested(f"stopped at sample {i}")
            cmd = plan.poses[i] + shift
            if i > 0:
                # The true step time: the plan was checked whole before the trial (check_trial),
                # and the arm checks each step again; never turn a bad dt into a short one.
                cmd = arm.servo(cmd, float(plan.times_s[i]) - prev_t)
            prev_t = float(plan.times_s[i])
            clock.sleep_until(t0 + prev_t)
            reading = arm.latest_pose()
            counts, missing = _pair_skin(skin.read_frames())
            data.missing_frames += int(missing)
            sample = Sample(n=i, t_s=prev_t, pose=np.asarray(reading.pose, dtype=float),
                            skin=counts)
            extra = {name: float(v) for name, v in zip(REPLAY_COLUMNS[:6], cmd)}
            extra["shift_x"], extra["shift_y"] = float(shift[0]), float(shift[1])
            if hook is not None:
                new_shift, hook_extra = hook.step(i, sample)
                extra.update(hook_extra)
                if new_shift is not None:
                    new_shift = np.asarray(new_shift, dtype=float)
                    if np.linalg.norm(new_shift[:3]) > max_shift_m + 1e-9:
                        raise ValueError(
                            f"recovery shift {np.linalg.norm(new_shift[:3]) * 1000:.1f} mm "
                            f"exceeds the {max_shift_m * 1000:.1f} mm max_recovery_shift_m limit")
                    shift = new_shift
            data.samples.append(sample)
            data.extras.append(extra)
            if writer is not None:
                writer.append(sample, extra)
            if on_tick is not None:
                on_tick(i, sample, extra)
        arm.stop()
        data.completed = True
    finally:
        try:
            skin.stop_stream()
        finally:
            if hook is not None:
                data.meta.update(hook.finish())
    data.meta["missing_frames"] = data.missing_frames
    verdict = rig.judge(trajectory_start_s=t_start)
    if verdict is not None:
        code, reason, details = verdict
        data.meta.update(label=code, label_source="auto", judge_reason=reason,
                         judge=toml_safe(details))
    return data


# --------------------------------------------------------------------------- planning


def plan_inputs_from_session(session, target=None, object_offset_m=(0.0, 0.0, 0.0),
                             lift_height_m: float | None = None, on_twin: bool = False,
                             adapt_to_target: bool = True) -> dict:
    """Everything ``make_plan`` needs, from a session with a template, as picklable data (so
    worker processes can receive it): the parsed ``Template`` (parsed once, not per trial), the
    demo's sample times, the adapted keypoint poses. ``target`` (ObjectSpec) adapts the
    template to another object (T = R + Δ); None replays it for the taught object.

    ``on_twin``: the plan is for the twin's arm. A session with a twin registration
    (``teachtool register-twin``, session.toml ``[twin_registration]``) then has its demo poses
    mapped into the twin's world first, so adaptation, the plan and every safety check see the
    registered poses; a real arm (``on_twin`` False) always gets the recorded poses.

    ``adapt_to_target`` False replays the taught keypoints R unchanged whatever the target
    (the control that measures what adaptation adds); ``adapted`` in the result says which."""
    from teachtool.template import adapt, template_from_dict
    from teachtool.twin_registration import from_meta
    from teachtool.types import ObjectSpec

    tdict = session.load_template()
    if not tdict or not tdict.get("keypoints"):
        raise UserError(f"{session.path}: no template yet — run 'teachtool keypoints "
                        f"{session.name} --k 7' (and 'teachtool tag ...') first")
    demo = session.load_demo()
    if len(demo) < 2:
        # say so before the template's length check, which would blame the template
        raise UserError(f"{session.demo_path}: the demonstration has {len(demo)} sample(s) "
                        "(cut short or emptied?); a replay needs at least 2: record it again")
    # The file's path in messages, and a relative classes_file read beside it (as the
    # keypoints command and the Author screen read it), not from the current folder.
    tpl = template_from_dict(tdict, n_samples=len(demo), base_dir=session.path,
                             source=str(session.template_path))
    taught = ObjectSpec.parse(session.meta.get("object", "sphere:60:34"))
    target = target or taught
    reg = from_meta(session.meta, session.path / "session.toml") if on_twin else None
    demo_pose = np.asarray(demo.pose, dtype=float) if reg is None else reg.apply(demo.pose)
    if adapt_to_target:
        kp_poses = adapt(tpl, demo_pose, taught, target, object_offset_m=object_offset_m,
                         lift_height_m=lift_height_m)
    else:
        kp_poses = demo_pose[tpl.indices]
    out = {
        "template": tpl,
        "t_s": [float(v) for v in demo.t_s],
        "keypoint_poses": np.asarray(kp_poses, dtype=float).tolist(),
        "rate_hz": float(session.meta.get("rate_hz", 10.0)),
        "taper_s": 1.0,
        "taught_object": taught.spec,
        "target_object": target.spec,
        "registration": None if reg is None else reg.to_meta(),
        "adapted": bool(adapt_to_target),
    }
    if tpl.until is not None:
        # The samples after B are replayed as recorded: the plan needs the demo's poses there.
        out["demo_pose"] = demo_pose.tolist()
    return out


def plan_fingerprint(plan_inputs: dict) -> str:
    """A fingerprint (40 hex digits, SHA-1) of what every trial's commanded trajectory is made
    of before its perturbation: the keypoints' sample indices and classes, their (adapted)
    poses, the demonstration's sample times, the samples replayed as recorded after ``until``,
    the taper, the objects and the twin registration. A batch records it, so that ``--resume``
    refuses to go on under the same batch with another template or demonstration (a keypoint
    moved or re-tagged in between would make the batch's trials two experiments in one).

    Free text (a keypoint's reason) is left out: it moves nothing. Poses are rounded to 1 nm /
    1 nrad and times to 1 ns first, so the last-bit differences of another machine's arithmetic
    in the adaptation do not count as a change."""
    import hashlib
    import json

    def r(v):  # + 0.0: a -0.0 from rounding a tiny negative is the same as 0.0
        return [round(float(x), 9) + 0.0 for x in np.asarray(v, dtype=float).reshape(-1)]

    tpl: Template = plan_inputs["template"]
    reg = plan_inputs.get("registration")
    content = {
        "indices": [int(i) for i in tpl.indices],
        "classes": [kp.class_name for kp in tpl.keypoints],
        "until": tpl.until,
        "keypoint_poses": r(plan_inputs["keypoint_poses"]),
        "t_s": r(plan_inputs["t_s"]),
        "demo_pose": r(plan_inputs["demo_pose"]) if plan_inputs.get("demo_pose") is not None
        else None,
        "taper_s": round(float(plan_inputs.get("taper_s", 0.0)), 9),
        "taught_object": plan_inputs.get("taught_object"),
        "target_object": plan_inputs.get("target_object"),
        "adapted": bool(plan_inputs.get("adapted", True)),
        "registration": json.loads(json.dumps(reg, sort_keys=True, default=str))
        if reg is not None else None,
    }
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha1(text.encode("utf-8")).hexdigest()


def make_plan(plan_inputs: dict, perturbation) -> ReplayPlan:
    """The trial's commanded trajectory: linear interpolation between the (adapted) keypoint
    poses at the demonstration's sample times, plus the planar perturbation up to the last
    keypoint, tapered to zero over the following ``taper_s`` (as the original code did)."""
    tpl: Template = plan_inputs["template"]
    demo_pose = plan_inputs.get("demo_pose")
    times, poses = replay_trajectory(
        tpl, np.asarray(plan_inputs["t_s"]), np.asarray(plan_inputs["keypoint_poses"]),
        perturbation, taper_s=plan_inputs.get("taper_s", 1.0),
        rate_hz=plan_inputs.get("rate_hz", 10.0),
        demo_pose=None if demo_pose is None else np.asarray(demo_pose, dtype=float))
    kps = tpl.indices
    kp_samples = np.asarray(kps) - kps[0]
    classes = [kp.class_name for kp in tpl.keypoints]
    # The keypoint tagged "release" is the pose pushed into the dowel; the segment leading to it
    # is the push, so a recovery shift must be gone at the keypoint before it. Without a release
    # tag, assume the usual ending (..., carry, release, retreat); with --until B and no release
    # tag, the shift must be gone by B, where the as-recorded part begins.
    if "release" in classes[1:]:
        release = int(kp_samples[classes.index("release", 1) - 1])
    elif tpl.until is not None:
        release = int(kp_samples[-1])
    else:
        release = int(kp_samples[max(len(kp_samples) - 3, 0)])
    n_body = int(kps[-1] - kps[0] + 1)
    demo_index = np.concatenate([np.arange(kps[0], kps[-1] + 1),
                                 np.full(len(times) - n_body, -1)]).astype(int)
    return ReplayPlan(times_s=np.asarray(times, dtype=float) - float(times[0]),
                      poses=np.asarray(poses, dtype=float), keypoint_samples=kp_samples,
                      release_sample=release, rate_hz=plan_inputs.get("rate_hz", 10.0),
                      demo_index=demo_index)


def replay_trajectory(template: Template, demo_t_s, keypoint_poses, perturbation: Perturbation,
                      taper_s: float = 1.0, rate_hz: float = 10.0, demo_pose=None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The commanded trajectory of one trial: (times_s (M,), poses (M, 6)).

    From the first to the last keypoint the poses are interpolated between ``keypoint_poses``
    (K, 6; e.g. from ``adapt``) at the demonstration's own sample times (so sample i of every
    trial is the same phase of the motion; times start at 0 at the first keypoint).

    Whole demonstration (``template.until`` None): then a tail of ``taper_s`` at ``rate_hz``
    holds the final pose. ``--until B``: the samples after B are the demonstration's own
    (``demo_pose`` (N, 6) is required), at their recorded times, moved with B's keypoint so the
    motion continues from where the keyframed part ended (the adaptation at B, position and
    rotation, carried over; zero when B is not adapted: then exactly as recorded).

    The perturbation's planar shift (dx, dy) is added to x, y up to the last keypoint and
    tapered linearly to zero over the following ``taper_s`` seconds (the original lab's
    replay: over its tail, or over the first second of the as-recorded part).

    The demonstration's time steps are kept as they are, gaps included: a gap in ``t`` longer
    than the rig's ``max_servo_step_s`` is not split into extra steps (that would change which
    phase of the grasp sample i is) but refused before the trial moves, naming the demo.csv
    sample (``experiment.check_trial``)."""
    t = np.asarray(demo_t_s, dtype=float).reshape(-1)
    if len(t) != template.n_samples:
        raise UserError(f"the demonstration has {len(t)} samples but the template was made for "
                        f"{template.n_samples}")
    if rate_hz <= 0 or taper_s < 0:
        raise UserError("rate_hz must be positive and taper_s not negative")
    idx = template.indices
    kp = np.asarray(keypoint_poses, dtype=float)
    body = interpolate_between(t, idx, kp)
    times = t[idx[0]:idx[-1] + 1] - t[idx[0]]
    if template.until is None:
        n_tail = int(round(taper_s * rate_hz))
        tail_t = times[-1] + np.arange(1, n_tail + 1) / rate_hz
        tail = np.repeat(body[-1:], n_tail, axis=0)
    else:
        if demo_pose is None:
            raise UserError("the template keyframes only up to sample "
                            f"{template.until} (--until): the replay needs the demonstration's "
                            "poses after it")
        dp = np.asarray(demo_pose, dtype=float)
        if dp.shape != (len(t), 6):
            raise UserError(f"demo poses must have shape ({len(t)}, 6), got {dp.shape}")
        b = idx[-1]
        tail_t = t[b + 1:] - t[idx[0]]
        tail = _follow(dp[b + 1:], dp[b], kp[-1])
    poses = np.vstack([body, tail])
    times_out = np.concatenate([times, tail_t])
    after = times_out - times[-1]
    gain = np.clip(1.0 - after / taper_s, 0.0, 1.0) if taper_s > 0 else \
        (after <= 0).astype(float)
    poses[:, 0] += gain * perturbation.dx_m
    poses[:, 1] += gain * perturbation.dy_m
    return times_out, poses


def _follow(rec: np.ndarray, rec_b: np.ndarray, new_b: np.ndarray) -> np.ndarray:
    """Recorded poses (M, 6) after B, moved by the change B's pose went through (recorded
    ``rec_b`` -> commanded ``new_b``): the same translation, and the same rotation applied in the
    base frame about B's position, so the recorded motion continues from the new B. Unchanged B:
    the recorded poses themselves."""
    from scipy.spatial.transform import Rotation

    from teachtool.keypoints import unwrap_rotvec

    if not len(rec) or np.allclose(rec_b, new_b, rtol=0.0, atol=1e-12):
        return np.array(rec, dtype=float)
    d_rot = Rotation.from_rotvec(new_b[3:]) * Rotation.from_rotvec(rec_b[3:]).inv()
    out = np.empty_like(rec)
    out[:, :3] = new_b[:3] + d_rot.apply(rec[:, :3] - rec_b[:3])
    rv = (d_rot * Rotation.from_rotvec(rec[:, 3:])).as_rotvec()
    # Continuous with B's rotation vector (UR vectors near pi flip sign otherwise).
    out[:, 3:] = unwrap_rotvec(np.vstack([new_b[None, 3:], rv]))[1:]
    return out
