"""Batches of trials: perturbed replays of a session's template, optionally with live prediction
and recovery, each saved under ``trials/<n>/`` with its outcome; and the per-trial seeding that
makes a batch reproducible whatever the number of worker processes.

Core module: must not import MuJoCo, torch or Textual (workers build their rig and predictor
through the factory and ``teachtool.predict``, imported lazily inside the worker).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from teachtool.errors import UserError
from teachtool.ranges import BLIND_AT_DEFAULT_S
from teachtool.predict.decision import DEFAULT_RULE  # numpy only
from teachtool.recovery import RecoveryConfig
from teachtool.replay import (
    REPLAY_COLUMNS, ReplayPlan, StopRequested, TrialData, make_plan, run_trial,
)
from teachtool.session.trials import abort_reason
from teachtool.types import ObjectSpec, Perturbation, is_success

#: Batch modes. open-loop: no predictor. predict: predictor runs, never intervenes.
#: recover: predictor runs and intervenes. alternate: baseline (even) / intervention (odd).
#: ("Arm" always means the robot arm; a trial's place in the study is its *group*: open-loop,
#: baseline or intervention, stored as ``mode`` in trial.toml.)
#: alternate-blind: baseline / intervention / blind in turn (trial k % 3); the blind control
#: group gets the same recovery at a fixed time whatever the prediction, so the report can
#: tell what the prediction adds to the shift. blind: every trial a blind control, so that a
#: recover batch and a blind batch with one seed give every draw both ways (paired by draw).
MODES = ("open-loop", "predict", "recover", "alternate", "alternate-blind", "blind")


@dataclass
class TrialSpec:
    """One trial to run: its position in the batch, seed and perturbation draw, and its group
    (whether the recovery may intervene)."""

    number: int
    seed: int
    perturbation: Perturbation
    group: str  # "open-loop", "baseline", "intervention" or "blind"


def trial_specs(n: int, seed: int, perturb_radius_m: float, mode: str,
                first_number: int = 0) -> list[TrialSpec]:
    """Deterministic per-trial seeds and perturbations: trial k of a batch with seed S always
    gets the same draw, however many workers run the batch."""
    if mode not in MODES:
        raise UserError(f"unknown mode {mode!r}: choose one of {', '.join(MODES)}")
    out = []
    for k in range(first_number, first_number + n):
        ss = np.random.SeedSequence([int(seed), int(k)])
        trial_seed = int(ss.generate_state(1, dtype=np.uint32)[0])
        rng = np.random.default_rng(ss.spawn(1)[0])
        pert = Perturbation.draw(rng, perturb_radius_m) if perturb_radius_m > 0 else Perturbation()
        if mode == "open-loop":
            group = "open-loop"
        elif mode == "predict":
            group = "baseline"
        elif mode == "recover":
            group = "intervention"
        elif mode == "alternate":
            group = "baseline" if k % 2 == 0 else "intervention"
        elif mode == "blind":
            group = "blind"
        else:
            group = ("baseline", "intervention", "blind")[k % 3]
        out.append(TrialSpec(k, trial_seed, pert, group))
    return out


def batch_specs(options: dict) -> list[TrialSpec]:
    """The specs of a batch from its recorded options (``teachtool.batches``: n, seed,
    perturb_mm, the mode flags, first_number), the same for the CLI, the UI and a resume."""
    from teachtool.batches import mode_of, numbers

    nums = numbers(options)
    return trial_specs(len(nums), int(options["seed"]),
                       float(options.get("perturb_mm", 5.0)) / 1000.0, mode_of(options),
                       first_number=nums.start)


@dataclass
class BatchConfig:
    """Everything a worker needs to run trials (picklable).

    plan_inputs: what ``make_plan`` needs (template dict, demo times and poses, objects).
    rig: rig spec; rig_options: factory options (seed overwritten per trial).
    model_path: predictor weights (None: open loop).
    """

    plan_inputs: dict
    rig: str = "twin"
    arm: str | None = None
    skin: str | None = None
    object_spec: str = "sphere:60:34"
    temperature_c: float = 22.0
    realtime: bool = False
    model_path: str | None = None
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    warmup_samples: int | None = None
    #: How the prediction becomes a decision: "threshold", "lab" or "paper" (``predict.decision``).
    decision_rule: str = DEFAULT_RULE
    rig_config: str | None = None
    #: Who resets and judges a real rig's trials: None/"person" or "emulator:HOST[:PORT]".
    operator: str | None = None
    #: Blind control group: trajectory time (s) at which the recovery is applied regardless of
    #: the prediction (the decision filter's first possible decision, 7.0 s, by default).
    blind_at_s: float = BLIND_AT_DEFAULT_S
    #: The batch record (``teachtool.batches``) the trials belong to, kept in each trial.toml
    #: as ``batch`` (None: not recorded, e.g. trials run directly by a test).
    batch: int | None = None


# --------------------------------------------------------------------------- the trial loop


def rig_options(cfg: BatchConfig, seed: int = 0):
    """The factory options of a batch's rig (the rig config file included)."""
    from teachtool.rig.base import RigOptions

    return RigOptions(seed=seed, object=ObjectSpec.parse(cfg.object_spec),
                      temperature_c=cfg.temperature_c, realtime=cfg.realtime,
                      rig_config=cfg.rig_config, operator=cfg.operator)


