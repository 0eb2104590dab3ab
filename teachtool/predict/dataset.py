"""Training data for the failure predictor: labelled sequences, input normalisation, held-out
split and augmentation. numpy only (no torch), so the UI and tests can use it cheaply.

Normalisation (the choice, and why)
-----------------------------------
The barometric skin drifts with temperature and from day to day: the same touch reads a few
hundred ADC counts higher or lower on a warm afternoon (paper: 650 trials over 5 days, offsets
with temperature). Contact itself moves a channel by tens to hundreds of counts around a resting
level of ~6500. So:

* **Per-trial baseline** (removes the temperature/day offset): from each channel, subtract its
  mean over the trial's first ``baseline_samples`` (20) samples, as the original lab code did.
  The hand is still reaching then, so that mean is the resting level of that trial. To make the
  normalisation *causal* (a prediction at sample k must not use samples after k, and the
  streaming predictor must equal batch inference on every prefix), sample k < 20 is referred to
  the running mean of samples 0..k; from sample 19 on, the baseline is fixed. The running mean
  differs from the final one only by the resting noise of a few counts, and training sees exactly
  the same rule.
* **Per-channel scale from the training set**: after baseline removal, divide each channel by
  its standard deviation over the training trials' samples (the first ``clip_max_s`` seconds,
  which is all the network ever sees), floored at ``min_scale_counts`` so an untouched channel
  is not amplified. This puts a squeezed fingertip and a barely bent joint on comparable input
  ranges without reading anything from the trial being predicted except its own baseline.
* **Clip** normalised inputs to +-``input_clip`` so one garbled reading cannot saturate the LSTM.

Rows without skin (NaN, e.g. legacy rows written before the sensor stream started)
---------------------------------------------------------------------------------
A row is *valid* when every selected channel is finite. Rows before the first valid row are
dropped: the trial's time for the predictor starts at its first valid skin row (so clip and
evaluation lengths count from there). After that, a NaN reading holds the channel's previous
value (the skin did not move as far as we know). The streaming predictor applies the same rule
(it returns NaN and does not advance until the first valid row).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from teachtool.errors import UserError
from teachtool.trial_status import trial_problem
from teachtool.types import N_CHANNELS, is_success


@dataclass
class LabelledSequence:
    """One trial as the predictor sees it.

    ``skin``: (N, 32) raw ADC counts (float, NaN where a row had no skin). ``t_s``: (N,) seconds
    since the trial started. ``label``: outcome code ("S1", "F1", ...). ``name``: where it came
    from (session/trial), for messages and the model card.
    """

    skin: np.ndarray
    t_s: np.ndarray
    label: str
    name: str = ""

    @property
    def failure(self) -> bool:
        return not is_success(self.label)


def as_sequences(trials: Iterable, n_skin_channels: int = N_CHANNELS
                 ) -> tuple[list[LabelledSequence], list[str]]:
    """Turn trials into labelled sequences.

    Accepts ``teachtool.session.Trial`` objects (``.meta['label']``, ``.recording.skin``,
    ``.recording.t_s``, ``.path``) or ``LabelledSequence``. Trials without a label, or whose
    data is not a finished trial (``trial_status.trial_problem``: still running, aborted, or
    marked done but cut short), are skipped and their names returned as the second value. A
    recording with another channel count raises UserError naming the trial.
    """
    out: list[LabelledSequence] = []
    skipped: list[str] = []
    for tr in trials:
        if isinstance(tr, LabelledSequence):
            seq = tr
        else:
            meta = getattr(tr, "meta", {}) or {}
            label = meta.get("label")
            path = getattr(tr, "path", None)
            name = str(path) if path is not None else f"trial {getattr(tr, 'index', '?')}"
            rec = tr.recording
            if not label or trial_problem(meta, len(rec.t_s)):
                skipped.append(name)
                continue
            seq = LabelledSequence(np.asarray(rec.skin, dtype=np.float64),
                                   np.asarray(rec.t_s, dtype=np.float64), str(label), name)
        if seq.skin.ndim != 2 or seq.skin.shape[1] != n_skin_channels:
            raise UserError(
                f"{seq.name}: skin has shape {seq.skin.shape}, expected (N, {n_skin_channels})")
        out.append(seq)
    return out, skipped


def estimate_rate_hz(t_s: np.ndarray) -> float:
    """Sampling rate from timestamps (1 / median step), Hz; NaN when fewer than 2 samples."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size < 2:
        return float("nan")
    dt = np.median(np.diff(t))
    return float(1.0 / dt) if dt > 0 else float("nan")


def check_rate(seqs: Sequence[LabelledSequence], rate_hz: float, tol: float = 0.25) -> None:
    """Refuse (UserError) a trial sampled at a rate more than ``tol`` (fraction) off ``rate_hz``:
    clip lengths and the decision warm-up are counted in samples."""
    for s in seqs:
        r = estimate_rate_hz(s.t_s)
        if np.isfinite(r) and abs(r / rate_hz - 1.0) > tol:
            raise UserError(f"{s.name}: sampled at {r:.2f} Hz, the predictor works at "
                            f"{rate_hz:g} Hz; resample it or train at that rate")


