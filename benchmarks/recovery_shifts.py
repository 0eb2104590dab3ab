"""Which recovery shift rescues most: blind batches at several shifts, paired draw by draw with
an open-loop batch (and, optionally, a gated batch) of the same seed, on the shipped template.

Trial k of a batch gets the same perturbation and posture draw whatever the batch's mode (it
depends only on the batch seed and k), so for every shift a ``--blind`` batch replays the open
loop's draws with the shift ramped in at ``--blind-at``. Per shift it prints what the shift did
to the would-be failures (rescued, by open-loop mode) and to the would-be successes (spoiled).

With ``--gated`` (a ``--recover`` batch at the default shift, same seed and length) it also
estimates each shift's gated success rate: a gated trial whose failure decision came at the
blind time started the same shift at the same sample as the blind trial of its draw (the two
are the same simulation; the script checks that on the gated batch's own shift), so its outcome
under another shift is that shift's blind outcome. Gated trials decided later keep their
measured outcome and are counted apart, so the estimate is exact only for the share decided at
the blind time (on the shipped model ~85 % of the failure decisions).

  python benchmarks/recovery_shifts.py --seed 900 --n 375 --gated \\
      --shifts-mm "8,0 10,0 12,0 14,0 16,0 12,0,2 12,0,-2 12,2" --keep /tmp/rs

Every batch runs on a fresh copy of sessions/sample through the CLI; ~1 min per 125 trials on
2 cores (seed 900's first run: 11 batches of 375 in 33 min). --keep DIR keeps the sessions
and reuses a finished one run with the same options (a rerun that adds shifts only runs the new
ones).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from paired_groups import trials_by_draw as load  # noqa: E402 (after the path)
from teachtool.recovery import RecoveryConfig  # noqa: E402

DEFAULT_STEPS = RecoveryConfig().steps

MODES = ("S1", "F1", "F2", "F3", "F4", "X")


def parse_shift(text: str) -> tuple[float, float, float, float | None]:
    """'DX,DY[,DZ][/RAMP_OUT_S]' (total shift in mm, ramp-out in s) -> (dx, dy, dz, ramp-out
    or None for the CLI's default)."""
    bad = f"--shifts-mm: expected DX,DY[,DZ][/RAMP_OUT_S] (mm, s), got '{text}'"
    head, _, ramp = text.partition("/")
    try:
        v = [float(p) for p in head.split(",")]
        r = float(ramp) if ramp else None
    except ValueError:
        raise SystemExit(bad) from None
    if len(v) not in (2, 3):
        raise SystemExit(bad)
    return (v[0], v[1], v[2] if len(v) == 3 else 0.0, r)


def shift_name(s) -> str:
    name = "_".join(f"{c:+g}".replace("+", "p").replace("-", "m").replace(".", "d")
                    for c in s[:3])
    return name if s[3] is None else f"{name}_out{s[3]:g}".replace(".", "d")


def shift_text(s) -> str:
    return f"{s[0]:+g}, {s[1]:+g}, {s[2]:+g}" + ("" if s[3] is None else f" (out {s[3]:g} s)")


def run_batch(sessions: Path, name: str, n: int, seed: int, extra: list[str],
              workers: int) -> dict[int, dict]:
    """Run one batch on a fresh copy of sessions/sample, unless a finished one is kept."""
    dest = sessions / name
    # What the kept session was run with, beside it: a session is reused only for the same
    # batch options (a kept one from another command is remade, not mistaken for this one).
    stamp = sessions / f"{name}.args"
    what = " ".join(["--n", str(n), "--seed", str(seed), *extra])
    if dest.exists():
        have = load(dest)
        if len(have) >= n and stamp.exists() and stamp.read_text() == what:
            print(f"  {name}: reusing {len(have)} finished trials", file=sys.stderr)
            return have
        shutil.rmtree(dest)
    shutil.copytree(ROOT / "sessions" / "sample", dest,
                    ignore=shutil.ignore_patterns("trials", "batches", ".lock"))
    cmd = [sys.executable, "-m", "teachtool", "--sessions-dir", str(sessions), "trials", name,
           "--n", str(n), "--seed", str(seed), "--workers", str(workers), *extra]
    print(f"  {name}: {' '.join(cmd[3:])}", file=sys.stderr)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=str(sessions))
    stamp.write_text(what)
    return load(dest)