def default_rig_factory(cfg: BatchConfig) -> Callable[[], object]:
    """Builds (not connects) the rig a batch config names."""

    def build():
        from teachtool.rig.factory import make_rig

        return make_rig(cfg.rig, cfg.arm, cfg.skin, options=rig_options(cfg))

    return build


@dataclass
class TrialEvents:
    """What a front end may watch of a batch (every callback is optional and runs on the
    batch's thread: it must not wait on a UI).

    trial_started(k, spec, plan, hook, writer): before the trial's first motion (k: 1-based
        position in the batch). tick(i, sample, extra): after every sample.
    trial_ended(k, spec, writer, data, status): ``status`` is "done" or "aborted" (``data`` is
        None when aborted). stop_note(): the note kept in a trial stopped by the operator.
    """

    trial_started: Callable | None = None
    tick: Callable | None = None
    trial_ended: Callable | None = None
    stop_note: Callable[[], str] | None = None


class TrialRunner:
    """The only trial loop: runs the trials of one ``BatchConfig`` on one rig in this process,
    for the CLI (``run_batch``, and each worker process of a parallel twin batch) and the UI
    alike.

    Before the first motion of every trial it applies every check of the rig's limits
    (``check``): the perturbation, the recovery shift an intervention may add, and the planned
    trajectory against the workspace, speed and acceleration limits. A refusal raises
    ``SafetyLimitError`` naming the limit, and nothing moves.

    ``rig``: a rig someone else owns, already connected (e.g. the UI's real arm): stopped at
    the end, never disconnected here. Otherwise ``rig_factory()`` (default: the factory, from
    ``cfg``) builds one, connected on first use and disconnected by ``close``.
    ``hook_factory(cfg, group)``: the live hook of a trial group (default ``self.make_hook``:
    the model file through ``StreamingPredictor``, loaded once).
    """

    def __init__(self, cfg: BatchConfig, *, rig=None, rig_factory: Callable[[], object] | None
                 = None, hook_factory: Callable | None = None) -> None:
        self.cfg = cfg
        self._rig = rig
        self._owned = rig is None
        self._connected = rig is not None
        self._factory = rig_factory or default_rig_factory(cfg)
        self._hook_factory = hook_factory
        self._predictor = None

    # --- rig and limits ------------------------------------------------------------------------

    @property
    def built_rig(self):
        """The rig, built (not connected) if it was not yet."""
        if self._rig is None:
            self._rig = self._factory()
        return self._rig

    def connected_rig(self):
        rig = self.built_rig
        if not self._connected:
            rig.connect()
            self._connected = True
        return rig

    def limits(self):
        """The limits the rig's arm applies (a twin and a UR5 have the same defaults)."""
        from teachtool.rig.safety import SafetyLimits

        return getattr(self.built_rig.arm, "limits", None) or SafetyLimits()

    def plan(self, spec: TrialSpec) -> ReplayPlan:
        return make_plan(self.cfg.plan_inputs, spec.perturbation)

    def check(self, spec: TrialSpec, plan: ReplayPlan | None = None, limits=None) -> ReplayPlan:
        """Every check of the rig's limits for one trial, before it moves; returns its plan."""
        lim = limits or self.limits()
        plan = plan if plan is not None else self.plan(spec)
        check_trial(lim, self.cfg, spec, plan)
        return plan

    # --- hooks ---------------------------------------------------------------------------------

    def make_hook(self, cfg: BatchConfig, group: str):
        """The live hook for a trial group, or None for open loop."""
        if cfg.model_path is None or group == "open-loop":
            return None
        if self._predictor is None:
            from teachtool.predict.stream import StreamingPredictor  # lazy: torch

            self._predictor = StreamingPredictor(cfg.model_path)
        from teachtool.live import LiveHook
        from teachtool.predict.decision import DecisionFilter

        filt = DecisionFilter(rule=cfg.decision_rule) if cfg.warmup_samples is None else \
            DecisionFilter(rule=cfg.decision_rule, warmup_samples=cfg.warmup_samples)
        return LiveHook(self._predictor, filt, cfg.recovery, intervene=(group == "intervention"),
                        blind_at_s=cfg.blind_at_s if group == "blind" else None)

    def hook(self, group: str):
        return (self._hook_factory or self.make_hook)(self.cfg, group)

    def preload(self) -> None:
        """Load the model now (torch), before anything moves, not at the first trial."""
        if self.cfg.model_path:
            self.hook("baseline")

    # --- trials --------------------------------------------------------------------------------

    def run_spec(self, spec: TrialSpec, writer=None, stop_event: threading.Event | None = None,
                 on_tick=None, plan: ReplayPlan | None = None, hook=None) -> TrialData:
        """Run one trial: the limit checks, then the trial on this runner's rig."""
        lim = self.limits()
        plan = self.check(spec, plan, lim)
        hook = hook if hook is not None else self.hook(spec.group)
        rig = self.connected_rig()
        return run_trial(rig, plan, seed=spec.seed, hook=hook, writer=writer,
                         stop_event=stop_event, on_tick=on_tick,
                         max_shift_m=lim.max_recovery_shift_m)

    def run(self, session, specs: list[TrialSpec], *, stop_event: threading.Event | None = None,
            events: TrialEvents | None = None,
            progress: Callable[[int, int, dict], None] | None = None) -> BatchSummary:
        """Run ``specs`` one after the other, writing every sample into ``session`` as it is
        taken. Every trial is checked against the limits before the batch starts, so a refused
        batch moves nothing. A stop (``stop_event``) halts the arm at the next sample and keeps
        the trial in progress as "aborted"; every finished trial stays."""
        ev = events or TrialEvents()
        stop_event = stop_event or threading.Event()
        summary = BatchSummary(session=session.name, n_requested=len(specs))
        t0 = time.perf_counter()
        lim = self.limits()
        plans = [self.check(spec, limits=lim) for spec in specs]
        self.preload()
        if not stop_event.is_set():
            self.connected_rig()
        try:
            self._run_all(session, specs, plans, summary, stop_event, ev, progress)
        except KeyboardInterrupt:  # Ctrl-C in the CLI: every finished trial stays
            summary.interrupted = True
        summary.seconds = time.perf_counter() - t0
        return summary

    def _run_all(self, session, specs, plans, summary: BatchSummary, stop_event, ev: TrialEvents,
                 progress) -> None:
        cols = extra_columns(self.cfg)
        for k, (spec, plan) in enumerate(zip(specs, plans), 1):
            if stop_event.is_set():
                summary.interrupted = True
                break
            hook = self.hook(spec.group)
            w = session.new_trial(trial_meta(spec, self.cfg, plan=plan), extra_columns=cols)
            if ev.trial_started:
                ev.trial_started(k, spec, plan, hook, w)
            try:
                data = self.run_spec(spec, writer=w, stop_event=stop_event, on_tick=ev.tick,
                                     plan=plan, hook=hook)
            except StopRequested:
                w.abort(ev.stop_note() if ev.stop_note else "stopped by operator")
                if ev.trial_ended:
                    ev.trial_ended(k, spec, w, None, "aborted")
                summary.interrupted = True
                break
            except KeyboardInterrupt:  # Ctrl-C in the CLI: keep what was sampled, stop
                w.abort("KeyboardInterrupt: interrupted by the operator")
                if ev.trial_ended:
                    ev.trial_ended(k, spec, w, None, "aborted")
                summary.interrupted = True
                break
            except BaseException as e:
                w.abort(abort_reason(e))
                if ev.trial_ended:
                    ev.trial_ended(k, spec, w, None, "aborted")
                raise
            w.finish(trial_meta(spec, self.cfg, data, plan=plan))
            if ev.trial_ended:
                ev.trial_ended(k, spec, w, data, "done")
            summary.add(spec.group, data.meta.get("label"))
            summary.trial_indices.append(w.index)
            if progress:
                progress(summary.n_done, len(specs), {"label": data.meta.get("label"),
                                                      "trial": w.index})

    def close(self) -> None:
        """Stop the arm; disconnect the rig if this runner built it. Idempotent."""
        rig, self._rig = self._rig, None
        if rig is None:
            return
        if not self._owned:
            if self._connected:
                rig.arm.stop()
            return
        if self._connected:
            self._connected = False
            rig.disconnect()


