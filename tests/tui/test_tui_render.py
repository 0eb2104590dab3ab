"""The part-2 drawing functions and screen helpers without an app: the prediction plot, line
plot, histogram, polar map, label-table rows and key map, dataset summary."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachtool.session import Session
from teachtool.tui.replay_render import trace_columns
from teachtool.tui.replay_runner import TrialLine, group_rates
from teachtool.tui.screen_label import (BUILTIN_KEYS, SPARE_KEYS, judge_of, outcome_keys,
                                        trial_row, unkeyed_codes)
from teachtool.tui.train_job import accuracy_curve, dataset_summary
from teachtool.tui.widgets_live import (decision_bands, histogram_text, line_plot_text,
                                        polar_map_text, zplot_text)


def rows_of(text) -> list[str]:
    return text.plain.split("\n")


def test_zplot_marks_decision_recovery_and_levels():
    z = [0.0] * 20 + [1.0] * 20
    t = zplot_text(z, z, width=45, height=8, decision_sample=25, decision_value=1,
                   recovery_sample=26)
    rows = rows_of(t)
    assert len(rows) == 8
    col = 5 + 25  # 5-column axis, one column per sample while they fit
    assert all(r[col] in "│●·" for r in rows)
    assert rows[-1][col + 1] == "R"
    f_row = next(i for i, r in enumerate(rows) if r.startswith(" F 1 "))
    s_row = next(i for i, r in enumerate(rows) if r.startswith(" S 0 "))
    assert rows[f_row][5 + 30] == "●" and rows[s_row][5 + 5] == "●"
    # the failure band row carries the band's background
    band = [s for s in t.spans if "rgb(70,20,20)" in str(s.style)]
    assert band


def _shaded_rows(t) -> dict[str, set[int]]:
    """Which rows of a Z plot carry the failure / success band's background."""
    rows: dict[str, set[int]] = {"fail": set(), "ok": set()}
    starts = [0] + [i + 1 for i, ch in enumerate(t.plain) if ch == "\n"]
    for sp in t.spans:
        row = max(i for i, st in enumerate(starts) if st <= sp.start)
        if "rgb(70,20,20)" in str(sp.style):
            rows["fail"].add(row)
        elif "rgb(20,60,25)" in str(sp.style):
            rows["ok"].add(row)
    return rows


@pytest.mark.parametrize("rule,fail_rows,ok_rows", [
    # 19 rows over -0.4..1.4: row r shows 1.4 - 0.1 r
    (None, range(2, 10), range(10, 17)),            # the default: threshold, Z above / below 0.5
    ("threshold", range(2, 10), range(10, 17)),
    ("lab", range(2, 7), range(12, 17)),            # within 0.2 of a class
    ("paper", range(2, 7), range(12, 17)),
])
def test_zplot_shades_the_decision_rules_bands(rule, fail_rows, ok_rows):
    t = zplot_text([0.3] * 10, [0.3] * 10, width=20, height=19, rule=rule)
    got = _shaded_rows(t)
    assert got["fail"] == set(fail_rows) and got["ok"] == set(ok_rows)
    assert decision_bands(rule)[0][0] == (0.8 if rule in ("lab", "paper") else 0.5)


def test_zplot_bins_long_trials_and_ignores_nan():
    z = [math.nan] * 5 + list(np.linspace(0, 1, 395))
    rows = rows_of(zplot_text(z, z, width=85, height=6))
    assert all(len(r) <= 85 for r in rows)
    assert sum(r.count("●") for r in rows) >= 70


def test_line_plot_spreads_points_and_skips_nan():
    t = line_plot_text({"a": [1.0, 0.5, math.nan, 0.0]}, width=27, height=7)
    rows = rows_of(t)
    grid = [r[7:] for r in rows[:5]]
    assert grid[0][0] == "●" and grid[-1][-1] == "●"
    assert "● a" in rows[-1]


def test_histogram_tallest_bin_is_full_height():
    t = histogram_text([0.0, 0.5, 1.0, 1.5], {"x": [1, 4, 0], "y": [0, 0, 2]}, height=4,
                       width=40)
    rows = rows_of(t)
    assert rows[0].startswith("   4") and "█" in rows[0]
    assert "x  (n=5)" in t.plain and "y  (n=2)" in t.plain


