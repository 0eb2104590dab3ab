"""Accuracy of a predictor against data length (paper Fig 6A) and per outcome code. Imports torch
through ``model``; only ``teachtool.predict`` and lazily-importing callers use it.

A trial's prediction "with L seconds of data" is Z after its first round(L * rate_hz) valid
samples (the sequence-to-one output of the clipped sequence); a trial shorter than that is read
at its last sample. Predicted failure means Z > 0.5. Accuracy at L is the fraction of trials whose
prediction matches their label (failure = any code not starting with "S").
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from teachtool.predict.dataset import LabelledSequence
from teachtool.predict.model import Predictor
from teachtool.types import LEGACY_MODE_CODES

THRESHOLD = 0.5


def predict_at_lengths(pred: Predictor, seqs: Sequence[LabelledSequence],
                       lengths_s: Sequence[float]) -> tuple[np.ndarray, list[np.ndarray | None]]:
    """Z of every trial at every length: (n_trials, n_lengths), NaN for a trial with no valid
    skin row; and per trial the mode-head probabilities at each length (or None)."""
    rate = pred.config.rate_hz
    idx_len = np.array([max(1, int(round(s * rate))) for s in lengths_s])
    z = np.full((len(seqs), len(idx_len)), np.nan)
    probs: list[np.ndarray | None] = []
    for i, s in enumerate(seqs):
        x = pred.norm.transform(s.skin)
        if x.shape[0] == 0:
            probs.append(None)
            continue
        zz, pp = pred.predict_inputs(x)
        at = np.minimum(idx_len, x.shape[0]) - 1
        z[i] = zz[at]
        probs.append(pp[at] if pp is not None else None)
    return z, probs


def evaluate(pred: Predictor, seqs: Sequence[LabelledSequence],
             lengths_s: Sequence[float] = tuple(float(s) for s in range(5, 16))) -> dict:
    """A report dict (JSON/TOML-ready): ``lengths_s``, ``accuracy`` per length, ``by_label``
    {code: {n, accuracy per length, mean_z per length}}, confusion counts at the longest
    length, ``majority_class`` / ``majority_accuracy`` (what always guessing the commoner
    outcome would score), and ``mode_accuracy`` per length when the model has a mode head.
    ``legacy_mode_code`` is the original lab's class number (0 success, 1 rolling, 2 grip
    failure; -1 for codes it had none for)."""
    lengths_s = [float(s) for s in lengths_s]
    z, probs = predict_at_lengths(pred, seqs, lengths_s)
    fail = np.array([s.failure for s in seqs], dtype=bool)
    ok = np.isfinite(z).all(axis=1)
    predicted = z > THRESHOLD
    correct = predicted == fail[:, None]
    rep: dict = {
        "n_trials": int(ok.sum()),
        "n_without_skin": int((~ok).sum()),
        "lengths_s": lengths_s,
        "accuracy": [_frac(correct[ok, j]) for j in range(len(lengths_s))],
        "by_label": {},
    }
    if ok.any():
        # What always guessing the commoner outcome scores: the accuracy to beat.
        share = float(np.mean(fail[ok]))
        rep["majority_class"] = "failure" if share >= 0.5 else "success"
        rep["majority_accuracy"] = max(share, 1.0 - share)
    labels = np.array([s.label for s in seqs])
    for code in sorted(set(labels[ok])):
        m = ok & (labels == code)
        rep["by_label"][code] = {
            "n": int(m.sum()),
            "failure": bool(fail[m][0]),
            "legacy_mode_code": LEGACY_MODE_CODES.get(code, -1),
            "accuracy": [_frac(correct[m, j]) for j in range(len(lengths_s))],
            "mean_z": [float(np.mean(z[m, j])) for j in range(len(lengths_s))],
        }
    last = len(lengths_s) - 1
    if ok.any():
        pf, tf = predicted[ok, last], fail[ok]
        rep["confusion_at_longest"] = {
            "true_failure_pred_failure": int((pf & tf).sum()),
            "true_failure_pred_success": int((~pf & tf).sum()),
            "true_success_pred_failure": int((pf & ~tf).sum()),
            "true_success_pred_success": int((~pf & ~tf).sum()),
        }
    if pred.codes and any(p is not None for p in probs):
        acc = []
        for j in range(len(lengths_s)):
            hits = [pred.codes[int(np.argmax(p[j]))] == s.label
                    for p, s in zip(probs, seqs) if p is not None]
            acc.append(_frac(np.array(hits)))
        rep["mode_codes"] = list(pred.codes)
        rep["mode_accuracy"] = acc
    return rep


def _frac(a: np.ndarray) -> float | None:
    return float(np.mean(a)) if a.size else None