def check_trial(limits, cfg: BatchConfig, spec: TrialSpec, plan: ReplayPlan) -> None:
    """Every check of ``limits`` for one trial, before it moves: the perturbation, the recovery
    shift an intervention may add, and the whole planned stream (``safety.check_plan``, the
    checker ``move_waypoints`` uses too): sample times that increase, every step's duration
    within [min_step_s, max_servo_step_s], and the poses against the workspace, speed and
    acceleration limits, both as planned and with every recovery shift a live decision could
    add (``recovery_envelope``: an intervention or blind trial's shift is not known before it
    runs, its envelope is). A real arm only sees absolute poses, so the replay checks what it
    adds. Raises ``SafetyLimitError`` naming the trial, the sample (and its demo.csv row) and
    the limit.

    A gap in the demonstration's ``t`` longer than ``max_servo_step_s`` is refused here, not
    split: the plan keeps the demonstration's sample times so sample i is the same phase of the
    grasp in every trial (the predictor was trained on 10 Hz samples); a demonstration that
    lost samples should be recorded again (or the limit raised in the rig config)."""
    from teachtool.recovery import recovery_envelope
    from teachtool.rig.base import SafetyLimitError
    from teachtool.rig.safety import check_plan, check_times

    try:
        limits.check_perturbation(spec.perturbation.r_m)
        offsets = None
        if cfg.model_path and spec.group in ("intervention", "blind"):
            limits.check_recovery_shift(cfg.recovery.full_shift_m)
            offsets = recovery_envelope(cfg.recovery, plan.release_sample, len(plan),
                                        plan.rate_hz)[:, 1:]
        name = (lambda i: plan.sample_name(i + 1))
        durations = check_times(plan.times_s[1:], start_s=float(plan.times_s[0]), name=name)
        try:
            check_plan(limits, limits.check_pose(plan.poses[0]), plan.poses[1:], durations,
                       name=name, offsets=offsets,
                       offset_name=lambda d: f"with the recovery shift decided at sample {d}")
        except SafetyLimitError as e:
            if "max_servo_step_s" in str(e):
                raise SafetyLimitError(
                    f"{e}: the demonstration's t has a gap there (samples lost while "
                    "recording); record it again, or raise max_servo_step_s in the rig "
                    "config's [twin.safety] / [ur5.safety] table") from None
            raise
    except SafetyLimitError as e:
        raise SafetyLimitError(f"trial {spec.number} refused before any motion: {e}") from None


