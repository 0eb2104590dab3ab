"""The replay loop, the recovery profile, per-trial seeding and the report's statistics, on a
small kinematic fake rig (no physics) so they are tested apart from the twin."""

from __future__ import annotations

import math
import re
import threading

import numpy as np
import pytest

from teachtool.errors import UserError
from teachtool.experiment import BatchSummary, trial_specs
from teachtool.live import LiveHook
from teachtool.recovery import RecoveryConfig, recovery_profile
from teachtool.replay import ReplayPlan, StopRequested, run_trial
from teachtool.report import (TrialRow, failure_window_lines, outcome_by_perturbation,
                              outcome_by_perturbation_unshifted,
                              outcome_by_prediction, recovery_by_decision_time, render_text,
                              success_rates)

from fakes import make_tick_rig


def plan(n=30):
    t = np.arange(n) * 0.1
    poses = np.zeros((n, 6))
    poses[:, 2] = np.linspace(0.3, 0.2, n)
    return ReplayPlan(times_s=t, poses=poses, keypoint_samples=np.array([0, 10, 20, n - 1]),
                      release_sample=20)


def test_run_trial_records_every_sample_and_counts_missing_frames():
    rig = make_tick_rig(skip_ticks={5})  # tick 0 is the approach (sample 0); sample 5 gets no frame
    data = run_trial(rig, plan(), seed=1)
    assert data.completed and len(data.samples) == 30
    assert data.missing_frames == 1
    missing = [i for i, s in enumerate(data.samples) if np.isnan(s.skin).all()]
    assert missing == [5]
    # never a silent repeat: the neighbours carry distinct frames
    assert data.samples[4].skin[0] != data.samples[6].skin[0]
    np.testing.assert_allclose(data.samples[-1].pose[2], 0.2)


class ConstPredictor:
    def __init__(self, z):
        self.z = z

    def reset(self):
        pass

    def step(self, skin):
        return self.z


class ImmediateFilter:
    """Decides the predictor's value from sample 3 on."""

    def reset(self):
        self.i = 0

    def step(self, z):
        self.i += 1
        return z, 0.0, (int(round(z)) if self.i > 3 else None)


def test_live_hook_shifts_only_in_intervention_and_ramps_out_before_release():
    cfg = RecoveryConfig(step_m=(-0.005, 0.001, 0.0), steps=4, ramp_out_s=0.5)
    for intervene in (False, True):
        rig = make_tick_rig()
        hook = LiveHook(ConstPredictor(1.0), ImmediateFilter(), cfg, intervene=intervene)
        # The original lab's shift (20.4 mm) is beyond the default 20 mm limit: allowed here
        # explicitly, as a rig config raising max_recovery_shift_m would.
        data = run_trial(rig, plan(), seed=1, hook=hook, max_shift_m=0.025)
        shifts = np.array([[e["shift_x"], e["shift_y"]] for e in data.extras])
        assert data.meta["decision"]["value"] == 1 and data.meta["decision"]["sample"] == 3
        if not intervene:
            assert np.all(shifts == 0) and not data.meta["recovery"]["fired"]
        else:
            assert data.meta["recovery"]["fired"]
            assert shifts[:4].tolist() == [[0, 0]] * 4  # applied from the sample after deciding
            np.testing.assert_allclose(shifts[4], [-0.005, 0.001])
            np.testing.assert_allclose(shifts[7], [-0.02, 0.004])  # full after 4 steps
            assert np.all(shifts[20:] == 0)  # gone at the release
            # the commanded pose carries the shift
            np.testing.assert_allclose(data.extras[7]["cmd_x"], -0.02)


class ScriptedPredictor:
    """Z from a list, one value per sample (the last repeated)."""

    def __init__(self, zs):
        self.zs = list(zs)

    def reset(self):
        self.i = 0

    def step(self, skin):
        z = self.zs[min(self.i, len(self.zs) - 1)]
        self.i += 1
        return z


@pytest.mark.parametrize("z_at_warmup,fires", [(0.6, True), (0.4, False)])
def test_threshold_rule_recovers_from_the_sample_after_the_warmup_or_never(z_at_warmup, fires):
    # The threshold rule decides once, at the warm-up's end (sample 5 here), on Z alone: Z = 0.6
    # (never within 0.2 of a class, so the band rules would wait) fires the recovery there;
    # 0.4 is a success decision, and a later Z of 1 changes nothing.
    from teachtool.predict.decision import DecisionFilter

    cfg = RecoveryConfig(step_m=(0.0025, 0.0, 0.0), steps=4, ramp_out_s=0.5)
    zs = [0.9] * 5 + [z_at_warmup] + [1.0] * 30
    hook = LiveHook(ScriptedPredictor(zs), DecisionFilter(rule="threshold", warmup_samples=5),
                    cfg, intervene=True)
    data = run_trial(make_tick_rig(), plan(), seed=1, hook=hook)
    shifts = np.array([e["shift_x"] for e in data.extras])
    assert data.meta["decision"] == {"value": int(fires), "sample": 5, "t_s": pytest.approx(0.5)}
    assert data.meta["recovery"]["fired"] is fires
    if fires:
        assert np.all(shifts[:6] == 0)
        np.testing.assert_allclose(shifts[9], 0.01)  # full +10 mm after 4 steps
    else:
        assert np.all(shifts == 0)


