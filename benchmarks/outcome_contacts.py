"""What the hand did to the object, per outcome, by the gate's first decision and over the whole
trial: is the grasp decided at first contact, and what is the twin's F4?

Replays the shipped template (``sessions/sample``) open loop on the twin, trial k with batch seed
``--seed``'s draw k (the same perturbation and posture variation as ``teachtool trials`` gives
trial k; the paper's 5 mm radius). From the twin's own 10 ms contact log (``TrialLog``, what the
judge reads), with the judge's own thresholds (``teachtool.rig.twin.judge``):

- pressed: time (s) the index or middle finger pushed the object with at least ``TRAP_N``
  (0.5 N) while it touched the table or the plate (the judge's "trapped" test);
- stable thumb: the thumb pushed it with at least ``THUMB_N`` (0.2 N) for ``THUMB_S`` (0.3 s)
  without a break (the judge's "stable thumb contact");
- the fingers' and the thumb's peak force (N); how far the object's centre moved sideways from
  its rest position (mm) and how high it rose (mm).

Each is given up to ``--until-s`` of trajectory time (t = 0 at the first replayed sample; default
7.0 s, where the predictor's warm-up ends and the lab gate's first decision falls), and for the
whole trial. Medians per outcome, with the count of trials that had a stable thumb contact. The
sideways move of the whole trial is left out: an object that left the recess rolls away.

Usage:
  python benchmarks/outcome_contacts.py --n 120 --seed 9200 [--until-s 7.0] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from machine import machine  # noqa: E402  (benchmarks/machine.py)

from teachtool.rig.twin import judge as J  # noqa: E402  (numpy only; no MuJoCo at import)


def contact_summary(log, t_origin_s: float, until_s: float) -> dict:
    """One trial's figures (see the module docstring) from its ``TrialLog``; ``t_origin_s``: the
    simulated time of the first trajectory sample."""
    t = np.asarray(log.t_s, dtype=float) - float(t_origin_s)
    dt = float(np.median(np.diff(t)))
    touch = np.asarray(log.touch, dtype=bool)
    force = np.asarray(log.force_n, dtype=float)
    rest = np.asarray(log.obj_rest_m, dtype=float)
    pos = np.asarray(log.obj_pos_m, dtype=float)
    support = touch[:, J._col("table")] | touch[:, J._col("plate")]
    finger = np.maximum(force[:, J._col("index")], force[:, J._col("middle")])
    thumb = force[:, J._col("thumb")]
    pressed = support & (finger >= J.TRAP_N)
    need = max(1, int(round(J.THUMB_S / dt)))
    early = t <= until_s + 1e-9
    horiz = np.hypot(pos[:, 0] - rest[0], pos[:, 1] - rest[1])

    def part(m):
        return {"pressed_s": float((pressed & m).sum() * dt),
                "stable_thumb": J.first_run((thumb >= J.THUMB_N) & m, need) is not None,
                "finger_peak_n": float(finger[m].max()) if m.any() else 0.0,
                "thumb_peak_n": float(thumb[m].max()) if m.any() else 0.0}

    by = part(early)
    by["moved_mm"] = float(horiz[early].max() * 1000) if early.any() else 0.0
    whole = part(np.ones_like(early))
    whole["rose_mm"] = float((pos[:, 2] - rest[2]).max() * 1000)
    return {"by": by, "whole": whole}


def medians(rows: list[dict]) -> dict:
    """Per part, the median of each figure over the trials and the count with a stable thumb."""
    out = {}
    for part in ("by", "whole"):
        d = {}
        for key in rows[0][part]:
            vals = [r[part][key] for r in rows]
            d[key] = int(sum(vals)) if key == "stable_thumb" else float(np.median(vals))
        out[part] = d
    return out


def run(n: int, seed: int, until_s: float) -> dict[str, list[dict]]:
    from teachtool.experiment import BatchConfig, TrialRunner, trial_specs
    from teachtool.replay import plan_inputs_from_session
    from teachtool.session import Session

    session = Session.open(ROOT / "sessions" / "sample")
    pi = plan_inputs_from_session(session, None, on_twin=True)  # the taught object, as taught
    runner = TrialRunner(BatchConfig(plan_inputs=pi, rig="twin", object_spec=pi["target_object"]))
    rig = runner.connected_rig()
    sim = rig.arm._core.sim
    origin = {}
    judge = rig.judge

    def judging(trajectory_start_s=None):
        # The replay hands the judge the trajectory's start (rig clock): keep it, in sim time.
        origin["t"] = float(trajectory_start_s) - rig._core.offset_s
        return judge(trajectory_start_s=trajectory_start_s)

    rig.judge = judging
    by_label: dict[str, list[dict]] = defaultdict(list)
    try:
        for k, ts in enumerate(trial_specs(n, seed, 0.005, "open-loop")):
            data = runner.run_spec(ts)
            by_label[data.meta.get("label") or "?"].append(
                contact_summary(sim.trial_log(), origin["t"], until_s))
            print(f"\r{k + 1}/{n} trials", end="", file=sys.stderr, flush=True)
    finally:
        print(file=sys.stderr)
        runner.close()
    return dict(by_label)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=120, help="trials (default 120)")
    ap.add_argument("--seed", type=int, default=9200, help="batch seed (default 9200)")
    ap.add_argument("--until-s", type=float, default=7.0,
                    help="trajectory time (s) of the first part (default 7.0)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error(f"--n {args.n}: at least one trial")
    t0 = time.monotonic()
    by_label = run(args.n, args.seed, args.until_s)
    res = {"machine": machine(), "n": args.n, "seed": args.seed, "until_s": args.until_s,
           "wall_s": round(time.monotonic() - t0, 1),
           "outcomes": {lab: {"n": len(rows), **medians(rows)}
                        for lab, rows in sorted(by_label.items())}}
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    u = f"{args.until_s:g} s"
    print(f"# {res['machine']}; {args.n} open-loop trials, seed {args.seed}, {res['wall_s']} s; "
          "medians")
    print(f"| outcome (n) | pressed by {u} | stable thumb by {u} | finger / thumb peak by {u} "
          f"| moved by {u} | pressed, whole trial | stable thumb, whole | finger / thumb peak, "
          "whole | rose |")
    print("| --- |" + " --- |" * 8)
    for lab, o in res["outcomes"].items():
        b, w = o["by"], o["whole"]
        print(f"| {lab} ({o['n']}) | {b['pressed_s']:.2f} s | {b['stable_thumb']} | "
              f"{b['finger_peak_n']:.2f} / {b['thumb_peak_n']:.2f} N | {b['moved_mm']:.1f} mm | "
              f"{w['pressed_s']:.2f} s | {w['stable_thumb']} | {w['finger_peak_n']:.2f} / "
              f"{w['thumb_peak_n']:.2f} N | {w['rose_mm']:.1f} mm |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
