"""The Replay screen: run perturbed replays of the session's template on the rig, with the
predictor live, and watch each trial's prediction against the decision bands.

Two halves:

* ``ReplayRunner`` (no Textual): the batch loop, run in a thread worker. It plans each trial,
  writes every sample to the session as it is taken (``TrialWriter``), and keeps a small
  ``ReplayLive`` state under a lock that the screen reads from a timer at 10-30 Hz. The replay's
  own 10 Hz loop (``replay.run_trial``) never waits for the UI: its per-sample callback only
  appends a few floats under that lock, the screen redraws only when that state changed, and
  the garbage collector is frozen for the batch (a full collection of the UI's heap would
  otherwise stall the loop for up to a third of a second; see BENCHMARKS.md). A stop (key, SIGHUP, quit) sets an event that
  ``run_trial`` checks every sample: the arm stops at once, the trial in progress is kept as
  "aborted", every finished trial stays.
* ``ReplayScreen``: settings (object, perturbation radius, trials, seed, model, mode), a
  confirmation before the first motion of a real rig, the live trace and counters, the running
  success rate per arm, and the stop key, always shown.

``register_part2(app_cls)`` hooks the four part-2 screens (Replay, Label, Train, Results) into
the app: modes, tab strip, keys; ``stop_background_work(reason)`` stops replays and training
(called from the app's shutdown path, SIGHUP included).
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
from pathlib import Path
from typing import Callable

import numpy as np
from rich.text import Text
from textual.binding import Binding
from textual.message import Message
from textual.widgets import Static

from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.dialogs import AskDialog, ChoiceDialog, FormDialog
from teachtool.tui.widgets_live import ZPlot

log = logging.getLogger("teachtool.tui")

#: How long a stop waits for the replay thread to finish its trial file (s).
STOP_JOIN_S = 2.5

MODE_TEXT = {
    "open-loop": "open loop (no predictor)",
    "predict": "predict only (baseline: never intervenes)",
    "recover": "predict and recover (intervention)",
    "alternate": "alternate baseline / intervention",
}


# =========================================================================== runner (no Textual)


@dataclass
class ReplaySetup:
    """What the operator chose for a batch.

    object_spec: object on the plate (spec string, e.g. ``sphere:60:34``); the template is
        adapted to it (T = R + Δ).
    perturb_mm: perturbation radius R, mm (r ~ U(0, R), θ ~ U(−π, π)).
    n_trials: trials in the batch. seed: batch seed (trial k always gets the same draw).
    model_path: predictor file (None: open loop). mode: one of ``experiment.MODES``.
    warmup_samples: samples before any decision (None: the filter's default, 70).
    """

    object_spec: str = "sphere:60:34"
    perturb_mm: float = 5.0
    n_trials: int = 5
    seed: int = 0
    model_path: str | None = None
    mode: str = "open-loop"
    warmup_samples: int | None = None
    recovery: object | None = None  # teachtool.recovery.RecoveryConfig; None: its defaults

    def validate(self, limits=None) -> None:
        """Refuse a setup that cannot run: the perturbation radius is checked against
        ``limits`` (the rig's ``SafetyLimits``; default: the defaults every rig starts from)."""
        from teachtool.errors import UserError
        from teachtool.experiment import MODES
        from teachtool.rig.safety import DEFAULT_LIMITS
        from teachtool.types import ObjectSpec

        ObjectSpec.parse(self.object_spec)
        if self.mode not in MODES:
            raise UserError(f"unknown mode {self.mode!r}")
        if self.mode != "open-loop" and not self.model_path:
            raise UserError(f"mode {self.mode!r} needs a model: press m to pick one")
        if not 1 <= int(self.n_trials) <= 10000:
            raise UserError("number of trials must be 1..10000")
        r = float(self.perturb_mm)
        if not r >= 0:
            raise UserError("perturbation radius must be 0 mm or more")
        (limits or DEFAULT_LIMITS).check_perturbation(r / 1000.0)
        if self.mode in ("recover", "alternate") and self.recovery is not None:
            self.recovery.validate()


@dataclass
class TrialLine:
    """A finished (or stopped) trial as the screen lists it."""

    number: int
    index: int
    arm: str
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
    arm: str = ""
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


def arm_rates(lines: list[TrialLine]) -> dict[str, dict]:
    """Running success rate per arm over finished, labelled trials: {arm: {n, s, unlabelled}}."""
    from teachtool.types import is_success

    out: dict[str, dict] = {}
    for ln in lines:
        if ln.status != "done":
            continue
        a = out.setdefault(ln.arm, {"n": 0, "s": 0, "unlabelled": 0})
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
    disconnected at the end. ``rig_spec`` names the rig for trial metadata."""

    #: Default of ``freeze_gc`` (the benchmark turns it off to show what it buys).
    FREEZE_GC = True

    def __init__(self, session, setup: ReplaySetup, rig_factory: Callable[[str], object] | None,
                 borrowed_rig=None, rig_spec: str = "twin", plan_inputs: dict | None = None,
                 hook_factory: Callable | None = None, freeze_gc: bool | None = None) -> None:
        self.session = session
        self.setup = setup
        self._factory = rig_factory
        self._borrowed = borrowed_rig
        self._rig_spec = rig_spec
        self._plan_inputs = plan_inputs
        #: ``hook_factory(cfg, arm)`` -> live hook or None; default ``experiment.make_hook``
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
        from teachtool.experiment import BatchConfig, TrialEvents, TrialRunner, trial_specs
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
            pi = self._plan_inputs
            if pi is None:
                pi = plan_inputs_from_session(self.session, ObjectSpec.parse(st.object_spec))
            self._kp_classes = [kp.class_name for kp in pi["template"].keypoints]
            cfg = BatchConfig(plan_inputs=pi, rig=self._rig_spec, object_spec=st.object_spec,
                              model_path=st.model_path,
                              recovery=st.recovery or RecoveryConfig(),
                              warmup_samples=st.warmup_samples)
            first = len(self.session.trial_indices())
            specs = trial_specs(int(st.n_trials), int(st.seed), float(st.perturb_mm) / 1000.0,
                                st.mode, first_number=first)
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
            with self._changing():
                self._state.rig_kind = str(getattr(runner.built_rig, "kind", self._rig_spec))
                if self._state.status == "starting":
                    self._state.status = "running"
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

    def _trial_started(self, k: int, spec, plan, hook, writer) -> None:
        warm = None
        if hook is not None:
            warm = getattr(getattr(hook.filter, "config", None), "warmup_samples", None)
            warm = self.setup.warmup_samples if self.setup.warmup_samples is not None else warm
        with self._changing():
            s = self._state
            s.trial_k, s.number, s.arm = k, spec.number, spec.arm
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
        line = TrialLine(spec.number, writer.index, spec.arm, spec.perturbation.r_m * 1000.0,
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


def trace_columns(extra: dict) -> tuple[list, list]:
    """(Z, Zf) of a trial read back, whichever name the file gives them."""
    def col(*names):
        for n in names:
            if n in extra:
                return [float(v) for v in extra[n]]
        return []

    return col("pred_z", "z_pred", "z"), col("pred_zf", "zf_pred", "zf")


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
    """Everything part 2 runs in the background, stopped: replays (arm stopped, finished trials
    kept) and training (cancelled). For the app's shutdown path (quit, SIGHUP, SIGTERM)."""
    import sys

    train = sys.modules.get("teachtool.tui.screen_train")  # never trained: nothing to cancel
    return {"replays_stopped": stop_all_replays(reason),
            "trainings_cancelled": train.cancel_all_training() if train is not None else 0}


# =========================================================================== rig and models


def default_replay_rig_factory(settings) -> Callable[[str], object]:
    """Builds the settings' rig with the chosen object on the plate (the twin places it; a real
    rig ignores it)."""

    def build(object_spec: str):
        return settings.build_rig(object_spec)

    return build


def models_folder(settings) -> Path:
    from teachtool.config import models_dir

    return Path(getattr(settings, "models_dir", None) or models_dir())


def list_models(folder: Path) -> list[tuple[str, str]]:
    """(path, label) for every ``*.pt`` in ``folder``, with the held-out accuracy from its card
    when there is one (cards are read without torch)."""
    out = []
    if not folder.is_dir():
        return out
    for p in sorted(folder.glob("*.pt")):
        lab = p.stem
        try:
            from teachtool.predict.card import read_card

            card = read_card(p) or {}
            tr = card.get("training", {})
            acc = (card.get("held_out") or {}).get("accuracy") or []
            bits = []
            if tr.get("n_train"):
                bits.append(f"{tr['n_train']} trials")
            if acc and isinstance(acc[-1], float) and math.isfinite(acc[-1]):
                bits.append(f"held-out acc {100 * acc[-1]:.0f} %")
            if bits:
                lab += "  (" + ", ".join(bits) + ")"
        except Exception:  # noqa: BLE001 - a bad card must not hide the model
            lab += "  (no readable card)"
        out.append((str(p), lab))
    return out


def is_real_rig(kind: str) -> bool:
    """True unless every half of the rig is the twin (motion of a real arm needs a yes)."""
    return any(part.split(":")[0].strip() != "twin" for part in str(kind).split("+"))


# =========================================================================== screen


class ReplayFinished(Message):
    """A batch ended (done, stopped or failed); ``summary`` is ``ReplayRunner.summary``."""

    def __init__(self, summary: dict) -> None:
        self.summary = summary
        super().__init__()


def status_text(live: ReplayLive) -> Text:
    """The status line: state badge, trial counter, arm, sample, time, keypoint."""
    t = Text(no_wrap=True, overflow="ellipsis")
    badge = {
        "idle": (" ready ", "bold black on grey70"),
        "starting": (" starting… ", "bold black on yellow"),
        "running": (" ▶ RUNNING ", "bold black on green"),
        "stopping": (" ■ stopping… ", "bold white on red"),
        "done": (" done ", "bold black on cyan"),
        "stopped": (" ■ stopped ", "bold white on red"),
        "failed": (" failed ", "bold white on red"),
    }.get(live.status, (live.status, ""))
    t.append(badge[0], style=badge[1])
    if live.trial_k:
        t.append(f"  trial {live.trial_k}/{live.n_trials}", style="bold")
        t.append(f" {live.arm}")
        if live.sample >= 0:
            t.append(f"  {live.sample + 1}/{live.n_samples} {live.t_s:.1f} s")
            kc = f" {live.keypoint_class}" if live.keypoint_class else ""
            t.append(f"  kp {live.keypoint + 1}/{live.n_keypoints}{kc}")
    return t


def prediction_text(live: ReplayLive) -> Text:
    """The trial's perturbation, Z, Zf, the decision (when and which), whether recovery
    fired."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if not live.trial_k:
        return t
    t.append(f"r {live.r_mm:.1f} mm {live.theta_deg:+.0f}°  ", style="dim")
    z = live.z[-1] if live.z else math.nan
    zf = live.zf[-1] if live.zf else math.nan
    if math.isnan(z) and math.isnan(zf):
        t.append("no predictor (open loop)" if live.arm == "open-loop" else "Z —", style="dim")
    else:
        t.append(f"Z {z:+.2f}  Zf {zf:+.2f}", style="bold")
        if live.warmup is not None and 0 <= live.sample < live.warmup:
            t.append(f"  warm-up to sample {live.warmup}", style="dim")
    if live.decision_sample is not None:
        fail = live.decision_value == 1
        t.append("  decided ")
        t.append("FAILURE" if fail else "SUCCESS", style="bold red" if fail else "bold green")
        t.append(f" at {live.decision_t_s:.1f} s")
    elif live.arm != "open-loop":
        t.append("  undecided", style="dim")
    if live.recovery_sample is not None:
        t.append("  recovery FIRED", style="bold black on yellow")
    elif live.arm == "intervention":
        t.append("  recovery armed", style="dim")
    return t


def rates_text(lines: list[TrialLine]) -> Text:
    """Running success rate per arm (labelled trials)."""
    t = Text(no_wrap=True, overflow="ellipsis")
    rates = arm_rates(lines)
    if not rates:
        t.append("success rate per arm: — (no finished trial yet)", style="dim")
        return t
    for arm in ("open-loop", "baseline", "intervention"):
        if arm not in rates:
            continue
        a = rates[arm]
        t.append(f"{arm} ", style="bold")
        if a["n"]:
            t.append(f"{a['s']}/{a['n']} = {100 * a['s'] / a['n']:.0f} %")
        else:
            t.append("—")
        if a["unlabelled"]:
            t.append(f" ({a['unlabelled']} to label)", style="yellow")
        t.append("   ")
    return t


def trial_line_text(ln: TrialLine) -> Text:
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(f"#{ln.index:<4}", style="bold")
    t.append(f"{ln.arm:<13}r {ln.r_mm:3.1f} mm θ {ln.theta_deg:+4.0f}°  ")
    if ln.status != "done":
        t.append(f"aborted after {ln.samples} samples (kept)", style="yellow")
        return t
    if ln.decision >= 0:
        t.append("pred F" if ln.decision == 1 else "pred S",
                 style="red" if ln.decision == 1 else "green")
        t.append(f" {ln.decision_t_s:4.1f} s" if ln.decision_t_s is not None else "")
    elif ln.arm != "open-loop":
        t.append("undecided", style="dim")
    if ln.recovered:
        t.append("  recovered", style="yellow")
    t.append("  → ")
    if ln.label:
        t.append(ln.label, style="bold green" if ln.label.upper().startswith("S") else "bold red")
    else:
        t.append("to label", style="yellow")
    return t


class ReplayScreen(TeachtoolScreen):
    MODE = "replay"
    HELP_INTRO = ("e sets object, radius, trials and seed; m picks the model, o the mode; g "
                  "starts. s, esc or space stops the arm at once (finished trials are kept).")

    DEFAULT_CSS = """
    ReplayScreen #replay-setup { height: 2; padding: 0 1; }
    ReplayScreen #replay-status { height: 1; padding: 0 1; }
    ReplayScreen #replay-pred { height: 1; padding: 0 1; }
    ReplayScreen #replay-plot { height: 1fr; min-height: 6; max-height: 14; padding: 0 1; }
    ReplayScreen #replay-rates { height: 1; padding: 0 1; }
    ReplayScreen #replay-log { height: 1fr; min-height: 2; padding: 0 1; }
    ReplayScreen #replay-stopbar { height: 1; padding: 0 1; }
    """

    BINDINGS = [
        Binding("s,escape,space", "stop", "STOP", priority=True),
        Binding("g,enter", "start", "Go"),
        Binding("e", "edit", "Settings"),
        Binding("m", "model", "Model"),
        Binding("o", "mode", "Mode"),
        Binding("l", "to_label", "Label them", show=False),
    ]

    def __init__(self, settings=None, session=None, rig_factory: Callable[[str], object] | None
                 = None, models_dir: Path | None = None) -> None:
        super().__init__()
        self._settings = settings
        self._session = session
        self._rig_factory = rig_factory
        self._models_dir = models_dir
        self.runner: ReplayRunner | None = None
        self.setup: ReplaySetup | None = None
        self._timer = None
        self._tpl_info = ""
        self._drawn = None

    # --- context -----------------------------------------------------------------------------

    @property
    def settings(self):
        return self._settings or self.app.settings

    @property
    def session(self):
        return self._session or getattr(self.app, "session", None)

    def session_changed(self, session) -> None:
        if self.runner is None or not self.runner.running:
            self.setup = None  # new session: its object becomes the default

    def _ensure_setup(self) -> ReplaySetup:
        if self.setup is None:
            sess = self.session
            obj = (sess.meta.get("object") if sess is not None else None) or \
                self.settings.object.spec
            self.setup = ReplaySetup(object_spec=str(obj), seed=int(self.settings.seed))
        return self.setup

    def _template_info(self) -> str:
        sess = self.session
        if sess is None:
            return "no session: open one on Sessions (1)"
        tpl = sess.load_template()
        if not tpl or not tpl.get("keypoints"):
            return f"{sess.name}: no template yet — author it on the Author screen (3)"
        kps = tpl["keypoints"]
        tagged = sum(1 for k in kps if k.get("class"))
        return f"{sess.name}: template {len(kps)} keypoints ({tagged} tagged)"

    # --- layout ------------------------------------------------------------------------------

    def compose(self):
        yield from self.compose_tabs()
        yield Static("", id="replay-setup")
        yield Static("", id="replay-status")
        yield Static("", id="replay-pred")
        yield ZPlot(id="replay-plot")
        yield Static("", id="replay-rates")
        yield Static("", id="replay-log")
        yield Static("", id="replay-stopbar")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        hz = min(30.0, max(10.0, float(getattr(self.settings, "poll_hz", 20.0))))
        self._timer = self.set_interval(1.0 / hz, self.poll)
        self._refresh_setup()
        self.poll()

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self._refresh_setup()
        self.poll(force=True)

    def on_unmount(self) -> None:
        if self.runner is not None and self.runner.running:
            self.runner.stop("screen closed")
            self.runner.join(STOP_JOIN_S)

    def _refresh_setup(self) -> None:
        st = self._ensure_setup()
        with self.guard("reading the template"):
            self._tpl_info = self._template_info()
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(self._tpl_info + "\n", style="bold")
        model = Path(st.model_path).stem if st.model_path else "none"
        t.append(f"{st.object_spec} · R {st.perturb_mm:g} mm · {st.n_trials} trials · seed "
                 f"{st.seed} · model {model} · {st.mode} · {self._rig_label()}")
        self.query_one("#replay-setup", Static).update(t)

    def _rig_label(self) -> str:
        ctl = getattr(self.app, "rigctl", None)
        if ctl is not None and ctl.connected and is_real_rig(getattr(ctl.rig, "kind", "twin")):
            return str(ctl.rig.kind)
        return self.settings.rig_label

    # --- live refresh (timer) -----------------------------------------------------------------

    def poll(self, force: bool = False) -> None:
        runner = self.runner
        if runner is not None and not force:
            # Between samples nothing changed: skip the redraw (the replay ticks at 10 Hz, the
            # poll may run at up to 30 Hz; every redraw costs the replay's thread CPU time).
            key = (runner.version, self.size)
            if key == self._drawn:
                return
            self._drawn = key
        live = runner.live() if runner is not None else ReplayLive()
        self.query_one("#replay-status", Static).update(status_text(live))
        self.query_one("#replay-pred", Static).update(prediction_text(live))
        self.query_one(ZPlot).show(live.z, live.zf, n_expected=live.n_samples or None,
                                   decision_sample=live.decision_sample,
                                   decision_value=live.decision_value,
                                   recovery_sample=live.recovery_sample,
                                   warmup_samples=live.warmup)
        self.query_one("#replay-rates", Static).update(rates_text(live.finished))
        log_box = self.query_one("#replay-log", Static)
        rows = max(1, log_box.size.height or 3)
        lines = live.finished[-rows:]
        if lines:
            out = Text(no_wrap=True)
            for k, ln in enumerate(lines):
                out.append_text(trial_line_text(ln))
                if k < len(lines) - 1:
                    out.append("\n")
            log_box.update(out)
        elif live.error:
            log_box.update(Text(live.error, style="bold red"))
        else:
            log_box.update(Text(self._idle_hint(), style="dim"))
        if live.error and lines:
            self.query_one("#replay-rates", Static).update(Text(live.error, style="bold red"))
        bar = Text(no_wrap=True, overflow="ellipsis")
        if self.runner is not None and self.runner.running:
            bar.append(" ■ STOP: s / esc / space ", style="bold white on red")
            bar.append("  halts the arm at once; finished trials are kept")
        else:
            bar.append(" ■ STOP: s / esc / space ", style="bold red")
            bar.append("  g: go   e: settings   m: model   o: mode", style="dim")
        self.query_one("#replay-stopbar", Static).update(bar)

    def _idle_hint(self) -> str:
        st = self._ensure_setup()
        if st.mode != "open-loop" and not st.model_path:
            return f"mode {st.mode} needs a model: press m"
        return "g: run the batch. Each trial is saved as it runs; labels go on Label (5)."

    # --- actions ------------------------------------------------------------------------------

    def action_stop(self) -> None:
        r = self.runner
        if r is None or not r.running:
            self.notify("nothing running", timeout=2)
            return
        r.stop("operator")
        self.notify("stopping: the arm halts now; finished trials are kept", severity="warning")
        self.poll()

    def action_start(self) -> None:
        if self.runner is not None and self.runner.running:
            self.notify("a batch is running: s stops it", severity="warning")
            return
        sess = self.session
        if sess is None:
            self.notify("no session: open one on Sessions (1)", severity="warning")
            return
        st = self._ensure_setup()
        with self.guard("replay settings"):
            st.validate(self.settings.safety_limits())
            tpl = sess.load_template()
            if not tpl or not tpl.get("keypoints"):
                self.notify(f"{sess.name} has no template: author it first (3)",
                            severity="warning")
                return
            ctl = getattr(self.app, "rigctl", None)
            if ctl is not None and ctl.recording:
                self.notify("recording on the Teach screen: stop it first", severity="warning")
                return
            kind = self._rig_label()
            if is_real_rig(kind):
                def answer(a: str | None) -> None:
                    if a == "y":
                        self._launch()

                self.app.push_screen(AskDialog(
                    f"The arm ({kind}) will move: {st.n_trials} trials of {sess.name}. Is the "
                    "workspace clear and the object on the plate?",
                    [("y", "yes, move the arm"), ("n", "no")]), answer)
                return
            self._launch()

    def _launch(self) -> None:
        sess = self.session
        st = self._ensure_setup()
        ctl = getattr(self.app, "rigctl", None)
        borrowed = None
        if ctl is not None and ctl.connected and is_real_rig(getattr(ctl.rig, "kind", "twin")):
            borrowed = ctl.rig  # one connection to a real arm: use the Teach screen's
        factory = self._rig_factory or getattr(self.app, "replay_rig_factory", None) or \
            default_replay_rig_factory(self.settings)
        self.runner = ReplayRunner(sess, st, factory, borrowed_rig=borrowed,
                                   rig_spec=self.settings.rig_label,
                                   hook_factory=getattr(self.app, "replay_hook_factory", None))
        runner = self.runner

        def work() -> None:
            summary = runner.run()
            self.app.call_from_thread(self.post_message, ReplayFinished(summary))

        self.run_worker(work, thread=True, group="replay", exclusive=False, exit_on_error=False)
        self.notify(f"replay started: {st.n_trials} trials, {st.mode}")
        self.poll()

    def on_replay_finished(self, msg: ReplayFinished) -> None:
        s = msg.summary
        counts = ", ".join(f"{v} {k}" for k, v in s.get("counts", {}).items()) or "none"
        if s.get("error"):
            self.notify(f"replay failed: {s['error']}", severity="error", timeout=10)
        else:
            how = "stopped" if s.get("stopped") else "done"
            self.notify(f"replay {how}: {s['done']} trials saved ({counts})"
                        + (f", {s['aborted']} aborted kept" if s.get("aborted") else "")
                        + "; label them on Label (5)", timeout=8)
        self.poll(force=True)

    def _busy(self) -> bool:
        if self.runner is not None and self.runner.running:
            self.notify("a batch is running: s stops it first", severity="warning")
            return True
        return False

    def action_edit(self) -> None:
        if self._busy():
            return
        st = self._ensure_setup()

        def done(ans: dict | None) -> None:
            if not ans:
                return
            from teachtool.types import ObjectSpec

            with self.guard("replay settings"):
                obj = ObjectSpec.parse(ans["object"] or st.object_spec).spec
                r = float(ans["radius"])
                n = int(ans["trials"])
                seed = int(ans["seed"])
                warm = int(ans["warmup"]) if ans.get("warmup") else None
                new = ReplaySetup(obj, r, n, seed, st.model_path, st.mode, warm, st.recovery)
                new.validate(self.settings.safety_limits())
                self.setup = new
            self._refresh_setup()

        self.app.push_screen(FormDialog("Replay settings", [
            ("object", "object (spec: sphere:DIAM_MM:MASS_G, ...)", st.object_spec),
            ("radius", "perturbation radius R (mm)", f"{st.perturb_mm:g}"),
            ("trials", "number of trials", str(st.n_trials)),
            ("seed", "batch seed", str(st.seed)),
            ("warmup", "warm-up samples before a decision (blank: 70)",
             "" if st.warmup_samples is None else str(st.warmup_samples)),
        ]), done)

    def action_model(self) -> None:
        if self._busy():
            return
        st = self._ensure_setup()
        folder = self._models_dir or getattr(self.app, "models_dir", None) or \
            models_folder(self.settings)
        opts = [("", "none (open loop)")] + list_models(Path(folder))

        def done(choice: str | None) -> None:
            if choice is None:
                return
            st.model_path = choice or None
            if st.model_path is None:
                st.mode = "open-loop"
            elif st.mode == "open-loop":
                st.mode = "recover"
            self._refresh_setup()
            self.poll()

        if len(opts) == 1:
            self.notify(f"no models in {folder}: train one on Train (6)", severity="warning")
        self.app.push_screen(ChoiceDialog(f"Model (from {folder})", opts,
                                          current=st.model_path or ""), done)

    def action_mode(self) -> None:
        if self._busy():
            return
        st = self._ensure_setup()

        def done(choice: str | None) -> None:
            if choice is None:
                return
            st.mode = choice
            self._refresh_setup()
            self.poll()

        self.app.push_screen(ChoiceDialog("Mode", list(MODE_TEXT.items()), current=st.mode), done)

    def action_to_label(self) -> None:
        goto = getattr(self.app, "goto", None)
        if goto is not None and "label" in getattr(self.app, "MODES", {}):
            goto("label")


# =========================================================================== app wiring

#: (key, mode, title, function key) of the part-2 screens.
PART2_TABS = [("4", "replay", "Replay", "f6"), ("5", "label", "Label", "f7"),
              ("6", "train", "Train", "f8"), ("7", "results", "Results", "f9")]


def _lazy_screen(module: str, name: str) -> Callable[[], object]:
    """A screen factory that imports its module when the screen is first shown (keeps the
    app's start fast)."""

    def make():
        import importlib

        return getattr(importlib.import_module(module), name)()

    make.__name__ = name
    return make


def part2_screens() -> dict[str, Callable[[], object]]:
    return {"replay": ReplayScreen,
            "label": _lazy_screen("teachtool.tui.screen_label", "LabelScreen"),
            "train": _lazy_screen("teachtool.tui.screen_train", "TrainScreen"),
            "results": _lazy_screen("teachtool.tui.screen_results", "ResultsScreen")}


def register_part2(app_cls) -> None:
    """Add Replay (4/F6), Label (5/F7), Train (6/F8) and Results (7/F9) to ``app_cls``: its
    ``MODES``, its key bindings, and the tab strip (``widgets.SCREEN_TABS``). Idempotent."""
    from teachtool.tui import widgets

    modes = dict(getattr(app_cls, "MODES", {}))
    modes.update(part2_screens())
    app_cls.MODES = modes
    have = {b.key if isinstance(b, Binding) else b[0] for b in app_cls.BINDINGS}
    extra = [Binding(f"{k},{fk}", f"goto('{mode}')", title, show=False)
             for k, mode, title, fk in PART2_TABS if f"{k},{fk}" not in have]
    if extra:
        # Before help/quit so the help overlay lists the screens together.
        base = list(app_cls.BINDINGS)
        at = next((i for i, b in enumerate(base)
                   if (b.action if isinstance(b, Binding) else b[1]) == "help"), len(base))
        app_cls.BINDINGS = base[:at] + extra + base[at:]
        # Textual merges a class's bindings when the class is made; merge again.
        app_cls._merged_bindings = app_cls._merge_bindings()
    for k, mode, title, _fk in PART2_TABS:
        if all(m != mode for _k, m, _t in widgets.SCREEN_TABS):
            widgets.SCREEN_TABS.append((k, mode, title))
    if not hasattr(app_cls, "action_stop_replay"):
        # The stop key works on every screen while a replay runs (and over the help overlay):
        # an app binding, so a screen that uses s or space for itself still gets it first and
        # a text field still types it.
        app_cls.action_stop_replay = _action_stop_replay
        app_cls.BINDINGS = list(app_cls.BINDINGS) + [
            Binding("s,space", "stop_replay", "Stop a running replay (arm halts)", show=False)]
        app_cls._merged_bindings = app_cls._merge_bindings()


def _action_stop_replay(app) -> None:
    if stop_all_replays("operator", timeout=0):
        app.notify("stopping the replay: the arm halts now; finished trials are kept",
                   severity="warning")
