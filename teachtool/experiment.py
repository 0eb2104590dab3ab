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
from teachtool.recovery import RecoveryConfig
from teachtool.replay import (
    REPLAY_COLUMNS, ReplayPlan, StopRequested, TrialData, make_plan, run_trial,
)
from teachtool.types import ObjectSpec, Perturbation, is_success

#: Trial modes. open-loop: no predictor. predict: predictor runs, never intervenes.
#: recover: predictor runs and intervenes. alternate: baseline (even) / intervention (odd).
#: alternate-blind: baseline / intervention / blind in turn (trial k % 3); the blind control group
#: gets the same recovery at a fixed time whatever the prediction, so the report can tell what
#: the prediction adds to the shift.
MODES = ("open-loop", "predict", "recover", "alternate", "alternate-blind")


@dataclass
class TrialSpec:
    """One trial to run: its position in the batch, seed and perturbation draw, and whether the
    recovery may intervene."""

    number: int
    seed: int
    perturbation: Perturbation
    arm: str  # "open-loop", "baseline" or "intervention"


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
            arm = "open-loop"
        elif mode == "predict":
            arm = "baseline"
        elif mode == "recover":
            arm = "intervention"
        elif mode == "alternate":
            arm = "baseline" if k % 2 == 0 else "intervention"
        else:
            arm = ("baseline", "intervention", "blind")[k % 3]
        out.append(TrialSpec(k, trial_seed, pert, arm))
    return out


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
    rig_config: str | None = None
    #: Blind control group: trajectory time (s) at which the recovery is applied regardless of
    #: the prediction (the decision filter's first possible decision, 7.0 s, by default).
    blind_at_s: float = 7.0


# --------------------------------------------------------------------------- worker side

_W: dict = {}


def _worker_init(cfg: BatchConfig) -> None:
    # Workers ignore SIGINT: the parent decides what to keep when the operator presses Ctrl-C.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _W.clear()
    _W["cfg"] = cfg
    _W["rig"] = None


def _get_rig(cfg: BatchConfig):
    if _W.get("rig") is None:
        from teachtool.rig.factory import RigOptions, load_rig_config, make_rig

        opts = RigOptions(seed=0, object=ObjectSpec.parse(cfg.object_spec),
                          temperature_c=cfg.temperature_c, realtime=cfg.realtime,
                          extra=load_rig_config(cfg.rig_config))
        rig = make_rig(cfg.rig, cfg.arm, cfg.skin, options=opts)
        rig.connect()
        _W["rig"] = rig
    return _W["rig"]


def make_hook(cfg: BatchConfig, arm: str):
    """The live hook for a trial arm, or None for open loop."""
    if cfg.model_path is None or arm == "open-loop":
        return None
    if "predictor" not in _W:
        from teachtool.predict.stream import StreamingPredictor  # lazy: torch

        _W["predictor"] = StreamingPredictor(cfg.model_path)
    from teachtool.live import LiveHook
    from teachtool.predict.decision import DecisionFilter

    filt = DecisionFilter() if cfg.warmup_samples is None else \
        DecisionFilter(warmup_samples=cfg.warmup_samples)
    return LiveHook(_W["predictor"], filt, cfg.recovery, intervene=(arm == "intervention"),
                    blind_at_s=cfg.blind_at_s if arm == "blind" else None)


def run_spec(cfg: BatchConfig, spec: TrialSpec, writer=None,
             stop_event: threading.Event | None = None, on_tick=None) -> TrialData:
    """Run one trial spec on this process's rig."""
    rig = _get_rig(cfg)
    limits = getattr(rig.arm, "limits", None)
    if limits is not None:
        # A real arm only sees absolute poses, so the replay checks the shifts it adds.
        limits.check_perturbation(spec.perturbation.r_m)
        if cfg.model_path and spec.arm in ("intervention", "blind"):
            limits.check_recovery_shift(cfg.recovery.full_shift_m)
    plan: ReplayPlan = make_plan(cfg.plan_inputs, spec.perturbation)
    hook = make_hook(cfg, spec.arm)
    data = run_trial(rig, plan, seed=spec.seed, hook=hook, writer=writer, stop_event=stop_event,
                     on_tick=on_tick)
    return data


def _worker_run(spec: TrialSpec):
    cfg = _W["cfg"]
    t0 = time.perf_counter()
    data = run_spec(cfg, spec)
    return spec, data, time.perf_counter() - t0


def close_worker_rig() -> None:
    rig = _W.pop("rig", None)
    if rig is not None:
        rig.disconnect()


# --------------------------------------------------------------------------- parent side


