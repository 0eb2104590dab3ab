"""How much does a twin trial's outcome depend on what is known early? Measure it before tuning
the network.

Over the trials of one or more sessions (e.g. the 650 training trials that
``benchmarks/make_shipped.sh`` records), with cross-validated simple classifiers of success (S1)
against failure (everything else):

(a) the ceiling: the *true* starting conditions of each trial, the perturbation (dx, dy) and the
    twin's per-trial hand variation that it draws from the trial seed (the rest-angle offsets,
    ``teachtool.rig.twin.sim.posture_jitter``, and the stiffness and friction factors,
    ``load_jitter``, whichever are on): what any sensor could at best tell. Two
    classifiers: logistic regression on the conditions with their squares and pairwise products,
    and k-nearest neighbours (k = 9) on the standardised conditions.
(b) the skin probe: logistic regression on simple features of the 32 skin channels up to 6, 7
    and 8 s of trajectory time (t = sample index / 10 Hz from the first replayed sample), each
    channel minus its mean over the first 20 samples (the predictor's baseline): the value at t,
    the mean of the last 1 s, and the largest rise and fall so far (4 × 32 features,
    standardised, L2 penalty).

(c) which of the hand's variations matter: for each one, the success rate of the trials whose
    value is below its median against those above it (positive offset = more flexion), and
    the correlation of value and success. Not cross-validated: a description, not a probe.

Every figure in (a) and (b) is 5-fold cross-validated accuracy (folds fixed by ``--seed``),
printed with the base rate (always guessing the majority class). Needs numpy and the twin (for
the variation's draw).

Usage:
  python benchmarks/info_probe.py sessions/train650 [more sessions] [--json]
  python benchmarks/info_probe.py S/train650 S/train650b --test S/fresh400   # (b) held out too
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine  # noqa: E402  (benchmarks/machine.py)

from teachtool.session import Session  # noqa: E402

TIMES_S = (6.0, 7.0, 8.0)
BASELINE_SAMPLES = 20


def load_trials(paths: list[str]):
    """(conditions (n, 2), seeds (n,), skin list of (m_i, 32), success (n,) bool, labels)."""
    cond, seeds, skins, ok, labels = [], [], [], [], []
    for p in paths:
        s = Session.open(p)
        for tr in s.trials():
            lab = tr.label
            if lab is None or tr.status != "done":
                continue
            pert = tr.meta.get("perturbation", {})
            skin = np.asarray(tr.recording.skin, dtype=float)
            if len(skin) < 90:
                continue
            cond.append((float(pert.get("dx_m", 0.0)), float(pert.get("dy_m", 0.0))))
            seeds.append(int(tr.meta["seed"]))
            skins.append(skin)
            ok.append(lab == "S1")
            labels.append(lab)
    return np.asarray(cond), np.asarray(seeds), skins, np.asarray(ok), labels


def posture(seeds: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """The twin's per-trial hand variation of each trial seed, (n, k), and a name per column:
    the rest-angle offsets (rad, ``posture_jitter``), the joint stiffness factors and the finger
    friction factors (``load_jitter``); only the kinds the twin has switched on."""
    from teachtool.rig.twin.scene import DEFAULT_HAND as H
    from teachtool.rig.twin.sim import load_jitter, posture_jitter

    joints = [f"{f.name}{j}" for f in H.fingers for j in range(f.n_joints)]
    cols, names = [], []
    if H.rest_jitter_rad > 0:
        cols.append(np.stack([posture_jitter(int(s), H) for s in seeds]))
        names += [f"{j} rest offset" for j in joints]
    if H.stiffness_jitter_frac > 0 or H.friction_jitter_frac > 0:
        k, mu = zip(*(load_jitter(int(s), H) for s in seeds))
        if H.stiffness_jitter_frac > 0:
            cols.append(np.stack(k))
            names += [f"{j} stiffness" for j in joints]
        if H.friction_jitter_frac > 0:
            cols.append(np.stack(mu))
            names += [f"{f.name} friction" for f in H.fingers]
    if not cols:
        return np.zeros((len(seeds), 0)), []
    return np.hstack(cols), names


def _standardise(tr: np.ndarray, te: np.ndarray):
    mu, sd = tr.mean(axis=0), tr.std(axis=0)
    sd[sd < 1e-12] = 1.0
    return (tr - mu) / sd, (te - mu) / sd


def logistic_fit(X: np.ndarray, y: np.ndarray, l2: float = 1.0, iters: int = 30) -> np.ndarray:
    """L2-penalised logistic regression by Newton steps; returns weights with the bias last."""
    Xb = np.hstack([X, np.ones((len(X), 1))])
    w = np.zeros(Xb.shape[1])
    reg = np.full(Xb.shape[1], l2)
    reg[-1] = 0.0
    for _ in range(iters):
        z = np.clip(Xb @ w, -30, 30)
        p = 1.0 / (1.0 + np.exp(-z))
        g = Xb.T @ (p - y) + reg * w
        H = (Xb * (p * (1 - p))[:, None]).T @ Xb + np.diag(reg + 1e-9)
        step = np.linalg.solve(H, g)
        w -= step
        if np.abs(step).max() < 1e-6:
            break
    return w


def logistic_predict(w: np.ndarray, X: np.ndarray) -> np.ndarray:
    return (np.hstack([X, np.ones((len(X), 1))]) @ w) > 0


def knn_predict(Xtr, ytr, Xte, k: int = 9) -> np.ndarray:
    d = ((Xte[:, None, :] - Xtr[None, :, :]) ** 2).sum(axis=2)
    nn = np.argsort(d, axis=1)[:, :k]
    return ytr[nn].mean(axis=1) > 0.5


def cv_accuracy(X: np.ndarray, y: np.ndarray, kind: str, folds: np.ndarray,
                l2: float = 1.0) -> float:
    right = 0
    for f in np.unique(folds):
        tr, te = folds != f, folds == f
        Xtr, Xte = _standardise(X[tr], X[te])
        if kind == "logistic":
            pred = logistic_predict(logistic_fit(Xtr, y[tr].astype(float), l2), Xte)
        else:
            pred = knn_predict(Xtr, y[tr], Xte)
        right += int((pred == y[te]).sum())
    return right / len(y)


def held_out_accuracy(Xtr: np.ndarray, ytr: np.ndarray, Xte: np.ndarray, yte: np.ndarray,
                      l2: float) -> float:
    """The logistic probe fitted on (Xtr, ytr), its accuracy on (Xte, yte)."""
    Xtr, Xte = _standardise(Xtr, Xte)
    pred = logistic_predict(logistic_fit(Xtr, ytr.astype(float), l2), Xte)
    return float(np.mean(pred == yte))


def with_products(X: np.ndarray) -> np.ndarray:
    cols = [X]
    n = X.shape[1]
    for i in range(n):
        for j in range(i, n):
            cols.append((X[:, i] * X[:, j])[:, None])
    return np.hstack(cols)


def skin_features(skins: list[np.ndarray], t_s: float, rate_hz: float = 10.0) -> np.ndarray:
    n = int(round(t_s * rate_hz))
    out = []
    for s in skins:
        x = s[: n + 1]
        x = x[np.all(np.isfinite(x), axis=1)] if np.isnan(x).any() else x
        base = x[:BASELINE_SAMPLES].mean(axis=0)
        d = x - base
        last = d[-int(rate_hz):]
        out.append(np.concatenate([d[-1], last.mean(axis=0), d.max(axis=0), d.min(axis=0)]))
    return np.asarray(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sessions", nargs="+", help="session folders with judged trials")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fold assignment")
    ap.add_argument("--l2", type=float, default=3.0, help="logistic L2 penalty (skin probe)")
    ap.add_argument("--test", nargs="+", default=None, metavar="SESSION",
                    help="also fit the skin probe on all of SESSIONS and score it on these "
                    "sessions' trials (held out, e.g. fresh seeds), as 'teachtool eval' scores "
                    "a model")
    ap.add_argument("--times", default="6,7,8",
                    help="probe times, s of trajectory time (default 6,7,8); the features use "
                    "samples 0..round(10 t), so 7.9 matches 'teachtool eval' at 8 s (its first "
                    "80 samples)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        times = [float(v) for v in a.times.split(",") if v.strip()]
    except ValueError:
        ap.error(f"--times: expected comma-separated seconds (got {a.times!r})")
    cond, seeds, skins, ok, labels = load_trials(a.sessions)
    n = len(ok)
    if n < 20:
        print(f"error: only {n} judged trials with at least 9 s of samples", file=sys.stderr)
        return 2
    folds = np.random.default_rng(a.seed).permutation(n) % 5
    base = max(ok.mean(), 1 - ok.mean())
    jit, names = posture(seeds)
    truth = np.hstack([cond, jit])
    res = {
        "trials": n, "success_rate": float(ok.mean()), "base_rate": float(base),
        "counts": {k: labels.count(k) for k in sorted(set(labels))},
        "truth_logistic": cv_accuracy(with_products(truth), ok, "logistic", folds, l2=1.0),
        "truth_knn": cv_accuracy(truth, ok, "knn", folds),
        "perturbation_only_knn": cv_accuracy(cond, ok, "knn", folds),
        "skin": {},
    }
    for t in times:
        res["skin"][f"{t:g}"] = cv_accuracy(skin_features(skins, t), ok, "logistic", folds,
                                            l2=a.l2)
    if a.test:
        _, _, t_skins, t_ok, _ = load_trials(a.test)
        if len(t_ok) == 0:
            print(f"error: no judged trials with at least 9 s of samples in {a.test}",
                  file=sys.stderr)
            return 2
        res["test"] = {"sessions": a.test, "trials": int(len(t_ok)),
                       "base_rate": float(max(t_ok.mean(), 1 - t_ok.mean())), "skin": {}}
        for t in times:
            res["test"]["skin"][f"{t:g}"] = held_out_accuracy(
                skin_features(skins, t), ok, skin_features(t_skins, t), t_ok, a.l2)
    res["posture"] = {}
    for j, name in enumerate(names):
        x, med = jit[:, j], np.median(jit[:, j])
        r = float(np.corrcoef(x, ok.astype(float))[0, 1]) if x.std() > 0 else 0.0
        res["posture"][name] = {"success_below_median": float(ok[x < med].mean()),
                                "success_above_median": float(ok[x >= med].mean()),
                                "correlation": r}
    res["machine"] = machine()
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"{n} trials from {', '.join(a.sessions)}: success {100 * ok.mean():.1f} %, "
          f"outcomes {res['counts']}")
    print(f"base rate (majority class): {base:.3f}")
    print("(a) true starting conditions (5-fold CV accuracy, success vs failure):")
    print(f"    perturbation + hand variation, logistic with products: {res['truth_logistic']:.3f}")
    print(f"    perturbation + hand variation, 9-nearest neighbours:   {res['truth_knn']:.3f}")
    print(f"    perturbation only, 9-nearest neighbours:        {res['perturbation_only_knn']:.3f}")
    print("(b) skin probe (logistic on baseline-removed channel features up to t):")
    for t, v in res["skin"].items():
        print(f"    {t} s: {v:.3f}")
    if "test" in res:
        r = res["test"]
        print(f"(b') the skin probe fitted on all {n} trials, scored on the {r['trials']} of "
              f"{', '.join(r['sessions'])} (base rate {r['base_rate']:.3f}):")
        for t, v in r["skin"].items():
            print(f"    {t} s: {v:.3f}")
    print("(c) success by the hand's variation (joint 0 = proximal; + offset = more flexion):")
    for name, d in res["posture"].items():
        print(f"    {name:18s} below median {100 * d['success_below_median']:5.1f} %, "
              f"above {100 * d['success_above_median']:5.1f} %, r = {d['correlation']:+.2f}")
    print(res["machine"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
