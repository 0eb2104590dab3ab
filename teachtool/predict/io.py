"""Saving and loading predictor files (``models/NAME.pt``) without pickle code execution.

The file is ``torch.save`` of a plain dict: a format tag, the model config and normalisation as
lists and numbers, the outcome codes, and the ``state_dict`` tensors. It is read back with
``torch.load(..., weights_only=True)``, whose unpickler only rebuilds tensors and plain
containers, so a file that carries any other object is refused instead of run. Writes go to a
temporary file that is renamed over the target, so a crash never leaves half a model.

A file that is not a predictor, is damaged, or was made for another skin (channel count) raises
``UserError`` with a message naming the file and what is wrong.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch

from teachtool.errors import UserError
from teachtool.predict.config import MODEL_RANGES, ModelConfig
from teachtool.ranges import Range, RangeError
from teachtool.predict.dataset import Normaliser
from teachtool.predict.model import FailureNet, Predictor

FORMAT = "teachtool-failure-predictor"
VERSION = 1


def save_model(pred: Predictor, path: str | os.PathLike) -> Path:
    """Write ``pred`` to ``path`` (parent folders created). Returns the path."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "model_config": pred.config.to_dict(),
        "normaliser": pred.norm.to_dict(),
        "codes": list(pred.codes),
        "info": dict(pred.info),
        "state_dict": {k: v.detach().cpu().clone() for k, v in pred.net.state_dict().items()},
    }
    from teachtool.files import atomic_file, storage_errors

    with storage_errors(path.parent, "cannot create the folder"):
        path.parent.mkdir(parents=True, exist_ok=True)
    # Serialised in memory first: torch's zip writer turns a refused write into a RuntimeError
    # about file positions, while a plain write raises the OSError that names the disk's
    # problem. (Weights are small: the paper's net is about 20 k parameters.)
    import io

    buf = io.BytesIO()
    torch.save(payload, buf)
    # write-then-rename: a full disk leaves the old weights (if any) and no temp file
    with atomic_file(path, "wb") as f:
        f.write(buf.getbuffer())
    return path


def load_model(path: str | os.PathLike, expect_channels: int | None = None) -> Predictor:
    """Read a predictor file. ``expect_channels``: the skin's channel count (32 for this hand);
    a model made for another count is refused."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such model file (train one with 'teachtool train')")
    try:
        with warnings.catch_warnings():  # a foreign pickle protocol is refused below anyway
            warnings.simplefilter("ignore")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # damaged zip, truncated file, or a non-weights object refused
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        if "weights_only" in str(e) or "Weights only" in str(e):
            raise UserError(f"{path}: refused: the file holds objects other than tensors and "
                            "plain data (not a teachtool model, or tampered with)") from None
        raise UserError(f"{path}: not a readable model file ({msg[:160]})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise UserError(f"{path}: not a teachtool failure-predictor file")
    if payload.get("version") != VERSION:
        raise UserError(f"{path}: model file version {payload.get('version')!r}, this teachtool "
                        f"reads version {VERSION}")
    try:
        cfg = ModelConfig.from_dict(payload["model_config"])
        cfg.validate()
        norm = Normaliser.from_dict(payload["normaliser"])
        codes = [str(c) for c in payload.get("codes", [])]
        state = payload["state_dict"]
    except RangeError as e:
        raise UserError(f"{path}: {e}") from None
    except (KeyError, TypeError, ValueError) as e:
        raise UserError(f"{path}: model file is missing or has a bad field ({e})") from None
    _check_normaliser(path, norm)
    if expect_channels is not None and cfg.n_skin_channels != expect_channels:
        raise UserError(f"{path}: model was trained for a {cfg.n_skin_channels}-channel skin, "
                        f"this skin has {expect_channels} channels")
    if tuple(norm.channels) != tuple(cfg.channels) or \
            np.asarray(norm.scale_counts).shape != (cfg.n_inputs,):
        raise UserError(f"{path}: normalisation does not match the model's {cfg.n_inputs} inputs")
    if any(not 0 <= c < cfg.n_skin_channels for c in cfg.channels):
        raise UserError(f"{path}: model inputs name channels outside 0..{cfg.n_skin_channels - 1}")
    if not isinstance(state, dict):
        raise UserError(f"{path}: state_dict is not a mapping of weights")
    for name, t in state.items():
        # NaN or infinite weights make every prediction NaN: refuse them when read, naming one.
        if isinstance(t, torch.Tensor) and t.is_floating_point() and not torch.isfinite(t).all():
            raise UserError(f"{path}: weight {name!r} holds NaN or infinite values")
    net = FailureNet(cfg, n_codes=len(codes))
    try:
        net.load_state_dict(state, strict=True)
    except (RuntimeError, TypeError, AttributeError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UserError(f"{path}: weights do not fit the model described in the file "
                        f"({first[:200]})") from None
    return Predictor(net, norm, codes, payload.get("info") or {})


def _check_normaliser(path: Path, norm: Normaliser) -> None:
    """The normalisation's numbers in the ranges a model config documents: every scale finite
    and above 0 counts (a zero scale divides by zero), the clip and baseline in range."""
    try:
        MODEL_RANGES["baseline_samples"].check(norm.baseline_samples, "normaliser.baseline_samples")
        MODEL_RANGES["input_clip"].check(norm.input_clip, "normaliser.input_clip")
        scale = Range(0.0, 1e9, "counts", lo_open=True)
        for j, v in enumerate(np.asarray(norm.scale_counts, dtype=np.float64).reshape(-1)):
            scale.check(float(v), f"normaliser.scale_counts[{j}]")
    except RangeError as e:
        raise UserError(f"{path}: {e}") from None