def clean_skin(skin: np.ndarray, channels: Sequence[int]) -> tuple[np.ndarray, int]:
    """Select ``channels`` and apply the NaN rule of the module docstring.

    Returns ``(x, first)``: x is (M, C) float64 counts with no NaN, ``first`` the index of the
    first valid row in the input (M = N - first; M = 0 when no row is valid)."""
    x = np.asarray(skin, dtype=np.float64)[:, list(channels)]
    valid = np.isfinite(x).all(axis=1)
    if not valid.any():
        return np.zeros((0, x.shape[1])), x.shape[0]
    first = int(np.argmax(valid))
    x = x[first:].copy()
    bad = ~np.isfinite(x)
    if bad.any():
        # hold the previous value: index of the last finite row, per channel
        idx = np.where(bad, 0, np.arange(x.shape[0])[:, None])
        np.maximum.accumulate(idx, axis=0, out=idx)
        x = np.take_along_axis(x, idx, axis=0)
    return x, first


def causal_baseline(x: np.ndarray, n: int) -> np.ndarray:
    """(M, C) baseline per row: mean of rows 0..min(k, n-1). See the module docstring."""
    m = x.shape[0]
    k = min(m, n)
    out = np.empty_like(x)
    if m == 0:
        return out
    run = np.cumsum(x[:k], axis=0) / np.arange(1, k + 1)[:, None]
    out[:k] = run
    out[k:] = run[-1]
    return out


@dataclass
class Normaliser:
    """Per-trial baseline removal and per-channel scaling (module docstring).

    ``scale_counts``: (C,) ADC counts per normalised unit, one per selected channel.
    """

    channels: tuple[int, ...]
    scale_counts: np.ndarray
    baseline_samples: int = 20
    input_clip: float = 10.0

    def transform(self, skin: np.ndarray) -> np.ndarray:
        """(N, 32) raw counts -> (M, C) float32 network inputs (leading invalid rows dropped)."""
        x, _ = clean_skin(skin, self.channels)
        if x.shape[0] == 0:
            return np.zeros((0, len(self.channels)), dtype=np.float32)
        z = (x - causal_baseline(x, self.baseline_samples)) / self.scale_counts
        np.clip(z, -self.input_clip, self.input_clip, out=z)
        return z.astype(np.float32)

    @classmethod
    def fit(cls, seqs: Sequence[LabelledSequence], channels: Sequence[int],
            baseline_samples: int = 20, max_samples: int | None = None,
            min_scale_counts: float = 5.0, input_clip: float = 10.0) -> "Normaliser":
        """Scale = std of baseline-removed counts over ``seqs`` (first ``max_samples`` valid rows
        of each), floored at ``min_scale_counts``."""
        chans = tuple(int(c) for c in channels)
        s1 = np.zeros(len(chans))
        s2 = np.zeros(len(chans))
        n = 0
        for s in seqs:
            x, _ = clean_skin(s.skin, chans)
            if max_samples is not None:
                x = x[:max_samples]
            if x.shape[0] == 0:
                continue
            d = x - causal_baseline(x, baseline_samples)
            s1 += d.sum(axis=0)
            s2 += (d * d).sum(axis=0)
            n += x.shape[0]
        if n == 0:
            raise UserError("no trial has any valid skin row: nothing to normalise")
        mean = s1 / n
        std = np.sqrt(np.maximum(s2 / n - mean * mean, 0.0))
        return cls(chans, np.maximum(std, min_scale_counts), int(baseline_samples),
                   float(input_clip))

    def to_dict(self) -> dict:
        return {"channels": list(self.channels),
                "scale_counts": [float(v) for v in self.scale_counts],
                "baseline_samples": int(self.baseline_samples),
                "input_clip": float(self.input_clip)}

    @classmethod
    def from_dict(cls, d: dict) -> "Normaliser":
        return cls(tuple(int(c) for c in d["channels"]),
                   np.asarray(d["scale_counts"], dtype=np.float64),
                   int(d["baseline_samples"]), float(d["input_clip"]))


def check_held_out(held_out: float, labels: list[str]) -> None:
    """Refuse a held-out share the trials cannot give, instead of shrinking it silently (a
    ``--held-out 1000`` of 30 trials used to leave a handful to train on): each outcome code
    keeps at least one training trial, and a count must be whole. Here, without torch, so the
    UI's Train screen previews the split with the very refusal training would give."""
    if held_out >= 1 and not float(held_out).is_integer():
        raise UserError(f"held-out {held_out:g}: a count of trials must be a whole number (a "
                        "fraction must be below 1)")
    n, n_codes = len(labels), len(set(labels))
    want = int(round(held_out * n)) if held_out < 1 else int(held_out)
    most = n - n_codes
    if want > most:
        raise UserError(f"held-out {held_out:g} asks for {want} of the {n} usable trials; with "
                        f"{n_codes} outcome codes at most {most} can be held out (each code "
                        "keeps one training trial)")


