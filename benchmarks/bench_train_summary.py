"""How long the Train screen's dataset preview takes (``tui.train_job.dataset_summary``, run in
the UI thread at every session picked or setting changed): the first read of the sessions'
trial metadata, then a repeat with nothing changed (served from the per-session cache), then
after one trial was relabelled (only that session is read again). The relabel is made on a
temporary copy of the first session's metadata (session.toml and each trial.toml), so nothing
given is written to.

  python benchmarks/bench_train_summary.py sessions/train650 sessions/train650b ... [--repeat 3]

Prints seconds per call (wall clock, this process) and the trials summarised.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from teachtool.session import Session  # noqa: E402
from teachtool.tui.train_job import dataset_summary  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sessions", nargs="+", help="session folders with trials")
    ap.add_argument("--repeat", type=int, default=3, help="cached calls to time (default 3)")
    a = ap.parse_args(argv)
    paths = [Path(p) for p in a.sessions]
    for p in paths:
        if not (p / "session.toml").is_file():
            print(f"{p}: not a session folder", file=sys.stderr)
            return 2
    t = time.perf_counter()
    first = dataset_summary(paths, 0.0625, 0)
    t_first = time.perf_counter() - t
    cached = []
    for _ in range(max(1, a.repeat)):
        t = time.perf_counter()
        dataset_summary(paths, 0.0625, 0)
        cached.append(time.perf_counter() - t)
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / paths[0].name
        (copy / "trials").mkdir(parents=True)
        shutil.copy2(paths[0] / "session.toml", copy / "session.toml")
        for d in (paths[0] / "trials").iterdir():
            if (d / "trial.toml").is_file():
                (copy / "trials" / d.name).mkdir()
                shutil.copy2(d / "trial.toml", copy / "trials" / d.name / "trial.toml")
        both = [copy, *paths[1:]]
        dataset_summary(both, 0.0625, 0)  # the copy read once, as its original was
        s = Session.open(copy)
        i = s.trial_indices()[0]
        old = s.load_trial_meta(i).get("label")
        relabel = None
        if old:
            s.set_trial_label(i, "F3" if old != "F3" else "F1", source="operator")
            t = time.perf_counter()
            dataset_summary(both, 0.0625, 0)
            relabel = time.perf_counter() - t
    print(f"{first['n']} labelled trials in {len(paths)} sessions: first read {t_first:.2f} s, "
          f"unchanged {min(cached):.3f} s (best of {len(cached)})"
          + (f", after one relabel {relabel:.2f} s" if relabel is not None else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
