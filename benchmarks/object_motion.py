"""How an object moves under the hand before it leaves the recess: the measurement behind the
written reason for an object the adapted template never grasps (issue 15: "box and cylinder ...
or a written reason tied to the hand's geometry").

Replays the shipped template (``sessions/sample``) on the twin, adapted to each object (T = R +
Δ, as ``teachtool trials --object``; ``--no-adapt`` replays it as taught), trial k with batch
seed ``--seed``'s draw k (the same perturbation and posture variation as ``teachtool trials``
gives trial k), the skin model on, no predictor. Records, every 0.1 s, the object's centre and
orientation; from the twin's own 10 ms contact log (``TrialLog``, what the judge reads), each
finger's contact force on the object.

Prints, per object, over its trials:
- the outcomes (the judge's codes);
- for the failures that left the recess without a lift (F1, F3), at the moment the centre first
  lies 12 mm from its rest position (the judge's ``EJECT_M``): the direction it left in (0° =
  +x, away from the thumb towards the fingertips; ±90° = sideways, ±y; ±180° = towards the
  thumb), the object's turn about the vertical (yaw) and its tilt (the angle between its rest
  and current vertical axes) by then, and whether the thumb had pressed it (≥ 0.2 N) before;
- per outcome, the largest turn and tilt before the object left the recess or was lifted, the
  peak thumb force then, and the highest the object rose in the whole trial (mm above rest);
- per outcome, the largest upward force the hand's contacts ever put on the object (N, against
  its weight), and the direction in which the index and middle push it before the lift or
  the ejection: the force-weighted |azimuth| from the pinch line (0°: straight at the thumb,
  along −x; 90°: sideways).

Usage:
  python benchmarks/object_motion.py --objects cylinder:50x50:34,box:50x50x50:34 --n 20 --seed 16
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

EJECT_M = 0.012  # as teachtool.rig.twin.judge.EJECT_M
THUMB_N = 0.2  # as teachtool.rig.twin.judge.THUMB_N


def _axis_angles(q0: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """(yaw, tilt) in degrees of orientation ``q`` against ``q0`` (MuJoCo w, x, y, z): yaw, the
    turn about world z of the object's rest x axis projected on the plane; tilt, the angle
    between its rest vertical axis and where that axis points now."""
    from scipy.spatial.transform import Rotation

    r0 = Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]])
    r = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    rel = r * r0.inv()
    x = rel.apply([1.0, 0.0, 0.0])
    z = rel.apply([0.0, 0.0, 1.0])
    yaw = math.degrees(math.atan2(x[1], x[0]))
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, z[2]))))
    return yaw, tilt


HAND_GEOMS = ("thumb", "index", "middle", "palm")


def hand_forces(m, d, obj: int, hand: set, fingers: set) -> tuple[float, list]:
    """(the upward force of the hand's contacts on the object (N, world z), and for each index
    or middle contact the azimuth of its push on the object (deg from +x, the pinch line; ±90°
    sideways) with its force (N))."""
    import mujoco

    up, az = 0.0, []
    f6 = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        if obj not in (con.geom1, con.geom2):
            continue
        other = con.geom2 if con.geom1 == obj else con.geom1
        if other not in hand:
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        # The force geom1 exerts on geom2, in world coordinates; on the object, its sign.
        fw = con.frame.reshape(3, 3).T @ f6[:3]
        if con.geom1 == obj:
            fw = -fw
        up += float(fw[2])
        if other in fingers:
            az.append((math.degrees(math.atan2(fw[1], -fw[0])), float(np.linalg.norm(fw))))
    return up, az


def run_object(spec: str, n: int, seed: int, adapt: bool) -> list[dict]:
    from teachtool.experiment import BatchConfig, TrialRunner, trial_specs
    from teachtool.replay import plan_inputs_from_session
    from teachtool.session import Session
    from teachtool.types import ObjectSpec

    session = Session.open(ROOT / "sessions" / "sample")
    pi = plan_inputs_from_session(session, ObjectSpec.parse(spec), on_twin=True,
                                  adapt_to_target=adapt)
    cfg = BatchConfig(plan_inputs=pi, rig="twin", object_spec=pi["target_object"])
    runner = TrialRunner(cfg)
    rig = runner.connected_rig()
    sim = rig.arm._core.sim
    frames: list[tuple[float, np.ndarray, np.ndarray, float, list]] = []
    inner = sim.on_frame
    m, d = sim.model, sim.data
    obj = m.geom("obj").id
    hand = {g for g in range(m.ngeom) if m.geom(g).name.startswith(HAND_GEOMS)}
    fingers = {g for g in hand if m.geom(g).name.startswith(("index", "middle"))}

    def on_frame(t_s: float) -> None:
        inner(t_s)
        qp = d.qpos[sim._obj_q:sim._obj_q + 7]
        up_n, az = hand_forces(m, d, obj, hand, fingers)
        frames.append((t_s, qp[:3].copy(), qp[3:7].copy(), up_n, az))

    sim.on_frame = on_frame
    out = []
    try:
        for ts in trial_specs(n, seed, 0.005, "open-loop"):
            frames.clear()
            data = runner.run_spec(ts)
            log = sim.trial_log()
            res = summarise(data.meta.get("label"), frames, log)
            res["weight_n"] = 9.81 * float(m.body("object").mass[0])
            out.append(res)
    finally:
        runner.close()
    return out


def summarise(label, frames, log) -> dict:
    """The motion of one trial's object (see the module docstring)."""
    rest = log.obj_rest_m
    q0 = frames[0][2]
    horiz = np.linalg.norm(log.obj_pos_m[:, :2] - rest[:2], axis=1)
    out_i = np.nonzero(horiz > EJECT_M)[0]
    t_end = log.t_s[out_i[0]] if len(out_i) else log.t_s[-1]
    lifted = np.nonzero(log.obj_pos_m[:, 2] > rest[2] + 0.015)[0]
    if len(lifted):
        t_end = min(t_end, log.t_s[lifted[0]])
    before = [f for f in frames if f[0] <= t_end]
    angles = [_axis_angles(q0, f[2]) for f in before] or [(0.0, 0.0)]
    # The fingers' pushes before the lift or the ejection, force-weighted.
    az = [a for f in before for a in f[4] if a[1] > 0.05]
    finger_az = (float(np.average([abs(a) for a, _ in az], weights=[w for _, w in az]))
                 if az else None)
    thumb = log.col("thumb")
    upto = log.t_s <= t_end
    rise = log.obj_pos_m[:, 2] - rest[2]
    res = {"label": label,
           "max_rise_mm": 1000 * float(rise.max()),
           "max_yaw_deg": max(abs(a[0]) for a in angles),
           "max_tilt_deg": max(a[1] for a in angles),
           "thumb_peak_n": float(log.force_n[upto, thumb].max()) if upto.any() else 0.0,
           # The most the hand ever carried of the object's weight (N up, whole trial).
           "hand_up_peak_n": max(f[3] for f in frames),
           "finger_azimuth_deg": finger_az}
    if len(out_i) and not len(lifted[lifted < out_i[0]]) and label != "S1":
        k = out_i[0]
        d = log.obj_pos_m[k, :2] - rest[:2]
        qk = min(frames, key=lambda f: abs(f[0] - log.t_s[k]))[2]
        yaw, tilt = _axis_angles(q0, qk)
        res["left"] = {"direction_deg": math.degrees(math.atan2(d[1], d[0])),
                       "yaw_deg": yaw, "tilt_deg": tilt,
                       "thumb_before": bool((log.force_n[:k, thumb] >= THUMB_N).any())}
    return res


