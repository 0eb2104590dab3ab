"""How deeply the twin's hand at rest can squeeze a sphere between its thumb and its fingers,
wherever the sphere sits in the hand: a property of the hand's rest posture and the sphere's
size alone, which no rigid move of the wrist (translation or turn) changes (issue 15).

The rest posture is read from the twin's own model (``HandParams`` defaults, every finger joint
at its spring reference, MuJoCo forward kinematics; no simulation). For a sphere of radius r
whose centre is at P (tool frame), the *squeeze* at P is min(r − d_thumb(P), r − d_fingers(P)),
d_* the distance from P to the nearest capsule surface of the thumb or of the fingers (the index,
and with ``--pair thumb-index-middle`` also the middle finger: min over both; the default pair
counts the index alone, so an off-mid-plane pinch between the thumb and the index is allowed).
Only centres with the sphere clear of the palm box are counted. The table gives, per diameter,
the largest squeeze over all centres on a 0.5 mm grid, and where: the deepest the passive
fingers can be pressed open by a sphere held between them at rest. Zero or below: no centre
lets the sphere touch both sides at once. The squeeze is r − r0 wherever the palm does not
bind, r0 the radius of the largest sphere that fits between the two sides without touching.

Usage:
  python benchmarks/hand_squeeze.py --sizes 40,45,50,55,60,65,70,75
  python benchmarks/hand_squeeze.py --sizes 40,60 --finger index.base_yaw_rad=-0.0698 \
      --finger middle.base_yaw_rad=0.0698 --finger thumb.base_m=0.044,0,-0.0296
(``--hand`` / ``--finger``: a hand variant, tune_twin.py's what-if overrides; the committed
defaults are untouched.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def rest_capsules(hand=None) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Each finger's capsule centre lines at rest (tool frame, m): {finger: [(a, b), ...]}, of
    ``hand`` (HandParams; default the committed ``DEFAULT_HAND``)."""
    import mujoco

    from teachtool.rig.twin.scene import DEFAULT_HAND, build_mjcf

    hand = hand or DEFAULT_HAND
    m = mujoco.MjModel.from_xml_string(build_mjcf(hand=hand))
    d = mujoco.MjData(m)
    for f in hand.fingers:
        for j in range(f.n_joints):
            adr = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{f.name}_j{j}")]
            d.qpos[adr] = f.rest_rad[j]
    mujoco.mj_kinematics(m, d)  # wrist joints at 0: the tool frame is the world frame
    out: dict[str, list] = {}
    for f in hand.fingers:
        segs = []
        for j in range(f.n_joints):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{f.name}{j}")
            c, ax = d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3)[:, 2].copy()
            half = m.geom_size[g][1]
            segs.append((c - ax * half, c + ax * half))
        out[f.name] = segs
    return out


def _seg_dist(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((P - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(P - (a + t[..., None] * ab), axis=-1)


def main(argv=None) -> int:
    from machine import machine

    from teachtool.rig.twin.scene import DEFAULT_HAND

    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="40,45,50,55,60,65,70,75", help="sphere diameters, mm")
    ap.add_argument("--step-mm", type=float, default=0.5, help="grid step, mm")
    ap.add_argument("--hand", action="append", default=[], metavar="KEY=VALUE",
                    help="a hand variant: a HandParams field in its SI unit; repeatable")
    ap.add_argument("--finger", action="append", default=[], metavar="NAME.KEY=VALUE",
                    help="a finger variant, e.g. index.base_yaw_rad=-0.0698; repeatable")
    a = ap.parse_args(argv)
    hand, what = DEFAULT_HAND, "HandParams defaults"
    if a.hand or a.finger:
        from tune_twin import hand_with

        try:
            hand = hand_with(a.hand, a.finger)
        except ValueError as e:
            ap.error(str(e))
        what = "hand variant " + " ".join(a.hand + a.finger)
    caps = rest_capsules(hand)
    rf = hand.finger_radius_m
    hx, _, hz = hand.palm_half_m
    s = a.step_mm / 1000.0
    X, Y, Z = np.meshgrid(np.arange(0.06, 0.16, s), np.arange(-0.03, 0.03 + s / 2, s),
                          np.arange(-0.10, -0.02, s), indexing="ij")
    P = np.stack([X, Y, Z], -1)
    d = {k: np.min([_seg_dist(P, *seg) for seg in v], 0) - rf for k, v in caps.items()}
    # Distance below / beyond the palm box (spans tool x 0..2hx, underside at z = -2hz).
    under = -2 * hz
    d_palm = np.where(X <= 2 * hx, under - Z,
                      np.hypot(np.maximum(X - 2 * hx, 0), np.maximum(under - Z, 0)))
    tips = {k: v[-1][0] for k, v in caps.items()}  # MuJoCo's capsule axis points tip → joint
    print(f"{machine()}; {what} at rest; grid {a.step_mm:g} mm")
    print("rest tip centres (tool frame, mm): " + "; ".join(
        f"{k} ({', '.join(f'{1000 * c:.1f}' for c in v)})" for k, v in tips.items()))
    print()
    print("| sphere | squeeze, thumb vs index+middle (mid-plane pinch) | where (x, y, z mm) "
          "| squeeze, thumb vs index alone | where (x, y, z mm) |")
    print("| --- | --- | --- | --- | --- |")
    for dia in (float(v) for v in a.sizes.split(",")):
        r = dia / 2000.0
        row = [f"{dia:g} mm"]
        for fingers in (np.maximum(d["index"], d["middle"]), d["index"]):
            # Both fingers must press for the mid-plane pinch: the weaker of the two counts.
            sq = np.where(d_palm >= r, np.minimum(r - d["thumb"], r - fingers), -np.inf)
            k = np.unravel_index(np.argmax(sq), sq.shape)
            row += [f"{1000 * sq[k]:+.1f} mm",
                    f"({1000 * X[k]:.1f}, {1000 * Y[k]:.1f}, {1000 * Z[k]:.1f})"]
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
