"""What the skin shows early, by outcome: for the labelled trials of a session, at a few trajectory
times, the share of trials whose largest thumb channel has risen more than --counts above its
baseline, and the median largest rise of the thumb, index, middle and palm channel groups.

Baseline = each channel's mean over the first 20 samples (the predictor's baseline); t = sample
index / 10 Hz from the first replayed sample (trajectory time). Raw ADC counts. A quick look at
whether a success's early thumb contact reaches the thumb's receptors, and how often a failure
shows the same (BENCHMARKS.md, "Twin outcomes").

Usage:
  python benchmarks/skin_by_outcome.py sessions/eval400 [--times 6,6.5,7,7.5,8] [--counts 40]
"""

from __future__ import annotations

import argparse
import csv
import sys
import tomllib
from pathlib import Path

import numpy as np

GROUPS = {"thumb": range(0, 10), "index": range(10, 20), "middle": range(20, 30),
          "palm": range(30, 32)}


def _trial(folder: Path) -> tuple[str | None, np.ndarray]:
    meta = tomllib.loads((folder / "trial.toml").read_text())
    with open(folder / "samples.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    skin = np.array([[float(r[f"s{i}"]) for i in range(32)] for r in rows])
    return meta.get("label"), skin


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("session", type=Path, help="a session folder with labelled trials")
    ap.add_argument("--times", default="6,6.5,7,7.5,8", help="trajectory times, s")
    ap.add_argument("--counts", type=float, default=40.0,
                    help="a thumb channel this many counts above baseline counts as touched")
    ap.add_argument("--rate-hz", type=float, default=10.0)
    a = ap.parse_args(argv)
    folders = sorted((p for p in (a.session / "trials").glob("*") if (p / "samples.csv").exists()),
                     key=lambda p: int(p.name) if p.name.isdigit() else p.name)
    if not folders:
        ap.error(f"{a.session}: no trials with samples.csv under trials/")
    times = [float(t) for t in a.times.split(",")]
    by: dict[str, list[np.ndarray]] = {}
    for f in folders:
        label, skin = _trial(f)
        if label and len(skin) > 20:
            by.setdefault(label, []).append(skin - skin[:20].mean(axis=0))
    print(f"# {a.session}: {sum(len(v) for v in by.values())} labelled trials; rises in counts "
          f"above each channel's first-20-sample mean\n")
    print("| outcome | n | t (s) | thumb > " + f"{a.counts:g}" + " | median largest rise: thumb "
          "| index | middle | palm |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for label in sorted(by):
        for t in times:
            i = int(round(t * a.rate_hz))
            at = [s[i] for s in by[label] if len(s) > i]
            if not at:
                continue
            m = np.array(at)
            rise = {g: m[:, list(idx)].max(axis=1) for g, idx in GROUPS.items()}
            share = float(np.mean(rise["thumb"] > a.counts))
            print(f"| {label} | {len(at)} | {t:g} | {share:.0%} | "
                  + " | ".join(f"{np.median(rise[g]):.0f}" for g in GROUPS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
