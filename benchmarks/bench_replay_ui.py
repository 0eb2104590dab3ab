"""Tick jitter of the replay's 10 Hz loop with the terminal UI attached, against the same loop
with no UI (``python benchmarks/bench_replay_ui.py [--trials N] [--model PATH]``).

What runs: a twin session is recorded with the scripted demonstration and a k = 7 template
(``teachtool record --demo scripted``, ``teachtool keypoints --k 7`` in a temporary folder). Then
the twin in real time (``realtime=True``: the loop sleeps on the wall clock like a real rig) runs
N trials of mode "recover" with a predictor (a small LSTM trained here on synthetic trials, or
``--model``) twice:

* headless: ``ReplayRunner.run()`` on a thread, nothing else running;
* UI attached: the full app (``make_app``) headless at 120x40, Replay screen, polling the shared
  state at ``poll_hz`` (20 Hz) and redrawing the trace, status and log when it changed;
* the same with the runner's garbage-collector freeze turned off (what the freeze buys).

Tick lateness of sample i = (wall time of its callback − that of sample 0) − (planned time of
sample i − planned time of sample 0); jitter = lateness minus its trial median (a constant
offset is not jitter). Also: the interval between consecutive ticks, and what one UI poll costs.
Results are printed as a Markdown table for BENCHMARKS.md ("Replay with UI attached").
"""

from __future__ import annotations

import argparse
import asyncio
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def record_session(root: Path) -> Path:
    env = dict(os.environ, TEACHTOOL_SESSIONS=str(root))
    for cmd in (["record", "--session", "bench", "--demo", "scripted", "--seed", "0"],
                ["keypoints", "bench", "--k", "7"]):
        subprocess.run([sys.executable, "-m", "teachtool", *cmd], check=True, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return root / "bench"


def tiny_model(path: Path) -> Path:
    from teachtool.predict.card import card_path, write_card
    from teachtool.predict.config import ModelConfig, TrainConfig
    from teachtool.predict.io import save_model
    from teachtool.predict.synthetic import synthetic_dataset
    from teachtool.predict.train import train_model

    cfg = TrainConfig(model=ModelConfig(), epochs=2, augment_factor=10, clips_per_draw=10,
                      held_out=4, threads=1)
    pred, card = train_model(synthetic_dataset(24, seed=0, duration_s=25.0), cfg, seed=0)
    save_model(pred, path)
    write_card(card, card_path(path))
    return path


def jitter_stats(ticks) -> dict:
    """Lateness and interval statistics (ms) from (trial, i, wall_s, planned_s) tuples."""
    by_trial: dict[int, list] = {}
    for k, i, wall, planned in ticks:
        by_trial.setdefault(k, []).append((i, wall, planned))
    jit, intervals = [], []
    for rows in by_trial.values():
        rows.sort()
        i0, w0, p0 = rows[0]
        late = np.array([(w - w0) - (p - p0) for _i, w, p in rows]) * 1000.0
        jit.extend(late - np.median(late))
        walls = np.array([w for _i, w, _p in rows])
        intervals.extend(np.diff(walls) * 1000.0)
    jit = np.abs(np.asarray(jit))
    iv = np.asarray(intervals)
    return {
        "ticks": int(len(jit)),
        "p50": float(np.percentile(jit, 50)), "p99": float(np.percentile(jit, 99)),
        "max": float(jit.max()),
        "iv_mean": float(iv.mean()), "iv_std": float(iv.std()), "iv_min": float(iv.min()),
        "iv_max": float(iv.max()),
    }


def setup_for(sess, model: Path, n: int):
    from teachtool.tui.replay_runner import ReplaySetup

    return ReplaySetup(object_spec=str(sess.meta.get("object") or "sphere:60:34"),
                       perturb_mm=5.0, n_trials=n, seed=0, model_path=str(model), mode="recover")


def run_headless(sess_path: Path, model: Path, n: int, settings) -> dict:
    from teachtool.session import Session
    from teachtool.tui.replay_runner import ReplayRunner
    from teachtool.tui.screen_replay import default_replay_rig_factory

    sess = Session.open(sess_path)
    r = ReplayRunner(sess, setup_for(sess, model, n), default_replay_rig_factory(settings))
    t = threading.Thread(target=r.run)
    t.start()
    t.join()
    assert r.summary and not r.summary["error"], r.summary
    return jitter_stats(r.ticks)


def run_with_ui(sess_path: Path, model: Path, n: int, settings) -> tuple[dict, dict]:
    from teachtool.tui.app import make_app

    app = make_app(settings)
    polls: list[float] = []

    async def main():
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("4")
            await pilot.pause()
            scr = app.screen
            inner = scr.poll

            def timed_poll(force: bool = False):
                t0 = time.perf_counter()
                inner(force)
                polls.append(time.perf_counter() - t0)

            scr.poll = timed_poll
            scr._timer.stop()
            hz = min(30.0, max(10.0, float(settings.poll_hz)))
            scr._timer = scr.set_interval(1.0 / hz, timed_poll)
            scr.setup = setup_for(app.session, model, n)
            scr._refresh_setup()
            await pilot.press("g")
            while scr.runner is None or scr.runner.summary is None:
                await asyncio.sleep(0.1)
            assert not scr.runner.summary["error"], scr.runner.summary
            return scr.runner

    t0 = time.perf_counter()
    runner = asyncio.run(main())
    wall = time.perf_counter() - t0
    p = np.asarray(polls) * 1000.0
    ui = {"polls": len(p), "hz": len(p) / wall, "poll_ms_median": float(np.median(p)),
          "poll_ms_p99": float(np.percentile(p, 99))}
    return jitter_stats(runner.ticks), ui


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2, help="trials per run (about 22 s each)")
    ap.add_argument("--model", default=None, help="predictor file (default: train a small one)")
    args = ap.parse_args()
    from teachtool.tui.settings import UiSettings

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "sessions"
        sess_path = record_session(root)
        model = Path(args.model) if args.model else tiny_model(Path(tmp) / "bench.pt")
        st = UiSettings(sessions_dir=root, realtime=True, session="bench", hangup_exit=False)
        head = run_headless(sess_path, model, args.trials, st)
        ui_ticks, ui = run_with_ui(sess_path, model, args.trials, st)
        from teachtool.tui.replay_runner import ReplayRunner

        ReplayRunner.FREEZE_GC = False
        try:
            ui_nofreeze, ui2 = run_with_ui(sess_path, model, args.trials, st)
        finally:
            ReplayRunner.FREEZE_GC = True
    load = os.getloadavg()[0]
    print(f"# {time.strftime('%Y-%m-%d')}, {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, load avg {load:.1f}; {args.trials} realtime "
          f"twin trials per row, mode recover\n")
    print("| run | ticks | jitter p50 ms | p99 ms | max ms | interval mean ± std ms | "
          "interval min..max ms |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, s in (("headless", head), ("UI attached (20 Hz poll)", ui_ticks),
                    ("UI attached, garbage collector not frozen", ui_nofreeze)):
        print(f"| {name} | {s['ticks']} | {s['p50']:.2f} | {s['p99']:.2f} | {s['max']:.2f} | "
              f"{s['iv_mean']:.2f} ± {s['iv_std']:.2f} | {s['iv_min']:.1f}..{s['iv_max']:.1f} |")
    print(f"\nUI: {ui['polls']} polls at {ui['hz']:.1f} Hz achieved, one poll (read state + "
          f"update widgets) median {ui['poll_ms_median']:.2f} ms, p99 {ui['poll_ms_p99']:.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
