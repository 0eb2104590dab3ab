"""Where things are during one tuning-replay trial of the twin: the sphere's centre, the wrist,
the thumb's and the index's fingertip (the far end of the distal capsule's centre line) and the
net normal force of every contact on the sphere, at fixed trajectory times.

The trial is ``tune_twin.py``'s (the scripted demonstration's phase boundaries as keypoints,
trial seed = perturbation and posture seed, skin model off), with the committed defaults
unless --thumb-base-mm / --wrist-dx-mm / --finger / --scene / --plan say otherwise (the same
what-if options as ``tune_twin.py``). Positions in world mm (x from the thumb towards the
fingertips, z up, the sphere resting at x = y = 0); times in trajectory seconds.

Usage:
  python benchmarks/probe_twin_trial.py 1000
  python benchmarks/probe_twin_trial.py 1005 --shift-mm 8,0 --decision-s 7.0
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tune_twin as T  # noqa: E402

TIMES_S = (4.5, 5.0, 5.3, 5.6, 6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10.0)


def _tip_m(m, d, geom: str) -> np.ndarray:
    """The end of capsule ``geom`` further from its body's origin (world, m)."""
    g = m.geom(geom)
    p = d.geom_xpos[g.id]
    axis = d.geom_xmat[g.id].reshape(3, 3)[:, 2] * m.geom_size[g.id][1]
    body = d.xpos[m.geom_bodyid[g.id]]
    a, b = p + axis, p - axis
    return a if np.linalg.norm(a - body) > np.linalg.norm(b - body) else b


def _contacts_n(m, d) -> dict[str, float]:
    """Net normal force (N) on the object per touching geom."""
    import mujoco

    out: dict[str, float] = {}
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        n1, n2 = m.geom(c.geom1).name, m.geom(c.geom2).name
        if "obj" not in (n1, n2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        other = n2 if n1 == "obj" else n1
        out[other] = out.get(other, 0.0) + float(f6[0])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("seed", type=int, help="trial seed (perturbation and posture variation)")
    ap.add_argument("--shift-mm", default=None, help="recovery shift x,y (mm), as tune_twin")
    ap.add_argument("--decision-s", type=float, default=7.0, help="shift start (trajectory s)")
    ap.add_argument("--thumb-base-mm", default=None, metavar="X,Z")
    ap.add_argument("--wrist-dx-mm", type=float, default=0.0)
    ap.add_argument("--finger", action="append", default=[], metavar="NAME.KEY=VALUE")
    ap.add_argument("--scene", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--plan", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--dx-mm", type=float, default=None,
                    help="instead of the seed's draw: this x shift (mm, y = 0) with the posture "
                         "variation off, as tune_twin's --sweep-dx-mm")
    a = ap.parse_args(argv)
    T._variant(a.thumb_base_mm, a.wrist_dx_mm)
    try:
        T._apply_overrides([], a.finger, a.scene, a.plan)
    except ValueError as e:
        ap.error(str(e))
    if a.dx_mm is not None:

        from teachtool.rig.twin.scene import DEFAULT_HAND

        T.HAND = (T.HAND or DEFAULT_HAND).without_variation()
    rig = T._rig()
    sim = rig.sim
    m, d = sim.model, sim.data
    snaps: dict[float, tuple] = {}
    start = {}
    advance = sim.advance_to

    def advance_and_look(t_s):
        advance(t_s)
        if "t" not in start:
            return
        tt = sim.t_s - start["t"]
        for w in TIMES_S:
            if w not in snaps and tt >= w:
                snaps[w] = (sim.object_pos() * 1000, sim.wrist_pose()[:3] * 1000,
                            _tip_m(m, d, "thumb1") * 1000, _tip_m(m, d, "index2") * 1000,
                            _contacts_n(m, d))

    sim.advance_to = advance_and_look
    rec = None
    if a.shift_mm:
        sx, sy = (float(v) / 1000 for v in a.shift_mm.split(","))
        rec = (sx, sy, a.decision_s)
    shift = None if a.dx_mm is None else (a.dx_mm / 1000, 0.0)
    res = T.run_trial(a.seed, 0.005, rec, shift_m=shift, on_start=lambda t_s: start.update(t=t_s))
    print(f"seed {a.seed}: perturbation {res['r_mm']:.1f} mm at {math.degrees(res['theta']):.0f}°"
          f" -> {res['code']}: {res['reason']}")
    print("| t (s) | sphere x, y, z | wrist x, z | thumb tip x, z | index tip x, y, z | "
          "contact forces on the sphere (N) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for w in TIMES_S:
        if w not in snaps:
            continue
        o, wr, tt, ix, c = snaps[w]
        cs = ", ".join(f"{k} {v:.2f}" for k, v in sorted(c.items()) if abs(v) > 0.01)
        print(f"| {w:.1f} | {o[0]:.1f}, {o[1]:.1f}, {o[2]:.1f} | {wr[0]:.1f}, {wr[2]:.1f} | "
              f"{tt[0]:.1f}, {tt[2]:.1f} | {ix[0]:.1f}, {ix[1]:.1f}, {ix[2]:.1f} | {cs} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
