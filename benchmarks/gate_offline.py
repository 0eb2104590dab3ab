"""Where a gated recovery gains and loses against the blind shift, draw by draw, on sessions that
``paired_blind.sh`` kept (``KEEP_SESSIONS=DIR``): O (open loop), B (``--blind``: the shift at
``--blind-at`` on every draw, the prediction still run and stored), and any gated groups, G (the
lab's rule), P (the printed rule), T (the threshold rule). Trial k of batch b has the same draw
in every group, and the twin is deterministic, so a draw's outcome with the shift from the blind
time is B's and without any shift O's.

  python benchmarks/gate_offline.py DIR [DIR ...] [--sample 70] [--thresholds 0.2,0.3,...]
  python benchmarks/gate_offline.py DIR --experiment SESSION   # the same simulations?

Prints, over all the draws of the DIRs:
- S1 of O, B and each gated group present;
- offline, for each threshold θ: the S1 a gate would get that shifts at the blind time exactly
  when the network's Z at that sample (``--sample``, the blind time × 10 Hz; read from B, where
  nothing has acted yet) is above θ, and not otherwise: B's outcome where it shifts, O's where
  not. No simulation is run; θ = 0.5 is the ``threshold`` rule (``--decision-rule threshold``)
  when the blind time is the warm-up's end;
- for each gated group, its draws by first decision (failure at the earliest sample, failure
  later and shifted, failure too late to act, success at the earliest sample, success later,
  none) with O's, the group's and B's S1 on them, the outcomes of the would-be successes
  that B spoils, and the group's own failures there by open-loop outcome (e.g. F1→F3: an index
  trap the shift turned into a push-out): where the group's lead over B comes from, and what
  its shift does not rescue.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tomllib
from collections import Counter
from pathlib import Path

GATED = {"G": "lab", "P": "paper", "T": "threshold"}


def load_group(path: Path) -> dict:
    """(batch, number in batch) -> (trial.toml dict, trial folder), finished and labelled
    trials only (``paired_groups.trials_by_draw`` keys by draw seed)."""
    out = {}
    for d in sorted((path / "trials").iterdir()):
        meta = tomllib.loads((d / "trial.toml").read_text())
        if meta.get("status", "done") == "done" and meta.get("label"):
            out[(meta["batch"], meta["number_in_batch"])] = (meta, d)
    return out


def z_at(folder: Path, sample: int) -> float:
    with open(folder / "samples.csv", newline="") as fh:
        for i, row in enumerate(csv.DictReader(fh)):
            if i == sample:
                return float(row["pred_z"])
    raise ValueError(f"{folder / 'samples.csv'}: fewer than {sample + 1} samples")


def ok(meta: dict) -> bool:
    return meta.get("label") == "S1"


def check_experiment(exp_path: Path, dirs: list[Path]) -> int:
    """The alternating experiment against the paired batches: the same simulations?"""
    if len(dirs) != 1:
        print("--experiment: give one DIR, the paired batches of the experiment's seed",
              file=sys.stderr)
        return 2
    of_mode = {"baseline": "O", "intervention": "G", "blind": "B"}
    groups = {g: load_group(dirs[0] / g) for g in of_mode.values() if (dirs[0] / g).is_dir()}
    same, differ = 0, []
    for key, (m, _) in sorted(load_group(exp_path).items()):
        g = of_mode.get(m.get("mode"))
        ref = groups.get(g, {}).get(key)
        if ref is None or ref[0]["seed"] != m["seed"]:
            print(f"{exp_path}: trial {key} ({m.get('mode')}) has no trial of the same draw in "
                  f"{dirs[0] / str(g)}", file=sys.stderr)
            return 2
        if ref[0]["label"] == m["label"]:
            same += 1
        else:
            differ.append(f"{key[1]} {m['mode']} {m['label']} / {g} {ref[0]['label']}")
    print(f"{exp_path}: {same + len(differ)} trials, {same} ended as their group's trial of the "
          f"same draw" + (f"; differ: {', '.join(differ)}" if differ else ""))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="KEEP_SESSIONS folders of paired_blind.sh")
    ap.add_argument("--sample", type=int, default=70,
                    help="sample index of the blind shift's start (default 70: 7.0 s)")
    ap.add_argument("--thresholds", default="0.2,0.3,0.4,0.5,0.6,0.7,0.8")
    ap.add_argument("--experiment", type=Path, default=None, metavar="SESSION",
                    help="an --alternate-blind session with the same seed and length as the one "
                         "DIR's batches: checks that each of its trials ended as the trial of "
                         "the same draw in O (baseline), G (intervention) or B (blind)")
    a = ap.parse_args(argv)
    thresholds = [float(v) for v in a.thresholds.split(",")]
    if a.experiment is not None:
        return check_experiment(a.experiment, a.dirs)
    draws = []  # per draw: {group: meta}, and Z at the sample from B
    for root in a.dirs:
        groups = {g: load_group(root / g) for g in ("O", "B", *GATED) if (root / g).is_dir()}
        if "O" not in groups or "B" not in groups:
            print(f"{root}: needs O and B sessions (benchmarks/paired_blind.sh KEEP_SESSIONS)",
                  file=sys.stderr)
            return 2
        for key, (bmeta, bdir) in sorted(groups["B"].items()):
            if any(key not in g for g in groups.values()):
                print(f"{root}: draw {key} is missing from a group", file=sys.stderr)
                return 2
            seeds = {g[key][0]["seed"] for g in groups.values()}
            if len(seeds) != 1:
                print(f"{root}: draw {key} has different trial seeds {sorted(seeds)}",
                      file=sys.stderr)
                return 2
            draws.append(({n: g[key][0] for n, g in groups.items()}, z_at(bdir, a.sample)))
    n = len(draws)
    present = [g for g in ("O", "B", *GATED) if all(g in d for d, _ in draws)]
    print(f"{n} draws; S1: " + ", ".join(
        f"{g} {sum(ok(d[g]) for d, _ in draws)} ({100 * sum(ok(d[g]) for d, _ in draws) / n:.1f} %)"
        for g in present))
    print(f"\noffline gate: shift at sample {a.sample} when Z > θ (B's outcome), else none (O's)")
    print("   θ    S1            shifted   spared would-be S1 the shift spoils   unshifted "
          "would-be failures it rescues")
    for th in thresholds:
        s1 = sum(ok(d["B"]) if z > th else ok(d["O"]) for d, z in draws)
        shifted = sum(z > th for _, z in draws)
        saved = sum(z <= th and ok(d["O"]) and not ok(d["B"]) for d, z in draws)
        lost = sum(z <= th and not ok(d["O"]) and ok(d["B"]) for d, z in draws)
        print(f"  {th:.2f}  {s1:4d} ({100 * s1 / n:5.1f} %)  {shifted:4d}      {saved:4d}"
              f"                               {lost:4d}")
    t0 = a.sample / 10.0
    for g in GATED:
        if g not in present:
            continue
        cats: dict[str, Counter] = {}
        spoiled: dict[str, Counter] = {}  # B's labels where B spoils a would-be success
        failed: dict[str, Counter] = {}  # "O's label→the group's" where the group failed
        for d, _ in draws:
            m = d[g]
            dec = m.get("decision") or {}
            v, t = dec.get("value", -1), dec.get("t_s")
            fired = (m.get("recovery") or {}).get("fired", False)
            if v == 1:
                c = (f"failure at {t0:.1f} s" if t <= t0 + 1e-9 else
                     "failure later, shifted" if fired else "failure, too late to shift")
            elif v == 0:
                c = f"success at {t0:.1f} s" if t <= t0 + 1e-9 else "success later"
            else:
                c = "no decision"
            cnt = cats.setdefault(c, Counter())
            cnt["n"] += 1
            cnt["O"] += ok(d["O"])
            cnt[g] += ok(m)
            cnt["B"] += ok(d["B"])
            if ok(d["O"]) and not ok(d["B"]):
                spoiled.setdefault(c, Counter())[d["B"]["label"]] += 1
            if not ok(m):
                failed.setdefault(c, Counter())[f"{d['O']['label']}→{m['label']}"] += 1
        print(f"\n{g} ({GATED[g]} rule), draws by its first decision: n, S1 of O / {g} / B")
        for c, cnt in sorted(cats.items(), key=lambda kv: -kv[1]["n"]):
            sp = spoiled.get(c, Counter())
            into = ", ".join(f"{m} {n}" for m, n in sorted(sp.items()))
            print(f"  {c:28s} {cnt['n']:4d}   O {cnt['O']:4d}   {g} {cnt[g]:4d}   B {cnt['B']:4d}"
                  f"   ({g} − B {cnt[g] - cnt['B']:+d})"
                  + (f"; B spoils {sum(sp.values())} of O's {cnt['O']} S1 into {into}"
                     if sp else ""))
            fl = failed.get(c)
            if fl:
                print(f"    {g}'s failures there, open-loop outcome → {g}'s: " + ", ".join(
                    f"{k} {v}" for k, v in sorted(fl.items(), key=lambda kv: -kv[1])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