def trial_meta(spec: TrialSpec, cfg: BatchConfig, data: TrialData | None = None) -> dict:
    """The trial.toml contents for a spec (and its result when known)."""
    meta = {
        "number_in_batch": spec.number,
        "seed": spec.seed,
        "perturbation": {"r_m": spec.perturbation.r_m, "theta_rad": spec.perturbation.theta_rad,
                         "dx_m": spec.perturbation.dx_m, "dy_m": spec.perturbation.dy_m},
        "object": cfg.object_spec,
        "mode": spec.arm,
        "rig": cfg.rig if not (cfg.arm or cfg.skin) else f"{cfg.arm}+{cfg.skin}",
    }
    if cfg.model_path:
        meta["model"] = os.path.basename(cfg.model_path)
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
    w = session.new_trial(trial_meta(spec, cfg), extra_columns=extra_columns(cfg))
    cols = extra_columns(cfg)
    for sample, extra in zip(data.samples, data.extras):
        w.append(sample, {c: extra.get(c, math.nan) for c in cols})
    w.finish(trial_meta(spec, cfg, data))
    return w.index


@dataclass
class BatchSummary:
    """Counts per outcome label, success rate, timing."""

    session: str
    n_requested: int
    n_done: int = 0
    counts: dict = field(default_factory=dict)
    by_arm: dict = field(default_factory=dict)
    trial_indices: list = field(default_factory=list)
    seconds: float = 0.0
    interrupted: bool = False

    @property
    def success_rate(self) -> float | None:
        if not self.n_done:
            return None
        s = sum(v for k, v in self.counts.items() if is_success(k))
        return s / self.n_done

    def add(self, arm: str, label: str | None) -> None:
        label = label or "unlabelled"
        self.n_done += 1
        self.counts[label] = self.counts.get(label, 0) + 1
        a = self.by_arm.setdefault(arm, {})
        a[label] = a.get(label, 0) + 1

    def to_json(self) -> dict:
        arms = {}
        for arm, c in self.by_arm.items():
            n = sum(c.values())
            s = sum(v for k, v in c.items() if is_success(k))
            arms[arm] = {"n": n, "counts": c, "success_rate": s / n if n else None}
        return {
            "session": self.session,
            "trials": self.n_done,
            "requested": self.n_requested,
            "counts": dict(sorted(self.counts.items())),
            "success_rate": self.success_rate,
            "by_arm": arms,
            "seconds_per_trial": self.seconds / self.n_done if self.n_done else None,
            "seconds": self.seconds,
            "trial_indices": self.trial_indices,
            "interrupted": self.interrupted,
        }


def run_batch(session, cfg: BatchConfig, specs: list[TrialSpec], workers: int = 1,
              progress: Callable[[int, int, dict], None] | None = None,
              stop_event: threading.Event | None = None) -> BatchSummary:
    """Run ``specs`` and write each finished trial into ``session``.

    Twin trials can run in ``workers`` processes, as fast as the physics allows; trials are
    written by this process as they finish, so an interruption (Ctrl-C or ``stop_event``) keeps
    every finished trial. A real rig runs in this process, one trial at a time, each trial's rows
    written as they are sampled."""
    summary = BatchSummary(session=session.name, n_requested=len(specs))
    t0 = time.perf_counter()
    stop_event = stop_event or threading.Event()

    def done(spec: TrialSpec, index: int, label: str | None) -> None:
        summary.add(spec.arm, label)
        summary.trial_indices.append(index)
        if progress:
            progress(summary.n_done, len(specs), {"label": label, "trial": index})

    try:
        if workers <= 1 or cfg.realtime or (cfg.rig != "twin" or cfg.arm or cfg.skin):
            _worker_init_local(cfg)
            try:
                for spec in specs:
                    if stop_event.is_set():
                        summary.interrupted = True
                        break
                    w = session.new_trial(trial_meta(spec, cfg), extra_columns=extra_columns(cfg))
                    try:
                        data = run_spec(cfg, spec, writer=w, stop_event=stop_event)
                    except StopRequested:
                        w.abort("stopped by operator")
                        summary.interrupted = True
                        break
                    except BaseException as e:
                        w.abort(f"{type(e).__name__}: {e}")
                        raise
                    w.finish(trial_meta(spec, cfg, data))
                    done(spec, w.index, data.meta.get("label"))
            finally:
                close_worker_rig()
        else:
            ctx = mp.get_context("fork" if hasattr(os, "fork") else "spawn")
            with ctx.Pool(workers, initializer=_worker_init, initargs=(cfg,)) as pool:
                try:
                    for spec, data, _dt in pool.imap(_worker_run, specs):
                        idx = write_trial(session, spec, cfg, data)
                        done(spec, idx, data.meta.get("label"))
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


def _worker_init_local(cfg: BatchConfig) -> None:
    _W.clear()
    _W["cfg"] = cfg
    _W["rig"] = None
