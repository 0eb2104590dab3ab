"""How sharply does a twin trial's outcome depend on its starting conditions, and when do two
nearly equal trials part? A ceiling on early prediction that no sensor and no network can pass.

For trials 0..N-1 of a batch seed (the same draws as ``teachtool trials SESSION --n N --seed
SEED``: ``experiment.trial_specs``), the script replays the session's template on the twin
through the product's own trial loop (``replay.run_trial``, fast mode, the 1 s approach), once
as drawn and once for each nudge: the planar perturbation moved by NUDGE mm in a direction drawn
per trial (seeded), everything else (the hand's per-trial variation, the physics) the same. It
reports, per nudge size:

* flips: trials whose outcome code differs from the drawn one's, and S1 / not-S1 flips (what
  a success-against-failure predictor is scored on);
* when they part, for the pairs whose S1 / not-S1 outcome flips: the first trajectory time
  at which the two runs differ physically, the sphere's centres more than ``--part-mm``
  (default 2 mm) apart or the net contact force between the sphere and any part of the hand,
  the table or the plate more than ``--part-n`` apart (default 0.02 N: about the skin's white
  noise at a fingertip receptor's gain, 3.5 counts at 150 counts/N); percentiles, and how many
  parted after 7 / 8 / 9 s;
* the ceiling this sets at 8 s: a pair of runs that has not parted by then presses the hand
  alike to within the skin's noise, so a prediction at 8 s is in effect the same for both and
  right on at most one of the two; over the 2 N runs it scores at most 1 - (pairs flipping S1 /
  not-S1 and not parted by 8 s) / (2 N). A bound for any predictor of the skin on this twin
  (approximate: the hand's contacts with the table and its bending are not compared), not an
  estimate of what one reaches.

A UR5 repeats a pose to about ±0.1 mm (its datasheet; a UR5e ±0.03 mm) and a lab places a
sphere in a recess to a fraction of a millimetre: an outcome that flips at a nudge of 0.05 mm
is not decided by anything a sensor could measure beforehand. One time base: trajectory time
(t = the twin's simulated time since the trial's reset, minus the 1 s approach).

The skin model is off (outcomes come from the physics; the skin does not act on it), so a
trial costs about 0.3 s of one core. Every run's physics log (100 Hz: the sphere's centre and
its 7 contact forces) is kept until the end to compare the pairs, about 0.2 MB a run: 1200
runs hold about 230 MB.

Usage:
  python benchmarks/outcome_sensitivity.py sessions/sample --n 200 --seed 950 \\
      --nudges-mm 0.001,0.05,0.2,0.5 [--workers 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from job_pool import run_jobs  # noqa: E402  (benchmarks/job_pool.py)
from machine import machine  # noqa: E402  (benchmarks/machine.py)

APPROACH_S = 1.0  # replay.run_trial's approach: the judge's log clock includes it
_STATE: dict = {}


class _NoSkin:
    """Outcomes do not depend on the skin: skip its cost (as ``tune_twin.py`` does)."""

    def reset(self, seed):
        pass

    def step(self, force, bend, t):
        return np.zeros(32, dtype=np.int64)


def _plan_inputs(session_path: str, object_spec: str | None):
    """(plan inputs, target object or None); UserError naming a bad session or object."""
    from teachtool.commands.common import object_option
    from teachtool.replay import plan_inputs_from_session
    from teachtool.session import Session

    target = object_option(object_spec)
    return plan_inputs_from_session(Session.open(session_path), target, on_twin=True), target


def _init(session_path: str, object_spec: str | None) -> None:
    from teachtool.rig.base import RigOptions
    from teachtool.rig.twin.rig import make_twin_rig
    from teachtool.types import DEFAULT_OBJECT

    plan_inputs, target = _plan_inputs(session_path, object_spec)
    rig = make_twin_rig(RigOptions(object=target or DEFAULT_OBJECT), skin_model=_NoSkin())
    rig.connect()
    _STATE.update(rig=rig, plan_inputs=plan_inputs)


def _one(job: tuple[int, float, float]) -> dict:
    """One run: (trial seed, dx m, dy m) -> its code and the sphere's path (t, xyz)."""
    from teachtool.replay import make_plan, run_trial
    from teachtool.types import Perturbation

    seed, dx, dy = job
    rig = _STATE["rig"]
    pert = Perturbation(math.hypot(dx, dy), math.atan2(dy, dx))
    data = run_trial(rig, make_plan(_STATE["plan_inputs"], pert), seed=seed)
    log = rig.sim.trial_log()
    return {"code": str(data.meta.get("label")), "t_s": log.t_s - APPROACH_S,
            "obj_m": log.obj_pos_m, "force_n": log.force_n}


def parting_time_s(a: dict, b: dict, part_m: float, part_n: float) -> float | None:
    """First trajectory time (s) at which the two runs' sphere centres are more than ``part_m``
    apart or a contact force on the sphere differs by more than ``part_n`` (None: never, over
    the shorter log)."""
    n = min(len(a["t_s"]), len(b["t_s"]))
    gap = np.linalg.norm(a["obj_m"][:n] - b["obj_m"][:n], axis=1)
    dforce = np.max(np.abs(a["force_n"][:n] - b["force_n"][:n]), axis=1)
    idx = np.flatnonzero((gap > part_m) | (dforce > part_n))
    return float(a["t_s"][idx[0]]) if idx.size else None


