"""Streaming inference: one predictor step per new skin sample, carrying the LSTM state, instead of
re-running the network over the whole prefix at every sample.

The step runs in numpy (float64) on weights copied out of the torch model: at batch size 1 and
these layer sizes, a torch call costs several hundred microseconds of dispatch overhead per
sample, while the whole numpy step costs tens. torch is needed only to read the model file.

What Z is during the first samples: the per-trial baseline is the running mean of the samples so
far until ``baseline_samples`` (20) have arrived, then fixed (see ``dataset``). Z is therefore
defined from the very first valid sample, and equals the batch prediction on every prefix, the
first 20 samples included. Before the first valid skin row (a row with NaN, legacy recordings)
``step`` returns NaN and does not advance; after it, a NaN reading holds the channel's previous
value, exactly as in batch inference.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from teachtool.predict.model import Predictor


def _lstm_params(lstm) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Weights of a one-layer torch LSTM, rescaled so one tanh computes every gate:
    sigmoid(x) = 0.5 * tanh(x / 2) + 0.5 for the i, f, o gates (torch order i, f, g, o)."""
    h = lstm.hidden_size
    wx = lstm.weight_ih_l0.detach().double().numpy().copy()
    wh = lstm.weight_hh_l0.detach().double().numpy().copy()
    b = (lstm.bias_ih_l0 + lstm.bias_hh_l0).detach().double().numpy().copy()
    pre = np.full(4 * h, 0.5)
    pre[2 * h:3 * h] = 1.0
    mul = pre.copy()          # 0.5 for sigmoid gates, 1 for the candidate
    add = np.where(pre == 0.5, 0.5, 0.0)
    return wx * pre[:, None], wh * pre[:, None], b * pre, mul, add, h


class StreamingPredictor:
    """Stateful per-sample predictor. ``StreamingPredictor(path_or_predictor)``; per trial:
    ``reset()``, then ``step(skin_counts)`` for each new sample, which returns Z (float; NaN
    until the first valid skin row)."""

    def __init__(self, model: Predictor | str | os.PathLike, expect_channels: int | None = None):
        if not isinstance(model, Predictor):
            from teachtool.predict.io import load_model

            model = load_model(Path(model), expect_channels=expect_channels)
        elif expect_channels is not None and model.config.n_skin_channels != expect_channels:
            from teachtool.errors import UserError

            raise UserError(f"model was trained for a {model.config.n_skin_channels}-channel "
                            f"skin, this skin has {expect_channels} channels")
        self.predictor = model
        cfg = model.config
        net = model.net
        self.n_skin_channels = cfg.n_skin_channels
        self._chans = np.asarray(cfg.channels, dtype=np.intp)
        self._scale = np.asarray(model.norm.scale_counts, dtype=np.float64)
        self._nbase = int(model.norm.baseline_samples)
        self._clip = float(model.norm.input_clip)
        self._extrema = bool(cfg.running_extrema)
        self._wx1, self._wh1, self._b1, self._m1, self._a1, self._h1n = _lstm_params(net.lstm1)
        self._wx2, self._wh2, self._b2, self._m2, self._a2, self._h2n = _lstm_params(net.lstm2)
        self._wf = net.fc.weight.detach().double().numpy()[0].copy()
        self._bf = float(net.fc.bias.detach().double().numpy()[0])
        if net.mode is not None:
            self._wm = net.mode.weight.detach().double().numpy().copy()
            self._bm = net.mode.bias.detach().double().numpy().copy()
        else:
            self._wm = None
        self.reset()

    def reset(self) -> None:
        """Start a new trial: clear the baseline, the held values and the LSTM state."""
        c = len(self._chans)
        self._sum = np.zeros(c)
        self._base = np.zeros(c)
        self._last = np.zeros(c)
        self._max = np.full(c, -np.inf)
        self._min = np.full(c, np.inf)
        self.n = 0  # valid samples consumed
        self._h1 = np.zeros(self._h1n)
        self._c1 = np.zeros(self._h1n)
        self._h2 = np.zeros(self._h2n)
        self._c2 = np.zeros(self._h2n)
        self.z = float("nan")

    @staticmethod
    def _cell(x, h, c, wx, wh, b, mul, add):
        g = wx @ x
        g += wh @ h
        g += b
        np.tanh(g, out=g)
        g *= mul
        g += add
        n = h.shape[0]
        c = g[n:2 * n] * c + g[:n] * g[2 * n:3 * n]
        h = g[3 * n:] * np.tanh(c)
        return h, c

    def step(self, skin_counts) -> float:
        """Consume one sample of raw counts (the full skin row, ``n_skin_channels`` values, or
        None / NaN where the sample has no skin reading); returns Z after it (1 = failure,
        0 = success)."""
        if skin_counts is None:  # a sample without a skin reading
            row = np.full(self.n_skin_channels, np.nan)
        else:
            row = np.asarray(skin_counts, dtype=np.float64)
        if row.shape != (self.n_skin_channels,):
            raise ValueError(f"expected {self.n_skin_channels} skin values, got {row.shape}")
        x = row[self._chans]
        bad = ~np.isfinite(x)
        if bad.any():
            if self.n == 0:
                return float("nan")
            x[bad] = self._last[bad]
        self._last = x
        if self.n < self._nbase:
            self._sum += x
            self._base = self._sum / (self.n + 1)
        self.n += 1
        u = (x - self._base) / self._scale
        np.clip(u, -self._clip, self._clip, out=u)
        if self._extrema:
            np.maximum(self._max, u, out=self._max)
            np.minimum(self._min, u, out=self._min)
            u = np.concatenate([u, self._max, self._min])
        self._h1, self._c1 = self._cell(u, self._h1, self._c1, self._wx1, self._wh1, self._b1,
                                        self._m1, self._a1)
        self._h2, self._c2 = self._cell(self._h1, self._h2, self._c2, self._wx2, self._wh2,
                                        self._b2, self._m2, self._a2)
        self.z = float(self._wf @ self._h2 + self._bf)
        return self.z

    def mode_probs(self) -> dict[str, float] | None:
        """Outcome-code probabilities after the last step (models with a mode head), else None."""
        if self._wm is None or self.n == 0:
            return None
        logit = self._wm @ self._h2 + self._bm
        p = np.exp(logit - logit.max())
        p /= p.sum()
        return {c: float(v) for c, v in zip(self.predictor.codes, p)}