def report(spec: str, rows: list[dict]) -> list[str]:
    from collections import Counter

    c = Counter(r["label"] for r in rows)
    lines = [f"{spec}: {len(rows)} trials, " + ", ".join(f"{k} {v}" for k, v in sorted(c.items()))]
    left = [r["left"] for r in rows if "left" in r]
    if left:
        dirs = np.array([x["direction_deg"] for x in left])
        side = int((np.abs(np.abs(dirs) - 90) <= 45).sum())
        fwd = int((np.abs(dirs) < 45).sum())
        back = len(dirs) - side - fwd
        lines.append(
            f"  failures that left the recess unlifted: {len(left)}; direction +x (away from "
            f"the thumb) "
            f"{fwd}, sideways (±y) {side}, towards the thumb {back}; median |yaw| "
            f"{np.median([abs(x['yaw_deg']) for x in left]):.0f}°, median tilt "
            f"{np.median([x['tilt_deg'] for x in left]):.0f}°; thumb had pressed it "
            f"(≥ {THUMB_N} N) in {sum(x['thumb_before'] for x in left)}")
    for lab in sorted(c):
        rs = [r for r in rows if r["label"] == lab]
        lines.append(
            f"  {lab} ({len(rs)}), medians before it left the recess or was lifted: largest "
            f"|yaw| {np.median([r['max_yaw_deg'] for r in rs]):.0f}°, tilt "
            f"{np.median([r['max_tilt_deg'] for r in rs]):.0f}°, thumb peak force "
            f"{np.median([r['thumb_peak_n'] for r in rs]):.2f} N; highest rise in the trial "
            f"{np.median([r['max_rise_mm'] for r in rs]):.1f} mm")
        azs = [r["finger_azimuth_deg"] for r in rs if r["finger_azimuth_deg"] is not None]
        up = np.median([r["hand_up_peak_n"] for r in rs])
        lines.append(
            f"    the hand's largest upward force on it {up:.2f} N against its weight "
            f"{rs[0]['weight_n']:.2f} N; index and middle push at "
            + (f"{np.median(azs):.0f}° from the pinch line (force-weighted |azimuth|)" if azs
               else "no force")
            + " before the lift or the ejection")
    return lines


def main(argv=None) -> int:
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="cylinder:50x50:34,box:50x50x50:34",
                    help="comma-separated object specs (default: %(default)s)")
    ap.add_argument("--n", type=int, default=20, help="trials per object (default 20)")
    ap.add_argument("--seed", type=int, default=16, help="batch seed (default 16)")
    ap.add_argument("--no-adapt", action="store_true", help="replay the template as taught")
    a = ap.parse_args(argv)
    if a.n < 1:
        ap.error("--n: at least 1 trial")
    t0 = time.perf_counter()
    lines = []
    for spec in a.objects.split(","):
        rows = run_object(spec.strip(), a.n, a.seed, not a.no_adapt)
        lines += report(spec.strip(), rows)
        print(f"{spec}: done", file=sys.stderr, flush=True)
    print(f"{time.strftime('%Y-%m-%d')}, {machine()}; seed {a.seed}, "
          f"{'as taught' if a.no_adapt else 'adapted'}, {time.perf_counter() - t0:.0f} s")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
