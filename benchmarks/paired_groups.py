"""What the recovery does to each trial: an experiment's intervention and blind trials paired
with the same draws replayed open loop.

Trial k of a batch gets the same perturbation and posture draw whatever the batch's mode (it
depends only on the batch seed and k), so an open-loop batch with the experiment's seed and
length replays every experiment trial without predictor or recovery. Pairing them says, per
group, how many would-be successes the shift spoiled and how many would-be failures it rescued,
by open-loop outcome, and, for the gated group, what the prediction did with each (shifted or
spared). It also gives the ceiling of any prediction: an "oracle gate" that shifts exactly the
would-be failures when the blind shift starts, rescuing them at the blind group's rate.

  S=300; cp -r sessions/sample /tmp/s/ol$S; rm -rf /tmp/s/ol$S/trials
  teachtool --sessions-dir /tmp/s trials ol$S --n 375 --seed $S          # open loop, same draws
  python benchmarks/paired_groups.py /tmp/s/exp$S /tmp/s/ol$S           # exp$S: --alternate-blind

Trials pair by their draw seed, so either session may hold other batches too.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def trials_by_draw(path) -> dict[int, dict]:
    """Finished, labelled trials of a session by their draw seed (trial.toml ``seed``: trial k
    of a batch with seed S always gets the same one, whatever else the session holds), so
    sessions with several batches pair up draw by draw, as ``teachtool report A --compare B``
    pairs them (also used by recovery_shifts.py). A draw seed twice in one session (the same
    batch seed run twice) is refused, naming both trials."""
    from teachtool.session import Session

    s = Session.open(path)
    out, index_of = {}, {}
    for i in s.trial_indices():
        m = s.load_trial_meta(i)
        if m.get("status", "done") == "done" and m.get("label"):
            if not isinstance(m.get("seed"), int):
                raise SystemExit(f"{path}: trial {i} records no draw seed: it cannot be paired")
            k = int(m["seed"])
            if k in out:
                raise SystemExit(f"{path}: trials {index_of[k]} and {i} replay the same draw "
                                 f"(seed {k}): use a session that holds each draw once")
            out[k], index_of[k] = m, i
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("experiment", help="session of the --alternate or --alternate-blind batch")
    ap.add_argument("open_loop", help="session of the open-loop batch with the same seed")
    a = ap.parse_args(argv)
    exp, ol = trials_by_draw(a.experiment), trials_by_draw(a.open_loop)
    common = sorted(set(exp) & set(ol))
    if not common:
        print("the sessions do not share draws (no trial of one has the draw seed of a trial "
              "of the other): run the open-loop batch with the experiment's --seed and --n",
              file=sys.stderr)
        return 2
    print(f"{a.experiment} against {a.open_loop}: {len(common)} paired trials")
    p_ok = sum(ol[k]["label"].startswith("S") for k in common) / len(common)
    standard = {}
    for group in ("baseline", "intervention", "blind"):
        ks = [k for k in common if exp[k].get("mode") == group]
        if not ks:
            continue
        ok_ol = [k for k in ks if ol[k]["label"].startswith("S")]
        fail_ol = [k for k in ks if not ol[k]["label"].startswith("S")]
        shifted = [k for k in ks if (exp[k].get("recovery") or {}).get("fired")]
        spoiled = [k for k in ok_ol if not exp[k]["label"].startswith("S")]
        rescued = [k for k in fail_ol if exp[k]["label"].startswith("S")]
        print(f"  {group}: {len(ks)} trials, {len(ok_ol)} S1 open loop; shifted {len(shifted)}; "
              f"would-be successes spoiled {len(spoiled)} of {len(ok_ol)}; would-be failures "
              f"rescued {len(rescued)} of {len(fail_ol)}")
        by_mode = Counter(ol[k]["label"] for k in fail_ol)
        res_mode = Counter(ol[k]["label"] for k in rescued)
        print("    rescued by open-loop outcome: " + ", ".join(
            f"{c} {res_mode.get(c, 0)}/{n}" for c, n in sorted(by_mode.items())))
        at = {k: (exp[k].get("recovery") or {}).get("at_sample") for k in shifted}
        first = min((v for v in at.values() if v is not None), default=None)
        if first is not None:
            sf = [k for k in fail_ol if k in shifted]
            early = [k for k in sf if at[k] == first]
            late = [k for k in sf if at[k] != first]
            print(f"    shifted would-be failures rescued: from sample {first} (the earliest) "
                  f"{sum(k in rescued for k in early)} of {len(early)}, later "
                  f"{sum(k in rescued for k in late)} of {len(late)}")
        if group == "intervention":
            spared = [k for k in ks if k not in shifted]
            print(f"    the gate shifted {sum(k in shifted for k in ok_ol)} of the {len(ok_ol)} "
                  f"would-be successes and {sum(k in shifted for k in fail_ol)} of the "
                  f"{len(fail_ol)} would-be failures; of the {len(spared)} it spared, "
                  f"{sum(ol[k]['label'].startswith('S') for k in spared)} were would-be "
                  "successes")
        if ok_ol and fail_ol:
            keep = 1 - len(spoiled) / len(ok_ol)
            rescue = len(rescued) / len(fail_ol)
            standard[group] = p_ok * keep + (1 - p_ok) * rescue
        if group == "blind":
            sp = Counter(exp[k]["label"] for k in spoiled)
            print("    spoiled into: " + (", ".join(f"{c} {n}" for c, n in sorted(sp.items()))
                                          or "none"))
            if fail_ol:
                # A perfect gate deciding when the blind shift starts: it spares every would-be
                # success and shifts every would-be failure, which the blind group shows the
                # shift rescues at this rate. The most any prediction can add over the blind
                # shift is then p_ok x (the share of successes the blind shift spoils).
                standard["oracle gate"] = p_ok + (1 - p_ok) * len(rescued) / len(fail_ol)
    # The groups are different trials: their open-loop success rates differ by chance. Each
    # group's success standardised to the same open-loop rate (all paired trials'): the share
    # of would-be successes it keeps and of would-be failures it rescues, weighted alike.
    print(f"standardised to the open-loop success rate of all {len(common)} paired trials "
          f"({100 * p_ok:.1f} %): " + ", ".join(f"{g} {100 * v:.1f} %"
                                                 for g, v in standard.items()))
    if {"oracle gate", "blind", "intervention"} <= set(standard):
        room = standard["oracle gate"] - standard["blind"]
        got = standard["intervention"] - standard["blind"]
        print(f"what prediction can add over the blind shift (oracle gate − blind): "
              f"{100 * room:+.1f} points; the gate adds {100 * got:+.1f}"
              + (f" ({100 * got / room:.0f} % of it)" if room > 0 else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