def is_s(label: str) -> bool:
    return label.startswith("S")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, required=True, help="batch seed (use a fresh one)")
    ap.add_argument("--n", type=int, default=375, help="trials per batch (default 375)")
    ap.add_argument("--shifts-mm", default="8,0 10,0 12,0 14,0",
                    help="total shifts to try, space separated: 'DX,DY[,DZ]' mm each, "
                         "'/S' after one sets its ramp-out (s; default the CLI's)")
    ap.add_argument("--steps", type=int, default=DEFAULT_STEPS,
                    help=f"ramp-in steps, samples (default {DEFAULT_STEPS}, the CLI's; 4 was the "
                         "default until 2026-12-24)")
    ap.add_argument("--blind-at", type=float, default=None,
                    help="trajectory time (s) the blind shift starts (default: the CLI's)")
    ap.add_argument("--model", default=str(ROOT / "models" / "sample.pt"),
                    help="the predictor (default the shipped one); a relative path is taken "
                         "from the current directory")
    ap.add_argument("--gated", action="store_true",
                    help="also run a gated (--recover) batch at the default shift and estimate "
                         "each shift's gated success rate")
    ap.add_argument("--why", action="store_true",
                    help="per shift, the would-be failures it did not rescue by the judge's "
                         "reason (times left out)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", default=None, help="directory to keep (and reuse) the sessions in")
    a = ap.parse_args(argv)
    from teachtool.ranges import BLIND_AT_DEFAULT_S

    blind_at = BLIND_AT_DEFAULT_S if a.blind_at is None else a.blind_at
    shifts = [parse_shift(t) for t in a.shifts_mm.split()]
    if not shifts:
        raise SystemExit("--shifts-mm: no shift given")
    # The batches run with the sessions directory as their working directory, where a relative
    # model path would point elsewhere: resolve it here, and refuse a missing one before any
    # trial runs.
    model = Path(a.model).expanduser().resolve()
    if not model.is_file():
        raise SystemExit(f"--model: {model} not found")
    tmp = None
    if a.keep:
        sd = Path(a.keep).resolve()
        sd.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.mkdtemp(prefix="recovery_shifts_")
        sd = Path(tmp)
    try:
        base = ["--predict", str(model)]
        ol = run_batch(sd, f"O{a.seed}", a.n, a.seed, [], a.workers)
        gated = None
        if a.gated:
            gated = run_batch(sd, f"G{a.seed}", a.n, a.seed, base + ["--recover"], a.workers)
        blinds = {}
        for s in shifts:
            step = ",".join(f"{c / a.steps:g}" for c in s[:3])
            ramp = [] if s[3] is None else ["--recover-ramp-out-s", f"{s[3]:g}"]
            blinds[s] = run_batch(
                sd, f"B{a.seed}_{shift_name(s)}" + ("" if a.steps == 4 else f"_st{a.steps}")
                + ("" if blind_at == BLIND_AT_DEFAULT_S else f"_at{blind_at:g}".replace(".", "d")),
                a.n, a.seed,
                base + ["--blind", "--blind-at", f"{blind_at:g}", "--recover-step-mm", step,
                        "--recover-steps", str(a.steps), *ramp], a.workers)
        report(ol, gated, blinds, blind_at, a)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


