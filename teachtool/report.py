"""The experiment report, as the paper gives it: real outcome × prediction split by baseline and
intervention (Table 5), success rate per group with a χ² test, decision times by prediction and
outcome (Figure 7C), the recovery rate by how early failure was decided, and outcome against
perturbation direction and size (the original's polar map).

Works on trial metadata only (``trial.toml``: label, mode, decision, recovery, perturbation), so
it reports real-rig sessions labelled by an operator exactly like twin sessions.

Core module: numpy and scipy only (matplotlib is imported lazily by ``write_plots``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachtool.report_decisions import (  # noqa: F401 (re-exported: the report's API)
    PRED_NAMES, decision_rules, decision_times, earliest_failure_decisions, earliest_failure_text,
    failure_decisions_by_window, failure_window_lines,
    prediction_accuracy, recorded_rule, recovery_by_decision_time, recovery_by_decision_time_lines,
)
from teachtool.types import is_success


#: The failure mode the recovery shift is made for (paper: "the recovery strategy targeted"
#: F1, the sphere trapped under the index); the report tests the others grouped, as the paper.
TARGETED_MODE = "F1"


@dataclass
class TrialRow:
    """What the report needs from one trial."""

    index: int
    label: str | None
    group: str
    decision: int  # 1 failure, 0 success, -1 none
    decision_t_s: float | None
    recovered: bool  # recovery fired
    r_m: float
    theta_rad: float
    #: The object the trial ran on, and whether the template was adapted to it (``--no-adapt``
    #: trials: False; trials before the flag existed were adapted).
    object: str = ""
    adapted: bool = True
    #: none | shift | noise | kpnoise (imported lab trials say which; a twin trial's
    #: perturbation is a shift, of size 0 when unperturbed).
    kind: str = "shift"
    session: str = ""
    #: How the prediction became a decision ("lab" or "paper", ``predict.decision``); trials
    #: with a model recorded before the rule was kept decided by "paper"; None without a model.
    decision_rule: str | None = None
    #: The trial's own draw seed (trial.toml ``seed``): trial k of two batches with one batch
    #: seed has the same one, so the same perturbation and posture variation on the twin.
    seed: int | None = None


def rows_from_trials(trials, session: str = "") -> list[TrialRow]:
    """Trial objects (``session.trials()``) to report rows; trials without a label are kept with
    label None (reported as unlabelled)."""
    out = []
    for t in trials:
        m = t.meta
        if m.get("status", "done") != "done":
            continue
        d = m.get("decision", {}) or {}
        rec = m.get("recovery", {}) or {}
        p = m.get("perturbation", {}) or {}
        kind = m.get("perturbation_kind") or ("shift" if p else "none")
        out.append(TrialRow(
            index=t.index, label=m.get("label"), group=m.get("mode", "open-loop"),
            decision=int(d.get("value", -1)), decision_t_s=d.get("t_s"),
            recovered=bool(rec.get("fired", False)),
            r_m=float(p.get("r_m", 0.0)), theta_rad=float(p.get("theta_rad", 0.0)),
            object=str(m.get("object", "")), adapted=bool(m.get("adapted", True)),
            kind=str(kind), session=session,
            decision_rule=recorded_rule(m),
            seed=int(m["seed"]) if isinstance(m.get("seed"), int) else None,
        ))
    return out


def _code_order(codes) -> list[str]:
    return sorted(codes, key=lambda c: (c == "unlabelled", not c.startswith("S"), c))


def outcome_counts(rows: list[TrialRow]) -> dict[str, int]:
    """Trials per outcome code (unlabelled ones as 'unlabelled')."""
    c: dict[str, int] = {}
    for r in rows:
        k = r.label or "unlabelled"
        c[k] = c.get(k, 0) + 1
    return {k: c[k] for k in _code_order(c)}


def outcome_by_perturbation_kind(rows: list[TrialRow]) -> dict[str, dict[str, int]]:
    """Outcome counts per perturbation kind (none, shift, noise, kpnoise)."""
    out: dict[str, dict[str, int]] = {}
    for kind in sorted({r.kind for r in rows}, key=lambda k: (k != "none", k)):
        out[kind] = outcome_counts([r for r in rows if r.kind == kind])
    return out


def _labels(rows) -> list[str]:
    labs = sorted({r.label or "unlabelled" for r in rows},
                  key=lambda c: (not c.startswith("S"), c))
    return labs


def outcome_by_prediction(rows: list[TrialRow]) -> dict:
    """{group: {prediction name: {label: count}}} (paper, Table 5)."""
    table: dict = {}
    for r in rows:
        a = table.setdefault(r.group, {})
        p = a.setdefault(PRED_NAMES.get(r.decision, "undecided"), {})
        lab = r.label or "unlabelled"
        p[lab] = p.get(lab, 0) + 1
    return table


def _two_by_two(a: dict, b: dict) -> dict:
    """χ² (2×2, no continuity correction) of group ``b`` against group ``a`` and the one-sided p
    for "b better than a" (the paper's single-ended test)."""
    from scipy.stats import chi2_contingency

    table = np.array([[a["successes"], a["failures"]], [b["successes"], b["failures"]]])
    out: dict = {}
    if (table.sum(axis=0) > 0).all() and a["n"] and b["n"]:
        chi2, p, _, _ = chi2_contingency(table, correction=False)
        better = b["success_rate"] > a["success_rate"]
        out = {"chi2": float(chi2), "p_two_sided": float(p),
               "p_one_sided": float(p / 2 if better else 1 - p / 2)}
    else:
        out = {"chi2": None, "p_two_sided": None, "p_one_sided": None}
    out["relative_improvement"] = ((b["success_rate"] - a["success_rate"]) / a["success_rate"]
                                   if a["success_rate"] else None)
    return out


def success_rates(rows: list[TrialRow]) -> dict:
    """Success rate per group with counts; intervention against baseline (χ², one-sided p,
    relative improvement, and a per-mode χ²), and where a blind control group ran (the recovery
    at a fixed time, no prediction), the blind group against baseline and the gated
    intervention against the blind group (``blind_vs_baseline``, ``gated_vs_blind``)."""
    from scipy.stats import chi2_contingency

    out: dict = {"groups": {}}
    for group in sorted({r.group for r in rows}):
        rs = [r for r in rows if r.group == group and r.label]
        s = sum(is_success(r.label) for r in rs)
        out["groups"][group] = {"n": len(rs), "successes": s, "failures": len(rs) - s,
                            "success_rate": s / len(rs) if rs else None}
    b, i = out["groups"].get("baseline"), out["groups"].get("intervention")
    blind = out["groups"].get("blind")
    if b and i and b["n"] and i["n"]:
        out.update(_two_by_two(b, i))
        # Per-mode χ² over all labels (is the change confined to the targeted mode?)
        labs = _labels([r for r in rows if r.group in ("baseline", "intervention") and r.label])
        mt = np.array([[sum(1 for r in rows if r.group == group and r.label == lab)
                        for lab in labs]
                       for group in ("baseline", "intervention")])
        keep = mt.sum(axis=0) > 0
        mt = mt[:, keep]
        if mt.shape[1] >= 2:
            chi2m, pm, dof, _ = chi2_contingency(mt, correction=False)
            out["modes_chi2"] = {"labels": [lab for lab, k in zip(labs, keep) if k],
                                 "chi2": float(chi2m), "dof": int(dof), "p": float(pm)}
        # Each mode on its own (that mode against all others, baseline against intervention):
        # did the targeted mode change, and did the others not?
        per = {}
        for lab, col in zip([lab for lab, k in zip(labs, keep) if k], mt.T):
            t2 = np.array([[col[0], b["n"] - col[0]], [col[1], i["n"] - col[1]]])
            if (t2.sum(axis=0) > 0).all():
                c2, p2, _, _ = chi2_contingency(t2, correction=False)
                per[lab] = {"baseline": int(col[0]), "intervention": int(col[1]),
                            "chi2": float(c2), "p_two_sided": float(p2)}
        out["per_mode"] = per
        # The paper's test of "the other modes": every failure but the recovery's target
        # grouped ("The remaining failure modes are grouped and do not change significantly").
        others = [lab for lab in per if not lab.startswith("S") and lab != TARGETED_MODE]
        if others:
            nb = sum(per[lab]["baseline"] for lab in others)
            ni = sum(per[lab]["intervention"] for lab in others)
            t2 = np.array([[nb, b["n"] - nb], [ni, i["n"] - ni]])
            if (t2.sum(axis=0) > 0).all():
                c2, p2, _, _ = chi2_contingency(t2, correction=False)
                out["others_grouped"] = {"labels": others, "baseline": int(nb),
                                         "intervention": int(ni), "chi2": float(c2),
                                         "p_two_sided": float(p2)}
    if blind and blind["n"]:
        if b and b["n"]:
            out["blind_vs_baseline"] = _two_by_two(b, blind)
        if i and i["n"]:
            out["gated_vs_blind"] = _two_by_two(blind, i)
    return out


def group_outcomes(rows: list[TrialRow]) -> dict:
    """{n, successes, success_rate, counts {label: n}} of the labelled rows."""
    rs = [r for r in rows if r.label]
    counts: dict = {}
    for r in rs:
        counts[r.label] = counts.get(r.label, 0) + 1
    s = sum(is_success(r.label) for r in rs)
    return {"n": len(rs), "successes": s, "failures": len(rs) - s,
            "success_rate": s / len(rs) if rs else None,
            "counts": dict(sorted(counts.items(), key=lambda kv: (not kv[0].startswith("S"),
                                                                  kv[0])))}


def by_object_and_adaptation(rows: list[TrialRow]) -> dict:
    """Outcomes per (object, adapted or as taught) group, keyed "OBJECT adapted" / "OBJECT as
    taught" (the --no-adapt control beside the adapted template)."""
    out: dict = {}
    for key in sorted({(r.object, r.adapted) for r in rows}):
        name = f"{key[0] or 'object?'} {'adapted' if key[1] else 'as taught'}"
        out[name] = group_outcomes([r for r in rows if (r.object, r.adapted) == key])
    return out


#: The experiment groups in which no recovery ever acts (``experiment.trial_specs``).
UNSHIFTED_GROUPS = ("open-loop", "baseline")


def outcome_by_perturbation(rows: list[TrialRow], n_sectors: int = 8,
                            r_edges_m=(0.0, 0.00167, 0.00333, 0.0051)) -> dict:
    """Success rate by perturbation direction sector (θ) and size ring (r) — the polar map.
    Sector k covers θ in [−π + k·2π/n, −π + (k+1)·2π/n)."""
    sectors = [{"from_deg": -180 + k * 360 / n_sectors, "to_deg": -180 + (k + 1) * 360 / n_sectors,
                "n": 0, "successes": 0, "labels": {}} for k in range(n_sectors)]
    rings = [{"from_mm": r_edges_m[k] * 1000, "to_mm": r_edges_m[k + 1] * 1000, "n": 0,
              "successes": 0} for k in range(len(r_edges_m) - 1)]
    grid = [[[0, 0] for _ in range(n_sectors)] for _ in rings]
    for r in rows:
        if not r.label or r.kind in ("noise", "kpnoise"):
            continue  # noise has no single direction: counted by kind, not on the map
        k = int((r.theta_rad + math.pi) / (2 * math.pi) * n_sectors) % n_sectors
        j = min(int(np.searchsorted(r_edges_m, r.r_m, side="right") - 1), len(rings) - 1)
        ok = is_success(r.label)
        sectors[k]["n"] += 1
        sectors[k]["successes"] += ok
        sectors[k]["labels"][r.label] = sectors[k]["labels"].get(r.label, 0) + 1
        rings[j]["n"] += 1
        rings[j]["successes"] += ok
        grid[j][k][0] += 1
        grid[j][k][1] += ok
    for s in sectors + rings:
        s["success_rate"] = s["successes"] / s["n"] if s["n"] else None
    return {"sectors": sectors, "rings": rings, "grid_n_successes": grid}


def outcome_by_perturbation_unshifted(rows: list[TrialRow]) -> dict | None:
    """The polar map of the trials where no recovery acted (open loop, baseline), when the rows
    also hold trials where one did (intervention, blind); None otherwise. The whole session's
    map mixes the shifted trials in, and the direction a grasp fails in is an open-loop
    property (paper, Figure 6C)."""
    if not any(r.group not in UNSHIFTED_GROUPS for r in rows):
        return None
    return outcome_by_perturbation([r for r in rows if r.group in UNSHIFTED_GROUPS])


def _gating_warnings(session, trials) -> list[str]:
    """One line per batch of ``trials`` that a model gated although its card lists training
    plans and the batch's ``plan_sha1`` is not among them (``predict.card``): its prediction
    table then measures a model on a template, demonstration or object it never learnt from.
    Nothing for open-loop batches, records without a fingerprint, or a model file that has
    moved (no card to read)."""
    from teachtool.batches import records_of
    from teachtool.predict.card import untrained_plan_warning

    out = []
    for bid, rec in sorted(records_of(session, trials).items()):
        if rec is None:  # a missing or unreadable record: nothing to say here
            continue
        opts = rec.get("options")
        model = opts.get("predict") if isinstance(opts, dict) else None
        sha = rec.get("plan_sha1")
        if isinstance(model, str) and model and isinstance(sha, str):
            w = untrained_plan_warning(model, sha)
            if w:
                out.append(f"batch {bid}: {w}")
    return out


def build_report(session) -> dict:
    """The whole report for a session (or a list of sessions, reported together: real and twin
    trials side by side), as a JSON-able dict. ``skipped`` says which trials were left out and
    why (unreadable, aborted, still running, marked done but cut short:
    ``trial_status.trial_problem``), so nothing is dropped silently."""
    from teachtool.trial_status import trial_problem

    sessions = list(session) if isinstance(session, (list, tuple)) else [session]
    rows: list[TrialRow] = []
    skipped: list[str] = []
    warnings: list[str] = []
    many = len(sessions) > 1
    for s in sessions:
        trials = s.trials()
        usable = []
        pre = f"{s.name}: " if many else ""
        skipped += [pre + str(w) for w in s.warnings if "skipped" in str(w)]
        for t in trials:
            why = trial_problem(t.meta, len(t.recording))
            if why:
                skipped.append(f"{pre}trial {t.index} skipped: {why}")
            else:
                usable.append(t)
        rows += rows_from_trials(usable, s.name)
        warnings += [pre + w for w in _gating_warnings(s, usable)]
    names = [s.name for s in sessions]
    return {
        "session": "+".join(names),
        "warnings": warnings,
        "sessions": {s.name: {"rig": s.meta.get("rig"), "trials": sum(r.session == s.name
                                                                      for r in rows)}
                     for s in sessions},
        "outcome_counts": outcome_counts(rows),
        "outcome_by_perturbation_kind": outcome_by_perturbation_kind(rows),
        "skipped": skipped,
        "trials": len(rows),
        "labelled": sum(1 for r in rows if r.label),
        "outcome_by_prediction": outcome_by_prediction(rows),
        "success_rates": success_rates(rows),
        "prediction_accuracy": prediction_accuracy(rows),
        "decision_times": decision_times(rows),
        "decision_rules": decision_rules(rows),
        "recovery_by_decision_time": recovery_by_decision_time(rows),
        "earliest_failure_decisions": earliest_failure_decisions(rows),
        "failure_decisions_by_window": failure_decisions_by_window(rows),
        "outcome_by_perturbation": outcome_by_perturbation(rows),
        "outcome_by_perturbation_unshifted": outcome_by_perturbation_unshifted(rows),
        "by_object_and_adaptation": by_object_and_adaptation(rows),
    }


# --------------------------------------------------------------------------- text rendering


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def render_text(rep: dict) -> str:
    """The report as plain-text tables for the terminal."""
    lines = [f"Session {rep['session']}: {rep['trials']} trials, {rep['labelled']} labelled"]
    sk = rep.get("skipped") or []
    if sk:
        lines.append(f"  {len(sk)} left out: " + "; ".join(sk[:5])
                     + (f"; and {len(sk) - 5} more (see --json)" if len(sk) > 5 else ""))
    for w in rep.get("warnings") or []:
        lines.append(f"  warning: {w}")
    oc = rep.get("outcome_counts") or {}
    if oc:
        lines.append("Outcomes by code: " + ", ".join(f"{k} {v}" for k, v in oc.items()))
    sess = rep.get("sessions") or {}
    if len(sess) > 1:
        lines.append("Sessions: " + ", ".join(f"{k} ({v['rig']}, {v['trials']} trials)"
                                              for k, v in sess.items()))
    kinds = rep.get("outcome_by_perturbation_kind") or {}
    if kinds and set(kinds) != {"shift"}:
        codes = _code_order({c for v in kinds.values() for c in v})
        w = {c: max(7, len(c) + 1) for c in codes}
        lines.append(f"  {'by perturbation kind':<25}" + "".join(f"{c:>{w[c]}}" for c in codes)
                     + f"{'total':>7}")
        for kind, c in kinds.items():
            lines.append(f"  {kind:<25}" + "".join(f"{c.get(x, 0):>{w[x]}}" for x in codes)
                         + f"{sum(c.values()):>7}")
    lines.append("")
    obp = rep["outcome_by_prediction"]
    labs = sorted({lab for a in obp.values() for p in a.values() for lab in p},
                  key=lambda c: (not c.startswith("S"), c))
    if obp:
        lines.append("Real outcome × prediction (paper, Table 5)")
        head = f"  {'group':<13}{'prediction':<20}" + "".join(f"{lab:>7}" for lab in labs) + \
            f"{'total':>7}"
        lines.append(head)
        for group, preds in obp.items():
            for pname in ("success predicted", "failure predicted", "undecided"):
                if pname not in preds:
                    continue
                c = preds[pname]
                lines.append(f"  {group:<13}{pname:<20}" + "".join(f"{c.get(lab, 0):>7}"
                                                                  for lab in labs)
                             + f"{sum(c.values()):>7}")
        lines.append("")
    sr = rep["success_rates"]
    lines.append("Success rate by group")
    for group, a in sr["groups"].items():
        lines.append(f"  {group:<13}{a['successes']:>4} / {a['n']:<4} {_pct(a['success_rate']):>8}")
    if "chi2" in sr:
        imp = sr.get("relative_improvement")
        lines.append(f"  relative improvement: {'—' if imp is None else f'{100 * imp:+.0f} %'}")
        if sr["chi2"] is not None:
            lines.append(f"  χ² = {sr['chi2']:.2f}, p (one-sided) = {sr['p_one_sided']:.2g}, "
                         f"p (two-sided) = {sr['p_two_sided']:.2g}")
        if "modes_chi2" in sr:
            m = sr["modes_chi2"]
            lines.append(f"  outcome modes {'/'.join(m['labels'])}: χ² = {m['chi2']:.2f} "
                         f"(dof {m['dof']}), p = {m['p']:.2g}")
    if sr.get("per_mode"):
        lines.append("  each mode, baseline → intervention: " + ", ".join(
            f"{lab} {m['baseline']}→{m['intervention']} (p {m['p_two_sided']:.2g})"
            for lab, m in sr["per_mode"].items()))
    if sr.get("others_grouped"):
        g = sr["others_grouped"]
        lines.append(f"  the failures other than {TARGETED_MODE}, grouped (as the paper tests "
                     f"them): {'+'.join(g['labels'])} {g['baseline']}→{g['intervention']} "
                     f"(p {g['p_two_sided']:.2g})")
    for key, name in (("blind_vs_baseline", "blind control against baseline"),
                      ("gated_vs_blind", "gated intervention against blind control")):
        c = sr.get(key)
        if c is None:
            continue
        imp = c.get("relative_improvement")
        txt = (f"χ² = {c['chi2']:.2f}, p (one-sided) = {c['p_one_sided']:.2g}"
               if c["chi2"] is not None else "χ² undefined")
        lines.append(f"  {name}: {'—' if imp is None else f'{100 * imp:+.0f} %'}, {txt}")
    lines.append("")
    groups = rep.get("by_object_and_adaptation") or {}
    if len(groups) > 1:
        lines.append("Success by object and adaptation (--no-adapt: as taught)")
        for k, g in groups.items():
            lines.append(f"  {k:<34}{g['successes']:>4} / {g['n']:<4} {_pct(g['success_rate']):>8}"
                         "   " + ", ".join(f"{lab} {n}" for lab, n in g["counts"].items()))
        lines.append("")
    pa = rep["prediction_accuracy"]
    if any(v["decided"] for v in pa.values()):
        lines.append("Prediction true-positive rates (decided trials)")
        for group, a in pa.items():
            lines.append(f"  {group:<13}success {_pct(a['success_tpr']):>8}   failure "
                         f"{_pct(a['failure_tpr']):>8}   decided {a['decided']}, undecided "
                         f"{a['undecided']}")
        lines.append("")
    dt = rep["decision_times"]
    if dt["counts"]:
        lines.append("Decision times (paper, Figure 7C), counts per bin")
        edges = dt["bins_s"]
        lines.append("  " + " " * 48 + "".join(f"{e:>5.1f}" for e in edges[:-1]))
        for key, h in dt["counts"].items():
            lines.append(f"  {key:<48}" + "".join(f"{v:>5}" if v else "    ." for v in h))
        lines.append("")
    mf = dt.get("failure_decision_time") or {}
    rules = rep.get("decision_rules") or {}
    if rules:
        lines.append("Decision rule: " + ", ".join(
            f"{k} ({v} trials)" for k, v in sorted(rules.items()))
            + ("  — mixed: the decision times are not comparable" if len(rules) > 1
               else "  — one decision per trial, at the warm-up's end: the failure decision "
                    "times below are that sample's" if "threshold" in rules else ""))
    if mf:
        lines.append("Failure decisions, mean (median) time: " + ", ".join(
            f"{group} {m['mean_s']:.2f} s ({m['median_s']:.2f} s, n {m['n']})"
            for group, m in mf.items()))
    ef = rep.get("earliest_failure_decisions")
    if ef:
        lines.append(earliest_failure_text(ef))
    if mf or ef:
        lines.append("")
    rec = rep["recovery_by_decision_time"]
    if rec:
        lines += recovery_by_decision_time_lines(rec) + [""]
    fw = rep.get("failure_decisions_by_window")
    if fw:
        lines += failure_window_lines(fw) + [""]
    pol = rep["outcome_by_perturbation"]
    if any(s["n"] for s in pol["sectors"]):
        quiet = rep.get("outcome_by_perturbation_unshifted")
        lines.append("Success rate by perturbation direction θ" + (", every group together"
                                                                 if quiet else "")
                     + " (rows: r ring, mm)")
        lines.append("  " + " " * 14 + "".join(f"{s['from_deg']:>+7.0f}°" for s in pol["sectors"]))
        for ring, row in zip(pol["rings"], pol["grid_n_successes"]):
            cells = "".join(f"{(100 * s / n):>7.0f}%" if n else "       ." for n, s in row)
            lines.append(f"  {ring['from_mm']:4.1f}-{ring['to_mm']:3.1f} mm  " + cells)
        cells = "".join(f"{_pct(s['success_rate']):>8}" for s in pol["sectors"])
        lines.append(f"  {'all':<14}" + cells)
        if quiet and any(s["n"] for s in quiet["sectors"]):
            cells = "".join(f"{_pct(s['success_rate']):>8}" for s in quiet["sectors"])
            n = sum(s["n"] for s in quiet["sectors"])
            lines.append(f"  {'unshifted':<14}" + cells
                         + f"   (baseline and open-loop trials, no recovery acted; n {n})")
        lines.append("Outcomes by perturbation direction θ (counts by code)")
        for sct in pol["sectors"]:
            if sct["n"]:
                lines.append(f"  {sct['from_deg']:+5.0f}° to {sct['to_deg']:+5.0f}°: " + ", ".join(
                    f"{k} {v}" for k, v in ((k, sct["labels"][k])
                                            for k in _code_order(sct["labels"]))))
    return "\n".join(lines)


def _save_png(fig, path: str) -> None:
    """Write a figure by write-then-rename (a full disk leaves the old file, or none, and no
    temp file) and close it whatever happens."""
    import matplotlib.pyplot as plt

    from teachtool.files import atomic_file

    try:
        with atomic_file(path, "wb") as f:
            fig.savefig(f, dpi=120, format="png")
    finally:
        plt.close(fig)


def write_plots(rep: dict, out_dir) -> list[str]:
    """PNG figures of the report into ``out_dir``; returns the paths written."""
    import os

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teachtool.files import check_writable

    check_writable(out_dir, "plot folder")
    paths = []
    sr = rep["success_rates"]["groups"]
    if sr:
        fig, ax = plt.subplots(figsize=(4, 3))
        groups = list(sr)
        ax.bar(groups, [100 * (sr[a]["success_rate"] or 0) for a in groups], color="#4a90d9")
        ax.set_ylabel("success rate (%)")
        ax.set_title("Success by group")
        p = os.path.join(out_dir, "success_rates.png")
        fig.tight_layout()
        _save_png(fig, p)
        paths.append(p)
    dt = rep["decision_times"]
    if dt["counts"]:
        fig, ax = plt.subplots(figsize=(7, 4))
        edges = np.array(dt["bins_s"])
        centers = (edges[:-1] + edges[1:]) / 2
        bottom = np.zeros(len(centers))
        for key, h in dt["counts"].items():
            ax.bar(centers, h, width=(edges[1] - edges[0]) * 0.9, bottom=bottom, label=key)
            bottom += np.array(h)
        ax.set_xlabel("decision time (s)")
        ax.set_ylabel("trials")
        ax.legend(fontsize=6)
        p = os.path.join(out_dir, "decision_times.png")
        fig.tight_layout()
        _save_png(fig, p)
        paths.append(p)
    pol = rep["outcome_by_perturbation"]
    if any(s["n"] for s in pol["sectors"]):
        fig = plt.figure(figsize=(4, 4))
        ax = fig.add_subplot(projection="polar")
        secs = pol["sectors"]
        width = 2 * math.pi / len(secs)
        theta = [math.radians(s["from_deg"]) + width / 2 for s in secs]
        ax.bar(theta, [100 * (s["success_rate"] or 0) for s in secs], width=width * 0.9,
               color="#5cb85c", label="every group")
        quiet = rep.get("outcome_by_perturbation_unshifted")
        if quiet and any(s["n"] for s in quiet["sectors"]):
            ax.bar(theta, [100 * (s["success_rate"] or 0) for s in quiet["sectors"]],
                   width=width * 0.6, fill=False, edgecolor="#333333", linewidth=1.2,
                   label="unshifted (no recovery acted)")
            ax.legend(loc="upper center", fontsize=7, bbox_to_anchor=(0.5, -0.1), ncol=2)
        ax.set_title("success rate (%) by perturbation direction")
        p = os.path.join(out_dir, "outcome_by_direction.png")
        fig.tight_layout()
        _save_png(fig, p)
        paths.append(p)
    return paths