def test_stop_event_halts_the_trial():
    rig = make_tick_rig()
    ev = threading.Event()
    calls = []

    def on_tick(i, s, e):
        calls.append(i)
        if i == 7:
            ev.set()

    with pytest.raises(StopRequested):
        run_trial(rig, plan(), seed=1, stop_event=ev, on_tick=on_tick)
    assert calls[-1] == 7


def test_recovery_profile_shape_and_bounds():
    cfg = RecoveryConfig(step_m=(-0.005, 0.001, 0.0), steps=4, ramp_out_s=1.0)
    prof = recovery_profile(cfg, decided_sample=70, release_sample=150, n_samples=200,
                            rate_hz=10.0)
    assert np.all(prof[:71] == 0)
    np.testing.assert_allclose(prof[71, :2], [-0.005, 0.001])  # one step
    np.testing.assert_allclose(prof[74, :2], [-0.02, 0.004])  # 74 = 71 + 3: fourth step
    np.testing.assert_allclose(prof[100, :2], [-0.02, 0.004])
    assert np.all(prof[150:] == 0)
    assert 0 < abs(prof[145, 0]) < 0.02  # ramping out
    # decided too late: nothing
    assert not recovery_profile(cfg, 149, 150, 200, 10.0).any()
    with pytest.raises(UserError):
        RecoveryConfig(step_m=(-0.01, 0.0, 0.0), steps=4, max_shift_m=0.025).validate()


def test_trial_specs_are_reproducible_and_independent_of_batch_split():
    a = trial_specs(20, seed=3, perturb_radius_m=0.005, mode="alternate")
    b = trial_specs(20, seed=3, perturb_radius_m=0.005, mode="alternate")
    assert [(s.seed, s.perturbation.r_m, s.perturbation.theta_rad) for s in a] == \
        [(s.seed, s.perturbation.r_m, s.perturbation.theta_rad) for s in b]
    tail = trial_specs(10, seed=3, perturb_radius_m=0.005, mode="alternate", first_number=10)
    assert [s.seed for s in tail] == [s.seed for s in a[10:]]
    assert [s.group for s in a[:4]] == ["baseline", "intervention", "baseline", "intervention"]
    assert all(0 <= s.perturbation.r_m <= 0.005 for s in a)
    assert all(-math.pi <= s.perturbation.theta_rad <= math.pi for s in a)
    c = trial_specs(20, seed=4, perturb_radius_m=0.005, mode="alternate")
    assert [s.seed for s in c] != [s.seed for s in a]
    with pytest.raises(UserError):
        trial_specs(3, 0, 0.005, "sideways")


def _rows():
    rows = []
    # baseline: 10 trials, 2 successes; intervention: 10 trials, 7 successes
    for k in range(10):
        rows.append(TrialRow(k, "S1" if k < 2 else "F1", "baseline", 1 if k >= 2 else 0,
                             7.0 + 0.1 * k, False, 0.004, -3.0 + 0.6 * k))
    for k in range(10):
        rows.append(TrialRow(10 + k, "S1" if k < 7 else "F2", "intervention", 1, 7.0 + 0.2 * k,
                             True, 0.002, 0.5))
    return rows


def test_report_statistics_match_hand_counts():
    rows = _rows()
    sr = success_rates(rows)
    assert sr["groups"]["baseline"]["success_rate"] == pytest.approx(0.2)
    assert sr["groups"]["intervention"]["success_rate"] == pytest.approx(0.7)
    # 2x2 chi-square by hand: [[2, 8], [7, 3]], expected [[4.5, 5.5], [4.5, 5.5]]
    exp = np.array([[4.5, 5.5], [4.5, 5.5]])
    obs = np.array([[2, 8], [7, 3]])
    assert sr["chi2"] == pytest.approx(((obs - exp) ** 2 / exp).sum())
    assert sr["p_one_sided"] == pytest.approx(sr["p_two_sided"] / 2)
    assert sr["relative_improvement"] == pytest.approx(2.5)
    t5 = outcome_by_prediction(rows)
    assert t5["baseline"]["failure predicted"] == {"F1": 8}
    assert t5["baseline"]["success predicted"] == {"S1": 2}
    rec = recovery_by_decision_time(rows)
    assert rec[0] == {"by_t_s": 7.0, "decided": 1, "succeeded": 1, "rate": 1.0}
    assert rec[-1]["decided"] == 10 and rec[-1]["succeeded"] == 7
    pol = outcome_by_perturbation(rows)
    assert sum(s["n"] for s in pol["sectors"]) == 20
    assert sum(r["n"] for r in pol["rings"]) == 20
    text = render_text({"session": "x", "trials": 20, "labelled": 20,
                        "outcome_by_prediction": t5, "success_rates": sr,
                        "prediction_accuracy": {}, "decision_times": {"counts": {}},
                        "recovery_by_decision_time": rec, "outcome_by_perturbation": pol})
    assert "χ²" in text and "Table 5" in text
    # The experiment groups are "groups" (an "arm" here is the robot).
    assert "Success rate by group" in text and "  group        prediction" in text
    assert not re.search(r"\barms?\b", text)


