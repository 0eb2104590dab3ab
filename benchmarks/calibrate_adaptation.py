"""Calibrate the finger-contact surface point of the built-in interaction classes on the twin.

The shipped template (``sessions/sample``, taught on the 60 mm sphere) is replayed on spheres of
other sizes with its grasp keypoints (approach, contact, close, lift: the keypoints 1..4 of the
template) moved by a wrist shift dx along the direction away from the thumb (+x on the twin),
and the hand kept at the height above the object's centre it had when taught (the surface
point's s_z = 0: Δz = Δz_c, the change of the centre's rest height in the recess). For each
size the success rate is measured for each dx, with the paper's 5 mm perturbation and the twin's
posture variation, the same trial seeds for every cell. The best dx per size, against the radius
change dr, is fitted through the origin as dx = s_a · dr: s_a is the finger contact's surface
point (``surface_point = [s_a, 0]`` in ``teachtool/data/classes.toml``).

Usage (2 workers; ~0.5 s per trial per free core):
  nice -n 10 python benchmarks/calibrate_adaptation.py --sizes 40,45,50,55,65,70,75 \\
      --dx-mm=-8,-6,-4,-2,0,2,4,6,8,10 --n 10

  nice -n 10 python benchmarks/calibrate_adaptation.py --band --sizes 45 \\
      --dx-mm=-4,-2,0,2,4,6,8,10,12 --dz-mm=-8,0,8
  nice -n 10 python benchmarks/calibrate_adaptation.py --cells --workers 1 --n 10 \\
      --objects cylinder:50x50:34 --dx-mm=16,18,20,22 --pitch-deg=4,6,8
(``--band``: the twin's hand variation off (rest angles, stiffness) and no perturbation, one
trial per cell, the outcome code of each: where the grasp's bands lie for a size, and whether
the wrist height matters; ``--dz-mm`` moves the grasp keypoints up or down from the
centre-height rule. ``--dy-mm`` shifts them sideways (base y; the index finger is on the hand's
+y side, the thumb in its mid-plane, so −dy puts the object between the thumb and the index).
``--cells``: the same grid measured, ``--n`` trials per cell with the 5 mm perturbation and the
posture variation, seed ``--seed``: successes per cell.)

Turns (issue 15: does a wrist rotation grasp what no translation does?):
  nice -n 10 python benchmarks/calibrate_adaptation.py --band --workers 1 \\
      --objects sphere:40:34,cylinder:50x50:34 --dx-mm=-4,0,4,8,12 \\
      --pitch-deg=-10,-5,0,5,10 --pivot wrist,object
(``--objects``: object specs instead of ``--sizes`` (any shape); ``--pitch-deg`` about world y,
positive tips the fingers down; ``--roll-deg`` about the tool x axis (the wrist-to-fingertips
axis), positive raises the index side (+y) and lowers the middle finger (−y; the thumb is in
the mid-plane); ``--yaw-deg`` about world z, positive turns the
fingertips towards +y; degrees, every combination of the three lists. Each grasp keypoint (1-4)
is first shifted (dx, centre-height rule, dz) and then turned about the pivot: ``wrist`` (the
tool origin: the fingertips, ~0.12 m away, swing by ~2 mm per degree) or ``object`` (an axis
through the object's rest centre: the hand keeps its pose relative to the object, the wrist
swings). A turn is applied in the world frame, W = Rz(yaw)·Ry(pitch)·Rx_tool(roll):
R' = W·R, p' = c + W·(p − c), c the pivot. The start, carry, release and end keypoints are not
turned: the hand turns on the way to the approach and back during the carry.)

A scoop (issue 15: can the fingers, once down, drag a small sphere into the thumb?):
  nice -n 10 python benchmarks/calibrate_adaptation.py --band --objects sphere:40:11.5 \
      --dx-mm=-4,0,4,8,12,16,20 --dz-mm=-12,-6,0,6 --drag-mm=-12,-6,0,6,12
(``--drag-mm``: the thumb-contact and lift keypoints (3, 4) shifted in x on top of the grasp's
dx, the approach and finger contacts (1, 2) not: negative drags the hand back toward the thumb
after the fingers land. A "drag mm" column appears when one is non-zero.)

Skin model off (outcomes do not depend on it), as in ``tune_twin.py``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

_STATE: dict = {}


def _load():
    if "tpl" not in _STATE:
        from teachtool.session import Session
        from teachtool.template import template_from_dict

        s = Session.open(ROOT / "sessions" / "sample")
        demo = s.load_demo()
        tpl = template_from_dict(s.load_template(), n_samples=len(demo))
        _STATE.update(tpl=tpl, t_s=list(demo.t_s), R0=np.asarray(demo.pose)[tpl.indices],
                      taught=s.meta.get("object", "sphere:60:34"))
    return _STATE


def _rig(spec: str):
    key = ("rig", spec)
    if key not in _STATE:

        from teachtool.rig.twin.scene import DEFAULT_HAND
        from teachtool.rig.base import RigOptions
        from teachtool.rig.twin.rig import make_twin_rig
        from teachtool.types import ObjectSpec

        class _NoSkin:
            def reset(self, seed): ...

            def step(self, f, b, t):
                return np.zeros(32, dtype=np.int64)

        hand = _STATE.get("hand") or DEFAULT_HAND
        if _STATE.get("band"):
            hand = hand.without_variation()
        rig = make_twin_rig(RigOptions(object=ObjectSpec.parse(spec)), skin_model=_NoSkin(),
                            hand=hand)
        rig.connect()
        _STATE[key] = rig
    return _STATE[key]


#: No turn: (pitch, roll, yaw) degrees and the pivot.
NO_TURN = (0.0, 0.0, 0.0, "wrist")


def turn_keypoints(kp: np.ndarray, pitch_deg: float, roll_deg: float, yaw_deg: float,
                   pivot_m=None) -> np.ndarray:
    """The poses ``kp`` (n, 6: x, y, z m, rotation vector rad, base frame) turned by
    W = Rz(yaw)·Ry(pitch)·Rx_tool(roll) (degrees; pitch about world y, positive tips the
    fingers (+x) down; roll about each pose's own tool x axis; yaw about world z) about the
    point ``pivot_m`` (3, m; None: each pose's own origin, the wrist): R' = W·R,
    p' = c + W·(p − c)."""
    from scipy.spatial.transform import Rotation

    out = np.array(kp, dtype=float, copy=True)
    world = (Rotation.from_euler("z", yaw_deg, degrees=True)
             * Rotation.from_euler("y", pitch_deg, degrees=True))
    for i, pose in enumerate(out):
        R = Rotation.from_rotvec(pose[3:6])
        W = world * R * Rotation.from_euler("x", roll_deg, degrees=True) * R.inv()
        c = pose[:3] if pivot_m is None else np.asarray(pivot_m, dtype=float)
        out[i, :3] = c + W.apply(pose[:3] - c)
        out[i, 3:6] = (W * R).as_rotvec()
    return out


def _trial(job):
    from teachtool.object_geometry import rest_centre_z
    from teachtool.replay import make_plan, run_trial
    from teachtool.types import ObjectSpec

    spec, dx_mm, ts, dz_mm = job[:4]
    pitch, roll, yaw, pivot = job[4] if len(job) > 4 else NO_TURN
    dy_mm = job[5] if len(job) > 5 else 0.0
    drag_mm = job[6] if len(job) > 6 else 0.0
    st = _load()
    obj, taught = ObjectSpec.parse(spec), ObjectSpec.parse(st["taught"])
    kp = st["R0"].copy()
    kp[1:5, 0] += dx_mm / 1000.0
    kp[1:5, 1] += dy_mm / 1000.0
    kp[3:5, 0] += drag_mm / 1000.0  # the thumb contact and the lift, apart from the fingers'
    kp[1:5, 2] += rest_centre_z(obj) - rest_centre_z(taught) + dz_mm / 1000.0
    if (pitch, roll, yaw) != (0.0, 0.0, 0.0):
        centre = None if pivot == "wrist" else (0.0, 0.0, rest_centre_z(obj))
        kp[1:5] = turn_keypoints(kp[1:5], pitch, roll, yaw, centre)
    plan = make_plan({"template": st["tpl"], "t_s": st["t_s"], "keypoint_poses": kp.tolist(),
                      "rate_hz": 10.0, "taper_s": 1.0}, ts.perturbation)
    label = run_trial(_rig(spec), plan, seed=ts.seed).meta.get("label")
    return spec, dx_mm, dz_mm, (pitch, roll, yaw, pivot, dy_mm, drag_mm), label


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",")]


