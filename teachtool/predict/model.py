"""The failure-prediction network (paper Fig 4D) and ``Predictor``, the network bundled with its
input normalisation. Imports torch; nothing outside ``teachtool.predict`` may import this module
at import time (the UI and the replay import it lazily).

Network: LSTM(hidden1=60, sequence output) -> dropout(0.2) -> LSTM(hidden2=15) -> Linear -> Z.
With ``running_extrema`` the first LSTM also reads each input's running max and min.
The paper's second LSTM is "sequence-to-one": only its last output feeds the regression. The
forward pass here returns Z at *every* step because the LSTM is causal: Z at step k is exactly the
sequence-to-one output of the sequence clipped after sample k. Training reads several clip points
per pass this way, and evaluation reads every data length from one pass.
"""

from __future__ import annotations


import numpy as np
import torch
from torch import nn

from teachtool.predict.config import ModelConfig
from teachtool.predict.dataset import Normaliser


class FailureNet(nn.Module):
    """Two-layer LSTM regressor. Input (B, T, C) normalised skin; output (B, T) Z (1 = failure,
    0 = success), plus (B, T, n_codes) outcome-code logits when the mode head is on."""

    def __init__(self, cfg: ModelConfig, n_codes: int = 0):
        super().__init__()
        self.cfg = cfg
        self.lstm1 = nn.LSTM(cfg.n_net_inputs, cfg.hidden1, batch_first=True)
        self.drop = nn.Dropout(cfg.dropout)
        self.lstm2 = nn.LSTM(cfg.hidden1, cfg.hidden2, batch_first=True)
        self.fc = nn.Linear(cfg.hidden2, 1)
        self.mode = nn.Linear(cfg.hidden2, n_codes) if (cfg.mode_head and n_codes) else None

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        if self.cfg.running_extrema:
            # causal: the max / min over samples 0..k only (padding after a short copy's end
            # only reaches outputs that are never read)
            x = torch.cat([x, torch.cummax(x, dim=1).values, torch.cummin(x, dim=1).values], -1)
        h, _ = self.lstm1(x)
        h, _ = self.lstm2(self.drop(h))
        z = self.fc(h).squeeze(-1)
        logits = self.mode(h) if self.mode is not None else None
        return z, logits


class Predictor:
    """A trained network with its normalisation: what a saved model file holds.

    ``codes``: outcome codes of the mode head's classes (empty without one). ``info``: free
    metadata carried into the file (e.g. training sessions), primitives only.
    """

    def __init__(self, net: FailureNet, norm: Normaliser, codes: list[str] | None = None,
                 info: dict | None = None):
        self.net = net.eval()
        self.norm = norm
        self.codes = list(codes or [])
        self.info = dict(info or {})

    @property
    def config(self) -> ModelConfig:
        return self.net.cfg

    @torch.no_grad()
    def predict_inputs(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Z for every prefix of already-normalised inputs (M, C) -> (M,), and mode
        probabilities (M, n_codes) or None."""
        if inputs.shape[0] == 0:
            return np.zeros(0), None
        self.net.eval()
        z, logits = self.net(torch.from_numpy(np.ascontiguousarray(inputs))[None])
        probs = torch.softmax(logits[0], -1).numpy() if logits is not None else None
        return z[0].numpy().astype(np.float64), probs

    def predict_sequence(self, skin: np.ndarray) -> np.ndarray:
        """(N, 32) raw counts -> (N,) Z after every sample: Z[k] is the prediction from samples
        0..k. NaN for the leading rows that have no skin (see ``dataset``)."""
        skin = np.asarray(skin, dtype=np.float64)
        x = self.norm.transform(skin)
        z, _ = self.predict_inputs(x)
        out = np.full(skin.shape[0], np.nan)
        out[skin.shape[0] - x.shape[0]:] = z
        return out

    def predict(self, skin: np.ndarray) -> float:
        """Z for the whole sequence (the sequence-to-one output)."""
        z = self.predict_sequence(skin)
        return float(z[-1]) if z.size else float("nan")