# --------------------------------------------------------------------------- worker processes

#: This worker process's runner (a parallel twin batch: one per process, made by the pool's
#: initializer; None in the parent).
_worker: TrialRunner | None = None


def _worker_init(cfg: BatchConfig) -> None:
    global _worker
    # Workers ignore SIGINT: the parent decides what to keep when the operator presses Ctrl-C.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _worker = TrialRunner(cfg)


def _worker_run(spec: TrialSpec):
    t0 = time.perf_counter()
    data = _worker.run_spec(spec)
    return spec, data, time.perf_counter() - t0


# --------------------------------------------------------------------------- parent side


def trial_meta(spec: TrialSpec, cfg: BatchConfig, data: TrialData | None = None,
               plan: ReplayPlan | None = None) -> dict:
    """The trial.toml contents for a spec (and its result when known). ``plan``: the trial's
    plan, whose length is kept as ``planned_samples`` (a trial marked done with fewer rows is
    cut short: ``trial_status.trial_problem``)."""
    meta = {
        "number_in_batch": spec.number,
        **({} if cfg.batch is None else {"batch": int(cfg.batch)}),
        "seed": spec.seed,
        "perturbation": {"r_m": spec.perturbation.r_m, "theta_rad": spec.perturbation.theta_rad,
                         "dx_m": spec.perturbation.dx_m, "dy_m": spec.perturbation.dy_m},
        "object": cfg.object_spec,
        "mode": spec.group,  # the stored name of the group (schema 1)
        "rig": cfg.rig if not (cfg.arm or cfg.skin) else f"{cfg.arm}+{cfg.skin}",
        # Whether the template was adapted to the object (T = R + Δ) or replayed as taught
        # (--no-adapt), and for which taught object: the report groups trials by it.
        "adapted": bool(cfg.plan_inputs.get("adapted", True)),
    }
    if cfg.plan_inputs.get("taught_object"):
        meta["taught_object"] = cfg.plan_inputs["taught_object"]
    if cfg.plan_inputs.get("registration"):
        # The twin registration the plan was mapped through (register-twin; twin only), as
        # session.toml held it when the trial ran, with its "assumed, not measured" note: a
        # later register-twin --force changes the session's, not this trial's.
        meta["twin_registration"] = dict(cfg.plan_inputs["registration"])
    if plan is not None:
        meta["planned_samples"] = len(plan)
    if cfg.model_path:
        meta["model"] = os.path.basename(cfg.model_path)
        meta["decision_rule"] = cfg.decision_rule
        rec = asdict(cfg.recovery)
        meta["recovery_config"] = {k: (list(v) if isinstance(v, tuple) else v)
                                   for k, v in rec.items() if v is not None}
    if data is not None:
        meta.update(data.meta)
        meta["samples"] = len(data.samples)
    return meta


