"""The model card: a human-readable TOML file beside the weights (``models/NAME.toml`` next to
``models/NAME.pt``) saying what the model takes as input, how inputs are normalised, its
architecture, what it was trained on, and how well it did on held-out trials by data length.
Imports no torch (the UI reads cards to list models without loading them).

The weights file is self-contained (it carries its own config and normalisation); the card is
for people and for listing, and ``read_card`` is forgiving of a missing card.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path

import tomli_w

from teachtool.errors import FileFormatError

NORMALISATION_TEXT = (
    "per-trial baseline: each channel minus its mean over the trial's first baseline_samples "
    "valid samples (running mean before that many exist, so it is causal); divided by the "
    "per-channel scale_counts (std of baseline-removed counts over the training trials, floored "
    "at min_scale_counts); clipped to +-input_clip. Rows before the first valid skin row are "
    "dropped; later NaN readings hold the previous value."
)


def card_path(weights: str | os.PathLike) -> Path:
    """``models/NAME.pt`` -> ``models/NAME.toml``."""
    return Path(weights).with_suffix(".toml")


def _counts(seqs) -> dict[str, int]:
    return dict(sorted(Counter(s.label for s in seqs).items()))


def build_card(pred, cfg, seed: int, train, test, skipped: list[str], held: dict | None,
               history: list[dict], train_time_s: float, sources: list[str]) -> dict:
    """The card as a dict (see module docstring). ``pred`` is a ``model.Predictor``; ``cfg`` a
    ``TrainConfig``; ``train``/``test`` the labelled sequences of each part."""
    m = pred.config
    card = {
        "card_version": 1,
        "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "task": "failure prediction: Z = 1 failure, 0 success; predicted failure when Z > 0.5",
        "inputs": {
            "kind": "skin",
            "unit": "ADC counts",
            "rate_hz": m.rate_hz,
            "n_skin_channels": m.n_skin_channels,
            "channels": list(m.channels),
        },
        "normalisation": {
            "method": NORMALISATION_TEXT,
            "baseline_samples": pred.norm.baseline_samples,
            "min_scale_counts": m.min_scale_counts,
            "input_clip": pred.norm.input_clip,
            "scale_counts": [round(float(v), 4) for v in pred.norm.scale_counts],
        },
        "architecture": {
            "layers": ("channels, running max, running min -> " if m.running_extrema else "")
                      + f"LSTM({m.n_net_inputs}->{m.hidden1}, sequence) -> dropout({m.dropout}) -> "
                      f"LSTM({m.hidden2}, last output) -> Linear(1)"
                      + (f" + mode head Linear({len(pred.codes)})" if pred.codes else ""),
            "hidden1": m.hidden1,
            "hidden2": m.hidden2,
            "dropout": m.dropout,
            "mode_head": bool(pred.codes),
            "running_extrema": bool(m.running_extrema),
            "mode_codes": list(pred.codes),
        },
        "training": {
            "sources": list(sources),
            "seed": int(seed),
            "epochs": cfg.epochs,
            "batch_size": cfg.batch_size,
            "lr": cfg.lr,
            "augment_factor": cfg.augment_factor,
            "clips_per_draw": cfg.clips_per_draw,
            "clip_s": [cfg.clip_min_s, cfg.clip_max_s],
            "noise_std": cfg.noise_std,
            "noise_tau_s": cfg.noise_tau_s,
            "n_train": len(train),
            "n_held_out": len(test),
            "train_labels": _counts(train),
            "held_out_labels": _counts(test),
            "n_skipped": len(skipped),
            "skipped": list(skipped)[:50],
            "train_time_s": round(train_time_s, 1),
            "loss_curve": [_round(_num(h["train_loss"]), 5) for h in history],
            "held_out_loss_curve": [_round(_num(h["held_out_loss"]), 5) for h in history],
        },
    }
    if held is not None:
        card["held_out"] = _round(_clean(held), 4)
    return card


def _round(obj, nd: int):
    """Floats rounded to ``nd`` decimals, through dicts and lists (a card is for reading)."""
    if isinstance(obj, dict):
        return {k: _round(v, nd) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_round(v, nd) for v in obj]
    if isinstance(obj, float) and math.isfinite(obj):
        return round(obj, nd)
    return obj


def _num(v):
    return float("nan") if v is None else float(v)


def _clean(obj):
    """TOML has no null: None -> nan in numbers, dropped in tables."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_num(v) if v is None else _clean(v) for v in obj]
    if isinstance(obj, float) and math.isnan(obj):
        return obj
    return obj