def test_the_direction_map_of_the_unshifted_trials_leaves_out_the_recovered_ones():
    rows = _rows()  # baseline spread over θ, the intervention all at θ 0.5 rad
    quiet = outcome_by_perturbation_unshifted(rows)
    assert sum(s["n"] for s in quiet["sectors"]) == 10  # the baseline's 10 only
    assert sum(s["successes"] for s in quiet["sectors"]) == 2
    k = int((0.5 + np.pi) / (2 * np.pi) * 8)  # the sector where the shifted ones sit
    assert outcome_by_perturbation(rows)["sectors"][k]["n"] == quiet["sectors"][k]["n"] + 10
    base = {"session": "x", "trials": 20, "labelled": 20,
            "outcome_by_prediction": outcome_by_prediction(rows),
            "success_rates": success_rates(rows), "prediction_accuracy": {},
            "decision_times": {"counts": {}}, "recovery_by_decision_time": [],
            "outcome_by_perturbation": outcome_by_perturbation(rows)}
    text = render_text({**base, "outcome_by_perturbation_unshifted": quiet})
    assert "perturbation direction θ, every group together" in text
    line = next(x for x in text.splitlines() if x.strip().startswith("unshifted"))
    assert "(baseline and open-loop trials, no recovery acted; n 10)" in line
    # a session where nothing ever acted has one map, as before
    only = [r for r in rows if r.group == "baseline"]
    assert outcome_by_perturbation_unshifted(only) is None
    text = render_text({**base, "outcome_by_perturbation": outcome_by_perturbation(only),
                        "outcome_by_perturbation_unshifted": None})
    assert "every group together" not in text and "unshifted" not in text


def test_failure_decisions_before_and_after_the_papers_8_1_s_against_hand_counts():
    """Failure decisions split at 8.1 s (at 8.1 s counts as by it), per group; Fisher's exact
    one-sided p of intervention above baseline in each window, computed by hand from the
    hypergeometric law; success decisions, undecided and unlabelled trials left out."""
    from teachtool.report import failure_decisions_by_window

    def row(k, label, group, decision, t):
        return TrialRow(k, label, group, decision, t, group == "intervention", 0.003, 0.0)

    rows = [row(0, "S1", "baseline", 1, 7.5)] + [row(k, "F1", "baseline", 1, 7.5)
                                                 for k in (1, 2, 3)]
    rows += [row(4, "S1", "baseline", 1, 9.0), row(5, "F1", "baseline", 1, 9.0),
             row(6, "F3", "baseline", 1, 9.0)]
    rows += [row(10 + k, "S1", "intervention", 1, 7.5) for k in range(4)]
    rows += [row(14, "S1", "intervention", 1, 8.1)]
    rows += [row(15, "S1", "intervention", 1, 9.0), row(16, "F1", "intervention", 1, 9.0),
             row(17, "F3", "intervention", 1, 9.2)]
    rows += [row(20, "S1", "intervention", 0, 7.0), row(21, "F1", "intervention", -1, None),
             row(22, None, "intervention", 1, 7.5), row(23, "S1", "blind", 1, 7.2)]
    fw = failure_decisions_by_window(rows)
    assert fw["split_s"] == 8.1
    assert fw["groups"]["baseline"] == {"by": {"decided": 4, "succeeded": 1},
                                        "after": {"decided": 3, "succeeded": 1}}
    assert fw["groups"]["intervention"] == {"by": {"decided": 5, "succeeded": 5},
                                            "after": {"decided": 3, "succeeded": 1}}
    assert fw["groups"]["blind"]["by"] == {"decided": 1, "succeeded": 1}
    # by: [[5, 0], [1, 3]]: 9 trials, 6 successes, 5 drawn: P(X = 5) = C(6,5) / C(9,5)
    assert fw["p_one_sided"]["by"] == pytest.approx(6 / 126)
    # after: [[1, 2], [1, 2]]: P(X >= 1) = 1 - C(4,3) / C(6,3)
    assert fw["p_one_sided"]["after"] == pytest.approx(1 - 4 / 20)
    lines = failure_window_lines(fw)
    assert lines[1] == ("  by 8.1 s:     baseline 1/4 (25.0 %), blind 1/1 (100.0 %), "
                        "intervention 5/5 (100.0 %)")
    assert lines[2].strip() == "intervention above baseline: p = 0.048 (Fisher's exact, one-sided)"
    assert lines[3].startswith("  after 8.1 s:  baseline 1/3 (33.3 %), blind none decided,")
    assert lines[-1] == "  (the blind group was shifted at its fixed time, whatever was decided)"
    assert all(len(ln) < 100 for ln in lines)
    # no failure decision anywhere: nothing to report
    assert failure_decisions_by_window([row(0, "S1", "baseline", 0, 7.0)]) is None
    # no baseline decisions after 8.1 s: no test there
    only = [r for r in rows if not (r.group == "baseline" and r.decision_t_s == 9.0)]
    assert failure_decisions_by_window(only)["p_one_sided"]["after"] is None


