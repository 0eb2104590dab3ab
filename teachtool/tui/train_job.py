"""Training the failure predictor behind the Train screen, without Textual: what the screen
exposes (``TrainSetup``, defaults from the predictor's own ``TrainConfig``), the job that trains
in a worker thread (``TrainJob``) and the small state under a lock a timer reads
(``TrainLive``), the dataset summary and the accuracy curve from a model card.

torch is imported only inside the training worker (``teachtool.predict.train``), never at
start. The worker reports after every epoch; the cancel key sets an event the training loop
checks every batch.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import weakref
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("teachtool.tui")


def _train_default(name: str):
    """The predictor's own default of a training setting (one definition: ``TrainConfig``)."""
    from teachtool.predict.config import TrainConfig

    return getattr(TrainConfig(), name)


@dataclass
class TrainSetup:
    """Training settings the screen exposes (the rest are ``TrainConfig`` defaults).

    epochs: passes over the augmented set. held_out: fraction (< 1) or count (≥ 1) of trials
    kept out for testing. augment_factor: noisy clipped copies per trial per epoch (paper 80).
    seed: split, weights, augmentation. threads: torch CPU threads (default: all cores but one,
    so the UI keeps one).
    """

    epochs: int = field(default_factory=lambda: _train_default("epochs"))
    held_out: float = 40 / 650
    augment_factor: int = field(default_factory=lambda: _train_default("augment_factor"))
    seed: int = 0
    threads: int = field(default_factory=lambda: max(1, (os.cpu_count() or 2) - 1))

    def config(self):
        from teachtool.predict.config import TrainConfig

        cfg = TrainConfig(epochs=int(self.epochs), held_out=float(self.held_out),
                          augment_factor=int(self.augment_factor), threads=int(self.threads))
        if cfg.augment_factor % cfg.clips_per_draw:
            cfg.clips_per_draw = math.gcd(cfg.augment_factor, cfg.clips_per_draw) or 1
        return cfg


@dataclass
class TrainLive:
    """What the screen shows while training, copied out under the lock."""

    status: str = "idle"  # idle | loading | training | done | cancelled | failed
    epoch: int = 0
    epochs: int = 0
    train_loss: list = field(default_factory=list)
    held_out_loss: list = field(default_factory=list)
    held_out_acc: list = field(default_factory=list)
    elapsed_s: float = 0.0
    n_trials: int = 0
    error: str | None = None
    card: dict | None = None
    saved_to: str | None = None


_TRAININGS: "weakref.WeakSet[TrainJob]" = weakref.WeakSet()


class TrainJob:
    """One training run, done by ``run()`` on a worker thread (no Textual)."""

    def __init__(self, session_paths: list[Path], setup: TrainSetup) -> None:
        self.session_paths = [Path(p) for p in session_paths]
        self.setup = setup
        self.cancel_event = threading.Event()
        self._lock = threading.Lock()
        self._state = TrainLive(epochs=int(setup.epochs))
        self._done = threading.Event()
        self.predictor = None
        _TRAININGS.add(self)

    def live(self) -> TrainLive:
        with self._lock:
            s = self._state
            return TrainLive(**{**s.__dict__, "train_loss": list(s.train_loss),
                                "held_out_loss": list(s.held_out_loss),
                                "held_out_acc": list(s.held_out_acc)})

    @property
    def running(self) -> bool:
        return not self._done.is_set()

    def cancel(self) -> None:
        self.cancel_event.set()

    def join(self, timeout: float | None = None) -> bool:
        return self._done.wait(timeout)

    def _on_epoch(self, rep) -> None:
        with self._lock:
            s = self._state
            s.epoch, s.epochs = rep.epoch, rep.epochs
            s.train_loss.append(float(rep.train_loss))
            s.held_out_loss.append(math.nan if rep.held_out_loss is None
                                   else float(rep.held_out_loss))
            s.held_out_acc.append(math.nan if rep.held_out_accuracy is None
                                  else float(rep.held_out_accuracy))
            s.elapsed_s = float(rep.elapsed_s)

    def run(self) -> TrainLive:
        from teachtool.session import Session

        try:
            with self._lock:
                self._state.status = "loading"
            trials = []
            names = []
            for p in self.session_paths:
                sess = Session.open(p)
                names.append(sess.name)
                trials += [t for t in sess.trials() if t.label and t.status == "done"]
                if self.cancel_event.is_set():
                    break
            with self._lock:
                self._state.n_trials = len(trials)
                self._state.status = "training"
            from teachtool.predict.train import TrainingCancelled, train_model  # lazy: torch

            try:
                pred, card = train_model(trials, self.setup.config(), seed=int(self.setup.seed),
                                         progress_cb=self._on_epoch,
                                         cancel_event=self.cancel_event, sources=names)
            except TrainingCancelled:
                with self._lock:
                    self._state.status = "cancelled"
                return self.live()
            self.predictor = pred
            with self._lock:
                self._state.card = card
                self._state.status = "done"
        except Exception as e:  # noqa: BLE001 - the operator sees it; the thread ends cleanly
            if self.cancel_event.is_set():
                with self._lock:
                    self._state.status = "cancelled"
            else:
                log.exception("training failed")
                with self._lock:
                    self._state.status = "failed"
                    self._state.error = str(e) or type(e).__name__
        finally:
            self._done.set()
        return self.live()

    def save(self, path: Path) -> Path:
        """Write the weights to ``path`` (``.pt``) and the card beside them (``.toml``)."""
        from teachtool.predict.card import card_path, write_card
        from teachtool.predict.io import save_model  # lazy: torch

        with self._lock:
            card = self._state.card
        if self.predictor is None or card is None:
            raise ValueError("no trained model to save")
        path = Path(path)
        if path.suffix != ".pt":
            path = path.with_name(path.name + ".pt")
        save_model(self.predictor, path)
        write_card(card, card_path(path))
        with self._lock:
            self._state.saved_to = str(path)
        return path


