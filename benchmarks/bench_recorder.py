"""Recorder benchmark: record in real-time mode on the twin (or any rig spec) for a while and
report dropped/missing frames, tick jitter p50/p99 (ms) and resident memory over time (is it
flat?).

    nice -n 10 python benchmarks/bench_recorder.py --duration 600 --write-md BENCHMARKS.md

Writes the session into a temporary folder (removed afterwards unless --keep).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import machine  # noqa: E402


def rss_mib() -> float:
    """Resident set size of this process in MiB (Linux /proc; falls back to ru_maxrss)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def twin_log_mib(rig) -> float:
    """Size of the twin's physics log (kept at 100 Hz for its outcome judge, so it grows during
    a long recording): measured so the recorder's own memory can be told apart."""
    log = getattr(getattr(rig, "sim", None), "_log", None)
    return (len(log) * (sys.getsizeof(log[0]) + 8) / 2**20) if log else 0.0


def run(args) -> dict:
    from teachtool.record import record_demo
    from teachtool.rig.factory import RigOptions, make_rig
    from teachtool.session import Session

    root = Path(tempfile.mkdtemp(prefix="bench_recorder_"))
    try:
        rig = make_rig(args.rig, options=RigOptions(seed=args.seed, realtime=not args.fast))
        rig.connect()
        load0 = os.getloadavg()[0]
        rss = [(0.0, rss_mib())]
        logs = [twin_log_mib(rig)]
        every = max(1, int(args.rate_hz * 30))  # a memory reading every 30 s of recording

        def on_sample(sample, st):
            if st.samples % every == 0:
                rss.append((sample.t_s, rss_mib()))
                logs.append(twin_log_mib(rig))
                if args.progress:
                    print(f"  t={sample.t_s:7.1f} s samples={st.samples} "
                          f"missing={st.missing_frames} rss={rss[-1][1]:.1f} MiB",
                          file=sys.stderr, flush=True)

        try:
            s = Session.create(root, "bench", {"rig": rig.kind, "seed": args.seed})
            wall0 = time.perf_counter()
            st = record_demo(rig, s, rate_hz=args.rate_hz, duration_s=args.duration,
                             stop_event=threading.Event(), on_sample=on_sample)
            wall = time.perf_counter() - wall0
        finally:
            rig.disconnect()
        rss.append((st.duration_s, rss_mib()))
        logs.append(twin_log_mib(rig))
        rec = Session.open(s.path).load_demo()
        return {
            "loadavg_1min_start_end": [round(load0, 2), round(os.getloadavg()[0], 2)],
            "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": machine(),
            "rig": rig.kind,
            "realtime": st.realtime,
            "nice": os.nice(0),
            "duration_s": st.duration_s,
            "wall_s": round(wall, 2),
            "rate_hz": st.rate_hz,
            "samples": st.samples,
            "rows_read_back": len(rec),
            "dropped_frames": st.dropped_frames,
            "missing_frames": st.missing_frames,
            "superseded_frames": st.superseded_frames,
            "overrun_ticks": st.overrun_ticks,
            **st.jitter,
            "rss_start_mib": round(rss[0][1], 1),
            "rss_after_first_30s_mib": round(rss[1][1], 1) if len(rss) > 2 else None,
            "rss_end_mib": round(rss[-1][1], 1),
            "rss_max_mib": round(max(r for _, r in rss), 1),
            "twin_judge_log_end_mib": round(logs[-1], 1),
            "twin_judge_log_growth_after_30s_mib": round(logs[-1] - logs[1], 1)
            if len(logs) > 2 else None,
            "rss_series_mib": [[round(t, 1), round(r, 1)] for t, r in rss],
        }
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
        else:
            print(f"session kept in {root}", file=sys.stderr)


def markdown(r: dict) -> str:
    flat = "n/a"
    if r.get("rss_after_first_30s_mib") is not None:
        growth = r["rss_end_mib"] - r["rss_after_first_30s_mib"]
        lg = r.get("twin_judge_log_growth_after_30s_mib") or 0.0
        flat = (f"RSS {growth:+.1f} MiB after the first 30 s; the twin's judge log (a 100 Hz "
                f"physics log the twin keeps for its outcome judge) grew {lg:+.1f} MiB of that, "
                f"leaving {growth - lg:+.1f} MiB for the recorder, writer and everything else")
    return "\n".join([
        "## Recorder",
        "",
        f"`benchmarks/bench_recorder.py`, {r['date']}, {r['machine']}; rig `{r['rig']}`, "
        f"{'real-time' if r['realtime'] else 'fast'} mode, nice {r['nice']}, "
        f"{r['rate_hz']:g} Hz, {r['duration_s']:.0f} s recorded ({r['wall_s']:.0f} s wall).",
        "",
        "| figure | value |",
        "| --- | --- |",
        f"| samples written / read back | {r['samples']} / {r['rows_read_back']} |",
        f"| dropped frames (stream gaps) | {r['dropped_frames']} |",
        f"| missing frames (ticks without a new skin frame) | {r['missing_frames']} |",
        f"| overrun ticks (loop more than one period late) | {r['overrun_ticks']} |",
        f"| tick jitter p50 / p99 / max | {r['jitter_p50_ms']:.3f} / {r['jitter_p99_ms']:.3f} / "
        f"{r['jitter_max_ms']:.3f} ms |",
        f"| RSS start / end / max | {r['rss_start_mib']} / {r['rss_end_mib']} / "
        f"{r['rss_max_mib']} MiB |",
        f"| memory over the run | {flat} |",
        "",
        "Jitter is the lateness of each tick (time after `clock.sleep_until` returned minus the "
        "scheduled tick time). The machine was shared with other work during the run "
        f"(1-minute load average {r['loadavg_1min_start_end'][0]} at the start, "
        f"{r['loadavg_1min_start_end'][1]} at the end, on {os.cpu_count()} CPUs). The recorder's "
        "own allocations are checked flat by "
        "`tests/unit/test_record.py::test_recorder_memory_is_flat` "
        "(tracemalloc over 1800 samples).",
        "",
    ])


def write_section(md_path: Path, section: str) -> None:
    """Replace (or append) the '## Recorder' section of a markdown file, leaving the rest."""
    text = md_path.read_text() if md_path.exists() else "# Benchmarks\n\n"
    pat = re.compile(r"^## Recorder\n.*?(?=^## |\Z)", re.S | re.M)
    if pat.search(text):
        text = pat.sub(lambda m: section + "\n", text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    tmp = md_path.with_name(md_path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, md_path)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=600.0, help="seconds to record (default 600)")
    p.add_argument("--rig", default="twin")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rate-hz", type=float, default=10.0)
    p.add_argument("--fast", action="store_true", help="fast (simulated-time) mode instead")
    p.add_argument("--keep", action="store_true", help="keep the recorded session")
    p.add_argument("--progress", action="store_true", help="print progress to stderr")
    p.add_argument("--write-md", metavar="FILE", default=None,
                   help="write the figures into FILE's '## Recorder' section")
    args = p.parse_args(argv)
    r = run(args)
    print(json.dumps(r, indent=2))
    if args.write_md:
        write_section(Path(args.write_md), markdown(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