_ARRAY = re.compile(r"\[\n((?:[ ]+[^\[\]{}\n]+,\n)+)[ ]*\]")


def _compact_arrays(text: str, width: int = 96) -> str:
    """tomli_w puts every array item on its own line; a card with 32 scales and loss curves
    reads better with arrays of scalars packed onto lines of ``width`` characters."""

    def pack(m: re.Match) -> str:
        items = [ln.strip()[:-1] for ln in m.group(1).splitlines()]
        one = "[" + ", ".join(items) + "]"
        if len(one) <= width - 30:
            return one
        lines, cur = [], ""
        for it in items:
            if cur and len(cur) + len(it) + 2 > width - 4:
                lines.append(cur)
                cur = ""
            cur = f"{cur}, {it}" if cur else it
        lines.append(cur)
        return "[\n" + ",\n".join("    " + ln for ln in lines) + ",\n]"

    out = _ARRAY.sub(pack, text)
    return out if tomllib.loads(out) == tomllib.loads(text) else text


def write_card(card: dict, path: str | os.PathLike) -> Path:
    """Write ``card`` as TOML (write-then-rename)."""
    from teachtool.files import atomic_file, storage_errors

    path = Path(path)
    with storage_errors(path.parent, "cannot create the folder"):
        path.parent.mkdir(parents=True, exist_ok=True)
    text = _compact_arrays(tomli_w.dumps(_clean(card)))
    with atomic_file(path) as f:
        f.write(text)
    return path


def read_card(path: str | os.PathLike) -> dict | None:
    """The card beside a weights file (or at a .toml path); None when there is none."""
    p = Path(path)
    if p.suffix != ".toml":
        p = card_path(p)
    if not p.is_file():
        return None
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise FileFormatError(p, f"model card is not valid TOML ({e})") from None


def trained_plans(card: dict | None) -> list[str]:
    """The plans (``replay.plan_fingerprint``, first 12 hex digits) a card says its training
    trials replayed: ``plans`` of each ``training.sessions`` entry, sorted. Empty for a card
    written before cards listed them, for synthetic or imported trials, and for a card that is
    not shaped as ``build_card`` writes it (nothing to compare is not an error)."""
    training = (card or {}).get("training")
    entries = training.get("sessions") if isinstance(training, dict) else None
    lists = [d["plans"] for d in (entries if isinstance(entries, list) else [])
             if isinstance(d, dict) and isinstance(d.get("plans"), list)]
    return sorted({p for ps in lists for p in ps if isinstance(p, str)})


def untrained_plan_warning(model_path: str | os.PathLike, plan_sha1: str) -> str | None:
    """A warning when the card beside ``model_path`` lists the plans its training trials
    replayed and ``plan_sha1`` (``replay.plan_fingerprint`` of a batch about to run) is not one
    of them: the predictor would gate grasps of another template, demonstration or object than
    it learnt from, and what the skin shows of a grasp changes with all three, so a recovery
    would fire on untested guesses. None when the card lists no plans or cannot be read (the
    weights are checked elsewhere; the card is for people)."""
    try:
        trained = trained_plans(read_card(model_path))
    except (FileFormatError, OSError, ValueError):  # not TOML, unreadable, not UTF-8
        return None
    if not trained or plan_sha1[:12] in trained:
        return None
    return (f"{Path(model_path).name} was trained on trials of plan {'/'.join(trained)}; this "
            f"batch replays plan {plan_sha1[:12]} (another template, demonstration or "
            "adaptation to another object), so its predictions here are untested: check it "
            "first with 'teachtool eval' on a batch of these trials, or train on them")