def extra_columns(cfg: BatchConfig) -> tuple[str, ...]:
    cols = REPLAY_COLUMNS
    if cfg.model_path:
        from teachtool.live import LiveHook

        cols = cols + tuple(LiveHook.extra_columns)
    return cols


def write_trial(session, spec: TrialSpec, cfg: BatchConfig, data: TrialData) -> int:
    """Write a finished trial produced in a worker; returns its index in the session."""
    cols = extra_columns(cfg)
    plan = make_plan(cfg.plan_inputs, spec.perturbation)
    # The writer's context aborts the trial (where the disk still allows) if a row fails.
    with session.new_trial(trial_meta(spec, cfg, plan=plan), extra_columns=cols) as w:
        for sample, extra in zip(data.samples, data.extras):
            w.append(sample, {c: extra.get(c, math.nan) for c in cols})
        w.finish(trial_meta(spec, cfg, data, plan=plan))
    return w.index


@dataclass
class BatchSummary:
    """Counts per outcome label (all, and per group), success rate, timing."""

    session: str
    n_requested: int
    n_done: int = 0
    counts: dict = field(default_factory=dict)
    by_group: dict = field(default_factory=dict)
    trial_indices: list = field(default_factory=list)
    seconds: float = 0.0
    interrupted: bool = False

    @property
    def success_rate(self) -> float | None:
        if not self.n_done:
            return None
        s = sum(v for k, v in self.counts.items() if is_success(k))
        return s / self.n_done

    def add(self, group: str, label: str | None) -> None:
        label = label or "unlabelled"
        self.n_done += 1
        self.counts[label] = self.counts.get(label, 0) + 1
        a = self.by_group.setdefault(group, {})
        a[label] = a.get(label, 0) + 1

    def to_json(self) -> dict:
        groups = {}
        for group, c in self.by_group.items():
            n = sum(c.values())
            s = sum(v for k, v in c.items() if is_success(k))
            groups[group] = {"n": n, "counts": c, "success_rate": s / n if n else None}
        return {
            "session": self.session,
            "trials": self.n_done,
            "requested": self.n_requested,
            "counts": dict(sorted(self.counts.items())),
            "success_rate": self.success_rate,
            "by_group": groups,
            "seconds_per_trial": self.seconds / self.n_done if self.n_done else None,
            "seconds": self.seconds,
            "trial_indices": self.trial_indices,
            "interrupted": self.interrupted,
        }


