"""The Train screen: pick sessions, see the dataset (labelled trials per outcome, the held-out
split), train the failure predictor in a thread worker with a progress bar and a live loss
curve, then see held-out accuracy against data length; save the model with its card.

torch is imported only inside the training worker (``teachtool.predict.train``), never at
start. The worker reports after every epoch into a small state under a lock that a timer reads;
the cancel key sets an event the training loop checks every batch.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

from rich.text import Text
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import DataTable, ProgressBar, Static

from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.dialogs import FormDialog
from teachtool.tui.messages import TrainingFinished
from teachtool.tui.train_job import (
    TrainJob, TrainLive, TrainSetup, accuracy_curve, dataset_summary,
)
from teachtool.tui.widgets_live import LinePlot

log = logging.getLogger("teachtool.tui")


class TrainScreen(TeachtoolScreen):
    MODE = "train"
    HELP_INTRO = ("space/x picks sessions, e sets epochs/held-out/seed, g trains (in the "
                  "background), c cancels, w saves the model and its card.")

    DEFAULT_CSS = """
    TrainScreen #train-sessions { height: 6; }
    TrainScreen #train-dataset { height: 2; padding: 0 1; }
    TrainScreen #train-progress-row { height: 1; padding: 0 1; }
    TrainScreen #train-bar { width: 24; }
    TrainScreen #train-status { width: 1fr; }
    TrainScreen #train-plots { height: 1fr; min-height: 6; }
    TrainScreen #train-loss { width: 1fr; height: 1fr; padding: 0 1; }
    TrainScreen #train-acc { width: 1fr; height: 1fr; padding: 0 1; }
    """

    BINDINGS = [
        Binding("space,x", "toggle", "Pick session"),
        Binding("a", "all", "All/none", show=False),
        Binding("down,j", "cursor(1)", "Down", show=False),
        Binding("up,k", "cursor(-1)", "Up", show=False),
        Binding("e", "edit", "Settings"),
        Binding("g,f10", "train", "Train"),
        Binding("c,escape", "cancel", "Cancel"),
        Binding("w,ctrl+s", "save", "Save model"),
    ]

    def __init__(self, settings=None, models_dir: Path | None = None) -> None:
        super().__init__()
        self._settings = settings
        self._models_dir = models_dir
        self._rows: list[dict] = []
        self._picked: set[str] = set()
        self.setup = TrainSetup()
        self.job: TrainJob | None = None
        self._summary: dict | None = None

    @property
    def settings(self):
        return self._settings or self.app.settings

    def compose(self):
        yield from self.compose_tabs()
        yield DataTable(id="train-sessions", cursor_type="row")
        yield Static("", id="train-dataset")
        with Horizontal(id="train-progress-row"):
            yield ProgressBar(total=1, show_eta=False, show_percentage=False, id="train-bar")
            yield Static("", id="train-status")
        with Horizontal(id="train-plots"):
            yield LinePlot(id="train-loss")
            yield LinePlot(id="train-acc")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        t = self.query_one(DataTable)
        for c in ("use", "session", "trials", "labelled"):
            t.add_column(c, key=c)
        self.setup.seed = int(getattr(self.settings, "seed", 0))
        self._load_sessions()
        hz = min(30.0, max(10.0, float(getattr(self.settings, "poll_hz", 20.0))))
        self.set_interval(1.0 / hz, self.poll)
        self.poll()

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self._load_sessions()
        self.poll()

    def on_unmount(self) -> None:
        if self.job is not None and self.job.running:
            self.job.cancel()

    # --- sessions and dataset ----------------------------------------------------------------

    def _load_sessions(self) -> None:
        from teachtool.session import list_sessions

        with self.guard("listing sessions"):
            self._rows = [r for r in list_sessions(self.settings.sessions_dir)
                          if not r.get("error") and r.get("trials")]
        cur = getattr(self.app, "session", None)
        names = {r["name"] for r in self._rows}
        self._picked &= names
        if not self._picked and cur is not None and cur.name in names:
            self._picked.add(cur.name)
        self._draw_sessions()
        self._update_dataset()

    def _draw_sessions(self) -> None:
        t = self.query_one(DataTable)
        keep = t.cursor_row or 0
        t.clear()
        for r in self._rows:
            t.add_row("[x]" if r["name"] in self._picked else "[ ]", r["name"],
                      str(r.get("trials", 0)), str(r.get("labelled", 0)), key=r["name"])
        if self._rows:
            t.move_cursor(row=min(keep, len(self._rows) - 1))

    def _picked_paths(self) -> list[Path]:
        return [Path(r["path"]) for r in self._rows if r["name"] in self._picked]

    def _update_dataset(self) -> None:
        box = self.query_one("#train-dataset", Static)
        paths = self._picked_paths()
        st = self.setup
        t = Text(overflow="ellipsis")
        if not self._rows:
            box.update(Text("No session has trials yet: run some on Replay (4) and label them "
                            "(5).", style="dim"))
            self._summary = None
            return
        if not paths:
            box.update(Text("Pick sessions with space (x).", style="yellow"))
            self._summary = None
            return
        with self.guard("reading the dataset"):
            self._summary = s = dataset_summary(paths, st.held_out, st.seed)
            t.append(f"{s['n']} labelled trials", style="bold")
            t.append(" (" + ", ".join(f"{k} {v}" for k, v in s["counts"].items()) + ")"
                     if s["counts"] else "")
            if s["unlabelled"]:
                t.append(f"  {s['unlabelled']} unlabelled skipped", style="yellow")
            if s.get("held_out_refused"):
                # what `g` would answer: the same words, before anyone waits for it
                t.append(f"\nrefused: {s['held_out_refused']}", style="bold red")
            else:
                t.append(f"\nheld out {s['n_held_out']}" + (" (" + ", ".join(
                    f"{k} {v}" for k, v in s["held_out"].items()) + ")" if s["held_out"]
                    else ""))
            t.append(f"  ·  {st.epochs} epochs, ×{st.augment_factor} augmentation, seed "
                     f"{st.seed}, {st.threads} threads", style="dim")
            box.update(t)

    # --- live refresh -----------------------------------------------------------------------

    def poll(self) -> None:
        live = self.job.live() if self.job is not None else TrainLive(epochs=self.setup.epochs)
        bar = self.query_one(ProgressBar)
        bar.update(total=max(1, live.epochs), progress=live.epoch)
        t = Text(no_wrap=True, overflow="ellipsis")
        badge = {"idle": ("ready", "dim"), "loading": ("loading trials…", "yellow"),
                 "training": ("training", "bold green"), "done": ("trained", "bold cyan"),
                 "cancelled": ("cancelled", "bold red"), "failed": ("failed", "bold red")}
        name, style = badge.get(live.status, (live.status, ""))
        t.append(f" {name}", style=style)
        if live.status in ("training", "done", "cancelled") and live.epochs:
            t.append(f" {live.epoch}/{live.epochs}")
        if live.train_loss:
            t.append(f"  loss {live.train_loss[-1]:.3f}")
        if live.held_out_acc and math.isfinite(live.held_out_acc[-1]):
            t.append(f"  held-out {100 * live.held_out_acc[-1]:.0f} %")
        if live.status == "done":
            t.append("  w: save" if not live.saved_to else f"  saved {Path(live.saved_to).name}",
                     style="yellow" if not live.saved_to else "green")
        if live.error:
            t.append(f"  {live.error}", style="red")
        self.query_one("#train-status", Static).update(t)
        n = max(live.epochs, 1)
        loss = self.query_one("#train-loss", LinePlot)
        if live.train_loss:
            series = {"train loss": live.train_loss}
            if any(math.isfinite(v) for v in live.held_out_loss):
                series["held-out loss"] = live.held_out_loss
            loss.show(series, x_labels=("epoch 1", f"{n}"), n_expected=n, y_fmt="{:.3f}")
        else:
            loss.show({})
        acc = self.query_one("#train-acc", LinePlot)
        xs, ys = accuracy_curve(live.card)
        if xs:
            acc.show({"held-out accuracy": ys}, x_labels=(f"{xs[0]:g} s", f"{xs[-1]:g} s data"),
                     y_range=(0.0, 1.0), y_fmt="{:.0%}")
        else:
            acc.show({})

    # --- actions -----------------------------------------------------------------------------

    def _busy(self) -> bool:
        if self.job is not None and self.job.running:
            self.notify("training: c cancels it first", severity="warning")
            return True
        return False

    def action_cursor(self, step: int) -> None:
        t = self.query_one(DataTable)
        if self._rows:
            t.move_cursor(row=max(0, min(len(self._rows) - 1, (t.cursor_row or 0) + step)))

    def action_toggle(self) -> None:
        if self._busy() or not self._rows:
            return
        t = self.query_one(DataTable)
        name = self._rows[t.cursor_row or 0]["name"]
        self._picked ^= {name}
        self._draw_sessions()
        self._update_dataset()

    def action_all(self) -> None:
        if self._busy() or not self._rows:
            return
        names = {r["name"] for r in self._rows}
        self._picked = set() if self._picked == names else names
        self._draw_sessions()
        self._update_dataset()

    def action_edit(self) -> None:
        if self._busy():
            return
        st = self.setup

        def done(ans: dict | None) -> None:
            if not ans:
                return
            from teachtool import ranges

            with self.guard("training settings"):
                # The ranges `teachtool train` documents for the same settings.
                new = TrainSetup(ranges.EPOCHS.parse(ans["epochs"], "epochs"),
                                 ranges.HELD_OUT.parse(ans["held_out"], "held out"),
                                 ranges.AUGMENT_FACTOR.parse(ans["augment"], "augmented copies"),
                                 ranges.SEED.parse(ans["seed"], "seed"),
                                 ranges.THREADS.parse(ans["threads"], "torch threads"))
                new.config().validate()
                self.setup = new
            self._update_dataset()
            self.poll()

        self.app.push_screen(FormDialog("Training settings", [
            ("epochs", "epochs", str(st.epochs)),
            ("held_out", "held out: fraction (<1) or number of trials", f"{st.held_out:.4g}"),
            ("augment", "augmented copies per trial per epoch (paper 80)",
             str(st.augment_factor)),
            ("seed", "seed (split, weights, augmentation)", str(st.seed)),
            ("threads", "torch threads", str(st.threads)),
        ]), done)

    def action_train(self) -> None:
        if self._busy():
            return
        paths = self._picked_paths()
        if not paths:
            self.notify("pick at least one session (space)", severity="warning")
            return
        if self._summary is not None and self._summary["n"] < 4:
            self.notify(f"only {self._summary['n']} labelled trials: label more on Label (5)",
                        severity="warning")
            return
        if self._summary is not None and self._summary.get("held_out_refused"):
            self.notify(f"training refused: {self._summary['held_out_refused']}; e changes the "
                        "held-out share", severity="error", timeout=10)
            return
        self.job = job = TrainJob(paths, self.setup)

        def work() -> None:
            live = job.run()
            self.app.call_from_thread(self.post_message, TrainingFinished(live))

        self.run_worker(work, thread=True, group="train", exit_on_error=False)
        self.notify(f"training on {len(paths)} session(s) in the background; c cancels")
        self.poll()

    def on_training_finished(self, msg: TrainingFinished) -> None:
        live = msg.live
        if live.status == "done":
            self.notify("training done: w saves the model and its card", timeout=6)
        elif live.status == "cancelled":
            self.notify("training cancelled", severity="warning")
        else:
            self.notify(f"training failed: {live.error}", severity="error", timeout=10)
        self.poll()

    def action_cancel(self) -> None:
        if self.job is None or not self.job.running:
            self.notify("no training running", timeout=2)
            return
        self.job.cancel()
        self.notify("cancelling at the next batch…", severity="warning")

    def action_save(self) -> None:
        job = self.job
        if job is None or job.running or job.live().status != "done":
            self.notify("nothing trained to save: g trains", severity="warning")
            return
        from teachtool.predict.catalog import models_folder

        folder = Path(self._models_dir or getattr(self.app, "models_dir", None)
                      or models_folder(self.settings))
        names = sorted({p.name for p in job.session_paths})
        default = ("-".join(n for n in names)[:40] or "model") + f"-s{self.setup.seed}"

        def done(ans: dict | None) -> None:
            if not ans:
                return
            from teachtool.session import validate_name

            with self.guard("saving the model"):
                name = validate_name(ans["name"] or default, "model")
                target = folder / f"{name}.pt"
                if target.exists():
                    raise ValueError(f"{target} exists: choose another name")
                p = job.save(target)
                self.notify(f"saved {p} and its card {p.with_suffix('.toml').name}", timeout=6)
            self.poll()

        self.app.push_screen(FormDialog(f"Save the model (into {folder})", [
            ("name", "model name", default)]), done)