def _turns(a) -> list[tuple]:
    """Every (pitch, roll, yaw, pivot, dy) asked for; a zero turn only once per dy (its pivot
    is moot)."""
    out = []
    for pivot in a.pivot.split(","):
        if pivot not in ("wrist", "object"):
            raise SystemExit(f"--pivot: {pivot!r} is not wrist or object")
        for p in _floats(a.pitch_deg):
            for r in _floats(a.roll_deg):
                for y in _floats(a.yaw_deg):
                    for dy in _floats(a.dy_mm):
                        for drag in _floats(a.drag_mm):
                            t = (p, r, y, pivot if (p, r, y) != (0.0, 0.0, 0.0) else "-", dy,
                                 drag)
                            if t not in out:
                                out.append(t)
    return out


def _objects(a) -> list[str]:
    from teachtool.types import ObjectSpec

    if a.objects:
        return [ObjectSpec.parse(o).spec for o in a.objects.split(",")]
    return [_sphere(float(d), a.masses) for d in a.sizes.split(",")]


def _sphere(diameter_mm: float, masses: str) -> str:
    """The spec of a sphere of this size: 34 g (the teaching sphere's mass) or, with
    ``masses == "paper"``, a hollow ball like the paper's (18 g at 50 mm, mass ∝ D²)."""
    from sweep_adaptation import paper_mass_g

    from teachtool.types import ObjectSpec

    g = 34.0 if masses == "34g" else paper_mass_g(diameter_mm)
    return ObjectSpec.parse(f"sphere:{diameter_mm:g}:{g:g}").spec


