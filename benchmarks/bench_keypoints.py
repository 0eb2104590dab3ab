"""How long keypoint proposal takes on a 10-minute demonstration (6,000 samples at 10 Hz).

Target: under 100 ms per proposal (the UI re-proposes when the operator changes the tolerance).
The demo is ``teachtool.synthetic_demo`` (drift, per-channel offsets, noise, four
contacts per grasp, a tool orientation near 180 degrees), one 25 s grasp repeated to N samples; the
figure is the median of several repeats after one warm-up, for --k 7, automatic mode (2 mm / 2°),
and the class suggestions that ``teachtool keypoints`` adds.

Run: ``python benchmarks/bench_keypoints.py [--samples 6000] [--repeats 7]``
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

from teachtool.keypoints import propose_keypoints, score_keypoints
from teachtool.synthetic_demo import synthetic_demo
from teachtool.class_suggestions import suggest_classes


def _time(fn, repeats: int) -> tuple[float, float, object]:
    """(median wall s, median CPU s of this process, last result). On a shared box the wall
    figure includes waiting for a core; the CPU figure is the work itself."""
    out = fn()  # warm-up (imports, caches)
    ts, cs = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return statistics.median(ts), statistics.median(cs), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    # One grasp every 25 s (realistic speeds), repeated over the whole demonstration.
    d = synthetic_demo(a.samples, seed=a.seed, cycles=max(1, round(a.samples / 250)))
    print(f"demo: {a.samples} samples ({(d.t_s[-1] - d.t_s[0]) / 60:.1f} min), "
          f"{platform.machine()} {platform.processor() or ''}, Python {platform.python_version()}")
    rows = []
    for label, k in (("--k 7", 7), ("--auto (2 mm / 2°)", None)):
        dt, dc, pr = _time(lambda: propose_keypoints(d.t_s, d.pose, d.skin, k=k), a.repeats)
        sc = score_keypoints(pr.indices, d.boundaries.values())
        rows.append((label, dt, dc, len(pr.indices), pr.max_error_mm, pr.max_error_deg, sc))
    pr = propose_keypoints(d.t_s, d.pose, d.skin, k=7)
    ds, _, _ = _time(lambda: suggest_classes(d.t_s, d.pose, pr.indices, pr.activity, pr.motion),
                  a.repeats)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) {load:.2f} on {os.cpu_count()} cores")
    print(f"{'mode':22} {'wall ms':>8} {'cpu ms':>7} {'keypoints':>9} {'max mm':>7} "
          f"{'max °':>6} {'within 3 samples of a boundary':>31}")
    for label, dt, dc, nk, mm, deg, sc in rows:
        print(f"{label:22} {dt * 1000:8.1f} {dc * 1000:7.1f} {nk:9d} {mm:7.2f} {deg:6.2f} "
              f"{sc:>24d} of {nk}")
    print(f"class suggestions (k 7): {ds * 1000:.1f} ms wall")
    ok = all(dc < 0.1 for _, _, dc, *_ in rows)
    print("target < 100 ms (CPU):", "met" if ok else "NOT met")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
