"""Predictor benchmark: training time at the paper's scale and streaming-step latency.

    nice -n 10 python benchmarks/bench_predict.py --write-md BENCHMARKS.md
    python benchmarks/bench_predict.py --skip-train          # streaming figures only (seconds)

Training: 650 synthetic 19 s trials (``teachtool.predict.synthetic``), default ``TrainConfig``
(40 held out, 80x augmentation, default epochs), one torch thread (the default). It also times a
slice of one epoch of the literal one-forward-pass-per-clipped-copy scheme (``clips_per_draw=1``)
and extrapolates, to show what reading ten clip points per pass saves.

Streaming: one ``StreamingPredictor.step`` pinned to one core with torch at one thread, p50/p99
over many steps, against re-running the network over a 150-sample prefix (what a non-streaming
predictor would do at every sample late in a trial).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import sys
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine  # noqa: E402


def bench_train(n_trials: int, epochs: int | None, seed: int, threads: int) -> dict:
    import numpy as np

    from teachtool.predict.config import TrainConfig
    from teachtool.predict.dataset import Augmenter
    from teachtool.predict.synthetic import synthetic_dataset
    from teachtool.predict.train import train_model

    seqs = synthetic_dataset(n_trials, seed=seed, nan_fraction=0.05)
    cfg = TrainConfig()
    if epochs is not None:
        cfg.epochs = epochs
    cfg.threads = threads
    epoch_s: list[float] = []
    last = [time.perf_counter()]

    def cb(rep):
        now = time.perf_counter()
        epoch_s.append(now - last[0])
        last[0] = now
        print(f"  epoch {rep.epoch}/{rep.epochs} loss {rep.train_loss:.4f} held-out loss "
              f"{rep.held_out_loss:.4f} acc {rep.held_out_accuracy:.2f} ({epoch_s[-1]:.1f} s)",
              file=sys.stderr)

    t0 = time.perf_counter()
    c0 = time.process_time()
    pred, card = train_model(seqs, cfg, seed=seed, progress_cb=cb)
    total = time.perf_counter() - t0
    cpu = time.process_time() - c0

    # the literal scheme: one forward pass per clipped copy, timed on a slice of an epoch
    train = seqs[: card["training"]["n_train"]]
    norm = pred.norm
    import torch
    from torch import nn

    from teachtool.predict.model import FailureNet

    clip_max = int(round(cfg.clip_max_s * cfg.model.rate_hz))
    aug = Augmenter([norm.transform(s.skin)[:clip_max] for s in train],
                    np.array([float(s.failure) for s in train], np.float32),
                    np.zeros(len(train), np.int64), cfg.model.rate_hz, 50, clip_max,
                    augment_factor=cfg.augment_factor, clips_per_draw=1)
    torch.set_num_threads(cfg.threads if cfg.threads > 0 else os.cpu_count())
    net = FailureNet(cfg.model)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    n_batches = 20
    rng = np.random.default_rng(0)
    it = aug.batches(cfg.batch_size, rng)
    t1 = time.perf_counter()
    for _ in range(n_batches):
        b = next(it)
        # a clipped copy only needs its prefix: cut the batch at its longest clip
        t = int(b.clip_idx.max()) + 1
        z, _ = net(torch.from_numpy(b.x[:, :t]))
        zc = torch.gather(z, 1, torch.from_numpy(b.clip_idx))
        loss = nn.functional.mse_loss(zc, torch.from_numpy(b.target)[:, None].expand_as(zc))
        opt.zero_grad()
        loss.backward()
        opt.step()
    per_batch = (time.perf_counter() - t1) / n_batches
    literal_epoch = per_batch * aug.n_copies() / cfg.batch_size
    held = card.get("held_out", {})
    return {
        "n_trials": n_trials,
        "n_train": card["training"]["n_train"],
        "n_held_out": card["training"]["n_held_out"],
        "epochs": cfg.epochs,
        "augment_factor": cfg.augment_factor,
        "clips_per_draw": cfg.clips_per_draw,
        "batch_size": cfg.batch_size,
        "threads": cfg.threads,
        "train_total_s": round(total, 1),
        "train_cpu_s": round(cpu, 1),
        "load_avg_1min_after": round(os.getloadavg()[0], 2),
        "epoch_s_median": round(float(np.median(epoch_s)), 2),
        "literal_epoch_s_estimate": round(literal_epoch, 1),
        "held_out_accuracy": [round(a, 3) for a in held.get("accuracy", [])],
        "held_out_lengths_s": held.get("lengths_s", []),
    }


def bench_stream(n_steps: int, seed: int) -> dict:
    import numpy as np
    import torch

    from teachtool.predict.config import ModelConfig
    from teachtool.predict.dataset import Normaliser
    from teachtool.predict.model import FailureNet, Predictor
    from teachtool.predict.stream import StreamingPredictor
    from teachtool.predict.synthetic import synthetic_dataset

    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        pinned = True
    except (AttributeError, OSError):
        pinned = False
    threads_before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        seqs = synthetic_dataset(8, seed=seed)
        cfg = ModelConfig()
        torch.manual_seed(seed)
        pred = Predictor(FailureNet(cfg), Normaliser.fit(seqs, cfg.channels))
        sp = StreamingPredictor(pred)
        rows = np.concatenate([s.skin for s in seqs])
        for r in rows[:200]:   # warm up
            sp.step(r)
        ts = np.empty(n_steps)
        tc = np.empty(n_steps)   # CPU time of the step: what it costs, whatever else runs
        k = 0
        while k < n_steps:
            sp.reset()
            for r in rows:
                if k == n_steps:
                    break
                c = time.thread_time()
                t = time.perf_counter()
                sp.step(r)
                ts[k] = time.perf_counter() - t
                tc[k] = time.thread_time() - c
                k += 1
        prefix = seqs[0].skin[:150]
        for _ in range(5):
            pred.predict(prefix)
        reps = 200
        tp = np.empty(reps)
        for i in range(reps):
            t = time.perf_counter()
            pred.predict(prefix)
            tp[i] = time.perf_counter() - t
        # torch nn.LSTM stepped one sample at a time (state carried), for comparison
        with torch.no_grad():
            x = torch.from_numpy(pred.norm.transform(prefix))[None]
            tt = np.empty(reps)
            h1 = h2 = None
            net = pred.net.eval()
            for i in range(reps):
                xi = x[:, i % 150: i % 150 + 1]
                t = time.perf_counter()
                y, h1 = net.lstm1(xi, h1)
                y, h2 = net.lstm2(y, h2)
                float(net.fc(y)[0, 0, 0])
                tt[i] = time.perf_counter() - t
    finally:
        torch.set_num_threads(threads_before)
    p50, p99 = (float(np.percentile(ts, q)) * 1e3 for q in (50, 99))
    pre50, pre99 = (float(np.percentile(tp, q)) * 1e3 for q in (50, 99))
    return {
        "pinned_one_core": pinned,
        "steps": n_steps,
        "step_ms_p50": round(p50, 4),
        "step_ms_p99": round(p99, 4),
        "step_ms_max": round(float(ts.max()) * 1e3, 3),
        "step_cpu_ms_p50": round(float(np.percentile(tc, 50)) * 1e3, 4),
        "step_cpu_ms_p99": round(float(np.percentile(tc, 99)) * 1e3, 4),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "prefix150_ms_p50": round(pre50, 3),
        "prefix150_ms_p99": round(pre99, 3),
        "ratio_prefix_over_step_p50": round(pre50 / p50, 1),
        "torch_lstm_step_ms_p50": round(float(np.percentile(tt, 50)) * 1e3, 3),
    }


def markdown(r: dict) -> str:
    d = r["date"]
    lines = [
        "## Predictor",
        "",
        f"`python benchmarks/bench_predict.py` on {d}, {r['machine']} (the shared 2-core CPU box; "
        "other work was running on it, so times are upper-ish figures).",
        "",
    ]
    s = r["stream"]
    lines += [
        "Streaming inference (`teachtool.predict.stream.StreamingPredictor.step`, numpy LSTM "
        f"cells carrying the state; pinned to one core: {s['pinned_one_core']}, torch 1 thread; "
        f"{s['steps']} steps):",
        "",
        "| figure | value |",
        "| --- | --- |",
        f"| one streaming step, p50 / p99 / max | {s['step_ms_p50']:.3f} / {s['step_ms_p99']:.3f}"
        f" / {s['step_ms_max']:.3f} ms |",
        f"| one streaming step, CPU time p50 / p99 (immune to other load) | "
        f"{s['step_cpu_ms_p50']:.3f} / {s['step_cpu_ms_p99']:.3f} ms |",
        f"| load average (1 min) while measuring | {s['load_avg_1min']} |",
        f"| re-running the network over a 150-sample prefix (torch), p50 / p99 | "
        f"{s['prefix150_ms_p50']:.2f} / {s['prefix150_ms_p99']:.2f} ms |",
        f"| ratio prefix re-run / streaming step (p50) | {s['ratio_prefix_over_step_p50']:.0f}x |",
        f"| torch `nn.LSTM` stepped one sample at a time, p50 (why the step is numpy) | "
        f"{s['torch_lstm_step_ms_p50']:.3f} ms |",
        "",
    ]
    t = r.get("train")
    if t:
        acc = ", ".join(f"{int(L)} s {a:.2f}" for L, a in zip(t["held_out_lengths_s"],
                                                             t["held_out_accuracy"]))
        lines += [
            f"Training (`train_model`, default `TrainConfig`) on {t['n_trials']} synthetic 19 s "
            f"trials ({t['n_train']} train, {t['n_held_out']} held out), {t['augment_factor']}x "
            f"augmentation, {t['epochs']} epochs, batch {t['batch_size']}, {t['threads']} torch "
            "threads:",
            "",
            "| figure | value |",
            "| --- | --- |",
            f"| whole training run, wall (CPU) | {t['train_total_s']:.0f} s "
            f"({t['train_total_s'] / 60:.1f} min; CPU {t['train_cpu_s']:.0f} s; load average "
            f"{t['load_avg_1min_after']} when it ended) |",
            f"| one epoch (= {t['augment_factor']} clipped copies of each training trial), median"
            f" | {t['epoch_s_median']:.1f} s |",
            f"| one epoch of the literal scheme (one forward pass per clipped copy), estimated "
            f"from 20 batches | {t['literal_epoch_s_estimate']:.0f} s |",
            f"| held-out accuracy by data length (synthetic data: only shows it learns) | {acc} |",
            "",
        ]
    if r.get("note"):
        lines += [r["note"], ""]
    return "\n".join(lines)


def write_section(path: Path, text: str) -> None:
    """Replace (or append) the '## Predictor' section of ``path``, leaving the others alone."""
    old = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    pat = re.compile(r"^## Predictor\n.*?(?=^## |\Z)", re.S | re.M)
    block = text.rstrip() + "\n\n"
    new = pat.sub(lambda m: block, old) if pat.search(old) else old.rstrip() + "\n\n" + block
    path.write_text(new.rstrip() + "\n", encoding="utf-8")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=650, help="synthetic trials for training")
    p.add_argument("--epochs", type=int, default=None, help="override TrainConfig.epochs")
    p.add_argument("--steps", type=int, default=20000, help="streaming steps to time")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads for training")
    p.add_argument("--skip-train", action="store_true", help="streaming figures only")
    p.add_argument("--reuse-train", metavar="JSON", default=None,
                   help="take the training figures from an earlier run's JSON output")
    p.add_argument("--write-md", metavar="FILE", default=None,
                   help="write the figures into FILE's '## Predictor' section")
    p.add_argument("--note", default=None, help="a paragraph to add under the figures")
    args = p.parse_args(argv)
    r = {"date": dt.date.today().isoformat(), "machine": machine()}
    if args.note:
        r["note"] = args.note
    if args.reuse_train:
        r["train"] = json.loads(Path(args.reuse_train).read_text())["train"]
    elif not args.skip_train:
        r["train"] = bench_train(args.trials, args.epochs, args.seed, args.threads)
    r["stream"] = bench_stream(args.steps, args.seed)
    print(json.dumps(r, indent=2))
    if args.write_md:
        write_section(Path(args.write_md), markdown(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
