"""Random search over twin variants for the paper's causal story (issue 10): does any nearby
variant of the hand, scene and demonstration give a grasp where a recovery shift spoils
successes, rescues index traps, and the success shows early at the thumb?

For each variant (drawn from the ranges below with a seeded generator) it runs the tuning
replay of ``tune_twin.py`` (skin model off) on trials seeds START..START+N-1, then the same
trials again with the recovery shift applied to every trial from DECISION_S (what the blind
control does), and prints one row:

* S1 / F1 / F3 / F4 shares of the baseline;
* spoiled: would-be successes that the shift turns into failures (what a gate can save);
* rescued: index traps (F1) that the shift turns into successes;
* blind: successes when every trial is shifted; perfect gate: successes when only the trials
  that would fail are shifted (the best any predictor could do) -- the gate can beat blind by
  at most ``perfect - blind`` trials;
* thumb<=T: share of S1 and of F1 trials whose thumb is in stable contact (>= 0.2 N held
  0.1 s) by trajectory time T (default 7.2 s): a proxy for an early skin signal of success.

Usage (2 workers; ~1 s per trial pair on a quiet 2-core box):
  nice -n 10 python benchmarks/search_twin.py --variants 30 --n 40 --seed 1
  nice -n 10 python benchmarks/search_twin.py --variants 1 --defaults     # the committed twin
  nice -n 10 python benchmarks/search_twin.py --variants 28 --seed 11 --range pad_friction=0.19:0.24

The committed defaults are untouched; a variant's parameters are printed so that any row can be
rerun with ``tune_twin.py``'s --thumb-base-mm / --wrist-dx-mm / --finger / --scene / --plan.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tune_twin as T  # noqa: E402

#: (low, high) of each searched parameter; units in the name. The ranges are the ones searched
#: around the previous twin (thumb base (38, -20) mm, pad 0.35, ring 6 mm; BENCHMARKS.md); set
#: others with --range.
RANGES = {
    "thumb_x_mm": (38.0, 52.0),        # thumb base, tool x
    "thumb_z_mm": (-32.0, -18.0),      # thumb base, tool z
    "thumb_stiff_x": (0.5, 1.5),       # scale of the thumb's joint stiffness
    "pad_friction": (0.26, 0.40),      # index and middle skin friction
    "finger_stiff_x": (0.7, 1.4),      # scale of index/middle joint stiffness
    "wrist_dx_mm": (-6.0, 2.0),        # the demonstration's wrist x, from the committed path
    "press_dz_mm": (-3.0, 3.0),        # contact and close keypoints lower (-) or higher (+)
    "ring_mm": (5.0, 8.0),             # recess ring radius
}


def _committed() -> dict:
    """The committed twin in the search's parameters (what --defaults and a --variant's missing
    keys mean): read from the defaults, so it follows the twin when the twin changes."""
    from teachtool.rig.twin.scene import DEFAULT_HAND, DEFAULT_SCENE

    th = DEFAULT_HAND.finger("thumb")
    return {"thumb_x_mm": th.base_m[0] * 1000, "thumb_z_mm": th.base_m[2] * 1000,
            "thumb_stiff_x": 1.0, "pad_friction": DEFAULT_HAND.finger("index").friction[0],
            "finger_stiff_x": 1.0, "wrist_dx_mm": 0.0, "press_dz_mm": 0.0,
            "ring_mm": DEFAULT_SCENE.recess_ring_radius_m * 1000}


def apply_variant(v: dict) -> None:
    """Set tune_twin's HAND / SCENE / PLAN module globals to the variant ``v``."""
    from teachtool.rig.twin.demo import DEFAULT_PLAN
    from teachtool.rig.twin.scene import DEFAULT_HAND, DEFAULT_SCENE

    fingers = []
    for f in DEFAULT_HAND.fingers:
        if f.name == "thumb":
            f = dataclasses.replace(
                f, base_m=(v["thumb_x_mm"] / 1000, f.base_m[1], v["thumb_z_mm"] / 1000),
                stiffness_nm_per_rad=tuple(k * v["thumb_stiff_x"] for k in f.stiffness_nm_per_rad))
        else:
            f = dataclasses.replace(
                f, friction=(v["pad_friction"], 0.005, 0.0002),
                stiffness_nm_per_rad=tuple(k * v["finger_stiff_x"]
                                           for k in f.stiffness_nm_per_rad))
        fingers.append(f)
    T.HAND = dataclasses.replace(DEFAULT_HAND, fingers=tuple(fingers))
    T.SCENE = dataclasses.replace(DEFAULT_SCENE, recess_ring_radius_m=v["ring_mm"] / 1000)
    dz = list(DEFAULT_PLAN.dz_m)
    for i in (2, 3):  # the contact and close keypoints: how deep the hand presses
        dz[i] += v["press_dz_mm"] / 1000
    T.PLAN = dataclasses.replace(DEFAULT_PLAN, dx_m=tuple(x + v["wrist_dx_mm"] / 1000
                                                          for x in DEFAULT_PLAN.dx_m),
                                 dz_m=tuple(dz))
    T._RIG = None


