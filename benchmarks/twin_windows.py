"""When is a twin grasp decided, sensed and rescuable? The three time windows of issue 10, measured
on the tuning replay of ``tune_twin.py`` (skin model off) for the committed twin or a what-if
variant of it.

For trial seeds START..START+N-1 (the paper's 5 mm perturbation, posture variation on) it prints:

* the outcome counts;
* F1 (index trap, then ejection): quartiles of the ejection time (the object 12 mm from rest), and
  the share whose thumb touched the object (>= 0.2 N held 0.1 s) before the ejection. The judge
  still calls those F1 when the touch was not *stable*, but a skin that feels the thumb then
  cannot tell them from successes by the thumb alone;
* S1: quartiles of the first thumb touch, and the share touched by --early-s (default 7.0 s);
* the recovery oracle: the F1 trials rerun with the recovery shift started at each of --times
  (ramped in over 4 samples), how many end S1; and the S1 trials shifted from the first of them,
  how many it spoils. A gate can only rescue what is still rescuable when it decides.

Times are trajectory seconds (t = 0 at the first replayed sample). The what-if options are
``tune_twin.py``'s (--thumb-base-mm, --wrist-dx-mm, --hand, --finger, --scene, --plan), plus
--contact-dz-mm / --close-dz-mm, which move the contact / close keypoints of the demonstration
up (+) or down (-). To measure a patched twin (e.g. ``benchmarks/twin_variant_r1.patch``) apply
the patch in a worktree and run this script from there.

Usage (2 workers; ~1-2 min for the defaults on a quiet 2-core box):
  nice -n 10 python benchmarks/twin_windows.py --n 60 --start 2000
  nice -n 10 python benchmarks/twin_windows.py --scene recess_ring_radius_m=0.008 --contact-dz-mm 3
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tune_twin as T  # noqa: E402


def _quartiles(values: list[float]) -> str:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=float)
    if not len(v):
        return "-"
    q = np.percentile(v, [25, 50, 75])
    return f"{q[0]:.2f} / {q[1]:.2f} / {q[2]:.2f} s"


def _share(flags: list[bool]) -> str:
    return f"{sum(flags)} of {len(flags)}" if flags else "-"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=60, help="trials (default 60)")
    ap.add_argument("--start", type=int, default=2000, help="first trial seed (default 2000)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--shift-mm", default="10,0", help="recovery shift x,y (mm; default 10,0)")
    ap.add_argument("--times", default="7.0,7.5,8.0",
                    help="recovery starts to try, trajectory s (default 7.0,7.5,8.0)")
    ap.add_argument("--early-s", type=float, default=7.0,
                    help="S1 thumb touch counted as early by this time (default 7.0 s)")
    ap.add_argument("--thumb-base-mm", default=None, metavar="X,Z")
    ap.add_argument("--wrist-dx-mm", type=float, default=0.0)
    ap.add_argument("--contact-dz-mm", type=float, default=0.0,
                    help="move the contact keypoint up (+) or down (-), mm")
    ap.add_argument("--close-dz-mm", type=float, default=0.0,
                    help="move the close keypoint up (+) or down (-), mm")
    ap.add_argument("--hand", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--finger", action="append", default=[], metavar="NAME.KEY=VALUE")
    ap.add_argument("--scene", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--plan", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args(argv)
    try:
        sx, sy = (float(v) / 1000 for v in a.shift_mm.split(","))
        times = [float(v) for v in a.times.split(",") if v.strip()]
    except ValueError:
        ap.error("--shift-mm takes X,Y in mm and --times a comma-separated list of seconds")
    if not times:
        ap.error("--times: give at least one time")
    T._variant(a.thumb_base_mm, a.wrist_dx_mm)
    try:
        T._apply_overrides(a.hand, a.finger, a.scene, a.plan)
    except ValueError as e:
        ap.error(str(e))
    if a.contact_dz_mm or a.close_dz_mm:
        from teachtool.rig.twin.demo import DEFAULT_PLAN, PHASES

        plan = T.PLAN or DEFAULT_PLAN
        dz = list(plan.dz_m)
        dz[PHASES.index("contact")] += a.contact_dz_mm / 1000
        dz[PHASES.index("close")] += a.close_dz_mm / 1000
        T.PLAN = dataclasses.replace(plan, dz_m=tuple(dz))
    seeds = list(range(a.start, a.start + a.n))
    base = T.run_many(seeds, 0.005, None, a.workers)
    counts = Counter(r["code"] for r in base)
    f1 = [r for r in base if r["code"] == "F1"]
    s1 = [r for r in base if r["code"] == "S1"]
    print(f"# twin_windows: trials {seeds[0]}..{seeds[-1]}, shift ({sx * 1000:+g}, "
          f"{sy * 1000:+g}) mm\n")
    print("outcomes: " + ", ".join(f"{k} {counts[k]}" for k in sorted(counts)))
    print(f"F1 ejection time, quartiles: {_quartiles([r['t_out'] for r in f1])}; thumb touched "
          "before the ejection: "
          + _share([math.isfinite(r["t_thumb"]) and r["t_thumb"] < r["t_out"] for r in f1]))
    print(f"S1 first thumb touch, quartiles: {_quartiles([r['t_thumb'] for r in s1])}; by "
          f"{a.early_s:g} s: "
          + _share([math.isfinite(r["t_thumb"]) and r["t_thumb"] <= a.early_s for r in s1]))
    for i, t in enumerate(times):
        line = f"shift from {t:g} s: "
        if f1:
            res = T.run_many([r["seed"] for r in f1], 0.005, (sx, sy, t), a.workers)
            c = Counter(r["code"] for r in res)
            line += (f"F1 rescued {c['S1']} of {len(f1)} ("
                     + ", ".join(f"{k} {v}" for k, v in sorted(c.items())) + ")")
        if i == 0 and s1:
            res = T.run_many([r["seed"] for r in s1], 0.005, (sx, sy, t), a.workers)
            spoiled = sum(r["code"] != "S1" for r in res)
            line += f"; S1 spoiled {spoiled} of {len(s1)}"
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