def is_s(code: str) -> bool:
    return code == "S1"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("session", help="a session with a template (e.g. sessions/sample)")
    ap.add_argument("--n", type=int, default=200, help="trials (default 200)")
    ap.add_argument("--seed", type=int, required=True,
                    help="batch seed: the draws of `teachtool trials --seed SEED`")
    ap.add_argument("--perturb-mm", type=float, default=5.0,
                    help="perturbation radius, mm (default 5, as the trials command)")
    ap.add_argument("--nudges-mm", default="0.001,0.05,0.2,0.5",
                    help="comma-separated nudge sizes of the perturbation, mm")
    ap.add_argument("--part-mm", type=float, default=2.0,
                    help="sphere centres this far apart (mm) count as parted (default 2)")
    ap.add_argument("--part-n", type=float, default=0.02,
                    help="a contact force on the sphere this much apart (N) counts as parted "
                    "(default 0.02)")
    ap.add_argument("--object", default=None, help="object SPEC (default: the twin's sphere)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    a = ap.parse_args(argv)
    if a.n < 1:
        ap.error("--n must be at least 1")
    try:
        nudges_mm = [float(v) for v in a.nudges_mm.split(",") if v.strip()]
    except ValueError:
        ap.error(f"--nudges-mm: expected comma-separated numbers (got {a.nudges_mm!r})")
    if not nudges_mm or any(not math.isfinite(v) or v <= 0 for v in nudges_mm):
        ap.error("--nudges-mm: each nudge must be a finite number above 0")

    from teachtool.errors import UserError
    from teachtool.experiment import trial_specs

    try:  # a bad session or object is said here, once, not by every worker
        _plan_inputs(a.session, a.object)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    specs = trial_specs(a.n, a.seed, a.perturb_mm / 1000.0, "open-loop")
    rng = np.random.default_rng([a.seed, 0x5E75])
    angles = rng.uniform(-math.pi, math.pi, a.n)  # one nudge direction per trial
    jobs = [(s.seed, s.perturbation.dx_m, s.perturbation.dy_m) for s in specs]
    for d in nudges_mm:
        jobs += [(s.seed, s.perturbation.dx_m + d / 1000.0 * math.cos(th),
                  s.perturbation.dy_m + d / 1000.0 * math.sin(th))
                 for s, th in zip(specs, angles)]
    t0 = time.perf_counter()
    print(f"{len(jobs)} twin trials ({a.n} drawn, {len(nudges_mm)} nudges), "
          f"{a.workers} workers", file=sys.stderr)
    runs = list(run_jobs(_one, jobs, workers=a.workers, init=_init,
                         initargs=(a.session, a.object)))
    wall = time.perf_counter() - t0
    base = runs[: a.n]
    out = {"session": a.session, "n": a.n, "seed": a.seed, "perturb_mm": a.perturb_mm,
           "part_mm": a.part_mm, "part_n": a.part_n, "wall_s": round(wall, 1), "machine": machine(),
           "drawn": dict(Counter(r["code"] for r in base)),
           "drawn_codes": [r["code"] for r in base], "nudges": []}
    print(f"# outcome sensitivity: {a.session}, trials 0..{a.n - 1} of seed {a.seed}, "
          f"r <= {a.perturb_mm:g} mm; {wall:.0f} s wall; {machine()}")
    print(f"drawn: {', '.join(f'{k} {v}' for k, v in sorted(out['drawn'].items()))}")
    print("| nudge mm | code flips | S1 / not-S1 flips | ceiling at 8 s | "
          "flipped pairs part at (s): 10th / 50th / 90th pct | parted after 7 / 8 / 9 s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for j, d in enumerate(nudges_mm):
        runs_d = runs[a.n * (j + 1): a.n * (j + 2)]
        flips = sum(r["code"] != b["code"] for r, b in zip(runs_d, base))
        sflip = [(b, r) for r, b in zip(runs_d, base) if is_s(r["code"]) != is_s(b["code"])]
        parts = [parting_time_s(b, r, a.part_mm / 1000.0, a.part_n) for b, r in sflip]
        known = np.array([p for p in parts if p is not None])
        pct = ([round(float(np.percentile(known, q)), 2) for q in (10, 50, 90)]
               if known.size else [])
        after = [int(np.sum(known > t)) for t in (7.0, 8.0, 9.0)]
        ceiling = 1.0 - (after[1] + sum(p is None for p in parts)) / (2.0 * a.n)
        out["nudges"].append({"nudge_mm": d, "codes": [r["code"] for r in runs_d],
                              "code_flips": flips, "s_flips": len(sflip),
                              "ceiling_8s": round(ceiling, 4), "parting_pct_10_50_90_s": pct,
                              "never_parted": sum(p is None for p in parts),
                              "parted_after_7_8_9_s": after})
        pct_txt = " / ".join(f"{v:.2f}" for v in pct) if pct else "-"
        print(f"| {d:g} | {flips}/{a.n} ({100 * flips / a.n:.1f} %) | {len(sflip)}/{a.n} "
              f"({100 * len(sflip) / a.n:.1f} %) | {ceiling:.3f} | {pct_txt} | "
              f"{' / '.join(str(v) for v in after)} of {len(sflip)} |")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