def test_polar_map_colours_the_right_sector():
    grid = [[[0, 0] for _ in range(8)] for _ in range(3)]
    grid[2][2] = [4, 4]  # outer ring, θ in [-90°, -45°): lower right of the disc, all success
    t = polar_map_text(grid, [0.0, 1.67, 3.33, 5.1], radius_chars=6)
    green = [s for s in t.spans if "rgb(30,170,40)" in str(s.style)]
    assert green
    plain = t.plain
    lines = plain.split("\n")
    # the green cells are below the x axis (rows after the centre row) and right of centre
    for s in green:
        row = plain.count("\n", 0, s.start)
        col = s.start - (plain.rfind("\n", 0, s.start) + 1)
        assert row > 6 and col >= 12, (row, col, lines[row])


def test_map_page_shows_the_unshifted_trials_where_the_screen_has_room():
    from rich.console import Console

    from teachtool.report import (TrialRow, outcome_by_perturbation,
                                  outcome_by_perturbation_unshifted)
    from teachtool.tui.screen_results import page_map

    rows = [TrialRow(k, "S1" if k % 4 else "F1", "baseline", -1, None, False, 0.003,
                     -3.0 + 0.3 * k) for k in range(20)]
    rows += [TrialRow(20 + k, "S1", "intervention", 1, 7.0, True, 0.003, 0.5) for k in range(10)]

    def shown(rep, width):
        con = Console(width=width + 2, color_system=None, record=True)
        con.print(page_map(rep, 7, width))
        return " ".join(con.export_text().split())  # the title wraps

    rep = {"outcome_by_perturbation": outcome_by_perturbation(rows),
           "outcome_by_perturbation_unshifted": outcome_by_perturbation_unshifted(rows)}
    wide = shown(rep, 116)
    assert "every group together; unshifted: the baseline and open-loop trials" in wide
    assert "unshifted (n)" in wide and "+y (θ 90°)" in wide
    narrow = shown(rep, 76)  # 80 columns: no room beside the disc, the title says where it is
    assert "unshifted (n)" not in narrow and "+y (θ 90°)" in narrow
    assert "`teachtool report` maps the unshifted trials too" in narrow
    only = {"outcome_by_perturbation": outcome_by_perturbation(rows[:20]),
            "outcome_by_perturbation_unshifted": None}
    assert "every group together" not in shown(only, 116)


def test_trial_row_and_judge():
    meta = {"index": 3, "mode": "intervention", "status": "done",
            "perturbation": {"r_m": 0.0021, "theta_rad": math.pi / 4},
            "decision": {"value": 1, "t_s": 7.25, "sample": 72},
            "recovery": {"fired": True, "at_sample": 72}, "label": "S1",
            "label_source": "operator",
            "label_history": [{"label": "F1", "label_source": "auto"}]}
    assert trial_row(meta) == ("3", "intervention", "2.1", "+45", "F", "7.2", "yes", "S1",
                               "you", "F1")
    assert judge_of(meta)[0] == "F1"
    assert judge_of({"label": "F2", "label_source": "auto", "judge_reason": "dropped"}) == \
        ("F2", "dropped")


def test_outcome_keys_builtin_and_lab_defined(tmp_path):
    s = Session.create(tmp_path, "k", {"outcomes": {"F7": "hit the plate", "S2": "regrasp"}})
    keys = outcome_keys(Session.open(s.path))
    assert [(k.code, k.key) for k in keys[:6]] == list(BUILTIN_KEYS.items())
    assert [(k.code, k.key) for k in keys[6:]] == [("F7", "a"), ("S2", "b")]
    assert len({k.key for k in keys}) == len(keys)
    # every allowed code has a key: the built-ins (X, "none of the rules", included) and the
    # lab's own
    from teachtool.session import outcome_codes
    from teachtool.types import BUILTIN_OUTCOMES

    assert [k.code for k in keys] == list(outcome_codes(s.meta))
    assert set(BUILTIN_KEYS) == set(BUILTIN_OUTCOMES)
    assert ("X", "x") in [(k.code, k.key) for k in keys]
    assert unkeyed_codes(s, keys) == []
    # more lab codes than spare letters: the ones left over are named, not dropped silently
    many = Session.create(tmp_path, "many", {"outcomes": {f"F{5 + i}": f"mode {i}"
                                                          for i in range(len(SPARE_KEYS) + 2)}})
    mk = outcome_keys(many)
    assert len(mk) == len(BUILTIN_KEYS) + len(SPARE_KEYS) and len({k.key for k in mk}) == len(mk)
    assert len(unkeyed_codes(many, mk)) == 2
    # One definition: every key the screen offers is a code set_trial_label accepts, and a
    # table entry that is no outcome code gets no key.
    s.meta["outcomes"]["cheese"] = "not a code"
    keys = outcome_keys(s)
    assert "CHEESE" not in {k.code for k in keys}
    assert {k.code for k in keys} <= set(outcome_codes(s.meta))


