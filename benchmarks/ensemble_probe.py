"""Does averaging several trained predictors lift the accuracy at 8 s? An offline probe.

For each evaluation session, the accuracy against data length (trajectory time, t = sample
index / 10 Hz from the first replayed sample; failure predicted when Z > 0.5, as ``teachtool
eval`` and every accuracy figure in BENCHMARKS.md) of every model file given, and of their
ensemble: Z averaged over the models at each sample. The models must share the skin and rate;
each keeps its own normalisation. Nothing is written.

Usage:
  python benchmarks/ensemble_probe.py --models m0.pt m1.pt m2.pt --sessions DIR/e400 DIR/e401
      [--lengths 6,7,8,15] [--json]

Make the models with ``teachtool train TRAIN... --out mK.pt --seed K`` (the shipped recipe, K the
training seed) and the evaluation sessions with ``teachtool trials E --n 200 --seed N`` on fresh
copies of ``sessions/sample``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine  # noqa: E402  (benchmarks/machine.py)

THRESHOLD = 0.5  # as teachtool.predict.evaluate.THRESHOLD (a test holds them equal)


def accuracy(z: np.ndarray, failure: np.ndarray) -> list[float]:
    """z (n_trials, n_lengths), failure (n_trials,) -> accuracy per length (finite rows)."""
    ok = np.isfinite(z).all(axis=1)
    hit = (z[ok] > THRESHOLD) == failure[ok, None]
    return [float(v) for v in hit.mean(axis=0)] if ok.any() else [float("nan")] * z.shape[1]


def ensemble_z(zs: list[np.ndarray]) -> np.ndarray:
    """Mean Z over the models, per trial and length."""
    return np.mean(np.stack(zs), axis=0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="+", required=True, help="model files (.pt)")
    ap.add_argument("--sessions", nargs="+", required=True, help="evaluation session folders")
    ap.add_argument("--lengths", default="6,7,8,15", help="data lengths in s (trajectory time)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from teachtool.predict.dataset import as_sequences
    from teachtool.predict.evaluate import predict_at_lengths
    from teachtool.predict.io import load_model
    from teachtool.session import Session

    lengths = [float(v) for v in args.lengths.split(",")]
    preds = [load_model(p) for p in args.models]
    out: dict = {"machine": machine(), "models": args.models, "lengths_s": lengths,
                 "sessions": {}}
    for sp in args.sessions:
        trials = [t for t in Session.open(sp).trials() if t.meta.get("label")]
        seqs, _ = as_sequences(trials, preds[0].config.n_skin_channels)
        fail = np.array([s.failure for s in seqs], dtype=bool)
        zs = [predict_at_lengths(p, seqs, lengths)[0] for p in preds]
        row = {"n": len(seqs), "success_rate": float(1 - fail.mean()),
               "each": [accuracy(z, fail) for z in zs],
               "ensemble": accuracy(ensemble_z(zs), fail)}
        out["sessions"][sp] = row
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"# {out['machine']}; accuracy at {' / '.join(f'{v:g}' for v in lengths)} s")
    head = [Path(m).name for m in args.models] + [f"ensemble of {len(preds)}"]
    print("| session (S1 rate) | " + " | ".join(head) + " |")
    print("| --- |" + " --- |" * len(head))
    for sp, row in out["sessions"].items():
        cells = [" / ".join(f"{a:.3f}" for a in acc) for acc in row["each"] + [row["ensemble"]]]
        print(f"| {Path(sp).name} ({row['success_rate']:.1%}) | " + " | ".join(cells) + " |")
    mean_each = np.mean([[r["each"][k] for r in out["sessions"].values()]
                         for k in range(len(preds))], axis=1)
    mean_ens = np.mean([r["ensemble"] for r in out["sessions"].values()], axis=0)
    cells = [" / ".join(f"{a:.3f}" for a in m) for m in list(mean_each) + [mean_ens]]
    print("| mean | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
