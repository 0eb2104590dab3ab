"""How each decision rule (``teachtool/predict/decision.py``: the lab's, equation 5 as printed,
the threshold at the warm-up's end) decides on already-run trials, offline: the shipped model's
Z over each trial's skin, then each rule's first decision. No recovery acts here, so it shows
how early and how often each rule would call failure on the same trials, not what a recovery
would then do (that is
``paper_experiment.sh``).

  python benchmarks/decision_rules.py sessions/eval200 sessions/eval401 [--model models/sample.pt]
      [--warmup 70] [--bands 0.2,0.5]

Prints per session and rule: failure decisions (on real failures / on successes), their mean
and median time (trajectory time, s), how many by 7.5 s and by 8.0 s, success decisions (and
how many of them on real failures), trials left undecided, and on how many trials the rule's
first decision is the threshold rule's (the same class at the same sample). ``--bands``: the
band rules (lab, paper) once per band (``DecisionConfig.band``, the paper's 0.2 by default),
e.g. 0.5 to see whether the slope test alone holds a decision back.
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
    ap.add_argument("--bands", default="0.2", metavar="B[,B...]",
                    help="the band rules' class bands to try (default 0.2, the paper's)")
    a = ap.parse_args(argv)
    try:
        bands = [float(b) for b in a.bands.split(",")]
        if not all(0 < b <= 1 for b in bands):
            raise ValueError
    except ValueError:
        print(f"--bands: expected numbers in (0, 1] separated by commas, got {a.bands!r}",
              file=sys.stderr)
        return 2
    configs = [(f"{r}" if r == "threshold" or bands == [0.2] else f"{r}/{b:g}",
                DecisionConfig(rule=r, warmup_samples=a.warmup, band=b))
               for r in RULES for b in (bands if r != "threshold" else [0.2])]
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
        same_as = first_decisions(pred, seqs, DecisionConfig(rule="threshold",
                                                              warmup_samples=a.warmup))
        for rule, cfg in configs:
            dec = first_decisions(pred, seqs, cfg)
            same = sum(d is not None and e is not None and (d.value, d.index) == (e.value, e.index)
                       for d, e in zip(dec, same_as))
            v = np.array([-1 if d is None else d.value for d in dec])
            t = np.array([np.nan if d is None else d.index / pred.config.rate_hz for d in dec])
            fd = v == 1
            tf = t[fd]
            print(f"  {rule:13s} failure decisions {int(fd.sum()):4d} (on failures "
                  f"{int((fd & fail).sum())}, on successes {int((fd & ~fail).sum())}); "
                  f"mean {np.mean(tf):.2f} s, median {np.median(tf):.2f} s; by 7.5 s "
                  f"{int((tf <= 7.5).sum())}, by 8.0 s {int((tf <= 8.0).sum())} | success "
                  f"decisions {int((v == 0).sum())} (on failures {int(((v == 0) & fail).sum())})"
                  f" | undecided {int((v == -1).sum())} | as the threshold rule {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
