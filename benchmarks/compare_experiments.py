"""Two settings of the same alternating experiments, paired draw by draw and group by group.

Trial k of a batch gets the same perturbation and posture draw whatever else changes (it
depends only on the batch seed and k), so two `paper_experiment.sh` runs with the same seeds
and a different setting (the recovery shift, the model, the rule) replay the same draws in
every group. Per group (baseline, intervention, blind) this prints the successes under A and
under B, the draws only A turned into a success and those only B did, and the exact McNemar
test on them (one-sided, A better), per seed pair and pooled over all the pairs given.

  python benchmarks/compare_experiments.py A1 B1 [A2 B2 ...]
  # e.g. the one-step recovery (A) against the 4-step ramp (B) on the same seed:
  python benchmarks/compare_experiments.py S1/exp_lab_step10_0_x1_617 S4/exp_lab_step2p5_0_x4_617

The baseline group should come out equal (nothing acts on it): a difference there means the
two runs did not replay the same draws, and the script says so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paired_groups import trials_by_draw  # noqa: E402 (after the path; it puts the repo on it)

from teachtool.report_compare import mcnemar_one_sided  # noqa: E402 (report --compare's test)

GROUPS = ("baseline", "intervention", "blind")


def compare(a_path, b_path) -> dict[str, list[int]]:
    """Per group: [S1 under A, S1 under B, only A S1, only B S1, draws] over the draws both
    sessions hold. A draw whose group differs between the two is refused (not the same
    experiment)."""
    a, b = trials_by_draw(a_path), trials_by_draw(b_path)
    common = sorted(set(a) & set(b))
    if not common:
        raise SystemExit(f"{a_path} and {b_path} share no draws: run both with the same seeds")
    out = {}
    for k in common:
        g = a[k].get("mode")
        if g != b[k].get("mode"):
            raise SystemExit(f"draw {k}: group {g!r} in {a_path}, {b[k].get('mode')!r} in "
                             f"{b_path}: not the same alternating experiment")
        sa, sb = a[k].get("label") == "S1", b[k].get("label") == "S1"
        row = out.setdefault(g, [0, 0, 0, 0, 0])
        row[0] += sa
        row[1] += sb
        row[2] += sa and not sb
        row[3] += sb and not sa
        row[4] += 1
    return out


def _line(name: str, r: list[int]) -> str:
    return (f"  {name:12s} {r[4]:4d} draws: A {r[0]:4d} S1, B {r[1]:4d} S1; only A {r[2]}, "
            f"only B {r[3]}; exact McNemar p (one-sided, A better) = "
            f"{mcnemar_one_sided(r[2], r[3]) or 1.0:.2g}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sessions", nargs="+", help="pairs of sessions: A1 B1 [A2 B2 ...]")
    a = ap.parse_args(argv)
    if len(a.sessions) % 2:
        print("give the sessions in pairs: A1 B1 [A2 B2 ...]", file=sys.stderr)
        return 2
    pooled: dict[str, list[int]] = {}
    unequal = []
    for i in range(0, len(a.sessions), 2):
        pa, pb = a.sessions[i], a.sessions[i + 1]
        res = compare(pa, pb)
        print(f"A = {pa}\nB = {pb}")
        for g in GROUPS + tuple(sorted(set(res) - set(GROUPS))):
            if g in res:
                print(_line(g, res[g]))
                acc = pooled.setdefault(g, [0, 0, 0, 0, 0])
                pooled[g] = [x + y for x, y in zip(acc, res[g])]
        if res.get("baseline", [0, 0, 0, 0, 0])[2:4] != [0, 0]:
            unequal.append(pa)
    if len(a.sessions) > 2:
        print(f"pooled over {len(a.sessions) // 2} pairs")
        for g in GROUPS + tuple(sorted(set(pooled) - set(GROUPS))):
            if g in pooled:
                print(_line(g, pooled[g]))
    for p in unequal:
        print(f"warning: the baseline group of {p} differs from its pair's: the two did not "
              "replay the same simulation", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