def cancel_all_training(timeout: float = 2.0) -> int:
    """Cancel every running training (quit, hangup); returns how many were running."""
    running = [j for j in list(_TRAININGS) if j.running]
    for j in running:
        j.cancel()
    for j in running:
        j.join(timeout)
    return len(running)


#: Per session folder: the stat of every trial.toml when it was last read, and what was read
#: (its name, the labels of its finished trials, how many finished trials had none). Picking
#: sessions on the Train screen re-summarises all of them at each key, in the UI thread; parsing
#: 5200 trial.toml files takes over a second (BENCHMARKS.md, "Train screen preview").
_SESSION_LABELS: dict[str, tuple[tuple, str, list[str], int]] = {}


def _trial_file_stats(s) -> tuple:
    """(index, inode, mtime ns, size) of each trial.toml of session ``s``: trial.toml is
    rewritten by rename, so a label change gives a new inode even where mtime is coarse."""
    from teachtool.session.recording import TRIAL_FILE

    out = []
    for i in s.trial_indices():
        try:
            st = (s.trial_path(i) / TRIAL_FILE).stat()
            out.append((i, st.st_ino, st.st_mtime_ns, st.st_size))
        except OSError:
            out.append((i, None, None, None))
    return tuple(out)


def _session_labels(path: Path) -> tuple[str, list[str], int]:
    """(name, labels of its finished labelled trials, finished trials without a label), read
    from trial metadata, or from the cache while no trial.toml changed."""
    from teachtool.session import Session

    s = Session.open(path)
    key = (s.schema_version, _trial_file_stats(s))
    where = str(Path(path).resolve())
    hit = _SESSION_LABELS.get(where)
    if hit is not None and hit[0] == key:
        return hit[1], hit[2], hit[3]
    labels: list[str] = []
    unlabelled = 0
    for i, *_ in key[1]:
        try:
            m = s.load_trial_meta(i)
        except Exception:  # noqa: BLE001 - broken trials are skipped by training too
            continue
        if m.get("status") != "done":
            continue
        if m.get("label"):
            labels.append(str(m["label"]))
        else:
            unlabelled += 1
    _SESSION_LABELS[where] = (key, s.name, labels, unlabelled)
    return s.name, labels, unlabelled


def dataset_summary(session_paths: list[Path], held_out: float, seed: int) -> dict:
    """What training would see, read from trial metadata only (no samples, no torch): labelled
    trials per outcome code, per session, and the planned stratified held-out split; when
    training would refuse that split, ``held_out_refused`` is its message (else None). Each
    session's trial metadata is read again only when one of its trial.toml files changed."""
    from teachtool.errors import UserError
    from teachtool.predict.dataset import check_held_out, split_held_out

    labels: list[str] = []
    per_session: dict[str, int] = {}
    unlabelled = 0
    for p in session_paths:
        name, lab, unl = _session_labels(Path(p))
        labels += lab
        per_session[name] = len(lab)
        unlabelled += unl
    counts: dict[str, int] = {}
    for lab in labels:
        counts[lab] = counts.get(lab, 0) + 1
    held: dict[str, int] = {}
    refused = None
    if labels:
        try:
            # The check training applies: the preview never shows a split it would refuse
            # (split_held_out alone shrinks a share that is too large, silently).
            check_held_out(held_out, labels)
        except UserError as e:
            refused = str(e)
        else:
            _tr, te = split_held_out(labels, held_out, seed)
            for k in te:
                held[labels[int(k)]] = held.get(labels[int(k)], 0) + 1
    return {"n": len(labels), "counts": dict(sorted(counts.items())), "held_out": held,
            "n_held_out": sum(held.values()), "per_session": per_session,
            "unlabelled": unlabelled, "held_out_refused": refused}


def accuracy_curve(card: dict | None) -> tuple[list[float], list[float]]:
    """(lengths_s, accuracy) of the held-out evaluation in a model card (empty when none)."""
    ho = (card or {}).get("held_out") or {}
    return [float(v) for v in ho.get("lengths_s", [])], [
        math.nan if v is None else float(v) for v in ho.get("accuracy", [])]
