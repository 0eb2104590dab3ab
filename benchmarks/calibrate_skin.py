"""Compare the twin's skin model with the real recordings: resting level, noise, wander, drift,
contact response sizes, hysteresis residual, temperature coefficient.

Usage: ``python benchmarks/calibrate_skin.py [--data DIR] [--seeds N]``. ``DIR`` defaults to
``../shared/data/sensing_hand`` next to the repository root. Prints a table of real vs model
figures; it fits nothing itself: the defaults of ``SkinParams`` were chosen from these figures.
Imports numpy and the skin model only.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from teachtool.rig.twin.skin_model import (  # noqa: E402
    SkinModel,
    SkinParams,
    common_mode_noise_counts,
    drift_rates_counts_per_s,
    rest_noise_counts,
    structure_counts,
)
from teachtool.types import CHANNEL_MAP, N_CHANNELS  # noqa: E402

DEFAULT_DATA = ROOT.parent / "shared" / "data" / "sensing_hand"
RATE_HZ = 10.0


def load_legacy(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s, pose (N, 6), skin (N, 32)) from a legacy ``_data.csv``; rows without skin skipped."""
    t, pose, skin = [], [], []
    with open(path) as fh:
        next(fh)
        for line in fh:
            vals = [v for v in line.strip().split(",") if v != ""]
            if len(vals) < 14 + N_CHANNELS:
                continue
            t.append(float(vals[1]))
            pose.append([float(v) for v in vals[2:8]])
            skin.append([float(v) for v in vals[14:14 + N_CHANNELS]])
    return np.array(t), np.array(pose), np.array(skin)


