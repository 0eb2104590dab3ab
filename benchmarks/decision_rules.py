"""How each decision rule (``teachtool/predict/decision.py``: the lab's, equation 5 as printed,
the threshold at the warm-up's end) decides on already-run trials, offline: the shipped model's
Z over each trial's skin, then each rule's first decision. No recovery acts here, so it shows
how early and how often each rule would call failure on the same trials, not what a recovery
would then do (that is
``paper_experiment.sh``).

  python benchmarks/decision_rules.py sessions/eval200 sessions/eval401 [--model models/sample.pt]
      [--warmup 70]

Prints per session and rule: failure decisions (on real failures / on successes), their mean
and median time (trajectory time, s), how many by 7.5 s and by 8.0 s, success decisions (and
how many of them on real failures), and trials left undecided.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from teachtool.predict.dataset import as_sequences  # noqa: E402
from teachtool.predict.decision import RULES, DecisionConfig, filter_series  # noqa: E402


def first_decisions(pred, seqs, config: DecisionConfig) -> list:
    """Each sequence's first decision (``Decision`` or None) under ``config``: the model's Z
    over its skin (NaN before the predictor has skin taken as 0), then the filter. Also used by
    ``train_variants.sh``."""
    return [filter_series(np.nan_to_num(pred.predict_sequence(q.skin), nan=0.0), config)[3]
            for q in seqs]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sessions", nargs="+", help="session folders with labelled trials")
    ap.add_argument("--model", default=str(ROOT / "models" / "sample.pt"))
    ap.add_argument("--warmup", type=int, default=70, help="samples before any decision")
    a = ap.parse_args(argv)
    from teachtool.predict.io import load_model
    from teachtool.session import Session

    pred = load_model(a.model)
    for path in a.sessions:
        seqs, skipped = as_sequences(list(Session.open(path).trials()),
                                     pred.config.n_skin_channels)
        if not seqs:
            print(f"{path}: no labelled trials", file=sys.stderr)
            return 2
        fail = np.array([q.failure for q in seqs])
        print(f"{path}: {len(seqs)} trials, {int(fail.sum())} failures"
              + (f" ({len(skipped)} skipped)" if skipped else ""))
        for rule in RULES:
            cfg = DecisionConfig(rule=rule, warmup_samples=a.warmup)
            dec = first_decisions(pred, seqs, cfg)
            v = np.array([-1 if d is None else d.value for d in dec])
            t = np.array([np.nan if d is None else d.index / pred.config.rate_hz for d in dec])
            fd = v == 1
            tf = t[fd]
            print(f"  {rule:9s} failure decisions {int(fd.sum()):4d} (on failures "
                  f"{int((fd & fail).sum())}, on successes {int((fd & ~fail).sum())}); "
                  f"mean {np.mean(tf):.2f} s, median {np.median(tf):.2f} s; by 7.5 s "
                  f"{int((tf <= 7.5).sum())}, by 8.0 s {int((tf <= 8.0).sum())} | success "
                  f"decisions {int((v == 0).sum())} (on failures {int(((v == 0) & fail).sum())})"
                  f" | undecided {int((v == -1).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
