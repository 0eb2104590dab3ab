"""The Replay screen: run perturbed replays of the session's template on the rig, with the
predictor live, and watch each trial's prediction against the decision bands.

Settings (object, perturbation radius, trials, seed, model, mode, the recovery shift's
shape), a confirmation before the first motion of a real rig, the live trace and counters, the
running success rate per group, and the stop key, always shown. The batch itself is
``replay_runner.ReplayRunner`` (which runs ``experiment``'s trial loop); what is drawn is
``replay_render``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from rich.text import Text
from textual.binding import Binding
from textual.widgets import Static

from teachtool.predict.catalog import list_models, models_folder
from teachtool.predict.decision import DEFAULT_RULE
from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.dialogs import AskDialog, ChoiceDialog, FormDialog
from teachtool.tui.messages import ReplayFinished
from teachtool.tui.replay_render import (
    MODE_TEXT, prediction_text, rates_text, status_text, trial_line_text,
)
from teachtool.tui.replay_runner import STOP_JOIN_S, ReplayLive, ReplayRunner, ReplaySetup
from teachtool.tui.widgets_live import ZPlot

def default_replay_rig_factory(settings) -> Callable[[str], object]:
    """Builds the settings' rig with the chosen object on the plate (the twin places it; a real
    rig ignores it)."""

    def build(object_spec: str):
        return settings.build_rig(object_spec)

    return build


def is_real_rig(kind: str) -> bool:
    """True unless every half of the rig is the twin (motion of a real arm needs a yes)."""
    return any(part.split(":")[0].strip() != "twin" for part in str(kind).split("+"))


class ReplayScreen(TeachtoolScreen):
    MODE = "replay"
    HELP_INTRO = ("e sets object, radius, trials, seed, the decision's warm-up and rule, and "
                  "the recovery shift; m picks the model, o the mode; g starts. s, esc or space "
                  "stops the arm at once (finished trials are kept).")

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
        self._warned = None  # the runner whose plan warning was shown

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

    def _shown_rule(self, runner) -> str | None:
        """The decision rule whose bands the Z plot shades: the running batch's, else the
        settings' (None before any: the default rule's)."""
        st = runner.setup if runner is not None else self.setup
        return st.decision_rule if st is not None else None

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
        if st.model_path and st.decision_rule != DEFAULT_RULE:  # the default is not repeated
            t.append(f" · decision rule {st.decision_rule}")
        if st.mode in ("alternate-blind", "blind"):
            t.append(f" · blind at {st.blind_at_s:g} s")
        if st.recovery is not None and st.mode != "open-loop":  # the default is not repeated
            t.append(f" · recovery {recovery_text(st.recovery)}")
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
        if live.warning and runner is not None and runner is not self._warned:
            self._warned = runner  # once per batch, not at every redraw
            self.notify(live.warning, severity="warning", timeout=15)
        self.query_one("#replay-status", Static).update(status_text(live))
        self.query_one("#replay-pred", Static).update(prediction_text(live))
        self.query_one(ZPlot).show(live.z, live.zf, n_expected=live.n_samples or None,
                                   decision_sample=live.decision_sample,
                                   decision_value=live.decision_value,
                                   recovery_sample=live.recovery_sample,
                                   warmup_samples=live.warmup,
                                   rule=self._shown_rule(runner))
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
                                   hook_factory=getattr(self.app, "replay_hook_factory", None),
                                   rig_record=self.settings.batch_rig_options())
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
        from teachtool import ranges

        st = self._ensure_setup()

        def done(ans: dict | None) -> None:
            if not ans:
                return
            from teachtool.types import ObjectSpec

            with self.guard("replay settings"):
                obj = ObjectSpec.parse(ans["object"] or st.object_spec).spec
                # Each field checked against the range its CLI option documents.
                r = ranges.PERTURB_MM.parse(ans["radius"], "perturbation radius")
                n = ranges.N_TRIALS.parse(ans["trials"], "number of trials")
                seed = ranges.SEED.parse(ans["seed"], "batch seed")
                warm = ranges.WARMUP_SAMPLES.parse(ans["warmup"], "warm-up samples") \
                    if ans.get("warmup") else None
                blind = ranges.BLIND_AT_S.parse(ans["blind"], "blind control's time") \
                    if ans.get("blind") else ranges.BLIND_AT_DEFAULT_S
                rec = _recovery_from_fields(ans)
                new = ReplaySetup(obj, r, n, seed, st.model_path, st.mode, warm, rec,
                                  decision_rule=(ans.get("rule") or DEFAULT_RULE).strip().lower(),
                                  blind_at_s=blind)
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
            ("rule", "decision rule: threshold (Z > 0.5 at the warm-up's end), lab (the "
                      "lab code's) or paper (eq. 5 as printed)",
             st.decision_rule),
            ("blind", "blind control's recovery at (s of trajectory; blank: "
                      f"{ranges.BLIND_AT_DEFAULT_S:g})",
             f"{st.blind_at_s:g}"),
            *_recovery_fields(st.recovery),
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


def recovery_text(cfg) -> str:
    """The recovery shift in a few words, its full length first: ``10 mm (1 × 10,0,0 mm, out
    0.4 s)``, and ``, decided by 7.5 s`` when the latest failure decision that still recovers
    is not the default."""
    from teachtool.recovery import RecoveryConfig

    full_mm = float(np.linalg.norm(cfg.full_shift_m)) * 1000.0
    step = ",".join(f"{v * 1000.0:g}" for v in cfg.step_m)
    late = cfg.latest_decision_s
    until = ("" if late == RecoveryConfig().latest_decision_s else
             ", whenever decided" if late is None else f", decided by {late:g} s")
    return f"{full_mm:.3g} mm ({cfg.steps} × {step} mm, out {cfg.ramp_out_s:g} s{until})"


def _recovery_fields(cfg) -> list[tuple[str, str, str]]:
    """The Replay settings' recovery fields, filled from ``cfg`` (None: blank, the defaults)."""
    from teachtool.recovery import RecoveryConfig

    d = RecoveryConfig()
    dstep = ",".join(f"{v * 1000.0:g}" for v in d.step_m[:2])
    if cfg is None:
        vals = ("", "", "", "")
    else:
        step = [v * 1000.0 for v in cfg.step_m]
        vals = (",".join(f"{v:g}" for v in (step if step[2] else step[:2])), str(cfg.steps),
                f"{cfg.ramp_out_s:g}",
                # blank when the default, so that clearing the other three fields gives the
                # defaults back
                "" if cfg.latest_decision_s in (None, d.latest_decision_s)
                else f"{cfg.latest_decision_s:g}")
    return [
        ("rstep", f"recovery shift per ramp step (mm, base frame x,y[,z]; blank: {dstep})",
         vals[0]),
        ("rsteps", f"recovery ramp-in steps (samples; blank: {d.steps})", vals[1]),
        ("rout", f"recovery ramp-out before the release (s; blank: {d.ramp_out_s:g})", vals[2]),
        ("rlate", "latest failure decision that still recovers (s of trajectory; blank: "
                  f"{d.latest_decision_s:g})", vals[3]),
    ]


def _recovery_from_fields(ans: dict):
    """The recovery shift the four fields describe (None when all are blank: the defaults),
    each field checked against the range its ``teachtool trials`` option documents, and the
    whole shift against the safety limits' bound (``RecoveryConfig.from_user``, as the CLI)."""
    from teachtool import ranges
    from teachtool.recovery import RecoveryConfig

    step, steps, out, late = (str(ans.get(k) or "").strip()
                              for k in ("rstep", "rsteps", "rout", "rlate"))
    if not (step or steps or out or late):
        return None
    return RecoveryConfig.from_user(
        ranges.parse_list(step, ranges.RECOVER_STEP_MM, (2, 3), "recovery shift per step",
                          "DX,DY[,DZ]", "2.5,0") if step else None,
        ranges.RECOVER_STEPS.parse(steps, "recovery ramp-in steps") if steps else None,
        ranges.RECOVER_RAMP_OUT_S.parse(out, "recovery ramp-out") if out else None,
        ranges.RECOVER_LATEST_S.parse(late, "latest failure decision that still recovers")
        if late else None)