def test_recovery_by_decision_time_shows_its_last_row_once():
    """The report thins the cumulative recovery rows to about 8; the last (every decision) is
    always shown, and only once, whatever the count (9 or 17 rows: the stride ends on it)."""
    for n in (3, 8, 9, 16, 17):
        rec = [{"by_t_s": 7.0 + 0.1 * k, "decided": k + 1, "succeeded": k, "rate": k / (k + 1)}
               for k in range(n)]
        text = render_text({"session": "x", "trials": n, "labelled": n,
                            "outcome_by_prediction": {}, "success_rates": {"groups": {}},
                            "prediction_accuracy": {}, "decision_times": {"counts": {}},
                            "recovery_by_decision_time": rec,
                            "outcome_by_perturbation": {"sectors": [], "rings": []}})
        lines = [ln for ln in text.splitlines() if ln.startswith("  decided by")]
        assert lines[-1].startswith(f"  decided by {7.0 + 0.1 * (n - 1):5.1f} s: {n - 1:>3} of"), n
        assert len(lines) == len(set(lines)) and len(lines) <= 10, n


def test_batch_summary_counts_by_group():
    s = BatchSummary("x", 4)
    for group, lab in (("baseline", "S1"), ("baseline", "F1"), ("intervention", "S1"),
                       ("intervention", "S1")):
        s.add(group, lab)
    j = s.to_json()
    assert j["success_rate"] == 0.75
    assert j["by_group"]["intervention"]["success_rate"] == 1.0


def test_report_groups_the_failures_other_than_the_recoverys_target():
    """Besides each mode on its own, the failures other than F1 (the recovery's target) are
    tested grouped, baseline against intervention, as the paper tests them; without another
    failure mode there is no grouped test."""
    from scipy.stats import chi2_contingency

    from teachtool.report import decision_times, earliest_failure_decisions

    labs_b = ["S1"] * 4 + ["F1"] * 10 + ["F2"] * 2 + ["F3"] * 3 + ["F4"] * 1
    labs_i = ["S1"] * 12 + ["F1"] * 2 + ["F2"] * 1 + ["F3"] * 5
    rows = [TrialRow(k, lab, "baseline", 1, 7.0, False, 0.0, 0.0) for k, lab in enumerate(labs_b)]
    rows += [TrialRow(100 + k, lab, "intervention", 1, 7.0, True, 0.0, 0.0)
             for k, lab in enumerate(labs_i)]
    g = success_rates(rows)["others_grouped"]
    assert g["labels"] == ["F2", "F3", "F4"]
    assert (g["baseline"], g["intervention"]) == (6, 6)
    want = chi2_contingency(np.array([[6, 14], [6, 14]]), correction=False)[1]
    assert g["p_two_sided"] == pytest.approx(want)
    text = render_text({"session": "s", "trials": 40, "labelled": 40,
                        "outcome_by_prediction": outcome_by_prediction(rows),
                        "success_rates": success_rates(rows), "prediction_accuracy": {},
                        "decision_times": decision_times(rows),
                        "earliest_failure_decisions": earliest_failure_decisions(rows, n=5),
                        "recovery_by_decision_time": [],
                        "outcome_by_perturbation": outcome_by_perturbation(rows)})
    assert "the failures other than F1, grouped (as the paper tests them): F2+F3+F4 6→6" in text
    only_f1 = [r for r in rows if r.label in ("S1", "F1")]
    assert "others_grouped" not in success_rates(only_f1)


def test_report_blind_group_and_earliest_failure_decisions():
    """A blind control group is compared with baseline and with the gated intervention; each
    outcome mode gets its own test; the earliest failure decisions are counted (paper: 34 of
    35)."""
    from teachtool.report import decision_times, earliest_failure_decisions

    rows = []
    for k in range(20):  # baseline: 4 successes
        rows.append(TrialRow(k, "S1" if k < 4 else "F1", "baseline", 1, 8.0, False, 0.0, 0.0))
    for k in range(20):  # intervention: 10 successes, decided at 7.0 .. 8.9 s
        rows.append(TrialRow(100 + k, "S1" if k % 2 == 0 else "F1", "intervention", 1,
                             7.0 + 0.1 * k, True, 0.0, 0.0))
    for k in range(20):  # blind: 16 successes
        rows.append(TrialRow(200 + k, "S1" if k < 16 else "F4", "blind", 0, 9.0, True, 0.0, 0.0))
    sr = success_rates(rows)
    assert sr["groups"]["blind"]["successes"] == 16
    assert sr["blind_vs_baseline"]["p_one_sided"] < 0.001
    assert sr["gated_vs_blind"]["relative_improvement"] == pytest.approx(10 / 16 - 1)
    assert sr["gated_vs_blind"]["p_one_sided"] > 0.5  # gated is worse than blind here
    assert sr["per_mode"]["F1"] == pytest.approx(
        {"baseline": 16, "intervention": 10, **{k: sr["per_mode"]["F1"][k]
                                                for k in ("chi2", "p_two_sided")}})
    ef = earliest_failure_decisions(rows, n=5)
    assert ef == {"n": 5, "by_t_s": pytest.approx(7.4), "succeeded": 3, "tie": None}
    mf = decision_times(rows)["failure_decision_time"]
    assert mf["baseline"]["mean_s"] == pytest.approx(8.0) and "blind" not in mf
    text = render_text({"session": "s", "trials": 60, "labelled": 60,
                        "outcome_by_prediction": outcome_by_prediction(rows), "success_rates": sr,
                        "prediction_accuracy": {}, "decision_times": decision_times(rows),
                        "earliest_failure_decisions": ef, "recovery_by_decision_time": [],
                        "outcome_by_perturbation": outcome_by_perturbation(rows)})
    assert "gated intervention against blind control" in text
    assert "The 5 earliest failure decisions of the intervention group (by 7.4 s): 3 ended" in text


