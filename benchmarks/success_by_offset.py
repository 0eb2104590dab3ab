"""Success rate of a session's labelled trials by the perturbation's x and y offset (1 mm bins,
base frame): whether success peaks at the taught pose (a band, as on the real rig, where the
unperturbed replays succeeded most) or keeps rising in one direction.

  python benchmarks/success_by_offset.py sessions/train650 [--bin-mm 1]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("session")
    ap.add_argument("--bin-mm", type=float, default=1.0)
    a = ap.parse_args(argv)
    if not (math.isfinite(a.bin_mm) and a.bin_mm > 0):
        ap.error(f"--bin-mm: must be a positive number of mm (got {a.bin_mm})")
    from teachtool.session import Session
    from teachtool.types import is_success

    s = Session.open(a.session)
    rows = []
    for i in s.trial_indices():
        m = s.load_trial_meta(i)
        p = m.get("perturbation") or {}
        if m.get("status", "done") == "done" and m.get("label") and p:
            rows.append((1000 * p["dx_m"], 1000 * p["dy_m"], is_success(m["label"])))
    if not rows:
        print(f"{a.session}: no labelled, perturbed trials", file=sys.stderr)
        return 2
    d = np.array(rows, dtype=float)
    print(f"{a.session}: {len(d)} trials, success {100 * d[:, 2].mean():.1f} %")
    lo = math.floor(d[:, :2].min() / a.bin_mm) * a.bin_mm
    hi = math.ceil(d[:, :2].max() / a.bin_mm) * a.bin_mm
    edges = np.arange(lo, hi + a.bin_mm / 2, a.bin_mm)
    print("| offset mm | success by dx | n | success by dy | n |")
    print("| --- | --- | --- | --- | --- |")
    for e0, e1 in zip(edges[:-1], edges[1:]):
        cells = []
        for col in (0, 1):
            sel = (d[:, col] >= e0) & (d[:, col] < e1)
            cells += [f"{100 * d[sel, 2].mean():.1f} %" if sel.any() else "—", str(int(sel.sum()))]
        print(f"| {e0:+g}..{e1:+g} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
