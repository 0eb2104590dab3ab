"""The replay batch behind the Replay screen, without Textual: ``ReplayRunner`` builds the batch's
config and specs, starts ``experiment.TrialRunner`` (the one trial loop, which checks the rig's
limits before every trial moves) on the worker thread it is given, and keeps a small
``ReplayLive`` state under a lock that the screen reads from a timer at 10-30 Hz.

The replay's own 10 Hz loop never waits for the UI: its per-sample callback only appends a few
floats under that lock, the screen redraws only when that state changed, and the garbage
collector is frozen for the batch (a full collection of the UI's heap would otherwise stall the
loop for up to a third of a second; see BENCHMARKS.md). A stop (key, SIGHUP, quit) sets an event
that the loop checks every sample: the arm stops at once, the trial in progress is kept as
"aborted", every finished trial stays.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import threading
import time
import weakref
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from teachtool.predict.decision import DEFAULT_RULE
from teachtool.ranges import BLIND_AT_DEFAULT_S

log = logging.getLogger("teachtool.tui")

#: How long a stop waits for the replay thread to finish its trial file (s).
STOP_JOIN_S = 2.5


@dataclass
class ReplaySetup:
    """What the operator chose for a batch.

    object_spec: object on the plate (spec string, e.g. ``sphere:60:34``); the template is
        adapted to it (T = R + Δ).
    perturb_mm: perturbation radius R, mm (r ~ U(0, R), θ ~ U(−π, π)).
    n_trials: trials in the batch. seed: batch seed (trial k always gets the same draw).
    model_path: predictor file (None: open loop). mode: one of ``experiment.MODES``.
    warmup_samples: samples before any decision (None: the filter's default, 70).
    decision_rule: how Z becomes a decision, "threshold" (the default), "lab" or "paper"
        (``predict.decision``; ``teachtool trials --decision-rule``).
    blind_at_s: when a blind control's recovery starts, trajectory time in s (the modes with
        blind controls; ``teachtool trials --blind-at``).
    """

    object_spec: str = "sphere:60:34"
    perturb_mm: float = 5.0
    n_trials: int = 5
    seed: int = 0
    model_path: str | None = None
    mode: str = "open-loop"
    warmup_samples: int | None = None
    recovery: object | None = None  # teachtool.recovery.RecoveryConfig; None: its defaults
    decision_rule: str = DEFAULT_RULE
    blind_at_s: float = BLIND_AT_DEFAULT_S

    def validate(self, limits=None) -> None:
        """Refuse a setup that cannot run: the perturbation radius is checked against
        ``limits`` (the rig's ``SafetyLimits``; default: the defaults every rig starts from)."""
        from teachtool import ranges
        from teachtool.errors import UserError
        from teachtool.experiment import MODES
        from teachtool.rig.safety import DEFAULT_LIMITS
        from teachtool.types import ObjectSpec

        ObjectSpec.parse(self.object_spec)
        if self.mode not in MODES:
            raise UserError(f"unknown mode {self.mode!r}")
        if self.mode != "open-loop" and not self.model_path:
            raise UserError(f"mode {self.mode!r} needs a model: press m to pick one")
        # The same documented ranges as the CLI's options (teachtool.ranges), then the rig's
        # own perturbation limit.
        self.n_trials = ranges.N_TRIALS.check(self.n_trials, "number of trials")
        self.seed = ranges.SEED.check(self.seed, "batch seed")
        r = self.perturb_mm = ranges.PERTURB_MM.check(self.perturb_mm, "perturbation radius")
        if self.warmup_samples is not None:
            self.warmup_samples = ranges.WARMUP_SAMPLES.check(self.warmup_samples,
                                                              "warm-up samples")
        from teachtool.predict.decision import RULES

        if self.decision_rule not in RULES:
            raise UserError(f"decision rule: expected one of {', '.join(RULES)} "
                            f"(got {self.decision_rule!r})")
        self.blind_at_s = ranges.BLIND_AT_S.check(self.blind_at_s, "blind control's time")
        (limits or DEFAULT_LIMITS).check_perturbation(r / 1000.0)
        if self.mode in ("recover", "alternate", "alternate-blind", "blind") \
                and self.recovery is not None:
            self.recovery.validate()


@dataclass
class TrialLine:
    """A finished (or stopped) trial as the screen lists it."""

    number: int
    index: int
    group: str
    r_mm: float
    theta_deg: float
    status: str = "done"  # done | aborted
    decision: int = -1  # 1 failure, 0 success, -1 none
    decision_t_s: float | None = None
    recovered: bool = False
    label: str | None = None
    samples: int = 0


@dataclass
class ReplayLive:
    """What the screen shows, copied out under the runner's lock."""

    status: str = "idle"  # idle | starting | running | stopping | done | stopped | failed
    trial_k: int = 0  # 1-based trial in the batch
    n_trials: int = 0
    number: int = 0  # trial number (seed index) of the current trial
    group: str = ""
    r_mm: float = 0.0
    theta_deg: float = 0.0
    sample: int = -1
    n_samples: int = 0
    t_s: float = 0.0
    keypoint: int = 0
    n_keypoints: int = 0
    keypoint_class: str = ""
    z: list = field(default_factory=list)
    zf: list = field(default_factory=list)
    decision_sample: int | None = None
    decision_value: int | None = None
    decision_t_s: float | None = None
    recovery_sample: int | None = None
    warmup: int | None = None
    finished: list = field(default_factory=list)  # TrialLine
    error: str | None = None
    rig_kind: str = ""
    stop_reason: str | None = None
    #: Said once on the screen when the batch starts: the model was trained on another plan
    #: (``predict.card.untrained_plan_warning``).
    warning: str | None = None


def group_rates(lines: list[TrialLine]) -> dict[str, dict]:
    """Running success rate per group over finished, labelled trials:
    {group: {n, s, unlabelled}}."""
    from teachtool.types import is_success

    out: dict[str, dict] = {}
    for ln in lines:
        if ln.status != "done":
            continue
        a = out.setdefault(ln.group, {"n": 0, "s": 0, "unlabelled": 0})
        if ln.label:
            a["n"] += 1
            a["s"] += int(is_success(ln.label))
        else:
            a["unlabelled"] += 1
    return out


_RUNNERS: "weakref.WeakSet[ReplayRunner]" = weakref.WeakSet()


class ReplayRunner:
    """One batch of trials on one rig, run by ``run()`` on a worker thread.

    ``session``: a ``teachtool.session.Session`` with a template. ``rig_factory(object_spec)``
    builds an unconnected rig (connected and disconnected here); or ``borrowed_rig``, an already
    connected rig owned by someone else (the Teach screen's real arm), which is stopped but not
    disconnected at the end. ``rig_spec`` names the rig for trial metadata.

    The batch is recorded like one of ``teachtool trials`` (``batches.recorded``: the options
    in SESSION/batches/<id>.toml, the id in each trial.toml), so a stopped or interrupted one is
    continued by ``teachtool trials SESSION --resume`` with the same draws."""

    #: Default of ``freeze_gc`` (the benchmark turns it off to show what it buys).
    FREEZE_GC = True

    def __init__(self, session, setup: ReplaySetup, rig_factory: Callable[[str], object] | None,
                 borrowed_rig=None, rig_spec: str = "twin", plan_inputs: dict | None = None,
                 hook_factory: Callable | None = None, freeze_gc: bool | None = None,
                 rig_record: dict | None = None) -> None:
        self.session = session
        self.setup = setup
        self._factory = rig_factory
        self._borrowed = borrowed_rig
        self._rig_spec = rig_spec
        self._plan_inputs = plan_inputs
        #: The rig part of the batch record (``UiSettings.batch_rig_options``: rig, arm, skin,
        #: temperature_c, realtime, rig_config); None: ``{"rig": rig_spec}``.
        self._rig_record = rig_record
        #: The batch record's id (``teachtool.batches``) once the batch has started.
        self.batch_id: int | None = None
        #: ``hook_factory(cfg, group)`` -> live hook or None; default ``TrialRunner.make_hook``
        #: (the model file through ``StreamingPredictor``). Tests pass a scripted predictor.
        self._hook_factory = hook_factory
        #: Freeze the garbage collector's view of the heap for the batch (see ``run``).
        self.freeze_gc = self.FREEZE_GC if freeze_gc is None else bool(freeze_gc)
        self._lock = threading.Lock()
        self._state = ReplayLive(n_trials=int(setup.n_trials))
        #: Bumped on every change of the live state, so a reader can tell nothing changed.
        self.version = 0
        self.stop_event = threading.Event()
        self._done = threading.Event()
        self._plan = None
        self._kp_classes: list[str] = []
        #: (trial k, sample i, perf_counter() at its callback, its planned time s) for the last
        #: samples: what the loop's tick jitter is measured from (bounded, a few MB at most).
        self.ticks: deque[tuple[int, int, float, float]] = deque(maxlen=50_000)
        self.summary: dict | None = None
        _RUNNERS.add(self)

    # --- reading ---------------------------------------------------------------------------

    @contextlib.contextmanager
    def _changing(self):
        """The lock, for a write: readers see ``version`` move."""
        with self._lock:
            self.version += 1
            yield

    def live(self) -> ReplayLive:
        with self._lock:
            st = self._state
            return ReplayLive(**{**st.__dict__, "z": list(st.z), "zf": list(st.zf),
                                 "finished": list(st.finished)})

    @property
    def running(self) -> bool:
        return not self._done.is_set() and self._state.status in ("starting", "running",
                                                                  "stopping")

    def stop(self, reason: str = "operator") -> None:
        """Ask the loop to stop now (the arm stops at the next sample, ≤ one sample period)."""
        with self._changing():
            if self._state.stop_reason is None:
                self._state.stop_reason = reason
            if self._state.status in ("starting", "running"):
                self._state.status = "stopping"
        self.stop_event.set()

    def join(self, timeout: float | None = None) -> bool:
        return self._done.wait(timeout)

    # --- the loop (worker thread) ------------------------------------------------------------

    def run(self) -> dict:
        """Run the batch through ``experiment.TrialRunner`` (the one trial loop, which checks
        the rig's limits before every trial moves); returns the summary dict. Never raises: an
        error (a refused limit included) ends the batch and is kept in ``live().error`` and the
        summary."""
        from teachtool import batches
        from teachtool.experiment import BatchConfig, TrialEvents, TrialRunner, batch_specs
        from teachtool.recovery import RecoveryConfig
        from teachtool.replay import plan_inputs_from_session
        from teachtool.types import ObjectSpec

        st = self.setup
        with self._changing():
            self._state.status = "starting"
        runner = None
        err = None
        frozen = False
        try:
            from teachtool.files import check_writable

            # a full or read-only disk is said before the first trial moves the arm
            check_writable(self.session.path, "session folder")
            pi = self._plan_inputs
            if pi is None:
                # A registered real recording is replayed in the twin's world on the twin only.
                on_twin = str(self._rig_spec or "twin").partition(":")[0].lower() == "twin"
                pi = plan_inputs_from_session(self.session, ObjectSpec.parse(st.object_spec),
                                              on_twin=on_twin)
            self._kp_classes = [kp.class_name for kp in pi["template"].keypoints]
            # Open loop runs no model (as on the command line: no --predict), whatever model
            # was picked before the mode was changed.
            cfg = BatchConfig(plan_inputs=pi, rig=self._rig_spec, object_spec=st.object_spec,
                              model_path=st.model_path if st.mode != "open-loop" else None,
                              recovery=st.recovery or RecoveryConfig(),
                              warmup_samples=st.warmup_samples,
                              decision_rule=st.decision_rule, blind_at_s=st.blind_at_s)
            # The batch starts after the session's trials, so that its draws are new ones.
            options = self.batch_options(first_number=len(self.session.trial_indices()),
                                         adapted=bool(pi.get("adapted", True)),
                                         blind_at_s=cfg.blind_at_s)
            specs = batch_specs(options)
            borrowed = self._borrowed
            if borrowed is not None and borrowed.arm.free_drive_active:
                borrowed.arm.stop_free_drive()
            runner = TrialRunner(
                cfg, rig=borrowed, hook_factory=self._hook_factory,
                rig_factory=None if self._factory is None else
                (lambda: self._factory(st.object_spec)))
            st.validate(runner.limits())
            runner.preload()  # the model (torch) loads now, before anything moves
            if self.stop_event.is_set():
                raise _Stopped()
            if self.freeze_gc:
                # A full garbage collection of the UI's heap (Textual, torch) holds the GIL for
                # 100-350 ms and stalls this loop; collect once now and freeze what exists, so
                # the collections during the batch only scan what the batch allocates.
                gc.collect()
                gc.freeze()
                frozen = True
            # Every trial against the limits before the batch is recorded (as the CLI does): a
            # refused batch leaves no record. runner.run checks again before each trial moves.
            lim = runner.limits()
            for spec in specs:
                runner.check(spec, limits=lim)
            with self._changing():
                self._state.rig_kind = str(getattr(runner.built_rig, "kind", self._rig_spec))
                if self._state.status == "starting":
                    self._state.status = "running"
            from teachtool.replay import plan_fingerprint

            plan_sha1 = plan_fingerprint(pi)
            if cfg.model_path:
                from teachtool.predict.card import untrained_plan_warning

                w = untrained_plan_warning(cfg.model_path, plan_sha1)
                if w:
                    log.warning("replay: %s", w)
                    with self._changing():
                        self._state.warning = w
            with batches.recorded(self.session, options, plan_sha1=plan_sha1) as bid:
                cfg.batch = self.batch_id = bid
                runner.run(self.session, specs, stop_event=self.stop_event, events=TrialEvents(
                    trial_started=self._trial_started, tick=self._on_tick,
                    trial_ended=self._trial_ended,
                    stop_note=lambda: f"stopped: {self._state.stop_reason or 'operator'}"))
        except _Stopped:
            pass
        except Exception as e:  # shown on the screen; the thread must end cleanly either way
            if _is_operator_error(e):
                log.warning("replay refused: %s", e)
            else:
                log.exception("replay failed")
            err = str(e) or type(e).__name__
        finally:
            err = self._release(runner, err)
            if frozen:
                gc.unfreeze()
        return self._finish(err)

    def batch_options(self, first_number: int = 0, adapted: bool = True,
                      blind_at_s: float = BLIND_AT_DEFAULT_S) -> dict:
        """The batch's record (``teachtool.batches.RECORDED_OPTIONS``, the names of the
        ``teachtool trials`` options), from the setup and the rig: what ``--resume`` needs to
        run the rest of the batch with the same draws."""
        from teachtool import batches

        st = self.setup
        opts = {"n": int(st.n_trials), "seed": int(st.seed), "perturb_mm": float(st.perturb_mm),
                **batches.mode_options(st.mode, st.model_path),
                "blind_at": float(blind_at_s), "warmup": st.warmup_samples,
                "decision_rule": st.decision_rule,
                "object": str(st.object_spec), "no_adapt": not adapted,
                "first_number": int(first_number)}
        if st.recovery is not None:
            opts["recover_step_mm"] = [float(v) * 1000.0 for v in st.recovery.step_m]
            opts["recover_steps"] = int(st.recovery.steps)
            opts["recover_ramp_out_s"] = float(st.recovery.ramp_out_s)
            if st.recovery.latest_decision_s is not None:
                opts["recover_latest_s"] = float(st.recovery.latest_decision_s)
        opts.update(self._rig_record if self._rig_record is not None
                    else {"rig": self._rig_spec})
        return opts

    def _trial_started(self, k: int, spec, plan, hook, writer) -> None:
        warm = None
        if hook is not None:
            warm = getattr(getattr(hook.filter, "config", None), "warmup_samples", None)
            warm = self.setup.warmup_samples if self.setup.warmup_samples is not None else warm
        with self._changing():
            s = self._state
            s.trial_k, s.number, s.group = k, spec.number, spec.group
            s.r_mm = spec.perturbation.r_m * 1000.0
            s.theta_deg = math.degrees(spec.perturbation.theta_rad)
            s.sample, s.n_samples, s.t_s = -1, len(plan), 0.0
            s.keypoint, s.n_keypoints = 0, len(plan.keypoint_samples)
            s.keypoint_class = self._kp_classes[0] if self._kp_classes else ""
            s.z, s.zf = [], []
            s.decision_sample = s.decision_value = s.decision_t_s = s.recovery_sample = None
            s.warmup = warm
        self._plan = plan

    def _trial_ended(self, k: int, spec, writer, data, status: str) -> None:
        line = TrialLine(spec.number, writer.index, spec.group, spec.perturbation.r_m * 1000.0,
                         math.degrees(spec.perturbation.theta_rad), status=status)
        if data is None:
            line.samples = writer.rows
        else:
            d = data.meta.get("decision") or {}
            line.decision = int(d.get("value", -1))
            line.decision_t_s = d.get("t_s")
            line.recovered = bool((data.meta.get("recovery") or {}).get("fired", False))
            line.label = data.meta.get("label")
            line.samples = len(data.samples)
        with self._changing():
            self._state.finished.append(line)

    def _on_tick(self, i: int, sample, extra: dict) -> None:
        """Called by ``run_trial`` after every sample, on the replay thread: a few appends under
        the lock, nothing that can wait on the UI."""
        self.ticks.append((self._state.trial_k, i, time.perf_counter(), float(sample.t_s)))
        plan = self._plan
        kp = plan.keypoint_at(i) if plan is not None else 0
        with self._changing():
            s = self._state
            s.sample, s.t_s = i, float(sample.t_s)
            s.keypoint = max(kp, 0)
            if 0 <= kp < len(self._kp_classes):
                s.keypoint_class = self._kp_classes[kp]
            s.z.append(float(extra.get("pred_z", extra.get("z", math.nan))))
            s.zf.append(float(extra.get("pred_zf", extra.get("zf", math.nan))))
            dec = extra.get("decision", -1.0)
            if s.decision_sample is None and dec is not None and dec >= 0:
                s.decision_sample, s.decision_value = i, int(dec)
                s.decision_t_s = float(sample.t_s)
            if s.recovery_sample is None and (abs(extra.get("shift_x", 0.0)) > 1e-9
                                              or abs(extra.get("shift_y", 0.0)) > 1e-9):
                s.recovery_sample = i

    def _release(self, runner, err: str | None) -> str | None:
        """Stop the arm; disconnect the rig if this batch built it."""
        if runner is None:
            return err
        try:
            runner.close()
        except Exception as e:  # noqa: BLE001 - reported with the batch's result
            log.warning("replay: releasing the rig: %s", e)
            err = err or f"disconnect: {e}"
        return err

    def _finish(self, err: str | None) -> dict:
        with self._changing():
            s = self._state
            s.error = err
            stopped = self.stop_event.is_set()
            s.status = "failed" if err else ("stopped" if stopped else "done")
            lines = list(s.finished)
            reason = s.stop_reason
        done = [ln for ln in lines if ln.status == "done"]
        counts: dict[str, int] = {}
        for ln in done:
            counts[ln.label or "unlabelled"] = counts.get(ln.label or "unlabelled", 0) + 1
        self.summary = {
            "session": getattr(self.session, "name", ""),
            "requested": int(self.setup.n_trials),
            "done": len(done),
            "aborted": sum(1 for ln in lines if ln.status != "done"),
            "counts": dict(sorted(counts.items())),
            "trial_indices": [ln.index for ln in done],
            "stopped": stopped,
            "stop_reason": reason,
            "error": err,
        }
        self._done.set()
        return self.summary


class _Stopped(Exception):
    """Internal: the batch ended because a stop was asked for."""


def _is_operator_error(e: BaseException) -> bool:
    """A refused limit or a bad setting: the operator's to fix, no traceback needed."""
    from teachtool.errors import UserError
    from teachtool.rig.base import RigError

    return isinstance(e, (UserError, RigError))


def stop_all_replays(reason: str = "quit", timeout: float = STOP_JOIN_S) -> int:
    """Stop every running replay and wait (up to ``timeout`` s in all; 0: do not wait) for their
    trial files to be closed. Returns how many were running. Safe from the event loop or a
    signal handler."""
    running = [r for r in list(_RUNNERS) if r.running]
    for r in running:
        r.stop(reason)
    if timeout <= 0:
        return len(running)
    deadline = time.monotonic() + timeout
    for r in running:
        r.join(max(0.0, deadline - time.monotonic()))
    return len(running)


def stop_background_work(reason: str = "quit") -> dict:
    """Everything the experiment screens run in the background, stopped: replays (arm stopped,
    finished trials kept) and training (cancelled). For the app's shutdown path (quit, SIGHUP,
    SIGTERM)."""
    import sys

    train = sys.modules.get("teachtool.tui.train_job")  # never trained: nothing to cancel
    return {"replays_stopped": stop_all_replays(reason),
            "trainings_cancelled": train.cancel_all_training() if train is not None else 0}