def test_earliest_failure_decisions_tied_in_time_are_not_picked_by_trial_order():
    """When the n-th earliest failure decision ties with later ones (the twin decides most at
    the end of the warm-up), the count is the tied group's rate, whatever the trial order."""
    from teachtool.report import earliest_failure_decisions, earliest_failure_text

    def rows(order):
        out = [TrialRow(0, "S1", "intervention", 1, 6.5, True, 0.0, 0.0),
               TrialRow(1, "F1", "intervention", 1, 6.8, True, 0.0, 0.0)]
        # 10 decisions tied at 7.0 s, 6 of them successes, then a later one
        labels = ["S1"] * 6 + ["F3"] * 4
        for k, lab in enumerate(labels if order else labels[::-1]):
            out.append(TrialRow(10 + k, lab, "intervention", 1, 7.0, True, 0.0, 0.0))
        out.append(TrialRow(30, "F1", "intervention", 1, 8.0, True, 0.0, 0.0))
        out.append(TrialRow(31, "S1", "baseline", 1, 6.0, False, 0.0, 0.0))
        return out

    a, b = earliest_failure_decisions(rows(True), n=5), earliest_failure_decisions(rows(False), n=5)
    assert a == b
    assert a["tie"] == {"at_t_s": 7.0, "decided": 10, "succeeded": 6, "before": 2,
                        "succeeded_before": 1}
    assert a["n"] == 5 and a["succeeded"] == pytest.approx(1 + 3 * 0.6)
    text = earliest_failure_text(a)
    assert "2 decided before it (1 succeeded) and 10 tied at 7.0 s, so no 5 come first" in text
    assert "6 of the 10 (60.0 %) ended in success, 2.8 of 5 at that rate" in text
    # n reaching past the tied group: no tie at the cut, a plain count
    c = earliest_failure_decisions(rows(True), n=13)
    assert c["tie"] is None and c["succeeded"] == 7 and c["by_t_s"] == pytest.approx(8.0)


def test_blind_group_recovers_at_its_time_whatever_the_prediction():
    """The blind control group: a success prediction (Z = 0) does not hold the shift back; it
    starts at blind_at_s; a gated hook cannot also be blind."""
    cfg = RecoveryConfig(step_m=(0.002, 0.0, 0.0), steps=4, ramp_out_s=0.5)
    hook = LiveHook(ConstPredictor(0.0), ImmediateFilter(), cfg, blind_at_s=0.5)
    data = run_trial(make_tick_rig(), plan(), seed=1, hook=hook)
    shifts = np.array([e["shift_x"] for e in data.extras])
    assert data.meta["decision"]["value"] == 0  # success predicted, and still:
    rec = data.meta["recovery"]
    assert rec["fired"] and rec["blind"] and rec["at_sample"] == 5
    assert data.meta["blind_at_s"] == 0.5
    assert np.all(shifts[:6] == 0)
    np.testing.assert_allclose(shifts[9], 0.008)
    with pytest.raises(ValueError):
        LiveHook(ConstPredictor(0.0), ImmediateFilter(), cfg, intervene=True, blind_at_s=0.5)
    groups = [s.group for s in trial_specs(6, 0, 0.005, "alternate-blind")]
    assert groups == ["baseline", "intervention", "blind"] * 2
    # A blind batch: every trial blind, with the draws a recover batch of its seed has
    blind, gated = trial_specs(6, 3, 0.005, "blind"), trial_specs(6, 3, 0.005, "recover")
    assert {s.group for s in blind} == {"blind"} and {s.group for s in gated} == {"intervention"}
    assert [(s.seed, s.perturbation) for s in blind] == [(s.seed, s.perturbation) for s in gated]


