"""Training recipes of the predictor compared on validation sessions, in one process.

Trains one model (``teachtool.predict.train.train_model``, the CLI's trainer) on the training
sessions with the recipe given, then prints its accuracy at 6 / 7 / 8 / 9 / 15 s of trajectory
time (t = sample index / 10 Hz from the first replayed sample; failure predicted when Z > 0.5,
as ``teachtool eval``) on each validation session and their mean. The recipe is a JSON object
of ``TrainConfig`` fields, ``"model": {ModelConfig fields}`` and one recipe the product does not
offer, ``"focus": [lo_s, hi_s, share]``: that share of the clip points of every augmented copy
drawn uniformly in lo_s..hi_s instead of the whole 5-15 s (training weighted to the decision
window). ``{}`` is the shipped recipe: trained on make_shipped.sh's batches it gives weights
equal to ``models/sample.pt``'s.

Usage (sessions made with ``teachtool trials NAME --n N --seed S`` on fresh copies of
``sessions/sample``, as make_shipped.sh and fresh_accuracy.sh make them):
  python benchmarks/train_recipes.py --train S/train650 S/train650b --val S/val600 S/val601 \
      --recipe '{"epochs": 8}' --seed 1 [--name ep8] [--out m.pt]

About 40 s per 1300 training trials and 4 epochs on one core (torch 2.13 CPU). Use validation
sessions that no figure quoted as fresh uses: choosing a recipe on them makes them spent.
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
from machine import machine  # noqa: E402  (benchmarks/machine.py)

LENGTHS_S = (6.0, 7.0, 8.0, 9.0, 15.0)


def focus_clips(lo_s: float, hi_s: float, share: float):
    """Patch the augmenter so ``share`` of the clip points fall in lo_s..hi_s (this process).
    Returns a function that undoes the patch."""
    import teachtool.predict.dataset as dataset

    make = dataset.Augmenter._make

    def _make(self, idx, rng):
        b = make(self, idx, rng)
        lens = np.array([self.inputs[i].shape[0] for i in idx])
        lo = np.minimum(int(round(lo_s * self.rate_hz)), lens)
        hi = np.minimum(int(round(hi_s * self.rate_hz)), lens)
        u = rng.random(b.clip_idx.shape)
        length = lo[:, None] + np.floor(u * (hi - lo + 1)[:, None]).astype(np.int64)
        pick = rng.random(b.clip_idx.shape) < share
        b.clip_idx = np.where(pick, length - 1, b.clip_idx)
        return b

    dataset.Augmenter._make = _make

    def undo() -> None:
        dataset.Augmenter._make = make

    return undo


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", nargs="+", required=True, help="training session folders")
    ap.add_argument("--val", nargs="+", required=True, help="validation session folders")
    ap.add_argument("--recipe", default="{}", help="JSON: TrainConfig fields, model, focus")
    ap.add_argument("--seed", type=int, default=0, help="training seed (default 0, shipped)")
    ap.add_argument("--name", default="", help="row name in the output")
    ap.add_argument("--out", default=None, help="also save the model there")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    from teachtool.errors import UserError
    from teachtool.predict.config import TrainConfig
    from teachtool.predict.dataset import as_sequences
    from teachtool.predict.evaluate import THRESHOLD, predict_at_lengths
    from teachtool.predict.io import save_model
    from teachtool.predict.train import train_model
    from teachtool.session import Session

    try:
        recipe = json.loads(a.recipe)
        if not isinstance(recipe, dict):
            raise ValueError("not an object")
    except ValueError as e:
        print(f"--recipe: not a JSON object ({e})", file=sys.stderr)
        return 2
    model_kw = recipe.pop("model", {})
    focus = recipe.pop("focus", None)
    if not isinstance(model_kw, dict):
        print("--recipe: \"model\" must be an object of ModelConfig fields", file=sys.stderr)
        return 2
    if focus is not None and not (
            isinstance(focus, list) and len(focus) == 3
            and all(isinstance(v, (int, float)) for v in focus)
            and 0 < focus[0] <= focus[1] and 0 <= focus[2] <= 1):
        print("--recipe: \"focus\" must be [lo_s, hi_s, share] with 0 < lo_s <= hi_s and "
              "share in 0..1", file=sys.stderr)
        return 2
    try:
        cfg = TrainConfig(**recipe)
        for k, v in model_kw.items():
            if not hasattr(cfg.model, k):
                raise TypeError(f"ModelConfig has no field {k!r}")
            setattr(cfg.model, k, v)
        train, vals = [], {}
        for p in a.train:
            train += list(Session.open(p).trials())
        for p in a.val:
            vals[p] = as_sequences(list(Session.open(p).trials()))[0]
    except (TypeError, UserError) as e:
        print(f"train_recipes.py: {e}", file=sys.stderr)
        return 2
    if focus:
        focus_clips(*focus)
    t0 = time.perf_counter()
    pred, _ = train_model(train, cfg, seed=a.seed, sources=list(a.train))
    train_s = time.perf_counter() - t0
    if a.out:
        save_model(pred, a.out)
    rows = {}
    for name, seqs in vals.items():
        z, _ = predict_at_lengths(pred, seqs, LENGTHS_S)
        y = np.array([s.failure for s in seqs])
        rows[name] = [float(v) for v in ((z > THRESHOLD) == y[:, None]).mean(axis=0)]
    mean = [float(v) for v in np.mean(list(rows.values()), axis=0)]
    if a.json:
        print(json.dumps({"machine": machine(), "name": a.name, "recipe": a.recipe,
                          "seed": a.seed, "train": a.train, "n_train": len(train),
                          "lengths_s": list(LENGTHS_S), "accuracy": rows, "mean": mean,
                          "train_s": train_s}, indent=1))
        return 0
    label = a.name or a.recipe
    print(f"recipe {label} (seed {a.seed}), {len(train)} training trials, trained in "
          f"{train_s:.0f} s; accuracy at " + " / ".join(f"{t:g}" for t in LENGTHS_S) + " s:")
    for name, acc in rows.items():
        print(f"  {name}: " + " / ".join(f"{v:.3f}" for v in acc))
    print("  mean: " + " / ".join(f"{v:.3f}" for v in mean))
    print(machine())
    return 0


if __name__ == "__main__":
    sys.exit(main())
