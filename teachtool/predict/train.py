"""Training the failure predictor from labelled trials (paper "Network Architecture and
Training"). Imports torch; the CLI and the UI's Train screen import this module lazily.

Order of work: split held-out trials first (stratified by outcome code, seeded), then fit the
normalisation on the training trials only, then augment every epoch (``dataset.Augmenter``: 80
clipped copies per trial, clip length uniform in 5..15 s, noise decaying exponentially with
time), regress Z (1 failure, 0 success) with mean squared error at each clip point, Adam with a
cosine-decayed learning rate and gradient clipping. Held-out loss and accuracy are reported after
every epoch; the final model is the last epoch's (no selection on the held-out set, which stays
a test set as in the paper).

Randomness: one seed drives the split, the initial weights, dropout and the augmentation
(torch's global generator is forked, so a caller's torch random state is left untouched). The
same seed on the same machine and thread count gives the same model.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np
import torch
from torch import nn

from teachtool.errors import UserError
from teachtool.predict.card import build_card
from teachtool.predict.config import TrainConfig
from teachtool.predict.dataset import (Augmenter, LabelledSequence, Normaliser, as_sequences,
                                       check_held_out, check_rate, split_held_out)
from teachtool.predict.evaluate import THRESHOLD, evaluate
from teachtool.predict.model import FailureNet, Predictor


class TrainingCancelled(Exception):
    """Raised by ``train_model`` when its ``cancel_event`` was set (checked every batch)."""


@dataclass(frozen=True)
class EpochReport:
    """What ``progress_cb`` receives after each epoch. Losses are mean squared errors of Z;
    ``held_out_accuracy`` is at the longest evaluation length (None without held-out trials)."""

    epoch: int
    epochs: int
    train_loss: float
    held_out_loss: float | None
    held_out_accuracy: float | None
    lr: float
    elapsed_s: float


def train_model(trials: Iterable, config: TrainConfig | None = None, seed: int = 0,
                progress_cb: Callable[[EpochReport], None] | None = None,
                cancel_event=None, sources: list[str] | None = None
                ) -> tuple[Predictor, dict]:
    """Train a predictor on labelled ``trials`` (``session.Trial`` or ``LabelledSequence``).

    Returns ``(predictor, card)``; ``card`` is the model-card dict (``card.write_card``).
    ``progress_cb(EpochReport)`` is called after every epoch (from this thread);
    ``cancel_event`` (anything with ``is_set()``) stops training with ``TrainingCancelled``.
    ``sources``: names of the sessions the trials came from, for the card.
    Raises UserError when the trials cannot train a model (no labels, one class only, ...).
    """
    cfg = config or TrainConfig()
    try:
        cfg.validate()
    except ValueError as e:
        raise UserError(f"training settings: {e}") from None
    mcfg = cfg.model
    seqs, skipped = as_sequences(trials, mcfg.n_skin_channels)
    check_rate(seqs, mcfg.rate_hz)
    empty = [s for s in seqs if not np.isfinite(s.skin[:, list(mcfg.channels)]).all(axis=1).any()]
    skipped += [s.name for s in empty]
    seqs = [s for s in seqs if not any(s is e for e in empty)]
    n_fail = sum(s.failure for s in seqs)
    if len(seqs) < 4 or n_fail == 0 or n_fail == len(seqs):
        raise UserError(f"need labelled successes and failures to train: got {len(seqs)} "
                        f"labelled trials with skin, {n_fail} failures")

    check_held_out(cfg.held_out, [s.label for s in seqs])
    train_idx, test_idx = split_held_out([s.label for s in seqs], cfg.held_out, seed)
    train = [seqs[i] for i in train_idx]
    test = [seqs[i] for i in test_idx]
    rate = mcfg.rate_hz
    clip_min = max(1, int(round(cfg.clip_min_s * rate)))
    clip_max = max(clip_min, int(round(cfg.clip_max_s * rate)))
    norm = Normaliser.fit(train, mcfg.channels, mcfg.baseline_samples, clip_max,
                          mcfg.min_scale_counts, mcfg.input_clip)
    codes = sorted({s.label for s in train}) if mcfg.mode_head else []
    code_of = {c: i for i, c in enumerate(codes)}
    aug = Augmenter(
        inputs=[norm.transform(s.skin)[:clip_max] for s in train],
        target=np.array([float(s.failure) for s in train], dtype=np.float32),
        code=np.array([code_of.get(s.label, 0) for s in train], dtype=np.int64),
        rate_hz=rate, clip_min=clip_min, clip_max=clip_max,
        augment_factor=cfg.augment_factor, clips_per_draw=cfg.clips_per_draw,
        noise_std=cfg.noise_std, noise_tau_s=cfg.noise_tau_s)
    test_inputs = [norm.transform(s.skin) for s in test]
    test_target = np.array([float(s.failure) for s in test])

    threads_before = torch.get_num_threads()
    t0 = time.perf_counter()
    history: list[dict] = []
    try:
        torch.set_num_threads(cfg.threads if cfg.threads > 0 else (os.cpu_count() or 1))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(seed))
            net = FailureNet(mcfg, n_codes=len(codes))
            opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
            steps_per_epoch = math.ceil(aug.n_copies() / cfg.batch_size)
            total = steps_per_epoch * cfg.epochs
            lr_at = lambda k: cfg.lr * (cfg.lr_final_ratio + (1 - cfg.lr_final_ratio) *  # noqa: E731
                                        0.5 * (1 + math.cos(math.pi * k / max(1, total - 1))))
            step = 0
            for epoch in range(cfg.epochs):
                net.train()
                rng = np.random.default_rng([int(seed), 1 + epoch])
                loss_sum, n_sum = 0.0, 0
                for batch in aug.batches(cfg.batch_size, rng):
                    if cancel_event is not None and cancel_event.is_set():
                        raise TrainingCancelled(f"training cancelled in epoch {epoch + 1}")
                    for g in opt.param_groups:
                        g["lr"] = lr_at(step)
                    x = torch.from_numpy(batch.x)
                    idx = torch.from_numpy(batch.clip_idx)
                    z, logits = net(x)
                    zc = torch.gather(z, 1, idx)
                    target = torch.from_numpy(batch.target)[:, None].expand_as(zc)
                    loss = nn.functional.mse_loss(zc, target)
                    total_loss = loss
                    if logits is not None:
                        lc = torch.gather(logits, 1,
                                          idx[..., None].expand(-1, -1, logits.shape[-1]))
                        code = torch.from_numpy(batch.code)[:, None].expand(-1, idx.shape[1])
                        total_loss = loss + cfg.mode_loss_weight * nn.functional.cross_entropy(
                            lc.reshape(-1, lc.shape[-1]), code.reshape(-1))
                    opt.zero_grad(set_to_none=True)
                    total_loss.backward()
                    nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
                    opt.step()
                    step += 1
                    loss_sum += float(loss.detach()) * len(batch.target)
                    n_sum += len(batch.target)
                pred = Predictor(net, norm, codes)
                ho_loss, ho_acc = _held_out(pred, test_inputs, test_target, clip_max)
                rep = EpochReport(epoch + 1, cfg.epochs, loss_sum / max(1, n_sum), ho_loss, ho_acc,
                                  lr_at(step - 1), time.perf_counter() - t0)
                history.append({"epoch": rep.epoch, "train_loss": rep.train_loss,
                                "held_out_loss": rep.held_out_loss,
                                "held_out_accuracy": rep.held_out_accuracy})
                if progress_cb is not None:
                    progress_cb(rep)
    finally:
        torch.set_num_threads(threads_before)
    train_time_s = time.perf_counter() - t0
    pred = Predictor(net.eval(), norm, codes,
                     info={"seed": int(seed), "sources": list(sources or [])})
    held = evaluate(pred, test, cfg.eval_lengths_s) if test else None
    card = build_card(pred, cfg, seed, train, test, skipped, held, history, train_time_s,
                      sources or [])
    return pred, card


def _held_out(pred: Predictor, inputs: list[np.ndarray], target: np.ndarray, at: int
              ) -> tuple[float | None, float | None]:
    """MSE and accuracy of Z after ``at`` samples (or the trial's last) on held-out trials."""
    if not inputs:
        return None, None
    z = np.array([pred.predict_inputs(x[:at])[0][-1] for x in inputs])
    return float(np.mean((z - target) ** 2)), float(np.mean((z > THRESHOLD) == (target > 0.5)))


__all__ = ["train_model", "TrainingCancelled", "EpochReport", "LabelledSequence"]