def test_report_says_which_trials_it_left_out(tmp_path):
    from teachtool.report import build_report
    from teachtool.session import Session
    from teachtool.types import Sample

    s = Session.create(tmp_path, "s", {"rate_hz": 10.0, "rig": "twin"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for k, how in enumerate(("done", "aborted", "broken")):
        w = s.new_trial({"seed": k, "mode": "open-loop"})
        w.append(Sample(0, 0.0, pose, np.full(32, 6500.0)))
        if how == "aborted":
            w.abort("stopped by operator")
        else:
            w.finish({"label": "S1", "label_source": "auto"})
    (s.trial_path(2) / "trial.toml").write_text("status = [not toml")
    rep = build_report(Session.open(s.path))
    assert rep["trials"] == 1
    assert len(rep["skipped"]) == 2
    assert any("trial 1 skipped: status 'aborted' (stopped by operator)" in w
               for w in rep["skipped"])
    assert any(w.startswith("trial 2 skipped") for w in rep["skipped"])
    assert "2 left out: " in render_text(rep)


def _cut_short(trial_dir, keep: int) -> None:
    """Truncate a finished trial's samples.csv to ``keep`` rows (what a disk or a hand did)."""
    f = trial_dir / "samples.csv"
    lines = f.read_text().splitlines(keepends=True)
    f.write_text("".join(lines[:1 + keep]))


def test_trial_problem_rule():
    from teachtool.trial_status import trial_problem

    assert trial_problem({"status": "done", "samples": 211}, 211) is None
    assert trial_problem({"status": "done"}, 3) is None  # nothing to compare with
    assert trial_problem({"status": "done", "samples": 211}, 49) == \
        "marked done but cut short: 49 of 211 rows (trial.toml's samples)"
    assert "of 200 rows (its plan)" in trial_problem(
        {"status": "done", "samples": 150, "planned_samples": 200}, 150)
    assert trial_problem({"status": "aborted", "abort_reason": "x"}, 5) == "status 'aborted' (x)"
    assert trial_problem({"status": "running"}, 5) == "status 'running'"


def test_report_leaves_out_a_trial_marked_done_but_cut_short(tmp_path):
    from teachtool.report import build_report
    from teachtool.session import Session
    from teachtool.types import Sample

    s = Session.create(tmp_path, "s", {"rate_hz": 10.0, "rig": "twin"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for k in range(3):
        w = s.new_trial({"seed": k, "mode": "open-loop", "planned_samples": 20})
        for i in range(20):
            w.append(Sample(i, 0.1 * i, pose, np.full(32, 6500.0)))
        w.finish({"label": "S1", "label_source": "auto"})
    _cut_short(s.trial_path(1), 7)
    rep = build_report(Session.open(s.path))
    assert rep["trials"] == 2
    assert rep["skipped"] == ["trial 1 skipped: marked done but cut short: 7 of 20 rows "
                              "(trial.toml's samples)"]
    assert "1 left out: trial 1 skipped: marked done but cut short" in render_text(rep)


def test_trials_record_their_planned_length(tmp_path):
    from fakes import make_session, ReplayFakeRig
    from teachtool.experiment import BatchConfig, TrialRunner, trial_specs
    from teachtool.replay import plan_inputs_from_session

    session = make_session(tmp_path / "sessions")
    rig = ReplayFakeRig()
    cfg = BatchConfig(plan_inputs=plan_inputs_from_session(session))
    runner = TrialRunner(cfg, rig_factory=lambda: rig)
    spec = trial_specs(1, 0, 0.0, "open-loop")[0]
    runner.run(session, [spec])
    runner.close()
    meta = session.load_trial_meta(0)
    assert meta["planned_samples"] == len(runner.plan(spec)) == meta["samples"]


def test_json_output_is_always_valid_json(capsys):
    """--json never prints NaN or Infinity (not JSON): they become null."""
    import json

    from teachtool.commands.common import emit_json

    emit_json({"a": float("nan"), "b": [1.0, float("inf")], "c": np.array([np.nan, 2.0]),
               "d": np.float64("-inf"), "e": "text", "f": 3})
    out = capsys.readouterr().out
    assert "NaN" not in out and "Infinity" not in out
    assert json.loads(out) == {"a": None, "b": [1.0, None], "c": [None, 2.0], "d": None,
                               "e": "text", "f": 3}


def test_compare_reads_as_the_command_a_against_b():
    """``report A --compare B`` reports A against B: the relative change (A − B) / B, the ratio
    A / B and the one-sided p for "A better", in the JSON and in the text."""
    from teachtool.report_compare import compare_groups, render_comparison

    a = [TrialRow(k, "S1" if k < 8 else "F1", "open-loop", -1, None, False, 0.0, 0.0)
         for k in range(10)]
    b = [TrialRow(k, "S1" if k < 4 else "F3", "open-loop", -1, None, False, 0.0, 0.0)
         for k in range(10)]
    cmp_ = compare_groups(a, b, "adapted", "taught")
    c = cmp_["a_vs_b"]
    assert c["success_ratio"] == pytest.approx(2.0)
    assert c["relative_improvement"] == pytest.approx(1.0)
    assert c["p_one_sided"] < 0.05  # adapted is the better one
    text = render_comparison(cmp_)
    assert "adapted against taught: +100 % relative (adapted / taught = 2.00)" in text
    assert "p (one-sided, adapted better)" in text and "taught against adapted" not in text


def test_compare_pairs_trials_with_the_same_draw_seed():
    """Trials of A and B with one draw seed pair up: the discordant pairs give an exact
    one-sided McNemar p; a seed repeated within a group, a trial without a seed or a label
    takes no part; without shared seeds there is no paired test."""
    from dataclasses import replace

    from teachtool.report_compare import compare_groups, mcnemar_one_sided, render_comparison

    def rows(labels, seeds):
        return [TrialRow(k, lab, "open-loop", -1, None, False, 0.0, 0.0, seed=sd)
                for k, (lab, sd) in enumerate(zip(labels, seeds))]

    a = rows(["S1", "S1", "S1", "S1", "F3", "S1", "S1", None],
             [10, 11, 12, 13, 14, 15, 15, 16])
    b = rows(["S1", "F1", "F1", "F4", "S1", "F1", "F1", "F1"],
             [10, 11, 12, 13, 14, 15, 17, 16])
    pr = compare_groups(a, b, "adapted", "taught")["a_vs_b"]["paired"]
    # seeds 10-14 pair (15 twice in A, 16 unlabelled in A, 17 only in B): 11, 12, 13 rescued,
    # 14 spoiled
    assert (pr["pairs"], pr["a_only"], pr["b_only"]) == (5, 3, 1)
    assert pr["p_one_sided"] == pytest.approx(5 / 16)  # P(X >= 3), X ~ B(4, 1/2)
    assert mcnemar_one_sided(0, 0) is None
    text = render_comparison(compare_groups(a, b, "adapted", "taught"))
    assert "paired by draw (5 trials with the same seed in both): adapted alone succeeded in 3, " \
           "taught alone in 1" in text
    assert "exact McNemar p (one-sided, adapted better) = 0.31" in text
    unseeded = [replace(r, seed=None) for r in b]
    assert compare_groups(a, unseeded)["a_vs_b"]["paired"] is None
    assert "paired by draw" not in render_comparison(compare_groups(a, unseeded))


def test_compare_splits_the_paired_draws_by_a_s_first_decision():
    """Where A made decisions, the shared draws are split by A's first decision (a failure at
    A's earliest decision time or later, shifted or not; a success; none), each with both
    groups' successes and the draws only one of them won; without decisions in A, no split."""
    from teachtool.report_compare import compare_groups, render_comparison

    def row(k, lab, dec, t, rec, seed):
        return TrialRow(k, lab, "intervention", dec, t, rec, 0.0, 0.0, decision_rule="lab",
                        seed=seed)

    a = [row(0, "S1", 1, 7.0, True, 1), row(1, "S1", 1, 7.0, True, 2),
         row(2, "F3", 1, 7.0, True, 3), row(3, "F3", 1, 8.2, True, 4),
         row(4, "F1", 1, 9.5, False, 5), row(5, "S1", 0, 7.4, False, 6),
         row(6, "S1", 0, 7.0, False, 7), row(7, "F1", -1, None, False, 8),
         row(8, "S1", 1, 7.0, True, 99)]  # seed 99 has no partner in B
    b = [TrialRow(k, lab, "blind", 1, 7.0, True, 0.0, 0.0, seed=k + 1)
         for k, lab in enumerate(["S1", "F1", "F3", "S1", "F1", "F4", "F4", "S1"])]
    cats = compare_groups(a, b, "G", "B")["a_vs_b"]["paired_by_decision"]
    got = [(c["decision"], c["pairs"], c["a_successes"], c["b_successes"], c["a_only"],
            c["b_only"]) for c in cats]
    assert got == [("failure at 7.0 s, shifted", 3, 2, 1, 1, 0),
                   ("failure later, shifted", 1, 0, 1, 0, 1),
                   ("failure later, not shifted", 1, 0, 0, 0, 0),
                   ("success", 2, 2, 0, 2, 0),
                   ("no decision", 1, 0, 1, 0, 1)]
    assert cats[3]["p_one_sided"] == pytest.approx(0.25)  # P(X >= 2), X ~ B(2, 1/2)
    assert cats[2]["p_one_sided"] is None
    text = render_comparison(compare_groups(a, b, "G", "B"))
    assert "the same draws by G's first decision" in text
    assert "failure at 7.0 s, shifted" in text and "no decision" in text
    # Open-loop rows decided nothing: no split, and no line for it.
    ol = [TrialRow(k, r.label, "open-loop", -1, None, False, 0.0, 0.0, seed=r.seed)
          for k, r in enumerate(a)]
    assert compare_groups(ol, b)["a_vs_b"]["paired_by_decision"] is None
    assert "first decision" not in render_comparison(compare_groups(ol, b))


def test_report_names_the_decision_rule_and_reads_older_trials_as_the_printed_one(tmp_path):
    from teachtool.report import build_report
    from teachtool.session import Session
    from teachtool.types import Sample

    s = Session.create(tmp_path, "s", {"rate_hz": 10.0, "rig": "twin"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    metas = [{"seed": 0, "mode": "open-loop"},                                # no model
             {"seed": 1, "mode": "baseline", "model": "m.pt"},                # before the rule
             {"seed": 2, "mode": "baseline", "model": "m.pt", "decision_rule": "lab"},
             {"seed": 3, "mode": "baseline", "model": "m.pt", "decision_rule": "lab"}]
    for m in metas:
        w = s.new_trial(m)
        w.append(Sample(0, 0.0, pose, np.full(32, 6500.0)))
        w.finish({"label": "S1", "label_source": "auto",
                  "decision": {"value": 1, "t_s": 7.0, "sample": 70}})
    rep = build_report(Session.open(s.path))
    assert rep["decision_rules"] == {"lab": 2, "paper": 1}
    text = render_text(rep)
    assert "Decision rule: lab (2 trials), paper (1 trials)  — mixed: the decision times are " \
           "not comparable" in text
    # one rule: no warning
    (s.trial_path(1) / "trial.toml").unlink()
    rep = build_report(Session.open(s.path))
    assert rep["decision_rules"] == {"lab": 2}
    assert "Decision rule: lab (2 trials)\n" in render_text(rep)


def test_recorded_rule_reads_older_trials_as_the_printed_rule():
    from teachtool.report_decisions import recorded_rule

    assert recorded_rule({"model": "m.pt", "decision_rule": "threshold"}) == "threshold"
    assert recorded_rule({"model": "m.pt"}) == "paper"  # decided before the rule was kept
    assert recorded_rule({"mode": "open-loop"}) is None


def test_report_says_the_threshold_rules_decision_times_are_its_sample(tmp_path):
    from teachtool.report import build_report
    from teachtool.session import Session
    from teachtool.types import Sample

    s = Session.create(tmp_path, "s", {"rate_hz": 10.0, "rig": "twin"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for k in range(2):
        w = s.new_trial({"seed": k, "mode": "baseline", "model": "m.pt",
                         "decision_rule": "threshold"})
        w.append(Sample(0, 0.0, pose, np.full(32, 6500.0)))
        w.finish({"label": "F1", "label_source": "auto",
                  "decision": {"value": 1, "t_s": 7.0, "sample": 70}})
    text = render_text(build_report(Session.open(s.path)))
    assert "Decision rule: threshold (2 trials)  — one decision per trial, at the warm-up's " \
           "end: the failure decision times below are that sample's\n" in text


@pytest.mark.parametrize("rule,warmup", [("lab", None), ("paper", None), ("paper", 12),
                                         ("threshold", None)])
def test_the_batch_decision_rule_reaches_the_live_hook_and_the_trial_record(rule, warmup):
    """The rule a batch is started with is the one its hooks decide by (not only what its
    trial.toml says), with or without a warm-up given."""
    from pathlib import Path

    from teachtool.experiment import BatchConfig, TrialRunner, TrialSpec, trial_meta
    from teachtool.types import Perturbation

    model = Path(__file__).resolve().parents[2] / "models" / "sample.pt"
    cfg = BatchConfig(plan_inputs={}, model_path=str(model), decision_rule=rule,
                      warmup_samples=warmup)
    runner = TrialRunner(cfg, rig_factory=lambda: None)
    for group in ("baseline", "intervention", "blind"):
        hook = runner.make_hook(cfg, group)
        assert hook.filter.config.rule == rule
        assert hook.filter.config.warmup_samples == (70 if warmup is None else warmup)
    assert runner.make_hook(cfg, "open-loop") is None
    meta = trial_meta(TrialSpec(0, 1, Perturbation(), "baseline"), cfg)
    assert meta["decision_rule"] == rule


def test_plan_fingerprint_follows_what_moves_and_ignores_last_bits_and_free_text():
    """The fingerprint a batch records for --resume: the same for the same plan (a reason
    edited, or the adaptation's last bits on another machine), different when a keypoint pose
    moves by 1 µm, a keypoint moves to another sample or is re-tagged."""
    import copy

    from teachtool.replay import plan_fingerprint
    from teachtool.template import Template, TemplateKeypoint

    n = 30
    kps = [TemplateKeypoint(index=i, reason="r", class_name="free") for i in (0, 10, 29)]
    pi = {"template": Template(n_samples=n, keypoints=kps),
          "t_s": [0.1 * i for i in range(n)],
          "keypoint_poses": [[0.1, 0.2, 0.3 - 0.01 * j, 3.1, 0.0, 0.0] for j in range(3)],
          "taper_s": 1.0, "taught_object": "sphere:60:34", "target_object": "sphere:60:34",
          "registration": None, "adapted": True}
    base = plan_fingerprint(pi)
    assert len(base) == 40 and base == plan_fingerprint(copy.deepcopy(pi))

    same = copy.deepcopy(pi)
    same["template"].keypoints[1].reason = "contact onset, edited"
    same["keypoint_poses"][1][0] += 1e-12  # another machine's rounding
    same["keypoint_poses"][1][4] -= 1e-13  # ... on a zero: -0.0 after rounding
    assert plan_fingerprint(same) == base

    for change in ("pose", "index", "class"):
        other = copy.deepcopy(pi)
        if change == "pose":
            other["keypoint_poses"][1][0] += 1e-6
        elif change == "index":
            other["template"].keypoints[1].index = 11
        else:
            other["template"].keypoints[1].class_name = "lift"
        assert plan_fingerprint(other) != base, change