def test_group_rates_counts_labelled_done_trials():
    lines = [TrialLine(0, 0, "baseline", 1, 0, label="S1"),
             TrialLine(1, 1, "intervention", 1, 0, label="F1"),
             TrialLine(2, 2, "baseline", 1, 0, label="F2"),
             TrialLine(3, 3, "baseline", 1, 0, label=None),
             TrialLine(4, 4, "baseline", 1, 0, status="aborted")]
    r = group_rates(lines)
    assert r == {"baseline": {"n": 2, "s": 1, "unlabelled": 1},
                 "intervention": {"n": 1, "s": 0, "unlabelled": 0}}


def test_trace_columns_reads_either_name():
    assert trace_columns({"pred_z": [1.0], "zf": [0.5]}) == ([1.0], [0.5])
    assert trace_columns({}) == ([], [])


def test_dataset_summary_and_accuracy_curve(tmp_path):
    s = Session.create(tmp_path, "d")
    for k, lab in enumerate(["S1", "S1", "S1", "F1", "F1", None]):
        w = s.new_trial({"seed": k})
        w.finish({} if lab is None else {"label": lab})
    d = dataset_summary([s.path], held_out=2, seed=0)
    assert d["n"] == 5 and d["counts"] == {"F1": 2, "S1": 3} and d["unlabelled"] == 1
    assert d["n_held_out"] == 2 and d["held_out"] == {"F1": 1, "S1": 1}
    assert accuracy_curve({"held_out": {"lengths_s": [5, 6], "accuracy": [0.5, None]}})[1][0] \
        == 0.5
    assert accuracy_curve(None) == ([], [])


def test_dataset_summary_reads_a_session_again_only_when_a_trial_changed(tmp_path, monkeypatch):
    """Picking sessions on the Train screen re-summarises every picked one at each key: trial
    metadata already read is not parsed again, and a relabel, a new trial or a trial that
    finished is seen at once."""
    s = Session.create(tmp_path, "d")
    for k, lab in enumerate(["S1", "F1", "F1", None]):
        s.new_trial({"seed": k}).finish({} if lab is None else {"label": lab})
    reads = []
    real = Session.load_trial_meta

    def counted(self, i):
        reads.append(i)
        return real(self, i)

    monkeypatch.setattr(Session, "load_trial_meta", counted)
    first = dataset_summary([s.path], held_out=0, seed=0)
    assert first["counts"] == {"F1": 2, "S1": 1} and first["unlabelled"] == 1 and len(reads) == 4
    reads.clear()
    assert dataset_summary([s.path], held_out=0, seed=0) == first and reads == []
    s.set_trial_label(1, "F3", source="operator")  # same length as F1: a new file all the same
    assert dataset_summary([s.path], held_out=0, seed=0)["counts"] == {"F1": 1, "F3": 1, "S1": 1}
    w = s.new_trial({"seed": 9})  # running: not counted until it finishes
    assert dataset_summary([s.path], held_out=0, seed=0)["n"] == 3
    w.finish({"label": "S1"})
    again = dataset_summary([s.path], held_out=0, seed=0)
    assert again["n"] == 4 and again["counts"]["S1"] == 2


def test_the_replay_screen_offers_every_batch_mode():
    from teachtool.experiment import MODES
    from teachtool.tui.replay_render import MODE_TEXT

    assert set(MODE_TEXT) == set(MODES)


# --------------------------------------------------------------------------- heatmap scale


def _rest_frames(rng, n, noise_counts):
    return [rng.normal(0.0, noise_counts, 32) for _ in range(n)]


