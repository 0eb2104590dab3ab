"""Does the skin's noise or its reach hold back the early prediction? The skin probe of
``info_probe.py`` on one batch of twin trials, the skin read several ways from the same physics.

For trials 0..N-1 of a batch seed (the draws of ``teachtool trials SESSION --n N --seed SEED``;
``--seed 100 --n 650`` are make_shipped.sh's first training batch), each trial is replayed once
through the product's trial loop (``replay.run_trial``, fast mode) and its skin is read these
ways at every 10 Hz frame:

* calibrated: the twin's skin model as it ships (``SkinModel``, seeded as in a batch), the
  counts the predictor sees;
* without white / wander / drift / supply / offsets: the calibrated model with one of its
  random parts off (``NOISE_PARTS``: which ``SkinParams`` are set to 0), to see which one costs;
* noise-free: the same model with every random part off (white noise, wander, drift, supply
  noise, per-trial offsets), its gains, saturation, creep and hysteresis kept: what a perfect
  readout of these receptors would give;
* receptors: the physics' own receptor inputs, the load on each of the 32 receptors (N) and the
  bending its joint feels (rad), 64 numbers a frame: what receptors placed as the twin's are
  could at best report; and its two halves apart (loads alone, bendings alone).

For each, the logistic probe of ``info_probe.py`` (baseline-removed features up to t, 5-fold CV,
success against failure) at 6, 7 and 8 s of trajectory time (t = sample index / 10 Hz from the
first replayed sample), beside the true starting conditions' probes. If noise-free is far above
calibrated, the noise the real skin has (it is calibrated against the real recordings) is what
costs; if the receptors read raw are not much above either, the receptors do not reach what
decides the grasp by then.

Usage:
  python benchmarks/skin_ideal_probe.py sessions/sample --n 650 --seed 100 [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import info_probe as IP  # noqa: E402  (benchmarks/info_probe.py)
from job_pool import run_jobs  # noqa: E402  (benchmarks/job_pool.py)
from machine import machine  # noqa: E402

APPROACH_S = 1.0  # replay.run_trial's approach before the first sample
#: The skin model's random parts (SkinParams fields set to 0 to remove each).
NOISE_PARTS = {
    "white": ("noise_std_counts",),
    "wander": ("wander_std_counts",),
    "drift": ("drift_rate_std_counts_per_s",),
    "supply": ("supply_noise_rel", "supply_wander_rel"),
    "offsets": ("trial_offset_std_counts", "trial_channel_offset_std_counts"),
}
READINGS = ("calibrated", *(f"without {k}" for k in NOISE_PARTS), "noise-free", "receptors")
_STATE: dict = {}


class _ManyWaySkin:
    """A skin model for the twin that returns the calibrated counts and keeps, per frame, the
    simulated time and every other reading of ``READINGS`` (the same receptor inputs through
    other skin models, and the inputs themselves)."""

    def __init__(self, sim_time) -> None:
        from teachtool.rig.twin.skin_model import SkinModel, SkinParams

        base = SkinParams()
        self.models = {"calibrated": SkinModel(0)}
        for part, names in NOISE_PARTS.items():
            self.models[f"without {part}"] = SkinModel(
                0, params=dataclasses.replace(base, **{n: 0.0 for n in names}))
        every = [n for names in NOISE_PARTS.values() for n in names]
        self.models["noise-free"] = SkinModel(
            0, params=dataclasses.replace(base, **{n: 0.0 for n in every}))
        self.sim_time = sim_time
        self.frames: list[tuple[float, dict]] = []

    def reset(self, seed) -> None:
        for m in self.models.values():
            m.reset(seed)
        self.frames = []

    def step(self, force, bend, t):
        out = {k: np.asarray(m.step(force, bend, t), dtype=float) for k, m in self.models.items()}
        out["receptors"] = np.concatenate([np.asarray(force, float), np.asarray(bend, float)])
        self.frames.append((float(self.sim_time()), out))
        return out["calibrated"].astype(np.int64)


def _plan_inputs(session_path: str) -> dict:
    """The session's plan inputs for the twin; UserError naming a bad session."""
    from teachtool.replay import plan_inputs_from_session
    from teachtool.session import Session

    return plan_inputs_from_session(Session.open(session_path), None, on_twin=True)


def _init(session_path: str) -> None:
    from teachtool.rig.base import RigOptions
    from teachtool.rig.twin.rig import make_twin_rig

    plan_inputs = _plan_inputs(session_path)
    holder = {}
    skin = _ManyWaySkin(lambda: holder["rig"].sim.t_s)
    rig = make_twin_rig(RigOptions(), skin_model=skin)
    holder["rig"] = rig
    rig.connect()
    _STATE.update(rig=rig, skin=skin, plan_inputs=plan_inputs)


def _one(job) -> dict:
    """One trial: its label and its skin read every way of READINGS, one row per sample."""
    from teachtool.replay import make_plan, run_trial

    seed, pert = job
    rig, skin = _STATE["rig"], _STATE["skin"]
    data = run_trial(rig, make_plan(_STATE["plan_inputs"], pert), seed=seed)
    ft = np.array([f[0] for f in skin.frames])
    rows = {k: [] for k in READINGS}
    for s in data.samples:
        # the newest frame at or before the sample (replay._pair_skin takes the newest arrived)
        j = int(np.searchsorted(ft, APPROACH_S + s.t_s + 1e-9, side="right")) - 1
        if not np.isfinite(s.skin).all():  # no new frame at this tick: missing in every reading
            for k in READINGS:
                rows[k].append(np.full(64 if k == "receptors" else 32, np.nan))
            continue
        if j < 0:
            raise RuntimeError(f"trial seed {seed}, sample {s.n}: no skin frame before it")
        frame = skin.frames[j][1]
        if not np.array_equal(frame["calibrated"], s.skin):  # the trial loop's own pairing
            raise RuntimeError(f"trial seed {seed}, sample {s.n}: frame pairing disagrees")
        for k in READINGS:
            rows[k].append(frame[k])
    return {"seed": seed, "label": str(data.meta.get("label")),
            "dx": pert.dx_m, "dy": pert.dy_m,
            **{k: np.asarray(v) for k, v in rows.items()}}