def drop_repeats(t: np.ndarray, skin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The legacy recorder repeated the newest serial line when no new one had come: drop frames
    identical to the one before, so repeats do not pass for zero noise."""
    keep = np.r_[True, np.any(np.diff(skin, axis=0) != 0, axis=1)]
    return t[keep], skin[keep]


def rest_mask(pose: np.ndarray, tol_m: float = 0.002) -> np.ndarray:
    """Frames before the arm first moves more than ``tol_m`` from its start (hand in free air)."""
    moved = np.linalg.norm(pose[:, :3] - pose[0, :3], axis=1) > tol_m
    first = int(np.argmax(moved)) if moved.any() else len(pose)
    m = np.zeros(len(pose), dtype=bool)
    m[: max(first - 2, 0)] = True
    return m


def block_stats(t: np.ndarray, skin: np.ndarray) -> dict:
    noise = rest_noise_counts(skin)
    lags = {lag: structure_counts(skin, lag) for lag in (1, 5, 20, 50) if lag < len(skin) - 2}
    return {
        "n": len(skin),
        "level_mean": float(skin.mean()),
        "level_min": float(skin.mean(axis=0).min()),
        "level_max": float(skin.mean(axis=0).max()),
        "pattern_std": float(skin.mean(axis=0).std()),
        "noise_median": float(np.median(noise)),
        "noise_min": float(noise.min()),
        "noise_max": float(noise.max()),
        "raw_std_median": float(np.median(skin.std(axis=0, ddof=1))),
        "cm_noise": common_mode_noise_counts(skin),
        "lags": lags,
    }


def response_stats(skin: np.ndarray, rest: np.ndarray, t: np.ndarray,
                   after_s: float | None) -> dict:
    """Largest rise and fall from the resting mean per channel, the channels that moved most,
    and the mean offset left over after ``after_s`` (the residual after unloading)."""
    base = skin[rest].mean(axis=0)
    dev = skin - base
    up, down = dev.max(axis=0), dev.min(axis=0)
    order = np.argsort(-np.maximum(up, -down))
    out = {
        "max_up": float(up.max()),
        "max_down": float(down.min()),
        "top": [(CHANNEL_MAP[c], float(up[c]), float(down[c])) for c in order[:6]],
        "n_over_20": int(np.sum(np.maximum(up, -down) > 20)),
    }
    if after_s is not None:
        late = dev[t > after_s].mean(axis=0)
        out["residual"] = {CHANNEL_MAP[c]: float(late[c]) for c in order[:6]}
    return out


# ---------------------------------------------------------------------------------------------
# Model runs

def model_rest(seed: int, n_frames: int, params: SkinParams,
               temperature_c: float = 22.0) -> np.ndarray:
    m = SkinModel(seed, temperature_c=temperature_c, params=params)
    z = np.zeros(N_CHANNELS)
    return np.array([m.step(z, z, i / RATE_HZ) for i in range(n_frames)], dtype=float)


def kind_index(kind: str) -> np.ndarray:
    from teachtool.rig.twin.skin_model import kinds_from_channel_map

    return np.array([k == kind for k in kinds_from_channel_map()])


def model_force_response(params: SkinParams, seeds: range, force_n: float, kind: str) -> np.ndarray:
    """Per-channel response (counts above rest, 1 s hold, mean of the last 5 frames) to a force
    step on every receptor of ``kind``, over several trial seeds."""
    sel = kind_index(kind)
    out = []
    for seed in seeds:
        m_rest = model_rest(seed, 30, params)
        m = SkinModel(seed, params=params)
        f = np.zeros(N_CHANNELS)
        z = np.zeros(N_CHANNELS)
        frames = [m.step(z, z, i / RATE_HZ) for i in range(20)]
        f[sel] = force_n
        frames += [m.step(f, z, (20 + i) / RATE_HZ) for i in range(10)]
        x = np.array(frames, dtype=float)
        # The same seed draws the same noise stream, so model_rest's frames 20..29 are this run's
        # frames without the force: the difference is the response alone.
        out.append((x[25:30] - m_rest[25:30]).mean(axis=0)[sel])
    return np.concatenate(out)


def twin_bend_signs() -> np.ndarray:
    """Per-channel sign with which the twin reports a finger's flexion to each receptor (+1
    palmar, -1 dorsal, 0 tip/palm), from the twin's receptor layout; a palmar/dorsal pattern if
    the scene module is not there."""
    try:
        from teachtool.rig.twin.scene import receptor_layout

        return np.array([s["bend_sign"] if s["joint"] else 0 for s in receptor_layout()],
                        dtype=float)
    except ImportError:
        return np.where(kind_index("joint"), np.tile([1.0, -1.0], N_CHANNELS // 2), 0.0)


def model_bend_response(params: SkinParams, seeds: range, flex_rad: float) -> np.ndarray:
    """Per-joint-receptor response to flexing every finger joint by ``flex_rad``, as the twin
    reports it (positive on palmar receptors, negative on dorsal ones)."""
    sel = kind_index("joint")
    out = []
    for seed in seeds:
        m_rest = model_rest(seed, 30, params)
        m = SkinModel(seed, params=params)
        z = np.zeros(N_CHANNELS)
        b = flex_rad * twin_bend_signs()
        frames = [m.step(z, z, i / RATE_HZ) for i in range(20)]
        frames += [m.step(z, b, (20 + i) / RATE_HZ) for i in range(10)]
        x = np.array(frames, dtype=float)
        out.append((x[25:30] - m_rest[25:30]).mean(axis=0)[sel])
    return np.concatenate(out)


def model_demo(seed: int, params: SkinParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A stand-in for the real demonstration, 24.8 s: rest until 8 s, then the sphere is caged
    (one tip receptor per finger at 0.1-0.7 N, two joint receptors at 0.1-0.3 N, every joint
    flexed 1-4 deg, signed per receptor as the twin reports it), the index presses it against the
    table for 1.2 s (2 N on index.joint2/3, +6 deg on the index joints), then the hold goes on to
    the end. Returns (t_s, force (N, 32), counts (N, 32))."""
    rng = np.random.default_rng(seed + 1000)
    n = 248
    t = np.arange(1, n + 1) / RATE_HZ
    force = np.zeros((n, N_CHANNELS))
    bend = np.zeros((n, N_CHANNELS))
    tips = [CHANNEL_MAP.index(f"{f}.tip{rng.integers(4)}") for f in ("thumb", "index", "middle")]
    touched = rng.choice(np.where(kind_index("joint"))[0], size=2, replace=False)
    joints = np.where(kind_index("joint"))[0]
    hold = np.clip((t - 8.0) / 1.0, 0.0, 1.0)
    force[:, tips] = hold[:, None] * rng.uniform(0.1, 0.7, size=len(tips))[None, :]
    force[:, touched] = hold[:, None] * rng.uniform(0.1, 0.3, size=len(touched))[None, :]
    signs = twin_bend_signs()
    bend[:, joints] = hold[:, None] * (
        signs[joints] * np.deg2rad(rng.uniform(1.0, 4.0, size=len(joints))))[None, :]
    press = np.clip((t - 9.8) / 0.3, 0.0, 1.0) * ((t >= 9.8) & (t < 11.0))
    idx_j = [CHANNEL_MAP.index("index.joint2"), CHANNEL_MAP.index("index.joint3")]
    force[:, idx_j] += 2.0 * press[:, None]
    index_joints = [CHANNEL_MAP.index(f"index.joint{i}") for i in range(6)]
    bend[:, index_joints] += math.radians(6.0) * press[:, None] * signs[index_joints][None, :]
    m = SkinModel(seed, params=params)
    counts = np.array([m.step(force[i], bend[i], t[i]) for i in range(n)], dtype=float)
    return t, force, counts