def test_heat_scale_follows_the_skins_noise_and_its_peaks():
    from teachtool.tui.heat_scale import HEAT_FULL_SCALE, HeatScale

    rng = np.random.default_rng(4)
    quiet, noisy = HeatScale(), HeatScale()
    assert quiet.value == HEAT_FULL_SCALE  # nothing seen yet
    for f in _rest_frames(rng, 60, 2.0):
        quiet.update(f)
    for f in _rest_frames(rng, 60, 15.0):
        noisy.update(f)
    # At rest the scale is a multiple of the skin's own noise: resting noise never reaches
    # a third of full colour on either skin.
    assert 15 < quiet.value < 60 and 150 < noisy.value < 500
    for sc, sd in ((quiet, 2.0), (noisy, 15.0)):
        assert 3 * sd < sc.value / 3
    # A touch of 80 counts on the quiet skin is the full scale (it stands out), and drops out
    # of the window again after 100 frames.
    touch = np.zeros(32)
    touch[5] = 80.0
    assert quiet.update(touch) == 80.0
    for f in _rest_frames(rng, 100, 2.0):
        quiet.update(f)
    assert quiet.value < 60


def test_heat_scale_ignores_missing_and_repeated_frames():
    from teachtool.tui.heat_scale import HeatScale

    sc = HeatScale()
    f = np.full(32, 3.0)
    for _ in range(10):
        sc.update(f)  # one frame repeated: no noise samples, still the initial scale
    assert sc.value == sc.initial
    bad = np.full(32, np.nan)
    assert sc.update(bad) == sc.initial and sc.update(None) == sc.initial


def test_the_legend_words_of_the_built_in_codes_say_what_the_codes_mean():
    """F3 is the shift (pushed out of the recess) and F4 the miss since session schema 2: the
    key and the word shown for each must say the same as the code's meaning (they once said
    "m missed" for F3)."""
    from teachtool.tui.screen_label import SHORT
    from teachtool.types import BUILTIN_OUTCOMES

    meaning = {c: o.meaning for c, o in BUILTIN_OUTCOMES.items()}
    assert "pushed out" in meaning["F3"] and SHORT["F3"] == "pushed out"
    assert BUILTIN_KEYS["F3"] == "p"
    assert meaning["F4"].startswith("miss") and SHORT["F4"] == "missed"
    assert BUILTIN_KEYS["F4"] == "m"
    assert not set(BUILTIN_KEYS.values()) & set(SPARE_KEYS)


def test_results_rates_page_shows_each_mode_and_the_others_grouped():
    """The Results screen's rates page gives what `teachtool report` does: each mode baseline →
    intervention, and the failures other than F1 grouped, as the paper tests them."""
    from rich.console import Console

    from teachtool.report import TrialRow, success_rates
    from teachtool.tui.screen_results import page_rates

    labs = {"baseline": ["S1"] * 4 + ["F1"] * 10 + ["F3"] * 4 + ["F4"] * 2,
            "intervention": ["S1"] * 13 + ["F1"] * 2 + ["F3"] * 5}
    rows = [TrialRow(100 * j + k, lab, g, 1, 7.0, g == "intervention", 0.0, 0.0)
            for j, (g, ls) in enumerate(labs.items()) for k, lab in enumerate(ls)]
    con = Console(width=160, record=True)
    con.print(page_rates({"success_rates": success_rates(rows)}))
    text = con.export_text()
    assert "each mode, baseline → intervention: S1 4→13" in text
    assert "the failures other than F1 grouped, as the paper tests them: F3+F4 6→5" in text


def test_results_rates_page_splits_the_failure_decisions_at_the_papers_8_1_s():
    from rich.console import Console

    from teachtool.report import TrialRow, failure_decisions_by_window, success_rates
    from teachtool.tui.screen_results import page_rates

    rows = [TrialRow(k, "S1" if k < 3 else "F1", "intervention", 1, 7.0 if k < 4 else 9.0, True,
                     0.0, 0.0) for k in range(6)]
    rows += [TrialRow(10 + k, "S1" if k < 1 else "F1", "baseline", 1, 7.0, False, 0.0, 0.0)
             for k in range(4)]
    con = Console(width=120, record=True)
    con.print(page_rates({"success_rates": success_rates(rows),
                          "failure_decisions_by_window": failure_decisions_by_window(rows)}))
    text = con.export_text()
    assert "Failure decided by 8.1 s and after (paper: none recovered after)" in text
    by = next(ln for ln in text.splitlines() if "by 8.1 s" in ln and "/" in ln)
    after = next(ln for ln in text.splitlines() if "after 8.1 s" in ln and "/" in ln)
    assert "1/4" in by and "3/4" in by        # baseline, intervention
    assert "—" in after and "0/2" in after    # no baseline decision after 8.1 s: no test