def split_held_out(labels: Sequence[str], held_out: float, seed: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Stratified, seeded split of trial indices into (train, held_out).

    ``held_out`` < 1 is a fraction, >= 1 a count. Each label gets its share by largest
    remainder; a label with a single trial stays in training."""
    labels = list(labels)
    n = len(labels)
    want = int(round(held_out * n)) if held_out < 1 else int(held_out)
    want = max(0, min(want, n - 1)) if n else 0
    rng = np.random.default_rng([int(seed), 0x5EED])
    groups: dict[str, list[int]] = {}
    for i, lab in enumerate(labels):
        groups.setdefault(lab, []).append(i)
    codes = sorted(groups)
    quota = {c: want * len(groups[c]) / n for c in codes} if n else {}
    take = {c: min(int(np.floor(quota[c])), len(groups[c]) - 1) for c in codes}
    rest = want - sum(take.values())
    for c in sorted(codes, key=lambda c: -(quota[c] - np.floor(quota[c]))):
        if rest <= 0:
            break
        if take[c] < len(groups[c]) - 1:
            take[c] += 1
            rest -= 1
    test: list[int] = []
    for c in codes:
        idx = np.array(groups[c])
        rng.shuffle(idx)
        test.extend(int(i) for i in idx[:take[c]])
    test_arr = np.array(sorted(test), dtype=np.int64)
    train_arr = np.setdiff1d(np.arange(n), test_arr)
    return train_arr, test_arr


@dataclass
class AugmentedBatch:
    """One optimiser step's worth of augmented copies.

    ``x``: (B, T, C) float32 normalised inputs with noise; ``clip_idx``: (B, K) index of the last
    sample of each clip (the output read there is the prediction for the clipped sequence);
    ``target``: (B,) 1.0 failure / 0.0 success; ``code``: (B,) outcome-code class index."""

    x: np.ndarray
    clip_idx: np.ndarray
    target: np.ndarray
    code: np.ndarray


@dataclass
class Augmenter:
    """The paper's augmentation: every epoch, each training trial yields ``augment_factor``
    clipped copies, as ``augment_factor / clips_per_draw`` noisy copies each read at
    ``clips_per_draw`` random clip lengths in [clip_min, clip_max] samples.

    ``inputs``: normalised (M_i, C) arrays, already truncated to ``clip_max`` samples.
    Noise std at sample k is ``noise_std * exp(-k / (noise_tau_s * rate_hz))``.
    """

    inputs: list[np.ndarray]
    target: np.ndarray
    code: np.ndarray
    rate_hz: float
    clip_min: int
    clip_max: int
    augment_factor: int = 80
    clips_per_draw: int = 10
    noise_std: float = 0.3
    noise_tau_s: float = 3.0
    _order: np.ndarray = field(init=False, repr=False, default=None)

    @property
    def draws(self) -> int:
        return self.augment_factor // self.clips_per_draw

    def n_copies(self) -> int:
        return len(self.inputs) * self.draws

    def batches(self, batch_size: int, rng: np.random.Generator):
        """Yield AugmentedBatch for one epoch, in a random order. Copies are grouped by
        similar length (shuffled buckets) so little padding is computed."""
        n = len(self.inputs)
        copies = np.repeat(np.arange(n), self.draws)
        rng.shuffle(copies)
        lengths = np.array([self.inputs[i].shape[0] for i in copies])
        # stable sort by length of a shuffled order: equal-length copies stay shuffled
        copies = copies[np.argsort(lengths, kind="stable")]
        starts = np.arange(0, len(copies), batch_size)
        rng.shuffle(starts)
        for s in starts:
            yield self._make(copies[s:s + batch_size], rng)

    def _make(self, idx: np.ndarray, rng: np.random.Generator) -> AugmentedBatch:
        lens = np.array([self.inputs[i].shape[0] for i in idx])
        t_max = int(lens.max())
        c = self.inputs[int(idx[0])].shape[1]
        x = np.zeros((len(idx), t_max, c), dtype=np.float32)
        for b, i in enumerate(idx):
            x[b, :lens[b]] = self.inputs[int(i)]
        k = np.arange(t_max)
        std = self.noise_std * np.exp(-k / (self.noise_tau_s * self.rate_hz))
        x += (rng.standard_normal(x.shape) * std[None, :, None]).astype(np.float32)
        hi = np.minimum(lens, self.clip_max)
        lo = np.minimum(self.clip_min, hi)
        # integers uniform in [lo, hi] per row, as clip lengths; index = length - 1
        u = rng.random((len(idx), self.clips_per_draw))
        length = lo[:, None] + np.floor(u * (hi - lo + 1)[:, None]).astype(np.int64)
        return AugmentedBatch(x, length - 1, self.target[idx], self.code[idx])
