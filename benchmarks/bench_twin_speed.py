"""How fast the twin runs on one core: a full replay trial of the scripted demonstration (1 s
approach + ~21 s trajectory and hold) including the real skin model at 10 Hz, in fast mode.

Prints the real-time factor (simulated seconds per wall second) for each repetition and the
median. The target is >= 20x (goal 50x).

  nice -n 10 python benchmarks/bench_twin_speed.py [--reps 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np


def one_trial(seed: int) -> tuple[float, float, str]:
    from teachtool.rig.factory import RigOptions
    from teachtool.rig.twin.demo import keypoint_replay, scripted_demo
    from teachtool.rig.twin.rig import make_twin_rig

    rig = make_twin_rig(RigOptions(seed=seed))
    rig.connect()
    demo = scripted_demo(0)
    times, poses = keypoint_replay(demo)
    w0 = time.perf_counter()
    rig.prepare_trial(seed, start_pose=poses[0])
    rig.skin.start_stream()
    c = rig.clock
    t_start = c.now()
    rig.arm.move_waypoints(poses[:1], np.array([1.0]), c)  # the approach, as run_trial's
    t0 = c.now()
    n_frames = 0
    for i in range(1, len(times)):
        rig.arm.servo(poses[i], times[i] - times[i - 1])
        c.sleep_until(t0 + times[i])
        rig.arm.latest_pose()
        n_frames += len(rig.skin.read_frames())
    code = rig.judge()[0]
    wall = time.perf_counter() - w0
    sim_s = c.now() - t_start
    rig.disconnect()
    return sim_s, wall, f"{code}, {n_frames} skin frames"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    factors = []
    for k in range(a.reps):
        sim_s, wall, what = one_trial(a.seed + k)
        factors.append(sim_s / wall)
        print(f"trial {k}: {sim_s:.1f} s simulated in {wall:.2f} s wall = "
              f"{sim_s / wall:.1f}x real time ({what})")
    print(f"median: {statistics.median(factors):.1f}x real time on one core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