def causal_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Each sample replaced by the mean of it and the ``window - 1`` before it (fewer at the
    start; missing samples, NaN, left out of the mean): causal, as a live predictor needs."""
    ok = np.isfinite(x)
    c = np.cumsum(np.where(ok, x, 0.0), axis=0)
    n = np.cumsum(ok, axis=0)
    c = np.vstack([np.zeros((1, x.shape[1])), c])
    n = np.vstack([np.zeros((1, x.shape[1])), n])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(i - window, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (c[i] - c[lo]) / (n[i] - n[lo])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("session", help="a session with a template (e.g. sessions/sample)")
    ap.add_argument("--n", type=int, default=650)
    ap.add_argument("--seed", type=int, required=True, help="batch seed (the trials' draws)")
    ap.add_argument("--perturb-mm", type=float, default=5.0)
    ap.add_argument("--times", default="6,7,8", help="probe times, s (default 6,7,8)")
    ap.add_argument("--l2", type=float, default=3.0, help="logistic L2 penalty (info_probe's)")
    ap.add_argument("--fold-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--smooth-s", default="",
                    help="also probe the calibrated skin through a causal moving mean over each "
                    "of these windows, s (e.g. 0.5,1): what a smoothing front end gives a "
                    "learner of the skin the predictor sees")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    a = ap.parse_args(argv)
    if a.n < 20:
        ap.error("--n: at least 20 trials for a 5-fold probe")
    times = [float(v) for v in a.times.split(",") if v.strip()]
    try:
        smooth_s = [float(v) for v in a.smooth_s.split(",") if v.strip()]
    except ValueError:
        ap.error(f"--smooth-s: expected comma-separated seconds (got {a.smooth_s!r})")
    if any(not 0.1 <= w <= 5.0 for w in smooth_s):
        ap.error("--smooth-s: each window must be 0.1-5 s")

    from teachtool.experiment import trial_specs

    specs = trial_specs(a.n, a.seed, a.perturb_mm / 1000.0, "open-loop")
    jobs = [(s.seed, s.perturbation) for s in specs]
    from teachtool.errors import UserError

    try:  # a bad session is said here, once, not by every worker
        _plan_inputs(a.session)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    print(f"{a.n} twin trials, {a.workers} workers", file=sys.stderr)
    trials = list(run_jobs(_one, jobs, workers=a.workers, init=_init, initargs=(a.session,),
                           every=50))
    wall = time.perf_counter() - t0
    ok = np.array([t["label"] == "S1" for t in trials])
    folds = np.random.default_rng(a.fold_seed).permutation(len(ok)) % 5
    cond = np.array([[t["dx"], t["dy"]] for t in trials])
    jit, _ = IP.posture(np.array([t["seed"] for t in trials]))
    truth = np.hstack([cond, jit])
    res = {"session": a.session, "n": a.n, "seed": a.seed, "wall_s": round(wall, 1),
           "success_rate": float(ok.mean()), "base_rate": float(max(ok.mean(), 1 - ok.mean())),
           "truth_logistic": IP.cv_accuracy(IP.with_products(truth), ok, "logistic", folds, 1.0),
           "truth_knn": IP.cv_accuracy(truth, ok, "knn", folds),
           "probe": {}, "machine": machine()}
    readings = list(READINGS)
    for t in trials:  # the receptors' two kinds of input apart
        t["receptor loads (N)"] = t["receptors"][:, :32]
        t["receptor bendings (rad)"] = t["receptors"][:, 32:]
    readings += ["receptor loads (N)", "receptor bendings (rad)"]
    for w in smooth_s:
        name = f"calibrated, causal mean over {w:g} s"
        for t in trials:
            t[name] = causal_mean(t["calibrated"], int(round(w * 10.0)))
        readings.insert(1 + smooth_s.index(w), name)
    for k in readings:
        res["probe"][k] = {}
        skins = [t[k] for t in trials]
        for ts in times:
            res["probe"][k][f"{ts:g}"] = IP.cv_accuracy(IP.skin_features(skins, ts), ok,
                                                        "logistic", folds, l2=a.l2)
    print(f"# skin read {len(readings)} ways: {a.session}, trials 0..{a.n - 1} of seed {a.seed}, "
          f"r <= {a.perturb_mm:g} mm; {wall:.0f} s wall; {res['machine']}")
    print(f"success {100 * ok.mean():.1f} %, base rate {res['base_rate']:.3f}; true starting "
          f"conditions: logistic with products {res['truth_logistic']:.3f}, 9-NN "
          f"{res['truth_knn']:.3f}")
    print("| skin read as | " + " | ".join(f"{t:g} s" for t in times) + " |")
    print("| --- |" + " --- |" * len(times))
    for k in readings:
        print(f"| {k} | " + " | ".join(f"{res['probe'][k][f'{t:g}']:.3f}" for t in times) + " |")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