def evaluate(v: dict, seeds: list[int], shift_mm: tuple[float, float], decision_s: float,
             workers: int, thumb_by_s: float) -> dict:
    apply_variant(v)
    base = T.run_many(seeds, 0.005, None, workers)
    rec = (shift_mm[0] / 1000, shift_mm[1] / 1000, decision_s)
    shifted = T.run_many(seeds, 0.005, rec, workers)
    b = [r["code"] for r in base]
    s = [r["code"] for r in shifted]
    n = len(seeds)
    c = Counter(b)
    spoiled = sum(1 for x, y in zip(b, s) if x == "S1" and y != "S1")
    rescued = sum(1 for x, y in zip(b, s) if x == "F1" and y == "S1")
    blind = sum(1 for y in s if y == "S1")
    perfect = c["S1"] + sum(1 for x, y in zip(b, s) if x != "S1" and y == "S1")

    def early(code):
        ts = [r["t_thumb"] for r in base if r["code"] == code]
        if not ts:
            return float("nan")
        return float(np.mean([math.isfinite(t) and t <= thumb_by_s for t in ts]))

    return {"n": n, **{k: c[k] for k in ("S1", "F1", "F2", "F3", "F4")},
            "spoiled": spoiled, "rescued": rescued, "blind": blind, "perfect": perfect,
            "thumb_s1": early("S1"), "thumb_f1": early("F1")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--variants", type=int, default=20, help="how many variants to draw")
    ap.add_argument("--seed", type=int, default=1, help="seed of the variant draw")
    ap.add_argument("--n", type=int, default=40, help="trials per variant (and as many shifted)")
    ap.add_argument("--start", type=int, default=1000, help="first trial seed")
    ap.add_argument("--shift-mm", default="8,0", help="recovery shift x,y (mm)")
    ap.add_argument("--decision-s", type=float, default=7.0, help="shift start, trajectory s")
    ap.add_argument("--thumb-by-s", type=float, default=7.2,
                    help="early-signal proxy: thumb contact by this trajectory time (s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--defaults", action="store_true", help="the first row is the committed twin")
    ap.add_argument("--variant", action="append", default=[], metavar="KEY=V,KEY=V",
                    help="evaluate this variant (keys of RANGES; missing keys take the "
                         "defaults) instead of drawing; repeatable")
    ap.add_argument("--range", action="append", default=[], metavar="KEY=LO:HI",
                    help="draw KEY from LO..HI instead of RANGES' default; repeatable")
    a = ap.parse_args(argv)
    for item in a.range:
        key, _, lohi = item.partition("=")
        lo, _, hi = lohi.partition(":")
        try:
            if key.strip() not in RANGES:
                raise ValueError
            RANGES[key.strip()] = (float(lo), float(hi))
        except ValueError:
            ap.error(f"--range {item!r}: expected KEY=LO:HI with KEY one of {', '.join(RANGES)}")
    shift = tuple(float(x) for x in a.shift_mm.split(","))
    rng = np.random.default_rng([a.seed, 0x5EA7C4])
    seeds = list(range(a.start, a.start + a.n))
    keys = list(RANGES)
    what = (f"{len(a.variant)} given variants" if a.variant
            else f"{a.variants} variants (draw seed {a.seed})")
    if a.range and not a.variant:
        what += " from " + ", ".join(f"{k} {lo:g}..{hi:g}" for k, (lo, hi) in RANGES.items())
    print(f"# search_twin: {what}, trials {seeds[0]}.."
          f"{seeds[-1]}, shift {shift} mm from {a.decision_s:g} s, thumb proxy by "
          f"{a.thumb_by_s:g} s\n")
    print("| # | " + " | ".join(keys) + " | S1 | F1 | F3 | F4 | spoiled | rescued | blind | "
          "perfect gate | thumb<=T S1 / F1 |")
    print("| " + " | ".join("---" for _ in range(len(keys) + 10)) + " |")
    t0 = time.perf_counter()
    given = []
    for text in a.variant:
        v = _committed()
        for item in text.split(","):
            key, _, val = item.partition("=")
            if key.strip() not in RANGES:
                ap.error(f"--variant {item!r}: KEY must be one of {', '.join(keys)}")
            v[key.strip()] = float(val)
        given.append(v)
    for k in range(len(given) if given else a.variants):
        if given:
            v = given[k]
        elif k == 0 and a.defaults:
            v = _committed()
        else:
            v = {key: float(rng.uniform(*RANGES[key])) for key in keys}
        r = evaluate(v, seeds, shift, a.decision_s, a.workers, a.thumb_by_s)
        print(f"| {k} | " + " | ".join(f"{v[key]:.2f}" for key in keys)
              + f" | {r['S1']} | {r['F1']} | {r['F3']} | {r['F4']} | {r['spoiled']} | "
              f"{r['rescued']} | {r['blind']} | {r['perfect']} | "
              f"{r['thumb_s1']:.2f} / {r['thumb_f1']:.2f} |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
