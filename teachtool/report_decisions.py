"""What the predictions decided, for the experiment report (``teachtool.report``): decision times
by group, prediction and outcome (paper Figure 7C), which decision rule decided the trials, the
earliest failure decisions, the recovery rate by how early failure was decided (cumulative, and
before and after the paper's 8.1 s), and how often a decision matched the outcome.

Works on report rows (``report.TrialRow``, not imported here: ``report`` imports this
module). Core module: numpy; scipy is imported lazily, for Fisher's exact test.
"""

from __future__ import annotations

import math

import numpy as np

from teachtool.types import is_success

PRED_NAMES = {1: "failure predicted", 0: "success predicted", -1: "undecided"}


def decision_times(rows: list, bin_s: float = 0.5) -> dict:
    """Histogram of decision times by group, prediction and real outcome (paper, Figure 7C)."""
    times = [r.decision_t_s for r in rows if r.decision_t_s is not None and r.decision >= 0]
    if not times:
        return {"bins_s": [], "counts": {}}
    lo = math.floor(min(times) / bin_s) * bin_s
    hi = math.ceil(max(times) / bin_s) * bin_s + bin_s
    edges = np.arange(lo, hi + 1e-9, bin_s)
    counts: dict = {}
    for r in rows:
        if r.decision_t_s is None or r.decision < 0:
            continue
        key = f"{r.group}/{PRED_NAMES[r.decision]}/{r.label or 'unlabelled'}"
        h = counts.setdefault(key, [0] * (len(edges) - 1))
        k = min(int((r.decision_t_s - lo) // bin_s), len(edges) - 2)
        h[k] += 1
    mean_fail: dict = {}
    for group in sorted({r.group for r in rows}):
        ft = [r.decision_t_s for r in rows if r.group == group and r.decision == 1
              and r.decision_t_s is not None]
        if ft:
            mean_fail[group] = {"n": len(ft), "mean_s": float(np.mean(ft)),
                              "median_s": float(np.median(ft))}
    return {"bins_s": [float(e) for e in edges], "counts": dict(sorted(counts.items())),
            "failure_decision_time": mean_fail}


def recorded_rule(meta: dict) -> str | None:
    """The decision rule a trial was decided by, from its trial.toml: the recorded one; a trial
    with a model recorded before the rule was kept decided by equation 5 as printed
    ("paper"); None without a model."""
    if meta.get("decision_rule"):
        return str(meta["decision_rule"])
    return "paper" if meta.get("model") else None


def decision_rules(rows: list) -> dict[str, int]:
    """Trials per decision rule (only trials that ran with a model)."""
    out: dict[str, int] = {}
    for r in rows:
        if r.decision_rule:
            out[r.decision_rule] = out.get(r.decision_rule, 0) + 1
    return out


def earliest_failure_decisions(rows: list, n: int = 35) -> dict | None:
    """Of the ``n`` earliest failure decisions in the intervention group, how many ended in
    success (paper: at 7.8 s, 35 failures identified, 34 of them successful outcomes).

    When the n-th earliest decision is tied in time with later-listed ones (on the twin most
    failures are decided at the end of the decision warm-up, all at one sample), no n of them
    come first: taking the first n in trial order would make the count depend on the trial
    order. Then ``tie`` gives the whole tied group (``at_t_s``, ``decided``, ``succeeded``, and
    ``before``/``succeeded_before`` for the decisions ahead of it), and ``succeeded`` is the
    count expected of n drawn from it: the decisions before the tie plus the rest at the tied
    group's rate (a float, one decimal)."""
    fails = sorted((r for r in rows if r.group == "intervention" and r.decision == 1
                    and r.decision_t_s is not None and r.label), key=lambda r: r.decision_t_s)
    if not fails:
        return None
    first = fails[:n]
    cut = first[-1].decision_t_s
    out = {"n": len(first), "by_t_s": float(cut),
           "succeeded": sum(is_success(r.label) for r in first), "tie": None}
    tied = [r for r in fails if r.decision_t_s == cut]
    before = [r for r in fails if r.decision_t_s < cut]
    if len(before) + len(tied) > len(first):
        s_tied = sum(is_success(r.label) for r in tied)
        s_before = sum(is_success(r.label) for r in before)
        out["tie"] = {"at_t_s": float(cut), "decided": len(tied), "succeeded": s_tied,
                      "before": len(before), "succeeded_before": s_before}
        out["succeeded"] = round(s_before + (len(first) - len(before)) * s_tied / len(tied), 1)
    return out


def earliest_failure_text(ef: dict) -> str:
    """One line of the report for ``earliest_failure_decisions``'s result."""
    head = f"The {ef['n']} earliest failure decisions of the intervention group"
    tie = ef.get("tie")
    if not tie:
        return (f"{head} (by {ef['by_t_s']:.1f} s): {ef['succeeded']} ended in success "
                "(paper: 34 of 35)")
    ahead = (f"{tie['before']} decided before it ({tie['succeeded_before']} succeeded) and "
             if tie["before"] else "")
    rate = 100 * tie["succeeded"] / tie["decided"]
    return (f"{head}: {ahead}{tie['decided']} tied at {tie['at_t_s']:.1f} s, so no "
            f"{ef['n']} come first; {tie['succeeded']} of the {tie['decided']} ({rate:.1f} %) "
            f"ended in success, {ef['succeeded']:.1f} of {ef['n']} at that rate "
            "(paper: 34 of 35)")


def recovery_by_decision_time(rows: list) -> list[dict]:
    """For intervention trials where failure was decided: cumulatively, of the failures decided
    by time T, how many ended in success (the paper: 34 of the 35 earliest recovered)."""
    fails = sorted((r for r in rows if r.group == "intervention" and r.decision == 1
                    and r.decision_t_s is not None and r.label),
                   key=lambda r: r.decision_t_s)
    out = []
    s = 0
    for k, r in enumerate(fails, 1):
        s += is_success(r.label)
        if k == len(fails) or fails[k].decision_t_s != r.decision_t_s:
            out.append({"by_t_s": float(r.decision_t_s), "decided": k, "succeeded": s,
                        "rate": s / k})
    return out


def recovery_by_decision_time_lines(rec: list[dict], most: int = 8) -> list[str]:
    """``recovery_by_decision_time``'s rows as the report prints them: about ``most`` evenly
    spaced, always ending with the last (every decision) once."""
    shown = rec[:: max(1, len(rec) // most)]
    if shown and shown[-1] is not rec[-1]:
        shown.append(rec[-1])
    return ["Recovery by how early failure was decided (intervention group)"] + [
        f"  decided by {r['by_t_s']:5.1f} s: {r['succeeded']:>3} of {r['decided']:<3} succeeded "
        f"({100 * r['rate']:.1f} %)" for r in shown]


#: The paper's last useful decision time (trajectory time): "after 8.1 s into the trajectory,
#: there are no additional success outcomes. The failure decision has to come before this time
#: for a chance of recovery."
PAPER_LAST_RECOVERY_S = 8.1


def failure_decisions_by_window(rows: list, split_s: float = PAPER_LAST_RECOVERY_S) -> dict | None:
    """Failure decisions made by ``split_s`` and after it, per group: how many ended in success.

    The baseline group's share is what those trials do with no shift, so the intervention's
    share above it, in each window, is what the shift rescued there. The paper found none after
    8.1 s: there the outcome was already settled. ``p_one_sided``: Fisher's exact test of
    "intervention succeeded more often than baseline" in each window (None where a group has no
    decision there). None when no group has a failure decision."""
    out: dict = {"split_s": float(split_s), "groups": {}, "p_one_sided": {}}
    for group in sorted({r.group for r in rows}):
        fails = [r for r in rows if r.group == group and r.decision == 1
                 and r.decision_t_s is not None and r.label]
        if not fails:
            continue
        win = {}
        for name, keep in (("by", lambda t: t <= split_s + 1e-9),
                           ("after", lambda t: t > split_s + 1e-9)):
            rs = [r for r in fails if keep(r.decision_t_s)]
            win[name] = {"decided": len(rs), "succeeded": sum(is_success(r.label) for r in rs)}
        out["groups"][group] = win
    if not out["groups"]:
        return None
    b, i = out["groups"].get("baseline"), out["groups"].get("intervention")
    for name in ("by", "after"):
        p = None
        if b and i and b[name]["decided"] and i[name]["decided"]:
            from scipy.stats import fisher_exact

            table = [[i[name]["succeeded"], i[name]["decided"] - i[name]["succeeded"]],
                     [b[name]["succeeded"], b[name]["decided"] - b[name]["succeeded"]]]
            p = float(fisher_exact(table, alternative="greater")[1])
        out["p_one_sided"][name] = p
    return out


def failure_window_lines(fw: dict) -> list[str]:
    """``failure_decisions_by_window``'s result as the report prints it (under 100 columns)."""
    split = fw["split_s"]
    lines = [f"Failure decisions by {split:.1f} s and after, succeeded / decided (paper: none "
             f"recovered after {split:.1f} s)"]
    for name, head in (("by", f"by {split:.1f} s:"), ("after", f"after {split:.1f} s:")):
        cells = []
        for group, win in fw["groups"].items():
            w = win[name]
            cells.append(f"{group} {w['succeeded']}/{w['decided']} "
                         f"({100 * w['succeeded'] / w['decided']:.1f} %)" if w["decided"]
                         else f"{group} none decided")
        lines.append(f"  {head:<13} " + ", ".join(cells))
        p = fw["p_one_sided"].get(name)
        if p is not None:
            lines.append(" " * 16 + f"intervention above baseline: p = {p:.2g} (Fisher's exact, "
                         "one-sided)")
    if "blind" in fw["groups"]:
        # Its decisions did not time its shift: not a test of lateness.
        lines.append("  (the blind group was shifted at its fixed time, whatever was decided)")
    return lines


def prediction_accuracy(rows: list) -> dict:
    """Of decided baseline/open trials, how often the decision matched the outcome (true positive
    rate of successes and of failures, paper: 36 % and 95 %)."""
    out = {}
    for group in sorted({r.group for r in rows}):
        rs = [r for r in rows if r.group == group and r.label and r.decision >= 0]
        succ = [r for r in rs if is_success(r.label)]
        fail = [r for r in rs if not is_success(r.label)]
        out[group] = {
            "decided": len(rs),
            "undecided": sum(1 for r in rows if r.group == group and r.decision < 0),
            "success_tpr": (sum(r.decision == 0 for r in succ) / len(succ)) if succ else None,
            "failure_tpr": (sum(r.decision == 1 for r in fail) / len(fail)) if fail else None,
        }
    return out