def fmt_lags(lags: dict) -> str:
    return "  ".join(f"{lag / RATE_HZ:g}s:{v:.2f}" for lag, v in lags.items())


def twin_trial_responses(path: Path, n: int = 40) -> int:
    """Peak rise and fall (counts above each trial's first-20-sample baseline) and how many
    channels moved more than 20 counts, over the first ``n`` trials of a twin session: the
    twin's grasp responses, to set beside the real recording's press (+219 / -29, 13 channels)."""
    from teachtool.session import Session

    rises, falls, moved = [], [], []
    for tr in Session.open(path).trials()[:n]:
        x = np.asarray(tr.recording.skin, dtype=float)
        x = x[np.all(np.isfinite(x), axis=1)]
        d = x - x[:20].mean(axis=0)
        rises.append(d.max())
        falls.append(d.min())
        moved.append(int((np.abs(d).max(axis=0) > 20).sum()))
    if not rises:
        print(f"{path}: no trials", file=sys.stderr)
        return 2
    print(f"twin trials ({len(rises)} of {path}): peak rise median {np.median(rises):.0f} "
          f"[{min(rises):.0f}..{max(rises):.0f}], peak fall median {np.median(falls):.0f}, "
          f"channels moved > 20 counts: median {int(np.median(moved))}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA,
                    help="folder with the legacy _data.csv files")
    ap.add_argument("--seeds", type=int, default=8, help="model trials (seeds) to average over")
    ap.add_argument("--twin-session", type=Path, default=None, metavar="PATH",
                    help="instead: the contact responses of the judged twin trials in PATH "
                         "(first 40), to compare with the real press")
    args = ap.parse_args(argv)
    if args.twin_session is not None:
        return twin_trial_responses(args.twin_session)
    params = SkinParams()
    seeds = range(args.seeds)
    t0 = time.perf_counter()
    print(f"# Skin model calibration  {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}  "
          f"{platform.node()} {platform.machine()} python {platform.python_version()}")

    files = sorted(args.data.glob("*_data.csv")) if args.data.is_dir() else []
    if not files:
        print(f"(no real recordings under {args.data}: model figures only)")
    real_rest = []
    for path in files:
        t, pose, skin = load_legacy(path)
        rest = rest_mask(pose)
        tu, su = drop_repeats(t[rest], skin[rest])
        st = block_stats(tu, su)
        real_rest.append(st)
        t_all, s_all = drop_repeats(t, skin)
        n_rep = len(t) - len(t_all)
        after = 13.0 if t[-1] > 20 else None
        rs = response_stats(skin, rest, t, after)
        slopes = drift_rates_counts_per_s(su, tu) if len(su) > 10 else None
        print(f"\n## real {path.name}: {len(t)} skin frames over {t[-1] - t[0]:.1f} s, "
              f"{n_rep} repeated frames dropped, rest = first {rest.sum()} frames "
              f"({st['n']} distinct)")
        print(f"  resting level: mean {st['level_mean']:.0f}, channel means "
              f"{st['level_min']:.0f}..{st['level_max']:.0f}, "
              f"pattern std {st['pattern_std']:.1f} counts")
        print(f"  noise (diff std/sqrt2): median {st['noise_median']:.2f}, range "
              f"{st['noise_min']:.1f}..{st['noise_max']:.1f}; "
              f"raw std median {st['raw_std_median']:.2f}; common mode {st['cm_noise']:.2f} counts")
        print(f"  structure sqrt(D(lag)): {fmt_lags(st['lags'])}")
        if slopes is not None:
            print(f"  drift at rest: median |slope| {np.median(np.abs(slopes)):.2f} counts/s")
        if len(t) > 200:
            quiet = np.ptp(skin, axis=0) < 45
            whole = drift_rates_counts_per_s(skin[:, quiet], t)
            print(f"  drift whole recording ({quiet.sum()} quiet channels): median |slope| "
                  f"{np.median(np.abs(whole)):.2f} counts/s")
        print(f"  contact: max rise {rs['max_up']:.0f}, max fall {rs['max_down']:.0f} counts; "
              f"{rs['n_over_20']} channels moved > 20 counts")
        print("  most moved: " + ", ".join(f"{n} {u:+.0f}/{d:+.0f}" for n, u, d in rs["top"]))
        if "residual" in rs:
            print("  left after t > 13 s (residual): "
                  + ", ".join(f"{n} {v:+.1f}" for n, v in rs["residual"].items()))

    if len(real_rest) == 2:
        ratio = (max(r['level_mean'] for r in real_rest)
                 / min(r['level_mean'] for r in real_rest))
        print(f"\n  level ratio between recordings {ratio:.3f} "
              f"(ideal gas would need {(ratio - 1) * 295.15:.0f} K)")

    # ---- model at rest
    rest_blocks = [model_rest(s, 248, params) for s in seeds]
    sts = [block_stats(np.arange(248) / RATE_HZ, b) for b in rest_blocks]
    slopes = np.concatenate([drift_rates_counts_per_s(b, np.arange(248) / RATE_HZ)
                             for b in rest_blocks])
    lags = {lag: float(np.mean([s["lags"][lag] for s in sts])) for lag in sts[0]["lags"]}
    print(f"\n## model at rest ({len(seeds)} trials x 24.8 s, 22 C, hand_seed {params.hand_seed})")
    print(f"  resting level: mean {np.mean([s['level_mean'] for s in sts]):.0f}, channel means "
          f"{min(s['level_min'] for s in sts):.0f}..{max(s['level_max'] for s in sts):.0f}, "
          f"pattern std {np.mean([s['pattern_std'] for s in sts]):.1f}; "
          f"trial-to-trial std of the mean "
          f"{np.std([s['level_mean'] for s in sts]):.1f} counts")
    print(f"  noise (diff std/sqrt2): median "
          f"{np.mean([s['noise_median'] for s in sts]):.2f}, range "
          f"{min(s['noise_min'] for s in sts):.1f}..{max(s['noise_max'] for s in sts):.1f}; "
          f"raw std median "
          f"{np.mean([s['raw_std_median'] for s in sts]):.2f}; common mode "
          f"{np.mean([s['cm_noise'] for s in sts]):.2f} counts")
    print(f"  structure sqrt(D(lag)): {fmt_lags(lags)}")
    print(f"  drift whole 24.8 s: median |slope| {np.median(np.abs(slopes)):.2f} counts/s")

    # ---- model responses
    print("\n## model responses (counts above rest; median [5th..95th percentile] over receptors "
          "and trials)")
    for kind, forces in (("tip", (0.1, 0.3, 0.7, 1.0, 2.0)), ("joint", (0.1, 0.7, 1.0, 2.0, 3.0)),
                         ("palm", (0.3, 1.0, 2.0))):
        cells = []
        for f in forces:
            r = model_force_response(params, seeds, f, kind)
            cells.append(f"{f:g} N: {np.median(r):.0f} "
                         f"[{np.percentile(r, 5):.0f}..{np.percentile(r, 95):.0f}]")
        print(f"  {kind:5s} force  " + "; ".join(cells))
    for deg in (1.0, 4.0, 15.0):
        r = model_bend_response(params, seeds, math.radians(deg))
        print(f"  joint flexion {deg:4.0f} deg (twin signs): palmar rise median "
              f"{np.median(r[r > 0]):.0f}, dorsal fall median {np.median(r[r < 0]):.0f} "
              f"(range {r.min():.0f}..{r.max():.0f})")

    # ---- model demo stand-in
    ups, downs, over, resid = [], [], [], []
    for s in seeds:
        t, force, counts = model_demo(s, params)
        rest = t < 3.4
        rs = response_stats(counts, rest, t, None)
        ups.append(rs["max_up"])
        downs.append(rs["max_down"])
        over.append(rs["n_over_20"])
        idx_j = [CHANNEL_MAP.index("index.joint2"), CHANNEL_MAP.index("index.joint3")]
        # Residual on the pressed channels while still holding: compare with just before the
        # press.
        before = counts[(t > 9.0) & (t < 9.8)][:, idx_j].mean()
        after = counts[(t > 12.0) & (t < 14.0)][:, idx_j].mean()
        resid.append(after - before)
    print(f"\n## model demo stand-in (3 tips at 0.1-0.7 N, joints bent 1-4 deg, 2 N index press "
          f"for 1.2 s), {len(seeds)} trials")
    print(f"  contact: max rise {np.median(ups):.0f} [{min(ups):.0f}..{max(ups):.0f}], max fall "
          f"{np.median(downs):.0f} "
          f"[{min(downs):.0f}..{max(downs):.0f}] counts; channels moved > 20 counts: median "
          f"{np.median(over):.0f}")
    print(f"  pressed index joints, 1-3 s after release vs before the press: "
          f"{np.mean(resid):+.1f} counts (creep residual)")

    # ---- temperature
    a = model_rest(0, 50, params, 22.0).mean()
    b = model_rest(0, 50, params, 27.0).mean()
    ideal_counts_per_k = ((a + params.sensor_zero_offset_counts)
                          / (params.reference_temperature_c + 273.15))
    print(f"\n## temperature: 22 -> 27 C shifts the mean by {b - a:+.1f} counts "
          f"({(b - a) / 5:+.1f} counts/K; "
          f"ideal gas predicts {ideal_counts_per_k:+.1f})")
    print(f"\n(ran in {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