def band(a) -> int:
    """A grid of (object, turn, dz, dx) cells. ``--band``: one deterministic trial per cell
    (hand variation off: rest angles, stiffness; no perturbation), the outcome code of each.
    ``--cells``: ``--n`` trials per cell with the 5 mm perturbation and the hand's variation
    (seed ``--seed``, the same trials in every cell), the successes of each and the outcome
    counts of the best."""
    from machine import machine

    from teachtool.experiment import TrialSpec, trial_specs
    from teachtool.types import Perturbation

    _STATE["band"] = a.band
    dxs, dzs = _floats(a.dx_mm), _floats(a.dz_mm)
    objs, turns = _objects(a), _turns(a)
    specs = ([TrialSpec(0, 0, Perturbation(), "open-loop")] if a.band
             else trial_specs(a.n, a.seed, 0.005, "open-loop"))
    jobs = [(o, dx, s, dz, t[:4], t[4], t[5]) for o in objs for t in turns for dz in dzs
            for dx in dxs for s in specs]
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(a.workers) as pool:
        res = pool.map(_trial, jobs, chunksize=2)
    wall = time.perf_counter() - t0
    how = ("hand variation off (rest angles, stiffness), no perturbation" if a.band else
           f"{a.n} trials per cell, seed {a.seed}, perturbation r <= 5 mm, posture variation on")
    print(f"{time.strftime('%Y-%m-%d %H:%M')}, {machine()}; {how}; {len(jobs)} trials in "
          f"{wall:.0f} s wall, {a.workers} worker(s){_STATE.get('variant', '')}")
    print()
    turned = len(turns) > 1 or turns[0] != (0.0, 0.0, 0.0, "-", 0.0, 0.0)
    dragged = any(t[5] != 0.0 for t in turns)  # a column only then: older tables stay as they were
    head = ("| object | pivot | pitch° | roll° | yaw° | dy mm | "
            + ("drag mm | " if dragged else "") + "dz mm | " if turned else "| object | dz mm | ")
    print(head + " | ".join(f"dx {dx:+g}" for dx in dxs) + " |")
    print("|" + " --- |" * (head.count("|") - 1 + len(dxs)))
    best = (-1, None, None)
    for o in objs:
        for t in turns:
            for dz in dzs:
                cells = []
                for dx in dxs:
                    labs = [lab or "?" for (oo, x, z, tt, lab) in res
                            if oo == o and z == dz and tt == t and x == dx]
                    k = labs.count("S1")
                    if k > best[0]:
                        best = (k, (o, t, dz, dx), labs)
                    cells.append(labs[0] if a.band else f"{k}/{len(labs)}")
                lead = (f"| {o} | {t[3]} | {t[0]:+g} | {t[1]:+g} | {t[2]:+g} | {t[4]:+g} | "
                        + (f"{t[5]:+g} | " if dragged else "") + f"{dz:+g} | "
                        if turned else f"| {o} | {dz:+g} | ")
                print(lead + " | ".join(cells) + " |")
    if not a.band and best[1] is not None:
        k, (o, t, dz, dx), labs = best
        counts = ", ".join(f"{c} {labs.count(c)}" for c in sorted(set(labs)))
        print()
        print(f"best cell: {o}, pivot {t[3]}, pitch {t[0]:+g}°, roll {t[1]:+g}°, yaw {t[2]:+g}°, "
              f"dy {t[4]:+g} mm, " + (f"drag {t[5]:+g} mm, " if dragged else "")
              + f"dz {dz:+g} mm, dx {dx:+g} mm: {k}/{len(labs)} S1 ({counts})")
    return 0


