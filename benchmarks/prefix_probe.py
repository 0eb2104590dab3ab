"""Is there more in the early skin than the linear probe and the shipped LSTM find? A nonlinear
probe, trained on the prefix alone.

``info_probe.py`` (b) fits a logistic regression on four summary features per channel. The
shipped LSTM is trained on clips of 5-15 s and asked, among other lengths, for 8 s. This script
asks the question that neither does: give a network *only* the first t seconds of the 32 skin
channels of each trial (t = sample index / 10 Hz from the first replayed sample, the eval's time
base), train it for that length alone, and see how well it separates success (S1) from failure
(everything else) under 5-fold cross-validation. If it does clearly better than the LSTM at 8 s,
the network or its training is what holds the 8 s accuracy back; if not, the skin is.

Inputs as the predictor's (``teachtool/predict/dataset.py``): each channel minus its mean over
the first 20 samples, divided by its standard deviation over the training folds' prefixes
(floored at 5 counts), clipped to ±10. Two probes, both small (the data is 650-2600 trials):
- ``gru``: one GRU layer (hidden 32) over the prefix, a linear read-out of its last state;
- ``cnn``: two 1-D convolutions (kernel 5, 32 and 32 filters, stride 2) over time, global mean
  and max pooling, a linear read-out.
Binary cross-entropy, AdamW (weight decay 1e-3), 40 epochs, batch 64, fixed seeds.
- ``lstm``: the shipped predictor itself (``teachtool.predict``: the paper's LSTM, its
  normalisation and noise augmentation, ``TrainConfig`` defaults) with every training clip
  exactly t s long instead of 5-15 s, no held-out split inside a fold, training seed ``--seed``;
  a failure call is Z > ``teachtool eval``'s threshold at t. The paper's "incentivising early
  predictions" taken to its end: a model that only ever answers at t.
- ``shipped``: the same predictor trained as it ships (clips of 5-15 s), read at t: what the
  ``lstm`` row gains by answering at t only, on the same folds.
The folds are ``info_probe.py``'s (``--seed``), so the figures sit beside its logistic probe's.

Usage:
  python benchmarks/prefix_probe.py SESSION [SESSION ...] [--times 6,7,8] [--probes gru,cnn,lstm]
Needs torch (the CPU build is enough). On the 2-core VM, 2600 trials at 8 s: gru ~3 min, cnn
~30 s, lstm ~2.5 min, shipped ~4 min, each per time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from info_probe import (BASELINE_SAMPLES, _standardise, cv_accuracy, load_trials,  # noqa: E402
                        logistic_fit, logistic_predict, skin_features)
from machine import machine  # noqa: E402  (benchmarks/machine.py)

from teachtool.errors import UserError  # noqa: E402

MIN_SCALE_COUNTS = 5.0
INPUT_CLIP = 10.0


def prefixes(skins: list[np.ndarray], n: int) -> np.ndarray:
    """(trials, n, 32): the first n samples of each trial, baseline removed (NaN rows held):
    what the eval's "accuracy at n / 10 Hz" reads. (``info_probe.py``'s features also take
    sample n itself, one more.)"""
    out = np.empty((len(skins), n, skins[0].shape[1]))
    for i, s in enumerate(skins):
        x = np.array(s[:n], dtype=float)
        for k in range(1, len(x)):  # a NaN reading holds the previous value, as the predictor
            bad = ~np.isfinite(x[k])
            x[k, bad] = x[k - 1, bad]
        out[i] = x - np.nanmean(x[:BASELINE_SAMPLES], axis=0)
    return np.nan_to_num(out)


def _net(kind: str, channels: int):
    import torch
    import torch.nn as nn

    class GRUProbe(nn.Module):
        def __init__(self):
            super().__init__()
            self.rnn = nn.GRU(channels, 32, batch_first=True)
            self.out = nn.Linear(32, 1)

        def forward(self, x):
            h, _ = self.rnn(x)
            return self.out(h[:, -1]).squeeze(-1)

    class CNNProbe(nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = nn.Sequential(
                nn.Conv1d(channels, 32, 5, stride=2, padding=2), nn.ReLU(),
                nn.Conv1d(32, 32, 5, stride=2, padding=2), nn.ReLU())
            self.drop = nn.Dropout(0.2)
            self.out = nn.Linear(64, 1)

        def forward(self, x):
            h = self.conv(x.transpose(1, 2))  # (batch, 32, time/4), after a ReLU
            z = self.drop(torch.cat([h.mean(dim=2), h.amax(dim=2)], dim=1))
            return self.out(z).squeeze(-1)

    return {"gru": GRUProbe, "cnn": CNNProbe}[kind]()


def cv_network(X: np.ndarray, y: np.ndarray, kind: str, folds: np.ndarray, epochs: int,
               seed: int) -> float:
    import torch

    torch.set_num_threads(2)
    right = 0
    for f in np.unique(folds):
        tr, te = folds != f, folds == f
        scale = np.maximum(X[tr].reshape(-1, X.shape[2]).std(axis=0), MIN_SCALE_COUNTS)
        xtr = torch.tensor(np.clip(X[tr] / scale, -INPUT_CLIP, INPUT_CLIP), dtype=torch.float32)
        xte = torch.tensor(np.clip(X[te] / scale, -INPUT_CLIP, INPUT_CLIP), dtype=torch.float32)
        ytr = torch.tensor(y[tr], dtype=torch.float32)
        torch.manual_seed(seed + int(f))
        net = _net(kind, X.shape[2])
        opt = torch.optim.AdamW(net.parameters(), lr=3e-3, weight_decay=1e-3)
        gen = torch.Generator().manual_seed(seed + int(f))
        for _ in range(epochs):
            net.train()
            for idx in torch.randperm(len(xtr), generator=gen).split(64):
                opt.zero_grad()
                loss = torch.nn.functional.binary_cross_entropy_with_logits(net(xtr[idx]),
                                                                            ytr[idx])
                loss.backward()
                opt.step()
        net.eval()
        with torch.no_grad():
            pred = (net(xte) > 0).numpy()
        right += int((pred == y[te]).sum())
    return right / len(y)


def cv_predictor(skins: list[np.ndarray], labels: list[str], ok: np.ndarray, t_s: float,
                 folds: np.ndarray, seed: int, as_shipped: bool = False) -> float:
    """5-fold CV accuracy at ``t_s`` of the shipped predictor trained on clips of exactly
    ``t_s`` (``as_shipped``: on the shipped clip lengths, ``TrainConfig``'s 5-15 s)."""
    import dataclasses

    import torch

    from teachtool.predict.config import TrainConfig
    from teachtool.predict.dataset import LabelledSequence
    from teachtool.predict.evaluate import THRESHOLD, predict_at_lengths
    from teachtool.predict.train import train_model

    torch.set_num_threads(1)  # train's own default on a shared 2-core machine
    seqs = [LabelledSequence(skin=np.asarray(s, dtype=float), t_s=np.arange(len(s)) / 10.0,
                             label=lab) for s, lab in zip(skins, labels)]
    cfg = dataclasses.replace(TrainConfig(), held_out=0.0)
    if not as_shipped:
        cfg = dataclasses.replace(cfg, clip_min_s=t_s, clip_max_s=t_s)
    right = 0
    for f in np.unique(folds):
        train = [q for q, g in zip(seqs, folds) if g != f]
        test = [q for q, g in zip(seqs, folds) if g == f]
        pred, _ = train_model(train, cfg, seed=seed + int(f))
        z, _ = predict_at_lengths(pred, test, [t_s])
        right += int(((z[:, 0] > THRESHOLD) == ~ok[folds == f]).sum())
    return right / len(ok)


def logistic_calls_by_label(skins, ok: np.ndarray, labels: list[str], t_s: float,
                            folds: np.ndarray) -> dict:
    """Where the linear probe errs at t: per outcome code, how many trials it calls a success
    (its out-of-fold calls, ``info_probe.py``'s features and penalty)."""
    X = skin_features(skins, t_s)
    called = np.zeros(len(ok), dtype=bool)
    for f in np.unique(folds):
        tr, te = folds != f, folds == f
        Xtr, Xte = _standardise(X[tr], X[te])
        called[te] = logistic_predict(logistic_fit(Xtr, ok[tr].astype(float), 3.0), Xte)
    lab = np.asarray(labels)
    return {code: {"n": int((lab == code).sum()),
                   "called_success": int(called[lab == code].sum())}
            for code in sorted(set(labels))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="+", help="session folders with judged trials")
    ap.add_argument("--times", default="6,7,8", help="prefix lengths, s of trajectory time")
    ap.add_argument("--probes", default="gru,cnn,lstm",
                    help="which networks: gru, cnn, lstm, shipped")
    ap.add_argument("--epochs", type=int, default=40,
                    help="passes over the training folds for gru and cnn (lstm and shipped "
                         "train as TrainConfig says, 4 epochs of the 80x augmented set)")
    ap.add_argument("--seed", type=int, default=0, help="fold assignment and network seeds")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        times = [float(t) for t in a.times.split(",")]
    except ValueError:
        ap.error(f"--times: comma-separated seconds, e.g. 6,7,8 (got {a.times!r})")
    if not all(2.0 <= t <= 9.0 for t in times):  # the baseline's 20 samples .. every trial's 90
        ap.error(f"--times: each in [2, 9] s of trajectory time (got {a.times})")
    kinds = [k.strip() for k in a.probes.split(",") if k.strip()]
    bad = [k for k in kinds if k not in ("gru", "cnn", "lstm", "shipped")]
    if bad or not kinds:
        ap.error(f"--probes: unknown probe {bad[0] if bad else '(none)'}; "
                 "use gru, cnn, lstm, shipped")
    try:
        _cond, _seeds, skins, ok, labels = load_trials(a.sessions)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    n = len(ok)
    if n < 50:
        print(f"error: only {n} judged trials with at least 9 s of samples", file=sys.stderr)
        return 2
    folds = np.random.default_rng(a.seed).permutation(n) % 5  # info_probe.py's folds
    res = {"trials": n, "success_rate": float(ok.mean()),
           "base_rate": float(max(ok.mean(), 1 - ok.mean())),
           "counts": {k: labels.count(k) for k in sorted(set(labels))}, "times_s": {}}
    print(f"{n} trials, success {100 * ok.mean():.1f} %, base rate {res['base_rate']:.3f}",
          file=sys.stderr)
    for t in times:
        row = {"logistic": cv_accuracy(skin_features(skins, t), ok, "logistic", folds, l2=3.0),
               "logistic_calls_by_label": logistic_calls_by_label(skins, ok, labels, t, folds)}
        X = prefixes(skins, int(round(t * 10)))
        for k in kinds:
            t0 = time.monotonic()
            if k in ("lstm", "shipped"):
                row[k] = cv_predictor(skins, labels, ok, t, folds, a.seed, k == "shipped")
            else:
                row[k] = cv_network(X, ok.astype(float), k, folds, a.epochs, a.seed)
            print(f"  {t:g} s {k}: {row[k]:.3f} ({time.monotonic() - t0:.0f} s)", file=sys.stderr)
        res["times_s"][f"{t:g}"] = row
    res["machine"] = machine()
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{n} trials from {', '.join(a.sessions)}: success {100 * ok.mean():.1f} %; "
          f"base rate {res['base_rate']:.3f}; 5-fold CV accuracy, success vs failure, from the "
          "first t s of skin")
    print("t s | logistic (info_probe.py b) | " + " | ".join(kinds))
    for t, row in res["times_s"].items():
        print(f"{t} | {row['logistic']:.3f} | " + " | ".join(f"{row[k]:.3f}" for k in kinds))
    print("the logistic probe's success calls by outcome code (called success / trials):")
    for t, row in res["times_s"].items():
        calls = row["logistic_calls_by_label"]
        print(f"  {t} s: " + ", ".join(f"{c} {d['called_success']}/{d['n']}"
                                       for c, d in calls.items()))
    print(res["machine"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
