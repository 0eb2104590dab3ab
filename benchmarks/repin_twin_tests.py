"""Outcomes of the tuning replay that tests/system/test_twin_rig.py pins, for trial seeds
0..N-1, so the seeds can be re-pinned after a twin change (each test names one seed per case).

For every trial seed it runs the test module's own ``_replay`` (the scripted demonstration's
keypoints, linear interpolation, the test rig's stand-in skin) at the planar shifts the
label-definition test uses, and once more unperturbed with the recovery shift the recovery
tests use (+10 mm x ramped in from 7.0 s), and prints one row per seed:

    seed | 0,0 | -3,0 | -5,0 | 2,4 | 3,3 | -2,0 | +10 mm @ 7 s | t_lift / t_dowel (judge clock, s)

What the tests need: an unperturbed S1 (seed 1, and a second one), an unperturbed F1 that the
recovery turns into S1 (the trap), an unperturbed S1 that the recovery spoils (F3), and one
seed per label at some shift (or with the recovery shift: since 2026-12-25 the only F2 among
seeds 0-39 is seed 14's, in the "+10 mm @ 7 s" column). Run from the repository root (or with
PYTHONPATH set to a worktree, to pin a twin variant before it lands):

    python benchmarks/repin_twin_tests.py --n 40 --workers 2      # ~30 s on 2 cores
"""

from __future__ import annotations

import argparse
import importlib.util
from multiprocessing import Pool
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIFTS_MM = ((0, 0), (-3, 0), (-5, 0), (2, 4), (3, 3), (-2, 0))
RECOVERY = (0.010, 0.0, 7.0)  # the recovery tests' shift: dx, dy (m) from t (s)


def _test_module():
    spec = importlib.util.spec_from_file_location(
        "test_twin_rig", ROOT / "tests" / "system" / "test_twin_rig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def one(seed: int):
    from teachtool.rig.factory import RigOptions
    from teachtool.rig.twin.rig import make_twin_rig

    t = _test_module()
    rig = make_twin_rig(RigOptions(seed=3), skin_model=t.RecordingSkin())  # the test fixture's
    rig.connect()
    try:
        codes, times = [], ""
        for dx, dy in SHIFTS_MM:
            code, _, det = t._replay(rig, seed, (dx / 1000, dy / 1000))
            codes.append(code)
            if (dx, dy) == (0, 0) and "t_lift_s" in det:
                times = f"{det['t_lift_s']:.2f} / {det.get('t_dowel_s', float('nan')):.2f}"
        rec, _, _ = t._replay(rig, seed, recovery=RECOVERY)
    finally:
        rig.disconnect()
    return seed, codes, rec, times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=40, help="trial seeds 0..N-1 (default 40)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    head = " | ".join(f"{dx},{dy}" for dx, dy in SHIFTS_MM)
    print(f"| seed | {head} | +10 mm @ 7 s | t_lift / t_dowel s |")
    print("| --- " * (len(SHIFTS_MM) + 3) + "|")
    with Pool(args.workers) as pool:
        for seed, codes, rec, times in pool.imap(one, range(args.n)):
            print(f"| {seed} | " + " | ".join(codes) + f" | {rec} | {times} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