def run_batch(session, cfg: BatchConfig, specs: list[TrialSpec], workers: int = 1,
              progress: Callable[[int, int, dict], None] | None = None,
              stop_event: threading.Event | None = None) -> BatchSummary:
    """Run ``specs`` and write each finished trial into ``session``.

    A real rig (or ``workers`` <= 1) runs in this process through one ``TrialRunner``, one
    trial at a time, each trial's rows written as they are sampled. Twin trials can run in
    ``workers`` processes, each with its own ``TrialRunner``, as fast as the physics allows;
    every trial is checked against the limits here before the pool starts, and trials are
    written by this process as they finish, so an interruption (Ctrl-C or ``stop_event``) keeps
    every finished trial."""
    stop_event = stop_event or threading.Event()
    if workers <= 1 or cfg.realtime or (cfg.rig != "twin" or cfg.arm or cfg.skin):
        runner = TrialRunner(cfg)
        try:
            return runner.run(session, specs, stop_event=stop_event, progress=progress)
        finally:
            runner.close()
    return _run_pool(session, cfg, specs, workers, progress, stop_event)


def _run_pool(session, cfg: BatchConfig, specs: list[TrialSpec], workers: int, progress,
              stop_event: threading.Event) -> BatchSummary:
    from teachtool.rig.factory import limits_for

    summary = BatchSummary(session=session.name, n_requested=len(specs))
    t0 = time.perf_counter()
    check = TrialRunner(cfg)
    lim = limits_for(cfg.rig, rig_options(cfg))
    for spec in specs:  # before any worker moves anything
        check.check(spec, limits=lim)
    # Not "fork": the parent has threads by now (the CLI's progress display refreshes from one)
    # and a worker forked while one of them held a lock (a stream's, the allocator's) waits for
    # it forever. A fork server is forked from a clean, single-threaded process instead.
    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods()
                         else "spawn")
    try:
        with ctx.Pool(workers, initializer=_worker_init, initargs=(cfg,)) as pool:
            try:
                for spec, data, _dt in pool.imap(_worker_run, specs):
                    idx = write_trial(session, spec, cfg, data)
                    summary.add(spec.group, data.meta.get("label"))
                    summary.trial_indices.append(idx)
                    if progress:
                        progress(summary.n_done, len(specs),
                                 {"label": data.meta.get("label"), "trial": idx})
                    if stop_event.is_set():
                        summary.interrupted = True
                        break
            except KeyboardInterrupt:
                summary.interrupted = True
            finally:
                pool.terminate()
    except KeyboardInterrupt:
        summary.interrupted = True
    summary.seconds = time.perf_counter() - t0
    return summary
