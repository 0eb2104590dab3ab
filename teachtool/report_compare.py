"""Two groups or sessions of trials side by side, for ``teachtool report A --compare B``: each
one's outcomes, A against B (χ², relative change, ratio), and where the trials share draws (the
same batch seed), the exact McNemar test of the pairs and the same pairs split by A's first
decision (where a gated batch's lead over a blind one comes from).

Works on report rows (``teachtool.report.TrialRow``). Core module: numpy and scipy only.
"""

from __future__ import annotations

from teachtool.report import (
    TrialRow, _pct, _two_by_two, by_object_and_adaptation, group_outcomes, rows_from_trials,
)
from teachtool.types import is_success


def mcnemar_one_sided(a_only: int, b_only: int) -> float | None:
    """Exact one-sided McNemar p for "A better than B" from the discordant pairs (A succeeded
    and B did not: ``a_only``; the reverse: ``b_only``): P(X ≥ a_only), X ~ B(a_only + b_only,
    1/2). None without discordant pairs."""
    from scipy.stats import binomtest

    n = a_only + b_only
    return float(binomtest(a_only, n, 0.5, alternative="greater").pvalue) if n else None


def paired_by_draw(a: list[TrialRow], b: list[TrialRow]) -> dict | None:
    """The labelled trials of A and B with the same draw seed, paired (each seed once in each
    group; a seed repeated within a group is left out): how many pairs, in how many only A's
    trial succeeded and in how many only B's, and the exact one-sided McNemar p for "A better".
    Pairing takes the draws' own luck out of the comparison, so a real difference shows with
    fewer trials than the χ² of the two rates needs. None when no trial pairs up (other seeds,
    or trials without one)."""
    sa, sb = _draws(a), _draws(b)
    both = sorted(set(sa) & set(sb))
    if not both:
        return None
    a_only = sum(1 for k in both if is_success(sa[k].label) and not is_success(sb[k].label))
    b_only = sum(1 for k in both if is_success(sb[k].label) and not is_success(sa[k].label))
    return {"pairs": len(both), "a_only": a_only, "b_only": b_only,
            "p_one_sided": mcnemar_one_sided(a_only, b_only)}


def _draws(rows: list[TrialRow]) -> dict[int, TrialRow]:
    """Labelled rows by draw seed, a seed repeated within the rows left out (as
    ``paired_by_draw``)."""
    seen: dict[int, list[TrialRow]] = {}
    for r in rows:
        if r.seed is not None and r.label:
            seen.setdefault(r.seed, []).append(r)
    return {k: v[0] for k, v in seen.items() if len(v) == 1}


def paired_by_decision(a: list[TrialRow], b: list[TrialRow]) -> list[dict] | None:
    """The draws that A and B share, split by A's first decision: where a gated group's lead
    over another (a blind shift, the open loop) comes from. Categories, in this order, each only
    where it has draws: a failure decided at A's earliest decision time (the end of the
    warm-up: 7.0 s with the default 70 samples), shifted or not (recovery fired or not); a
    failure decided later, shifted or not; a success decision; no decision. For each: the
    pairs, the successes of A and of B, and how many succeeded only in A and only in B, with
    the exact one-sided McNemar p for "A better". None when A made no decisions (no model) or
    no draw pairs up."""
    sa, sb = _draws(a), _draws(b)
    both = sorted(set(sa) & set(sb))
    if not both or all(sa[k].decision == -1 for k in both):
        return None
    times = [sa[k].decision_t_s for k in both
             if sa[k].decision != -1 and sa[k].decision_t_s is not None]
    t0 = min(times) if times else None

    def category(r: TrialRow) -> tuple[int, str]:
        if r.decision == 1:
            early = t0 is not None and r.decision_t_s is not None and r.decision_t_s <= t0 + 1e-6
            when = f"at {t0:.1f} s" if early else "later"
            how = "shifted" if r.recovered else "not shifted"
            return (0 if early else 2) + (0 if r.recovered else 1), f"failure {when}, {how}"
        if r.decision == 0:
            return 4, "success"
        return 5, "no decision"

    cats: dict[tuple[int, str], list[int]] = {}
    for k in both:
        cats.setdefault(category(sa[k]), []).append(k)
    out = []
    for (_, name), ks in sorted(cats.items()):
        a_ok = [is_success(sa[k].label) for k in ks]
        b_ok = [is_success(sb[k].label) for k in ks]
        a_only = sum(x and not y for x, y in zip(a_ok, b_ok))
        b_only = sum(y and not x for x, y in zip(a_ok, b_ok))
        out.append({"decision": name, "pairs": len(ks), "a_successes": sum(a_ok),
                    "b_successes": sum(b_ok), "a_only": a_only, "b_only": b_only,
                    "p_one_sided": mcnemar_one_sided(a_only, b_only)})
    return out


