"""Tune and characterise the twin: run N replay trials of the scripted demonstration with the
paper's perturbation and print outcome tables (overall, by perturbation direction and size), and
run the recovery oracle experiment.

Replay model (what the lead's ``replay`` module does): keypoints = the scripted demo's phase
boundaries; trajectory = linear interpolation between keypoint poses at the demo's sample times;
perturbation = constant planar shift (r ~ U(0, R), theta ~ U(-pi, pi)) up to the last keypoint,
tapered to zero over the 1 s hold; the arm first holds the start pose for 1 s (the replay's
approach). Trial k uses seed k for the twin (posture variation) and for the perturbation.

Usage (2 worker processes; keep N small on the shared box):
  nice -n 10 python benchmarks/tune_twin.py --n 60 [--radius-mm 5] [--start 0]
  nice -n 10 python benchmarks/tune_twin.py --n 60 --radius-mm 0
  nice -n 10 python benchmarks/tune_twin.py --oracle --n 120 --shift-mm -5,1 --decision-s 7.5
  nice -n 10 python benchmarks/tune_twin.py --oracle --n 40 --shift-mm 8,0 --decision-s 7.0 \
      --scene impratio=10 --hand rest_jitter_rad=0.01 --finger index.friction=0.8,0.005,0.0002

What-if overrides (--hand, --finger, --scene, --plan) take a dataclass field of HandParams,
FingerParams, SceneParams or DemoPlan and a value in that field's SI unit (its name says which),
a number or a comma-separated tuple; the committed defaults are untouched.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from collections import Counter

import numpy as np

DIRS = ("+x", "+y", "-x", "-y")


def perturbation(seed: int, radius_m: float) -> tuple[float, float]:
    rng = np.random.default_rng([int(seed), 0x9E27])
    r = float(rng.uniform(0.0, radius_m))
    th = float(rng.uniform(-math.pi, math.pi))
    return r, th


_RIG = None
#: Tuning hooks: set to a HandParams / SceneParams / DemoPlan to try a variant (None: defaults).
HAND = None
SCENE = None
PLAN = None


def _rig():
    global _RIG
    if _RIG is None:
        from teachtool.rig.twin.scene import DEFAULT_HAND, DEFAULT_SCENE
        from teachtool.rig.factory import RigOptions
        from teachtool.rig.twin.rig import make_twin_rig

        class _NoSkin:  # outcomes do not depend on the skin: skip its cost while tuning
            def reset(self, seed): ...
            def step(self, f, b, t): return np.zeros(32, dtype=np.int64)

        _RIG = make_twin_rig(RigOptions(), hand=HAND or DEFAULT_HAND, scene=SCENE or DEFAULT_SCENE,
                             skin_model=_NoSkin())
        _RIG.connect()
    return _RIG


#: Shape of the recovery shift: ramped in over RAMP_IN samples from the decision, held, and ramped
#: out over 4 samples ending at the keypoint SHIFT_UNTIL (set by --ramp-in / --shift-until).
RAMP_IN = 4
SHIFT_UNTIL = "carry"


def run_trial(seed: int, radius_m: float = 0.005, recovery: tuple | None = None,
              demo_seed: int = 0, shift_m: tuple[float, float] | None = None,
              on_start=None) -> dict:
    """One replay trial. ``recovery``: (shift_x_m, shift_y_m, decision_s) ramped in over
    RAMP_IN samples from decision_s and out over 4 samples ending at the SHIFT_UNTIL keypoint.
    ``on_start(sim_t_s)``: called with the simulated time of the first replayed sample."""
    from teachtool.rig.twin.demo import DEFAULT_PLAN, keypoint_replay, scripted_demo

    rig = _rig()
    demo = scripted_demo(demo_seed, rig.sim.obj, plan=PLAN or DEFAULT_PLAN)
    r, th = perturbation(seed, radius_m)
    if shift_m is not None:  # a given planar shift instead of a drawn one
        r, th = math.hypot(*shift_m), math.atan2(shift_m[1], shift_m[0])
    times, poses = keypoint_replay(demo, (r * math.cos(th), r * math.sin(th)))
    shift = np.zeros((len(times), 2))
    if recovery is not None:
        sx, sy, t_dec = recovery
        i0 = int(round(t_dec * demo.rate_hz))
        i_out = demo.phase_boundaries[SHIFT_UNTIL]
        ramp = np.zeros(len(times))
        for i in range(len(times)):
            a = np.clip((i - i0 + 1) / float(RAMP_IN), 0.0, 1.0)
            b = np.clip((i_out - i) / 4.0, 0.0, 1.0)
            ramp[i] = min(a, b)
        shift = np.outer(ramp, [sx, sy])
    rig.prepare_trial(seed, start_pose=poses[0])
    arm, clock = rig.arm, rig.clock
    arm.move_waypoints(poses[:1], np.array([1.0]), clock)  # the approach, as run_trial's
    t0 = clock.now()
    if on_start is not None:
        on_start(rig.sim.t_s)
    for i in range(1, len(times)):
        p = poses[i].copy()
        p[:2] += shift[i]
        arm.servo(p, times[i] - times[i - 1])
        clock.sleep_until(t0 + times[i])
    code, reason, details = rig.judge(trajectory_start_s=t0)
    return {"seed": seed, "r_mm": r * 1000, "theta": th, "code": code, "reason": reason,
            **{k: v for k, v in details.items() if isinstance(v, float)},
            **contact_timeline(rig, t0)}


def contact_timeline(rig, t0: float) -> dict:
    """Trajectory times (s) of the first contact events of a trial, from the physical log:
    ``t_index`` / ``t_middle`` / ``t_thumb`` first force >= 0.2 N held 0.1 s, ``t_out`` the
    object 12 mm from rest; NaN when it never happens. What the timeline table reports."""
    from teachtool.rig.twin.judge import first_run

    log = rig.sim.trial_log()
    origin = t0 - rig._core.offset_s
    t = np.asarray(log.t_s) - origin
    dt = float(np.median(np.diff(t)))
    out = {}
    for name in ("index", "middle", "thumb"):
        i = first_run(log.force_n[:, log.col(name)] >= 0.2, max(1, int(round(0.1 / dt))))
        out[f"t_{name}"] = float(t[i]) if i is not None else float("nan")
    rest = log.obj_rest_m
    horiz = np.hypot(log.obj_pos_m[:, 0] - rest[0], log.obj_pos_m[:, 1] - rest[1])
    i = first_run(horiz > 0.012, 1)
    out["t_out"] = float(t[i]) if i is not None else float("nan")
    for ts in (6.0, 7.0, 7.5, 8.0):  # signed x travel of the object from rest (mm)
        j = int(np.searchsorted(t, ts))
        if j < len(t):
            out[f"dx{ts:g}_mm"] = float(log.obj_pos_m[j, 0] - rest[0]) * 1000
    return out


def timeline_table(results: list[dict]) -> str:
    """Median (and share present) of the contact event times per outcome."""
    keys = ["t_index", "t_middle", "t_thumb", "t_out", "dx6_mm", "dx7_mm", "dx7.5_mm", "dx8_mm"]
    unit = {k: ("mm" if k.startswith("dx") else "s") for k in keys}
    lines = ["| outcome | n | " + " | ".join(f"{k} median {unit[k]} (share)" for k in keys) + " |",
             "| --- | --- | " + " | ".join("---" for _ in keys) + " |"]
    for code in ["S1", "F1", "F2", "F3", "F4"]:
        rs = [r for r in results if r["code"] == code]
        if not rs:
            continue
        cells = []
        for k in keys:
            v = np.array([r.get(k, np.nan) for r in rs], dtype=float)
            ok = np.isfinite(v)
            cells.append(f"{np.median(v[ok]):.2f} ({ok.mean():.0%})" if ok.any() else "-")
        lines.append(f"| {code} | {len(rs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _variant(thumb_base_mm: str | None, wrist_dx_mm: float) -> None:
    """Set the module's HAND / PLAN to a variant of the twin's defaults (what-if tuning runs;
    the committed defaults are untouched)."""
    import dataclasses

    global HAND, PLAN
    from teachtool.rig.twin.demo import DEFAULT_PLAN
    from teachtool.rig.twin.scene import DEFAULT_HAND

    if thumb_base_mm:
        x_mm, z_mm = (float(v) for v in thumb_base_mm.split(","))
        fingers = list(DEFAULT_HAND.fingers)
        th = fingers[0]
        fingers[0] = dataclasses.replace(th, base_m=(x_mm / 1000, th.base_m[1], z_mm / 1000))
        HAND = dataclasses.replace(HAND or DEFAULT_HAND, fingers=tuple(fingers))
    if wrist_dx_mm:
        PLAN = dataclasses.replace(DEFAULT_PLAN, dx_m=tuple(v + wrist_dx_mm / 1000
                                                             for v in DEFAULT_PLAN.dx_m))


def _parse_value(text: str, current):
    """``text`` as the type of the field's current value: a float/int, or a comma-separated
    tuple of them (same length as the current tuple), or a string. Raises ValueError."""
    if isinstance(current, tuple):
        parts = [p for p in text.split(",") if p.strip()]
        if current and len(parts) != len(current):
            raise ValueError(f"needs {len(current)} comma-separated values, got {len(parts)}")
        kinds = [type(v) for v in current] or [float] * len(parts)
        return tuple((int(p) if k is int else float(p)) for k, p in zip(kinds, parts))
    if isinstance(current, bool):
        raise ValueError("boolean fields are not supported")
    if isinstance(current, int):
        return int(text)
    if current is None:  # an optional field (e.g. a finger's own friction): number or tuple
        vals = tuple(float(p) for p in text.split(",") if p.strip())
        return vals if "," in text else vals[0]
    if isinstance(current, float):
        return float(text)
    return text


def _override(obj, assignment: str, what: str):
    """``obj`` (a frozen dataclass) with the field in ``KEY=VALUE`` replaced. Raises ValueError
    with a one-line message naming the option and the field."""
    import dataclasses

    key, sep, text = assignment.partition("=")
    key = key.strip()
    names = [f.name for f in dataclasses.fields(obj)]
    if not sep or key not in names:
        raise ValueError(f"{what} {assignment!r}: expected KEY=VALUE with KEY one of "
                         + ", ".join(n for n in names if n != "fingers"))
    try:
        value = _parse_value(text, getattr(obj, key))
    except ValueError as e:
        raise ValueError(f"{what} {key}: bad value {text!r} ({e})") from None
    return dataclasses.replace(obj, **{key: value})


def hand_with(hand: list[str], finger: list[str], base=None):
    """``base`` (default: the committed ``DEFAULT_HAND``) with the ``--hand`` KEY=VALUE and
    ``--finger`` NAME.KEY=VALUE overrides applied, in order. Raises ValueError naming the
    option and the field. Shared by the benchmarks that take a hand variant."""
    import dataclasses

    from teachtool.rig.twin.scene import DEFAULT_HAND

    h = base or DEFAULT_HAND
    for a in hand:
        h = _override(h, a, "--hand")
    for a in finger:
        name, dot, rest = a.partition(".")
        names = [f.name for f in h.fingers]
        if not dot or name not in names:
            raise ValueError(f"--finger {a!r}: expected NAME.KEY=VALUE with NAME one of "
                             + ", ".join(names))
        fingers = tuple(_override(f, rest, f"--finger {name}") if f.name == name else f
                        for f in h.fingers)
        h = dataclasses.replace(h, fingers=fingers)
    return h


def _apply_overrides(hand: list[str], finger: list[str], scene: list[str],
                     plan: list[str]) -> None:
    """Set the module's HAND / SCENE / PLAN from KEY=VALUE overrides
    (``finger``: NAME.KEY=VALUE)."""
    global HAND, SCENE, PLAN
    from teachtool.rig.twin.demo import DEFAULT_PLAN
    from teachtool.rig.twin.scene import DEFAULT_SCENE

    if hand or finger:
        HAND = hand_with(hand, finger, HAND)
    s = SCENE or DEFAULT_SCENE
    for a in scene:
        s = _override(s, a, "--scene")
    if scene:
        SCENE = s
    p = PLAN or DEFAULT_PLAN
    for a in plan:
        p = _override(p, a, "--plan")
    if plan:
        PLAN = p


def _direction(theta: float) -> str:
    k = int(round(theta / (math.pi / 2))) % 4
    return DIRS[k]


def table(results: list[dict], title: str) -> str:
    codes = ["S1", "F1", "F2", "F3", "F4"]
    n = len(results)
    c = Counter(r["code"] for r in results)
    lines = [f"### {title} (n = {n})", "",
             "| group | n | " + " | ".join(codes) + " |",
             "| --- | --- | " + " | ".join("---" for _ in codes) + " |"]

    def row(name, rs):
        cc = Counter(r["code"] for r in rs)
        m = max(len(rs), 1)
        return (f"| {name} | {len(rs)} | "
                + " | ".join(f"{cc[k]} ({100 * cc[k] / m:.0f}%)" for k in codes) + " |")

    lines.append(row("all", results))
    if any(r["r_mm"] > 0 for r in results):
        for d in DIRS:
            lines.append(row(f"towards {d}", [r for r in results if _direction(r["theta"]) == d]))
        for lo, hi in ((0, 2), (2, 3.5), (3.5, 5.01)):
            lines.append(row(f"r {lo}-{hi:g} mm",
                             [r for r in results if lo <= r["r_mm"] < hi]))
    del c
    return "\n".join(lines)


def _work(args):
    seed, radius_m, recovery = args
    return run_trial(seed, radius_m, recovery)


def run_many(seeds, radius_m, recovery=None, workers=2):
    jobs = [(s, radius_m, recovery) for s in seeds]
    if workers <= 1:
        return [_work(j) for j in jobs]
    with mp.get_context("fork").Pool(workers) as pool:
        return pool.map(_work, jobs, chunksize=4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--start", type=int, default=0, help="first trial seed")
    ap.add_argument("--seeds", default=None, help="explicit comma-separated trial seeds")
    ap.add_argument("--radius-mm", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--oracle", action="store_true",
                    help="rerun F1 trials (and a sample of S1 trials) with a recovery shift")
    ap.add_argument("--shift-mm", default="-5,1", help="recovery shift x,y in mm")
    ap.add_argument("--decision-s", type=float, default=7.5,
                    help="recovery start, seconds into the trajectory")
    ap.add_argument("--f1-seeds", default=None,
                    help="oracle only: comma-separated seeds known to end F1 (skips the baseline)")
    ap.add_argument("--s1-seeds", default=None,
                    help="oracle only: comma-separated seeds known to end S1")
    ap.add_argument("--sweep-dx-mm", default=None, metavar="LIST",
                    help="instead: one trial per x shift in LIST (mm, y = 0, trial seed 0) with "
                         "the posture variation switched off, to see the outcome as a function "
                         "of where the hand lands")
    ap.add_argument("--thumb-base-mm", default=None, metavar="X,Z",
                    help="try another thumb base position in the hand frame (mm; default "
                         "38,-20): where the thumb meets the sphere")
    ap.add_argument("--wrist-dx-mm", type=float, default=0.0,
                    help="move the scripted demonstration's wrist path by this much in x (mm)")
    ap.add_argument("--hand", action="append", default=[], metavar="KEY=VALUE",
                    help="override a HandParams field (SI units, tuples comma-separated)")
    ap.add_argument("--finger", action="append", default=[], metavar="NAME.KEY=VALUE",
                    help="override a FingerParams field of thumb, index or middle")
    ap.add_argument("--scene", action="append", default=[], metavar="KEY=VALUE",
                    help="override a SceneParams field (e.g. impratio=10)")
    ap.add_argument("--plan", action="append", default=[], metavar="KEY=VALUE",
                    help="override a DemoPlan field (e.g. dz_m with 8 values)")
    ap.add_argument("--ramp-in", type=int, default=4, metavar="SAMPLES",
                    help="oracle: ramp the recovery shift in over this many 10 Hz samples")
    ap.add_argument("--shift-until", default="carry", metavar="KEYPOINT",
                    help="oracle: the shift is ramped out over 4 samples ending at this keypoint "
                         "(default carry; e.g. lift to take it away before the lift)")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args(argv)
    from teachtool.rig.twin.demo import PHASES

    global RAMP_IN, SHIFT_UNTIL
    if a.ramp_in < 1:
        ap.error(f"--ramp-in: must be at least 1 sample, got {a.ramp_in}")
    if a.shift_until not in PHASES:
        ap.error(f"--shift-until: {a.shift_until!r} is not a keypoint (one of {', '.join(PHASES)})")
    RAMP_IN, SHIFT_UNTIL = a.ramp_in, a.shift_until
    _variant(a.thumb_base_mm, a.wrist_dx_mm)
    try:
        _apply_overrides(a.hand, a.finger, a.scene, a.plan)
    except ValueError as e:
        ap.error(str(e))
    if a.sweep_dx_mm:

        from teachtool.rig.twin.scene import DEFAULT_HAND

        global HAND
        HAND = (HAND or DEFAULT_HAND).without_variation()
        dxs = [float(v) for v in a.sweep_dx_mm.split(",")]
        res = [run_trial(0, 0.0, shift_m=(dx / 1000, 0.0)) for dx in dxs]
        print("x shift (mm), hand variation off (rest angles, stiffness): "
              + ", ".join(f"{dx:+g}: {r['code']}" for dx, r in zip(dxs, res)))
        if a.verbose:  # when the thumb first touched and when the object left the recess
            for dx, r in zip(dxs, res):
                print(f"  {dx:+g} mm: {r['code']}, thumb {r['t_thumb']:.2f} s, out "
                      f"{r['t_out']:.2f} s, object x at 7 s {r.get('dx7_mm', math.nan):+.1f} mm")
        return 0
    seeds = (list(range(a.start, a.start + a.n)) if not a.seeds
             else [int(v) for v in a.seeds.split(",")])
    if a.f1_seeds is not None:
        sx, sy = (float(v) / 1000 for v in a.shift_mm.split(","))
        rec = (sx, sy, a.decision_s)
        print(f"## Oracle: shift ({sx * 1000:+.1f}, {sy * 1000:+.1f}) mm from "
              f"{a.decision_s:.1f} s, r <= {a.radius_mm:g} mm")
        for name, txt in (("F1", a.f1_seeds), ("S1", a.s1_seeds or "")):
            group = [int(v) for v in txt.split(",") if v]
            if not group:
                continue
            res = run_many(group, a.radius_mm / 1000, rec, a.workers)
            c = Counter(r["code"] for r in res)
            print(f"{name} trials ({len(group)}) with recovery -> "
                  + ", ".join(f"{k} {v} ({100 * v / len(group):.0f}%)"
                              for k, v in sorted(c.items())))
            if a.verbose:
                print("  " + " ".join(f"{r['seed']}:{r['code']}" for r in res))
        return 0
    t = time.perf_counter()
    base = run_many(seeds, a.radius_mm / 1000, None, a.workers)
    wall = time.perf_counter() - t
    print(table(base, f"Baseline, perturbation r <= {a.radius_mm:g} mm, seeds "
                      f"{seeds[0]}..{seeds[-1]}"))
    print(f"\n({wall:.1f} s wall, {len(base) / wall:.2f} trials/s)")
    print("\nContact timeline (trajectory time):\n" + timeline_table(base))
    if a.verbose:
        for r in base:
            print(f"seed {r['seed']:4d} r={r['r_mm']:.1f} th={math.degrees(r['theta']):6.0f} "
                  f"{r['code']}: {r['reason']}")
    if a.oracle:
        sx, sy = (float(v) / 1000 for v in a.shift_mm.split(","))
        rec = (sx, sy, a.decision_s)
        f1 = [r["seed"] for r in base if r["code"] == "F1"]
        s1 = [r["seed"] for r in base if r["code"] == "S1"]
        others = [r["seed"] for r in base if r["code"] not in ("F1", "S1")]
        print(f"\n## Oracle: shift ({sx * 1000:+.1f}, {sy * 1000:+.1f}) mm from "
              f"{a.decision_s:.1f} s")
        for name, group in (("F1", f1), ("S1", s1), ("F2/F3/F4", others)):
            if not group:
                print(f"{name}: none")
                continue
            res = run_many(group, a.radius_mm / 1000, rec, a.workers)
            c = Counter(r["code"] for r in res)
            print(f"{name} trials ({len(group)}) with recovery -> "
                  + ", ".join(f"{k} {v} ({100 * v / len(group):.0f}%)"
                              for k, v in sorted(c.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