def main(argv=None) -> int:
    from machine import machine

    from teachtool.experiment import trial_specs
    from teachtool.types import ObjectSpec

    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="40,45,50,55,65,70,75", help="sphere diameters, mm")
    ap.add_argument("--masses", choices=("34g", "paper"), default="34g",
                    help="sphere masses for --sizes: 34 g each (the teaching sphere's), or the "
                         "paper's hollow balls (18 g at 50 mm, mass ∝ D²)")
    ap.add_argument("--dx-mm", default="-8,-6,-4,-2,0,2,4,6,8,10", help="wrist shifts, mm")
    ap.add_argument("--n", type=int, default=10, help="trials per cell")
    ap.add_argument("--seed", type=int, default=11, help="batch seed (same trials per cell)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--band", action="store_true",
                    help="hand variation off (rest angles, stiffness), no perturbation, one trial "
                    "per cell: codes")
    ap.add_argument("--cells", action="store_true",
                    help="the --band grid (objects, turns, dz, dx) with --n trials per cell, "
                         "perturbation and posture variation on: successes per cell")
    ap.add_argument("--dz-mm", default="0",
                    help="with --band / --cells: heights from the centre rule")
    ap.add_argument("--objects", default="",
                    help="object specs (any shape), instead of --sizes, e.g. cylinder:50x50:34")
    ap.add_argument("--pitch-deg", default="0",
                    help="turns about world y, degrees; positive tips the fingers down")
    ap.add_argument("--roll-deg", default="0", help="turns about the tool x axis, degrees")
    ap.add_argument("--yaw-deg", default="0", help="turns about world z, degrees")
    ap.add_argument("--dy-mm", default="0",
                    help="with --band / --cells: sideways wrist shifts (base y), mm; "
                         "negative puts the object nearer the index")
    ap.add_argument("--drag-mm", default="0",
                    help="with --band / --cells: x shifts of the thumb-contact and lift "
                         "keypoints (3, 4) on top of the grasp's, mm; negative drags the "
                         "hand back toward the thumb after the fingers land (a scoop)")
    ap.add_argument("--pivot", default="wrist",
                    help="wrist, object or both (wrist,object): the point the turn is about")
    ap.add_argument("--hand", action="append", default=[], metavar="KEY=VALUE",
                    help="a hand variant: a HandParams field in its SI unit (tune_twin.py's "
                         "what-if overrides); repeatable. --band turns the per-trial variation "
                         "(rest angles, stiffness, friction) off whatever is given here")
    ap.add_argument("--finger", action="append", default=[], metavar="NAME.KEY=VALUE",
                    help="a finger variant, e.g. index.base_yaw_rad=-0.0698 (-4°) or "
                         "thumb.base_m=0.044,0,-0.0296; repeatable")
    a = ap.parse_args(argv)
    if a.hand or a.finger:
        from tune_twin import hand_with

        try:
            _STATE["hand"] = hand_with(a.hand, a.finger)
        except ValueError as e:
            ap.error(str(e))
        _STATE["variant"] = "; hand variant " + " ".join(a.hand + a.finger)
    if a.band or a.cells:
        return band(a)
    if a.objects or _turns(a) != [(0.0, 0.0, 0.0, "-", 0.0, 0.0)]:
        raise SystemExit("--objects and turns are for --band (or --cells)")
    sizes = [float(v) for v in a.sizes.split(",")]
    dxs = [float(v) for v in a.dx_mm.split(",")]
    specs = trial_specs(a.n, a.seed, 0.005, "open-loop")
    objs = [_sphere(d, a.masses) for d in sizes]
    jobs = [(o, dx, s, 0.0) for o in objs for dx in dxs for s in specs]
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(a.workers) as pool:
        res = pool.map(_trial, jobs, chunksize=2)
    wall = time.perf_counter() - t0
    print(f"{time.strftime('%Y-%m-%d')}, {machine()}; {len(jobs)} trials in {wall:.0f} s wall; "
          f"{a.n} trials per cell, seed {a.seed}, perturbation r <= 5 mm"
          f"{_STATE.get('variant', '')}")
    print()
    print("| sphere | dr mm | " + " | ".join(f"dx {dx:+g}" for dx in dxs) + " | best dx mm |")
    print("| --- | --- | " + " | ".join("---" for _ in dxs) + " | --- |")
    taught_r = ObjectSpec.parse(_load()["taught"]).radius_m
    pts = []
    for o, d in zip(objs, sizes):
        succ = [sum(1 for (oo, x, _, _t, lab) in res if oo == o and x == dx and lab == "S1")
                for dx in dxs]
        best = max(succ)
        # The middle of the best cells (a plateau of equal rates is centred, not its edge).
        best_dx = float(np.mean([dx for dx, s in zip(dxs, succ) if s == best]))
        dr_mm = (ObjectSpec.parse(o).radius_m - taught_r) * 1000
        pts.append((dr_mm, best_dx, best))
        print(f"| {d:g} mm | {dr_mm:+.1f} | " + " | ".join(f"{s}/{a.n}" for s in succ)
              + f" | {best_dx:+.1f} |")
    # The surface point s_a (dx = s_a · dr) that grasps best over the sizes on each side of
    # the taught one, the success at dx read off the table by linear interpolation.
    table = {o: [sum(1 for (oo, x, _, _t, lab) in res if oo == o and x == dx and lab == "S1")
                 for dx in dxs] for o in objs}
    cands = np.round(np.arange(-2.5, 1.51, 0.25), 2)
    print()
    print("| s_a | " + " | ".join(f"{d:g} mm" for d in sizes) + " | smaller | larger |")
    print("| --- | " + " | ".join("---" for _ in sizes) + " | --- | --- |")
    best = {"smaller": (-1, None), "larger": (-1, None)}
    for sa in cands:
        got = []
        for (dr_mm, _, _), o in zip(pts, objs):
            x = sa * dr_mm
            got.append(float(np.interp(x, dxs, table[o])) if dxs[0] <= x <= dxs[-1] else 0.0)
        sm = sum(g for g, p in zip(got, pts) if p[0] < 0)
        lg = sum(g for g, p in zip(got, pts) if p[0] > 0)
        for side, v in (("smaller", sm), ("larger", lg)):
            if v > best[side][0]:
                best[side] = (v, sa)
        print(f"| {sa:+.2f} | " + " | ".join(f"{g:.1f}" for g in got) + f" | {sm:.1f} | "
              f"{lg:.1f} |")
    print()
    print(f"best s_a: smaller spheres {best['smaller'][1]:+.2f} ({best['smaller'][0]:.1f} "
          f"successes), larger {best['larger'][1]:+.2f} ({best['larger'][0]:.1f}); "
          f"out of {a.n} per size (interpolated between the dx cells)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