def report(ol, gated, blinds, blind_at, a) -> None:
    common = set(ol)
    for b in blinds.values():
        common &= set(b)
    if gated is not None:
        common &= set(gated)
    common = sorted(common)
    n = len(common)
    ol_c = Counter(ol[k]["label"] for k in common)
    print(f"seed {a.seed}: {n} draws paired; open loop "
          + ", ".join(f"{m} {ol_c[m]}" for m in MODES if ol_c[m]))
    print(f"blind shift ramped in over {a.steps} samples from {blind_at:g} s (trajectory time)")
    fails = [k for k in common if not is_s(ol[k]["label"])]
    succ = [k for k in common if is_s(ol[k]["label"])]
    f1 = [k for k in fails if ol[k]["label"] == "F1"]
    print()
    print("| total shift (x, y, z) mm | blind S1 | would-be failures rescued | of them F1 "
          "| would-be successes spoiled | blind outcomes |")
    print("| --- | --- | --- | --- | --- | --- |")
    for s, b in blinds.items():
        bs = sum(is_s(b[k]["label"]) for k in common)
        res = sum(is_s(b[k]["label"]) for k in fails)
        res1 = sum(is_s(b[k]["label"]) for k in f1)
        spoil = sum(not is_s(b[k]["label"]) for k in succ)
        bc = Counter(b[k]["label"] for k in common)
        mix = ", ".join(f"{m} {bc[m]}" for m in MODES if bc[m])
        print(f"| {shift_text(s)} | {bs}/{n} ({100 * bs / n:.1f} %) "
              f"| {res}/{len(fails)} ({100 * res / max(len(fails), 1):.0f} %) "
              f"| {res1}/{len(f1)} ({100 * res1 / max(len(f1), 1):.0f} %) "
              f"| {spoil}/{len(succ)} ({100 * spoil / max(len(succ), 1):.0f} %) | {mix} |")
    if getattr(a, "why", False):
        import re

        for s, b in blinds.items():
            why = Counter(re.sub(r"\d+(\.\d+)? (s|mm)", "T", b[k].get("judge_reason", "?"))
                          for k in fails if not is_s(b[k]["label"]))
            print(f"\nnot rescued at {shift_text(s)}: {sum(why.values())}")
            for reason, c in why.most_common():
                print(f"  {c:4d}  {reason}")
    if gated is None:
        return
    at = [k for k in common if gated[k].get("decision", {}).get("value") == 1
          and (gated[k].get("recovery") or {}).get("fired")
          and abs(float(gated[k]["decision"]["t_s"]) - blind_at) < 1e-6]
    later = [k for k in common if gated[k].get("decision", {}).get("value") == 1
             and (gated[k].get("recovery") or {}).get("fired") and k not in set(at)]
    gs = sum(is_s(gated[k]["label"]) for k in common)
    print()
    print(f"gated batch (default shift): {gs}/{n} S1 ({100 * gs / n:.1f} %); shifted at "
          f"{blind_at:g} s: {len(at)}, later: {len(later)} (their outcomes kept as measured)")
    # The check that makes the estimate exact: at the default shift, a gated trial shifted at
    # the blind time ends as the blind trial of its draw does.
    from teachtool.recovery import RecoveryConfig

    d = RecoveryConfig()
    default = tuple(round(c * d.steps * 1000, 6) for c in d.step_m)
    same = next((b for s, b in blinds.items()
                 if tuple(round(c, 6) for c in s[:3]) == default and a.steps == d.steps
                 and s[3] in (None, d.ramp_out_s)), None)
    if same is not None:
        agree = sum(same[k]["label"] == gated[k]["label"] for k in at)
        print(f"check: {agree} of {len(at)} gated trials shifted at {blind_at:g} s end as the "
              f"blind trial of their draw at the default shift")
    print()
    print("| total shift (x, y, z) mm | estimated gated S1 | shifted at the blind time, S1 |")
    print("| --- | --- | --- |")
    at_set = set(at)
    for s, b in blinds.items():
        est = sum(is_s((b if k in at_set else gated)[k]["label"]) for k in common)
        s_at = sum(is_s(b[k]["label"]) for k in at)
        print(f"| {shift_text(s)} | {est}/{n} ({100 * est / n:.1f} %) "
              f"| {s_at}/{len(at)} ({100 * s_at / max(len(at), 1):.1f} %) |")


if __name__ == "__main__":
    sys.exit(main())