def compare_groups(a: list[TrialRow], b: list[TrialRow], name_a: str = "A",
                   name_b: str = "B") -> dict:
    """Two groups of trials side by side: outcome counts and success rate of each, and A against
    B (``a_vs_b``, as ``report A --compare B`` reads): the χ² (2×2) with its one-sided p for "A
    better than B", the relative change (A − B) / B and the ratio A / B of the success rates,
    and where trials share draws (the same batch seed), the paired test (``paired``,
    ``paired_by_draw``) and, where A made decisions, the same pairs by A's first decision
    (``paired_by_decision``)."""
    ga, gb = group_outcomes(a), group_outcomes(b)
    c = _two_by_two(gb, ga)  # _two_by_two(x, y) tests y against x
    c["success_ratio"] = (ga["success_rate"] / gb["success_rate"]
                          if ga["success_rate"] is not None and gb["success_rate"] else None)
    c["paired"] = paired_by_draw(a, b)
    c["paired_by_decision"] = paired_by_decision(a, b) if c["paired"] else None
    return {"names": [name_a, name_b], "groups": {name_a: ga, name_b: gb}, "a_vs_b": c}


def build_comparison(session_a, session_b) -> dict:
    """Two sessions side by side (e.g. adapted and ``--no-adapt`` batches on copies of one
    session): each one's outcomes and object/adaptation groups, and A against B."""
    from teachtool.trial_status import trial_problem

    def usable(s):  # as build_report: no aborted, running or cut-short trial is compared
        return rows_from_trials([t for t in s.trials()
                                 if not trial_problem(t.meta, len(t.recording))], s.name)

    rows_a, rows_b = usable(session_a), usable(session_b)
    name_a, name_b = session_a.name, session_b.name
    if name_a == name_b:  # two folders of the same name: tell them apart by their paths
        name_a, name_b = str(session_a.path), str(session_b.path)
    out = compare_groups(rows_a, rows_b, name_a, name_b)
    out["by_object_and_adaptation"] = {name_a: by_object_and_adaptation(rows_a),
                                       name_b: by_object_and_adaptation(rows_b)}
    return out


def render_comparison(cmp: dict) -> str:
    """A comparison (``compare_groups`` / ``build_comparison``) as a side-by-side text table."""
    na, nb = cmp["names"]
    ga, gb = cmp["groups"][na], cmp["groups"][nb]
    labs = sorted(set(ga["counts"]) | set(gb["counts"]), key=lambda c: (not c.startswith("S"), c))
    w = max(len(na), len(nb), 8) + 2
    lines = [f"  {'':<{w}}{'n':>5}" + "".join(f"{lab:>7}" for lab in labs) + f"{'success':>10}"]
    for name, g in ((na, ga), (nb, gb)):
        lines.append(f"  {name:<{w}}{g['n']:>5}" + "".join(f"{g['counts'].get(lab, 0):>7}"
                                                          for lab in labs)
                     + f"{_pct(g['success_rate']):>10}")
    c = cmp["a_vs_b"]
    imp, ratio = c.get("relative_improvement"), c.get("success_ratio")
    txt = (f"χ² = {c['chi2']:.2f}, p (one-sided, {na} better) = {c['p_one_sided']:.2g}"
           if c["chi2"] is not None else "χ² undefined")
    lines.append(f"  {na} against {nb}: "
                 f"{'—' if imp is None else f'{100 * imp:+.0f} %'} relative "
                 f"({na} / {nb} = {'—' if ratio is None else f'{ratio:.2f}'}), {txt}")
    pr = c.get("paired")
    if pr:
        pp = pr["p_one_sided"]
        lines.append(f"  paired by draw ({pr['pairs']} trials with the same seed in both): "
                     f"{na} alone succeeded in {pr['a_only']}, {nb} alone in {pr['b_only']}")
        lines.append(f"    exact McNemar p (one-sided, {na} better) = {pp:.2g}" if pp is not None
                     else "    no pair differs")
    cats = c.get("paired_by_decision")
    if cats:
        wd = max(len(x["decision"]) for x in cats) + 2
        lines.append(f"  the same draws by {na}'s first decision: pairs, S1 {na} / {nb}, "
                     f"only {na} / only {nb}, exact McNemar p (one-sided, {na} better)")
        for x in cats:
            pp = x["p_one_sided"]
            lines.append(f"    {x['decision']:<{wd}}{x['pairs']:>5}{x['a_successes']:>7} /"
                         f"{x['b_successes']:>5}{x['a_only']:>7} /{x['b_only']:>5}"
                         + (f"   p = {pp:.2g}" if pp is not None else ""))
    for name, groups in (cmp.get("by_object_and_adaptation") or {}).items():
        if len(groups) > 1:
            lines.append(f"  {name} by object: " + "; ".join(
                f"{k} {g['successes']}/{g['n']} ({_pct(g['success_rate'])})"
                for k, g in groups.items()))
    return "\n".join(lines)
