"""Small benchmark scripts around the twin: their bad input is a one-line usage error (exit 2)
naming the option, and skin_by_outcome.py's table is computed from the trials it is given.
No MuJoCo (nothing here runs a trial)."""

from pathlib import Path

import numpy as np
import pytest
from fakes import load_bench

_load = load_bench


def _trial(folder: Path, label: str, thumb_rise: float, at_sample: int, n: int = 90):
    folder.mkdir(parents=True)
    (folder / "trial.toml").write_text(f'label = "{label}"\n')
    cols = ["n", "t"] + [f"s{i}" for i in range(32)]
    lines = [",".join(cols)]
    for k in range(n):
        skin = [6500.0] * 32
        if k >= at_sample:
            skin[1] += thumb_rise  # thumb.tip1
            skin[12] += 100.0       # an index channel
        lines.append(",".join([str(k), f"{k / 10:g}"] + [f"{v:g}" for v in skin]))
    (folder / "samples.csv").write_text("\n".join(lines) + "\n")


def test_skin_by_outcome_counts_thumb_rises_per_outcome(tmp_path, capsys):
    sbo = _load("skin_by_outcome")
    _trial(tmp_path / "trials" / "0", "S1", 120.0, at_sample=65)
    _trial(tmp_path / "trials" / "1", "S1", 120.0, at_sample=75)
    _trial(tmp_path / "trials" / "2", "F1", 10.0, at_sample=60)
    assert sbo.main([str(tmp_path), "--times", "7,8"]) == 0
    rows = {tuple(c.strip() for c in line.split("|")[1:4]): line
            for line in capsys.readouterr().out.splitlines() if line.startswith("| S1")
            or line.startswith("| F1")}
    assert "| 50% |" in rows[("S1", "2", "7")]   # one of the two has risen by 7 s
    assert "| 100% |" in rows[("S1", "2", "8")]
    assert "| 0% |" in rows[("F1", "1", "7")]    # 10 counts is below the 40-count threshold


def test_skin_by_outcome_without_trials_names_the_folder(tmp_path, capsys):
    sbo = _load("skin_by_outcome")
    with pytest.raises(SystemExit) as e:
        sbo.main([str(tmp_path)])
    assert e.value.code == 2
    assert str(tmp_path) in capsys.readouterr().err


@pytest.mark.parametrize("script,args,needle", [
    ("search_twin", ["--range", "thumb=1:2"], "--range 'thumb=1:2'"),
    ("search_twin", ["--range", "ring_mm=5"], "--range 'ring_mm=5'"),
    ("twin_windows", ["--times", "soon"], "--times"),
    ("twin_windows", ["--times", ""], "--times"),
    ("twin_windows", ["--scene", "no_such_field=1"], "--scene"),
    ("demo_outcomes", ["--template-trials", "many"], "--template-trials"),
    ("sweep_adaptation", ["--masses", "heavy"], "--masses"),
    ("calibrate_adaptation", ["--masses", "heavy"], "--masses"),
    ("calibrate_adaptation", ["--band", "--finger", "index.yaw=1"], "--finger index 'yaw=1'"),
    ("hand_squeeze", ["--finger", "pinky.base_yaw_rad=1"], "thumb, index, middle"),
    ("outcome_contacts", ["--n", "0"], "--n 0"),
    ("prefix_probe", ["S", "--times", "soon"], "--times"),
    ("prefix_probe", ["S", "--times", "12"], "[2, 9] s"),
    ("prefix_probe", ["S", "--probes", "gru,svm"], "unknown probe svm"),
])
def test_bad_options_are_usage_errors(script, args, needle, capsys):
    mod = _load(script)
    with pytest.raises(SystemExit) as e:
        mod.main(args)
    assert e.value.code == 2
    assert needle in capsys.readouterr().err


def test_search_twin_defaults_are_the_committed_twin():
    """--defaults and a --variant's missing keys mean the committed twin, read from its
    defaults (they were once a copy of the previous twin's numbers)."""
    from teachtool.rig.twin.scene import DEFAULT_HAND, DEFAULT_SCENE

    c = _load("search_twin")._committed()
    th = DEFAULT_HAND.finger("thumb")
    assert (c["thumb_x_mm"], c["thumb_z_mm"]) == pytest.approx((th.base_m[0] * 1e3,
                                                                th.base_m[2] * 1e3))
    assert c["pad_friction"] == DEFAULT_HAND.finger("index").friction[0]
    assert c["ring_mm"] == pytest.approx(DEFAULT_SCENE.recess_ring_radius_m * 1e3)
    assert c["thumb_stiff_x"] == c["finger_stiff_x"] == 1.0
    assert c["wrist_dx_mm"] == c["press_dz_mm"] == 0.0


def _session(root: Path, name: str, rows):
    """A session whose trial k has (group, seed, label, shift fired)."""
    import numpy as np

    from teachtool.session import Session
    from teachtool.types import Sample

    s = Session.create(root, name, {"rate_hz": 10.0, "rig": "twin"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for k, (group, seed, label, fired) in enumerate(rows):
        w = s.new_trial({"seed": seed, "mode": group, "number_in_batch": k})
        w.append(Sample(0, 0.0, pose, np.full(32, 6500.0)))
        w.finish({"label": label, "label_source": "auto",
                  "recovery": {"fired": fired, "at_sample": 70} if fired else {"fired": False}})
    return s.path


def test_paired_groups_counts_spoiled_and_rescued_trials(tmp_path, capsys):
    pg = _load("paired_groups")
    groups = ["baseline", "intervention", "blind"] * 2
    ol = _session(tmp_path, "ol", [("open-loop", 10 + k, lab, False) for k, lab in
                                   enumerate(["S1", "S1", "S1", "F1", "F1", "F4"])])
    ex_labels = ["S1", "S1", "F4", "F1", "S1", "S1"]
    ex = _session(tmp_path, "ex", [(g, 10 + k, lab, g != "baseline" and bool(f))
                                   for k, (g, lab, f) in enumerate(zip(groups, ex_labels,
                                                                       [0, 1, 1, 0, 1, 1]))])
    assert pg.main([str(ex), str(ol)]) == 0
    out = capsys.readouterr().out
    # blind: trial 2 (S1 open loop) spoiled into F4, trial 5 (F4) rescued
    assert "blind: 2 trials, 1 S1 open loop; shifted 2; would-be successes spoiled 1 of 1; " \
           "would-be failures rescued 1 of 1" in out
    # intervention: trial 1 kept, trial 4 (F1) rescued by the shift
    assert "intervention: 2 trials, 1 S1 open loop; shifted 2; would-be successes spoiled 0 of " \
           "1; would-be failures rescued 1 of 1" in out
    assert "spoiled into: F4 1" in out
    # standardised to the open-loop rate 3/6: intervention keeps all and rescues all; blind
    # keeps none and rescues all
    assert "intervention 100.0 %, blind 50.0 %" in out
    # the oracle gate spares the would-be success and rescues at the blind group's rate (1 of 1)
    assert "oracle gate 100.0 %" in out
    assert "(oracle gate − blind): +50.0 points; the gate adds +50.0 (100 % of it)" in out


def test_compare_experiments_pairs_two_settings_group_by_group(tmp_path, capsys):
    """Two runs of one alternating experiment (same draws), per group: successes under each,
    the draws only one turned into a success, the exact McNemar p; pooled over the pairs; a
    draw whose group differs is refused, and a baseline that differs is warned about."""
    ce = _load("compare_experiments")
    groups = ["baseline", "intervention", "blind"] * 2
    a = _session(tmp_path, "a", [(g, 20 + k, lab, False) for k, (g, lab) in
                                 enumerate(zip(groups, ["S1", "S1", "S1", "F1", "S1", "F3"]))])
    b = _session(tmp_path, "b", [(g, 20 + k, lab, False) for k, (g, lab) in
                                 enumerate(zip(groups, ["S1", "F1", "F3", "F1", "S1", "S1"]))])
    res = ce.compare(a, b)
    assert res["baseline"] == [1, 1, 0, 0, 2]
    assert res["intervention"] == [2, 1, 1, 0, 2]
    assert res["blind"] == [1, 1, 1, 1, 2]
    assert ce.main([str(a), str(b), str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "pooled over 2 pairs" in out
    assert ("  intervention    4 draws: A    4 S1, B    2 S1; only A 2, only B 0; exact McNemar "
            "p (one-sided, A better) = 0.25") in out
    assert ce.main([str(a)]) == 2 and "in pairs" in capsys.readouterr().err
    c = _session(tmp_path, "c", [("blind", 20, "S1", False)])
    with pytest.raises(SystemExit, match="draw 20: group 'baseline'.*'blind'"):
        ce.compare(a, c)
    d = _session(tmp_path, "d", [("baseline", 20, "F1", False)])
    assert ce.main([str(a), str(d)]) == 0
    assert "did not replay the same simulation" in capsys.readouterr().err
    e = _session(tmp_path, "e", [("baseline", 99, "S1", False)])
    with pytest.raises(SystemExit, match="share no draws"):
        ce.compare(a, e)


def test_paired_groups_refuses_sessions_without_shared_draws(tmp_path, capsys):
    pg = _load("paired_groups")
    a = _session(tmp_path, "a", [("baseline", 1, "S1", False)])
    b = _session(tmp_path, "b", [("open-loop", 2, "S1", False)])
    assert pg.main([str(a), str(b)]) == 2
    assert "do not share draws" in capsys.readouterr().err


def test_paired_groups_pairs_by_draw_seed_across_batches(tmp_path, capsys):
    """A second batch numbers its trials from 0 again: trials pair by draw seed, so a session
    with two batches pairs with the right draws; one draw twice in a session is refused."""
    import numpy as np

    from teachtool.session import Session
    from teachtool.types import Sample

    pg = _load("paired_groups")
    ex = _session(tmp_path, "ex", [("blind", 11, "S1", True)])
    w = Session.open(ex).new_trial({"seed": 12, "mode": "blind", "number_in_batch": 0})
    w.append(Sample(0, 0.0, np.zeros(6), np.full(32, 6500.0)))
    w.finish({"label": "F4", "label_source": "auto", "recovery": {"fired": True}})
    ol = _session(tmp_path, "ol", [("open-loop", 12, "S1", False),
                                   ("open-loop", 11, "F1", False)])
    assert set(pg.trials_by_draw(ex)) == {11, 12}
    assert pg.main([str(ex), str(ol)]) == 0
    out = capsys.readouterr().out
    # seed 11: F1 open loop, rescued; seed 12: S1 open loop, spoiled into F4
    assert "blind: 2 trials, 1 S1 open loop; shifted 2; would-be successes spoiled 1 of 1; " \
           "would-be failures rescued 1 of 1" in out
    w = Session.open(ol).new_trial({"seed": 12, "mode": "open-loop", "number_in_batch": 2})
    w.append(Sample(0, 0.0, np.zeros(6), np.full(32, 6500.0)))
    w.finish({"label": "F1", "label_source": "auto"})
    with pytest.raises(SystemExit, match="trials 0 and 2 replay the same draw"):
        pg.trials_by_draw(ol)


def test_success_by_offset_bins_trials_by_dx_and_dy(tmp_path, capsys):
    import numpy as np

    from teachtool.session import Session
    from teachtool.types import Sample

    sbo = _load("success_by_offset")
    s = Session.create(tmp_path, "s", {"rate_hz": 10.0, "rig": "twin"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for dx, dy, lab in ((-0.0015, 0.0005, "F1"), (0.0015, 0.0005, "S1"), (0.0012, -0.0005, "F3")):
        w = s.new_trial({"seed": 1, "mode": "open-loop",
                         "perturbation": {"r_m": 0.0, "theta_rad": 0.0, "dx_m": dx, "dy_m": dy}})
        w.append(Sample(0, 0.0, pose, np.full(32, 6500.0)))
        w.finish({"label": lab, "label_source": "auto"})
    assert sbo.main([str(s.path)]) == 0
    out = capsys.readouterr().out
    assert "3 trials, success 33.3 %" in out
    assert "| -2..-1 | 0.0 % | 1 | — | 0 |" in out
    assert "| +1..+2 | 50.0 % | 2 | — | 0 |" in out
    assert "| -1..+0 | — | 0 | 0.0 % | 1 |" in out
    assert "| +0..+1 | — | 0 | 50.0 % | 2 |" in out
    with pytest.raises(SystemExit) as e:
        sbo.main([str(s.path), "--bin-mm", "0"])
    assert e.value.code == 2 and "--bin-mm" in capsys.readouterr().err


def test_sweep_paper_masses_are_hollow_balls_through_the_papers_50_mm_sphere():
    from teachtool.types import ObjectSpec

    sw = _load("sweep_adaptation")
    assert sw.paper_mass_g(50) == 18.0          # paper, Table 2
    assert abs(sw.paper_mass_g(70) - 34) < 1.5  # paper: 34 g; the shell rule gives 35.3 g
    assert sw.paper_mass_g(40) == 11.5
    specs = [ObjectSpec.parse(s) for s in sw.PAPER_SPHERES]
    assert [round(o.size_m[0] * 1000) for o in specs] == list(range(40, 80, 5))
    assert [o.mass_kg * 1000 for o in specs] == pytest.approx(
        [sw.paper_mass_g(d) for d in range(40, 80, 5)])


def test_sweep_pairs_trials_by_draw_and_tests_the_discordant_ones(tmp_path):
    sw = _load("sweep_adaptation")
    _session(tmp_path, "ad", [("open-loop", k, lab, False)
                              for k, lab in enumerate(["S1", "S1", "S1", "F3", "S1"])])
    _session(tmp_path, "un", [("open-loop", k, lab, False)
                              for k, lab in enumerate(["S1", "F1", "F1", "S1", "F4"])])
    # trials 1, 2 and 4 rescued by adapting, trial 3 spoiled, trial 0 the same
    assert sw.paired_counts(tmp_path, "ad", "un") == (3, 1)


def test_calibration_paper_masses_come_from_the_sweeps_rule():
    cal, sw = _load("calibrate_adaptation"), _load("sweep_adaptation")
    assert cal._sphere(40, "paper") == f"sphere:40:{sw.paper_mass_g(40):g}" == "sphere:40:11.5"
    assert cal._sphere(40, "34g") == "sphere:40:34"


def test_demo_outcomes_replays_the_templates_of_the_demonstrations_that_held(monkeypatch,
                                                                             capsys):
    """--template-trials: only a demonstration that held (S1) gets keypoints, the shipped tags
    and N replays, and its row is computed from the replays' counts."""
    do = _load("demo_outcomes")
    labels = {1: "S1", 2: "F1"}
    monkeypatch.setattr(do, "record_outcome", lambda root, seed, off: labels[seed])
    calls = []

    def cli(root, *args):
        calls.append(args)
        if args[0] == "trials":
            return '{"counts": {"S1": 3, "F1": 1}}'
        return "{}"

    monkeypatch.setattr(do, "_cli", cli)
    assert do.main(["--seeds", "1-2", "--offsets-mm", "0,0", "--template-trials", "4",
                    "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert [c[:2] for c in calls] == [("keypoints", "s1_0_0"), ("tag", "s1_0_0"),
                                      ("tag", "s1_0_0"), ("trials", "s1_0_0")]
    assert ("trials", "s1_0_0", "--n", "4", "--seed", "3000", "--workers", "1",
            "--json") == calls[-1]
    assert "| 1 | 0, 0 | 75.0 % | 25.0 % | 0.0 % | 0.0 % | 0.0 % | 0.0 % |" in out
    assert "| 0, 0 | S1 | F1 | 1 of 2 |" in out


def test_demo_outcomes_unperturbed_replays_run_on_a_copy_made_before_any_trial(monkeypatch,
                                                                               capsys):
    """--unperturbed-trials M: the tagged session is copied before its perturbed batch, and the
    copy gets M replays with --perturb-mm 0 and the unperturbed seed; both rows are printed."""
    do = _load("demo_outcomes")
    monkeypatch.setattr(do, "record_outcome", lambda root, seed, off: "S1")
    calls = []
    monkeypatch.setattr(do.shutil, "copytree", lambda a, b: calls.append(("copy", a.name, b.name)))

    def cli(root, *args):
        calls.append(args)
        if args[0] == "trials":
            return ('{"counts": {"S1": 1, "F1": 3}}' if "--perturb-mm" in args
                    else '{"counts": {"S1": 3, "F1": 1}}')
        return "{}"

    monkeypatch.setattr(do, "_cli", cli)
    assert do.main(["--seeds", "1", "--offsets-mm", "0,0", "--template-trials", "4",
                    "--unperturbed-trials", "2", "--unperturbed-seed", "77",
                    "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert [c[:2] for c in calls] == [("keypoints", "s1_0_0"), ("tag", "s1_0_0"),
                                      ("tag", "s1_0_0"), ("copy", "s1_0_0"),
                                      ("trials", "s1_0_0"), ("trials", "s1_0_0_u")]
    assert calls[3] == ("copy", "s1_0_0", "s1_0_0_u")
    assert calls[-1] == ("trials", "s1_0_0_u", "--n", "2", "--seed", "77", "--perturb-mm", "0",
                         "--workers", "1", "--json")
    assert ("| 1 | 0, 0 | 75.0 % | 25.0 % | 0.0 % | 0.0 % | 0.0 % | 0.0 % | 25.0 % | 75.0 % |"
            in out)


def _band_table(rows: dict[int, str], dxs=(-1, 0, 1)) -> str:
    """A calibrate_adaptation.py --band table: rows {dy: 'S1 F1 S1'} at dz 0, plus a dz 8 row
    that the reader must skip."""
    head = ("| object | pivot | pitch° | roll° | yaw° | dy mm | dz mm | "
            + " | ".join(f"dx {d:+d}" for d in dxs) + " |")
    out = ["2026-12-23, a note line", "", head, "| --- " * (7 + len(dxs)) + "|"]
    for dy, codes in rows.items():
        out.append(f"| sphere:60:34 | - | +0 | +0 | +0 | {dy:+d} | +0 | "
                   + " | ".join(codes.split()) + " |")
    out.append("| sphere:60:34 | - | +0 | +0 | +0 | +0 | +8 | " + " | ".join(["F4"] * len(dxs))
               + " |")
    return "\n".join(out) + "\n"


def test_band_map_shares_reads_the_table_and_counts_the_draws_by_nearest_cell(tmp_path, capsys):
    bms = _load("band_map_shares")
    p = tmp_path / "map.txt"
    p.write_text(_band_table({-1: "F1 F1 F1", 0: "F1 S1 F3", 1: "F4 F4 F4"}))
    cells = bms.load_map(p)
    assert len(cells) == 9 and cells[(0, 0)] == "S1" and cells[(1, 0)] == "F3"  # dz 8 skipped
    # a radius of 0.4 mm never leaves the own cell; 20 mm reaches the map's clamped edges
    assert bms.shares(cells, (0.0, 0.0), radius_mm=0.4, n=500) == {"S1": 100.0}
    assert bms.shares(cells, (1.0, 0.0), radius_mm=0.4, n=500) == {"F3": 100.0}
    wide = bms.shares(cells, (0.0, 0.0), radius_mm=20.0, n=4000)
    assert set(wide) == {"S1", "F1", "F3", "F4"} and abs(sum(wide.values()) - 100.0) < 1e-9
    assert 40.0 < wide["F4"] < 50.0 and wide["S1"] < 5.0  # dy > 0.5 mm: just under half
    assert not bms.robust(cells, (0.0, 0.0))  # S1, but none of its neighbours
    assert bms.main([str(p), "--offsets", "0,0 1,0", "--radius-mm", "0.4", "--n", "200"]) == 0
    out = capsys.readouterr().out
    assert "| 0, 0 | S1 | S1 100.0 %, F1 0.0 %" in out and "| 1, 0 | F3 |" in out


def test_band_map_shares_robust_search_and_bad_input(tmp_path, capsys):
    bms = _load("band_map_shares")
    p = tmp_path / "map.txt"
    p.write_text(_band_table({-1: "F1 S1 F1", 0: "S1 S1 S1", 1: "F1 F1 F1"}))
    cells = bms.load_map(p)
    assert bms.robust(cells, (0.0, 0.0))        # S1 with three S1 neighbours of four
    assert bms.robust(cells, (0.4, -0.4))       # the same cell
    assert not bms.robust(cells, (0.5, 0.0))    # (1, 0): S1, but only one S1 neighbour
    bad = tmp_path / "bad.txt"
    bad.write_text(_band_table({0: "S1 S9 S1"}))
    assert bms.main([str(bad)]) == 2
    assert f"{bad}:5: outcome 'S9'" in capsys.readouterr().err
    empty = tmp_path / "empty.txt"
    empty.write_text("nothing here\n")
    assert bms.main([str(empty)]) == 2
    assert "no band-map rows" in capsys.readouterr().err
    assert bms.main([str(p), "--offsets", "1"]) == 2
    assert "--offsets: '1' is not DX,DY" in capsys.readouterr().err


def test_band_map_shares_search_keeps_only_offsets_whose_draws_stay_on_the_map(tmp_path,
                                                                                capsys):
    """A 9 × 3 map: an offset 2 mm from its y edge with R 5 mm would read the clamped edge
    cells for most draws, so --search skips it, and --offsets marks it."""
    bms = _load("band_map_shares")
    p = tmp_path / "map.txt"
    dxs = tuple(range(-4, 5))
    p.write_text(_band_table({-1: " ".join(["F1"] * 9), 0: " ".join(["S1"] * 9),
                              1: " ".join(["F1"] * 9)}, dxs=dxs))
    cells = bms.load_map(p)
    assert bms.covers(cells, (0.0, 0.0), radius_mm=1.5)
    assert not bms.covers(cells, (0.0, 0.0), radius_mm=1.6)   # y spans -1.5..+1.5 mm
    assert not bms.covers(cells, (3.5, 0.0), radius_mm=1.5)   # x spans -4.5..+4.5 mm
    assert bms.main([str(p), "--search", "--radius-mm", "5", "--n", "1000"]) == 0
    assert "| (none) |" in capsys.readouterr().out
    assert bms.main([str(p), "--offsets", "0,0", "--radius-mm", "5", "--n", "100"]) == 0
    assert "draws off the map" in capsys.readouterr().out
    bad = tmp_path / "nohead.txt"
    bad.write_text(_band_table({0: "S1 S1 S1"}).replace("| dz mm |", "| height |"))
    assert bms.main([str(bad)]) == 2
    assert "needs 'dy mm', 'dz mm'" in capsys.readouterr().err


def test_recovery_shifts_pairs_blind_batches_with_the_open_loop_and_estimates_the_gate(capsys):
    """Per shift: would-be failures rescued and would-be successes spoiled, paired by draw; the
    gated estimate swaps in a shift's blind outcome only where the gate shifted at the blind
    time, and checks that at the default shift the gated and blind trials agree."""
    import argparse

    rs = _load("recovery_shifts")
    assert rs.parse_shift("12,0") == (12.0, 0.0, 0.0, None)
    assert rs.parse_shift("14,0,-2/7.5") == (14.0, 0.0, -2.0, 7.5)
    assert rs.shift_name((14.0, 0.0, -2.0, 7.5)) == "p14_p0_m2_out7d5"
    for bad in ("12", "a,b", "1,2,3,4", "12,0/x"):
        with pytest.raises(SystemExit, match="DX,DY"):
            rs.parse_shift(bad)
    ol = {k: {"label": lab} for k, lab in enumerate(["S1", "S1", "F1", "F1", "F3"])}

    def gate(value, t, label):
        return {"label": label, "decision": {"value": value, "t_s": t},
                "recovery": {"fired": value == 1}}
    # trial 1 a would-be success shifted at 7.0 (spoiled), 2 and 3 shifted at 7.0, 4 later
    gated = {0: gate(0, 7.0, "S1"), 1: gate(1, 7.0, "F4"), 2: gate(1, 7.0, "S1"),
             3: gate(1, 7.0, "F3"), 4: gate(1, 8.2, "S1")}
    b10 = {k: {"label": lab} for k, lab in enumerate(["F4", "F4", "S1", "F3", "F3"])}
    b14 = {k: {"label": lab} for k, lab in enumerate(["S1", "S1", "S1", "S1", "F3"])}
    a = argparse.Namespace(seed=1, steps=rs.DEFAULT_STEPS)  # the gate's own ramp: checked
    rs.report(ol, gated, {(10.0, 0.0, 0.0, None): b10, (14.0, 0.0, 0.0, None): b14}, 7.0, a)
    out = capsys.readouterr().out
    assert "5 draws paired; open loop S1 2, F1 2, F3 1" in out
    assert "| +10, +0, +0 | 1/5 (20.0 %) | 1/3 (33 %) | 1/2 (50 %) | 2/2 (100 %) |" in out
    assert "| +14, +0, +0 | 4/5 (80.0 %) | 2/3 (67 %) | 2/2 (100 %) | 0/2 (0 %) |" in out
    assert "shifted at 7 s: 3, later: 1" in out
    assert "check: 3 of 3 gated trials shifted at 7 s end as the blind trial" in out
    # 14 mm: trial 0 kept (not shifted), 1-3 from b14 (all S1), 4 as measured (S1)
    assert "| +14, +0, +0 | 5/5 (100.0 %) | 3/3 (100.0 %) |" in out
    assert "| +10, +0, +0 | 3/5 (60.0 %) | 1/3 (33.3 %) |" in out
    # --why: the would-be failures a shift left, by the judge's reason with the times left out
    b10[3]["judge_reason"] = "never lifted: pushed out of the recess at 8.10 s by the thumb"
    b10[4]["judge_reason"] = "never lifted: pushed out of the recess at 9.35 s by the thumb"
    rs.report(ol, None, {(10.0, 0.0, 0.0, None): b10}, 7.0, argparse.Namespace(
        seed=1, steps=rs.DEFAULT_STEPS, why=True))
    out = capsys.readouterr().out
    assert "not rescued at +10, +0, +0: 2\n     2  never lifted: pushed out of the recess at T " \
           "by the thumb" in out


def _gate_trial(folder: Path, batch: int, k: int, label: str, z70: float, dec=None,
                fired=False):
    folder.mkdir(parents=True)
    text = (f'batch = {batch}\nnumber_in_batch = {k}\nseed = {1000 + k}\nlabel = "{label}"\n'
            f"[recovery]\nfired = {'true' if fired else 'false'}\n")
    if dec is not None:
        text += f"[decision]\nvalue = {dec[0]}\nt_s = {dec[1]}\n"
    (folder / "trial.toml").write_text(text)
    rows = ["n,pred_z"] + [f"{i},{z70 if i == 70 else 0.9}" for i in range(80)]
    (folder / "samples.csv").write_text("\n".join(rows) + "\n")


def test_gate_offline_takes_the_blind_outcome_where_z_is_above_the_threshold(tmp_path, capsys):
    go = _load("gate_offline")
    # draw: (open loop, blind, Z at sample 70 read from B, lab gate's decision, its outcome)
    draws = [("S1", "F4", 0.1, (0, 7.0), "S1"),   # the gate spares a would-be success
             ("F1", "S1", 0.9, (1, 7.0), "S1"),   # rescued either way
             ("F1", "S1", 0.45, (1, 8.2), "F3"),  # the late shift fails where 7.0 s worked
             ("S1", "S1", 0.7, (1, 7.0), "S1")]
    for k, (o, b, z, dec, g) in enumerate(draws):
        _gate_trial(tmp_path / "O" / "trials" / str(k), 0, k, o, z)
        _gate_trial(tmp_path / "B" / "trials" / str(k), 0, k, b, z, fired=True)
        _gate_trial(tmp_path / "G" / "trials" / str(k), 0, k, g, z, dec=dec,
                    fired=dec[0] == 1)
    assert go.main([str(tmp_path), "--thresholds", "0.5,0.95"]) == 0
    out = capsys.readouterr().out
    assert "4 draws; S1: O 2 (50.0 %), B 3 (75.0 %), G 3 (75.0 %)" in out
    # θ 0.5: shifted draws 1 and 3 (B: S1, S1), spared 0 and 2 (O: S1, F1): 3 S1, one would-be
    # success spared, one would-be failure left unshifted that the shift rescues
    assert "0.50     3 ( 75.0 %)     2         1" in out
    assert "0.95     2 ( 50.0 %)     0         1" in out
    assert "failure later, shifted          1   O    0   G    0   B    1   (G − B -1)" in out
    # ... and what the late shift made of that index trap
    assert "    G's failures there, open-loop outcome → G's: F1→F3 1\n" in out
    assert ("success at 7.0 s                1   O    1   G    1   B    0   (G − B +1); "
            "B spoils 1 of O's 1 S1 into F4 1") in out


def _exp_trial(folder: Path, k: int, mode: str, label: str, seed: int | None = None):
    folder.mkdir(parents=True)
    (folder / "trial.toml").write_text(f'batch = 0\nnumber_in_batch = {k}\nmode = "{mode}"\n'
                                       f'seed = {1000 + k if seed is None else seed}\n'
                                       f'label = "{label}"\n')


def test_gate_offline_checks_an_experiment_against_the_paired_batches(tmp_path, capsys):
    go = _load("gate_offline")
    for k, (o, g, b) in enumerate([("F1", "S1", "F4"), ("S1", "S1", "F4"), ("F1", "F3", "S1")]):
        _gate_trial(tmp_path / "p" / "O" / "trials" / str(k), 0, k, o, 0.5)
        _gate_trial(tmp_path / "p" / "G" / "trials" / str(k), 0, k, g, 0.5)
        _gate_trial(tmp_path / "p" / "B" / "trials" / str(k), 0, k, b, 0.5)
    exp = tmp_path / "exp"
    _exp_trial(exp / "trials" / "0", 0, "baseline", "F1")        # = O
    _exp_trial(exp / "trials" / "1", 1, "intervention", "S1")    # = G
    _exp_trial(exp / "trials" / "2", 2, "blind", "F3")           # B ended S1: differs
    assert go.main([str(tmp_path / "p"), "--experiment", str(exp)]) == 0
    out = capsys.readouterr().out
    assert "3 trials, 2 ended as their group's trial of the same draw; differ: 2 blind F3 / B S1" \
        in out
    _exp_trial(exp / "trials" / "3", 3, "baseline", "S1")       # no draw 3 in O
    assert go.main([str(tmp_path / "p"), "--experiment", str(exp)]) == 2
    assert "trial (0, 3) (baseline) has no trial of the same draw" in capsys.readouterr().err


def test_gate_offline_refuses_groups_without_the_same_draws(tmp_path, capsys):
    go = _load("gate_offline")
    _gate_trial(tmp_path / "O" / "trials" / "0", 0, 0, "S1", 0.2)
    assert go.main([str(tmp_path)]) == 2
    assert "needs O and B sessions" in capsys.readouterr().err
    _gate_trial(tmp_path / "B" / "trials" / "0", 0, 1, "S1", 0.2)
    assert go.main([str(tmp_path)]) == 2
    assert "draw (0, 1) is missing from a group" in capsys.readouterr().err


def test_object_motion_summarises_where_an_object_went_and_how_it_turned():
    """object_motion.py: from 10 Hz frames and the 10 ms contact log, a failure's direction out
    of the recess, its turn and tilt by then, the thumb's force, the hand's upward force and the
    fingers' push direction; a lifted success has no 'left' entry; the report counts both."""
    import math

    import numpy as np

    from teachtool.rig.twin.sim import PARTNERS, TrialLog

    om = _load("object_motion")
    t = np.arange(0.0, 2.0, 0.01)
    n = len(t)
    force = np.zeros((n, len(PARTNERS)))
    force[50:, PARTNERS.index("thumb")] = 0.5  # the thumb presses from 0.5 s
    # pushed out sideways (+y) from 1.0 s, reaching 20 mm; never lifted
    pos = np.zeros((n, 3))
    pos[:, 2] = 0.04
    pos[100:, 1] = np.linspace(0.0, 0.02, n - 100)
    log = TrialLog(t_s=t, obj_pos_m=pos, touch=force > 0, force_n=force,
                   wrist_q=np.zeros((n, 6)), obj_rest_m=np.array([0.0, 0.0, 0.04]))
    # turned 30° about z by 1.5 s; the index pushes at 30° off the pinch line with 1 N
    q30 = [math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15))]
    frames = [(k / 10, pos[k * 10], np.array([1.0, 0, 0, 0] if k < 15 else q30), 0.1,
               [(30.0, 1.0)]) for k in range(20)]
    res = om.summarise("F3", frames, log)
    assert res["left"]["direction_deg"] == pytest.approx(90.0)
    assert res["left"]["yaw_deg"] == pytest.approx(30.0, abs=1e-6)
    assert res["left"]["tilt_deg"] == pytest.approx(0.0, abs=1e-6)
    assert res["left"]["thumb_before"] is True
    assert res["thumb_peak_n"] == pytest.approx(0.5)
    assert res["hand_up_peak_n"] == pytest.approx(0.1)
    assert res["finger_azimuth_deg"] == pytest.approx(30.0)
    # a success lifted 50 mm before it moves sideways: no "left" entry
    lifted = pos.copy()
    lifted[60:, 2] = 0.09
    log2 = TrialLog(t_s=t, obj_pos_m=lifted, touch=force > 0, force_n=force,
                    wrist_q=np.zeros((n, 6)), obj_rest_m=np.array([0.0, 0.0, 0.04]))
    ok = om.summarise("S1", frames, log2)
    assert "left" not in ok and ok["max_rise_mm"] == pytest.approx(50.0)
    for r in (res, ok):
        r["weight_n"] = 0.33
    lines = om.report("cylinder:50x50:34", [res, ok])
    assert lines[0] == "cylinder:50x50:34: 2 trials, F3 1, S1 1"
    assert "sideways (±y) 1" in lines[1] and "thumb had pressed it (≥ 0.2 N) in 1" in lines[1]


def test_ensemble_probe_averages_z_and_scores_at_the_evaluation_threshold():
    ep = _load("ensemble_probe")
    fail = np.array([True, True, False, False])
    # two models, two lengths; each wrong on a different trial at the first length
    a = np.array([[0.9, 0.9], [0.4, 0.8], [0.1, 0.2], [0.3, 0.1]])
    b = np.array([[0.7, 0.9], [0.8, 0.9], [0.6, 0.1], [0.2, 0.1]])
    assert ep.accuracy(a, fail) == [0.75, 1.0]
    assert ep.accuracy(b, fail) == [0.75, 1.0]
    z = ep.ensemble_z([a, b])
    assert z[1, 0] == pytest.approx(0.6) and z[2, 0] == pytest.approx(0.35)
    assert ep.accuracy(z, fail) == [1.0, 1.0]
    # Z of exactly 0.5 is not a failure (Z > 0.5, as teachtool eval); a row without skin is
    # left out, not scored as a success
    c = np.array([[0.5, 0.6], [np.nan, np.nan], [0.1, 0.1], [0.2, 0.2]])
    assert ep.accuracy(c, fail) == pytest.approx([2 / 3, 1.0])
    # the threshold is teachtool eval's, so the probe's single-model column is eval's figure
    from teachtool.predict.evaluate import THRESHOLD

    assert ep.THRESHOLD == THRESHOLD


def test_outcome_contacts_measures_the_press_and_the_thumb_by_the_decision_and_after():
    """outcome_contacts.py, on a constructed 10 ms log in trajectory time (origin 1.0 s): the
    index presses the object against the table from 5 s to 8 s, the thumb holds it from 7.5 s;
    by 7 s that is 2 s pressed and no thumb, over the trial 3 s and a stable thumb; the medians
    count the stable thumbs."""
    from teachtool.rig.twin.sim import PARTNERS, TrialLog

    oc = _load("outcome_contacts")
    t = np.round(np.arange(0.0, 10.0, 0.01), 6)
    tt = t - 1.0
    n = len(t)
    force = np.zeros((n, len(PARTNERS)))
    force[:, PARTNERS.index("table")] = 0.3
    force[(tt >= 5.0) & (tt < 8.0), PARTNERS.index("index")] = 1.0
    force[(tt >= 7.5) & (tt < 9.0), PARTNERS.index("thumb")] = 0.5
    pos = np.zeros((n, 3))
    pos[:, 0] = np.clip(tt - 5.0, 0.0, 1.0) * 0.003  # 3 mm by 6 s
    pos[tt >= 8.5, 2] = 0.02                         # lifted 20 mm
    log = TrialLog(t_s=t, obj_pos_m=pos, touch=force > 0, force_n=force,
                   wrist_q=np.zeros((n, 6)), obj_rest_m=np.zeros(3))
    s = oc.contact_summary(log, t_origin_s=1.0, until_s=7.0)
    assert s["by"]["pressed_s"] == pytest.approx(2.0, abs=0.011)
    assert s["by"]["stable_thumb"] is False and s["by"]["thumb_peak_n"] == 0.0
    assert s["by"]["finger_peak_n"] == 1.0 and s["by"]["moved_mm"] == pytest.approx(3.0)
    assert s["whole"]["pressed_s"] == pytest.approx(3.0, abs=0.011)
    assert s["whole"]["stable_thumb"] is True and s["whole"]["thumb_peak_n"] == 0.5
    assert s["whole"]["rose_mm"] == pytest.approx(20.0)
    # a thumb touch shorter than the judge's 0.3 s is not stable
    force[(tt >= 7.5) & (tt < 9.0), PARTNERS.index("thumb")] = 0.0
    force[(tt >= 6.0) & (tt < 6.2), PARTNERS.index("thumb")] = 0.5
    short = oc.contact_summary(TrialLog(t_s=t, obj_pos_m=pos, touch=force > 0, force_n=force,
                                        wrist_q=np.zeros((n, 6)), obj_rest_m=np.zeros(3)),
                               t_origin_s=1.0, until_s=7.0)
    assert short["whole"]["stable_thumb"] is False and short["by"]["thumb_peak_n"] == 0.5
    m = oc.medians([s, short, s])
    assert m["by"]["pressed_s"] == pytest.approx(2.0, abs=0.011)
    assert m["whole"]["stable_thumb"] == 2 and m["by"]["stable_thumb"] == 0



def test_recovery_shifts_resolves_a_relative_model_path_and_refuses_a_missing_one(
        tmp_path, monkeypatch):
    """The batches run inside the sessions directory, so ``--model models/x.pt`` is resolved
    from where the script was started; a missing model is refused before any trial runs."""
    rs = _load("recovery_shifts")
    calls = []

    def fake_batch(sessions, name, n, seed, extra, workers):
        calls.append(list(extra))
        if extra:  # the gated batch: enough seen
            raise SystemExit("stop")
        return {}

    monkeypatch.setattr(rs, "run_batch", fake_batch)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match="not found"):
        rs.main(["--seed", "1", "--model", "models/none.pt", "--keep", "kept"])
    assert calls == []
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "x.pt").write_bytes(b"")
    with pytest.raises(SystemExit, match="stop"):
        rs.main(["--seed", "1", "--model", "models/x.pt", "--keep", "kept", "--gated"])
    # the open-loop batch gets no model, the gated one the absolute path
    assert calls[0] == []
    assert calls[1][:2] == ["--predict", str((tmp_path / "models" / "x.pt").resolve())]


def test_prefix_probe_prefixes_remove_the_baseline_and_hold_a_missing_reading():
    pp = _load("prefix_probe")
    skin = np.full((30, 32), 6500.0)
    skin[:20, 3] = 6400.0       # channel 3 rests 100 counts lower for the baseline's 20 samples
    skin[25:, 5] += 80.0        # a contact on channel 5 from sample 25
    skin[26, 5] = np.nan        # one reading lost: held at its previous value
    other = np.full((40, 32), 7000.0)
    x = pp.prefixes([skin, other], 28)
    assert x.shape == (2, 28, 32)
    assert x[0, 0, 0] == 0.0 and x[1, 27, 31] == 0.0  # the resting level is removed per trial
    assert x[0, 24, 3] == pytest.approx(100.0)          # the baseline is the first 20 samples'
    assert x[0, 25, 5] == pytest.approx(80.0)
    assert x[0, 26, 5] == pytest.approx(80.0)           # NaN held, not zero
    assert np.isfinite(x).all()
    # only the prefix is used: nothing after sample 28 enters
    late = skin.copy()
    late[28:, :] += 1000.0
    assert np.array_equal(pp.prefixes([late, other], 28), x)


def test_prefix_probe_names_a_missing_session(tmp_path, capsys):
    pp = _load("prefix_probe")
    assert pp.main([str(tmp_path / "nope"), "--probes", "cnn"]) == 2
    assert "nope: no such session folder" in capsys.readouterr().err


def test_prefix_probe_counts_the_linear_probes_success_calls_by_outcome():
    pp = _load("prefix_probe")
    labels = ["S1"] * 30 + ["F1"] * 30 + ["F3"] * 20
    ok = np.array([lab == "S1" for lab in labels])
    folds = np.arange(len(ok)) % 5

    def skins(rise_at):
        rng = np.random.default_rng(0)
        out = []
        for lab in labels:
            s = 6500.0 + rng.normal(0.0, 3.0, (40, 32))
            if lab == "S1":
                s[rise_at:, 4] += 50.0  # the successes rise on one channel
            out.append(s)
        return out

    # the rise before the 3 s cut-off: every trial is called right
    calls = pp.logistic_calls_by_label(skins(22), ok, labels, 3.0, folds)
    assert calls == {"F1": {"n": 30, "called_success": 0}, "F3": {"n": 20, "called_success": 0},
                     "S1": {"n": 30, "called_success": 30}}
    # the same rise after it tells the probe nothing: the successes are not found
    assert pp.logistic_calls_by_label(skins(35), ok, labels, 3.0, folds)["S1"][
        "called_success"] < 15  # 7 of 30 measured


def test_calibration_drag_moves_the_thumb_contact_and_lift_apart_from_the_fingers(monkeypatch):
    """--drag-mm shifts keypoints 3 and 4 (thumb contact, lift) in x on top of the grasp's dx;
    keypoints 1 and 2 (approach, finger contacts) get the dx alone; nothing else moves."""
    import argparse

    import teachtool.replay as replay
    from teachtool.experiment import TrialSpec
    from teachtool.types import Perturbation

    cal = _load("calibrate_adaptation")
    seen = {}

    def fake_plan(d, pert):
        seen["kp"] = np.asarray(d["keypoint_poses"])
        return "plan"

    class Done:
        meta = {"label": "S1"}

    monkeypatch.setattr(replay, "make_plan", fake_plan)
    monkeypatch.setattr(replay, "run_trial", lambda rig, plan, seed: Done())
    monkeypatch.setattr(cal, "_rig", lambda spec: None)
    spec = TrialSpec(0, 0, Perturbation(), "open-loop")
    out = cal._trial(("sphere:60:34", 4.0, spec, 0.0, cal.NO_TURN, 0.0, -6.0))
    assert out[3] == (0.0, 0.0, 0.0, "wrist", 0.0, -6.0) and out[4] == "S1"
    d = (seen["kp"] - cal._load()["R0"]) * 1000.0  # mm
    assert d[1:3, 0] == pytest.approx([4.0, 4.0]) and d[3:5, 0] == pytest.approx([-2.0, -2.0])
    assert np.abs(d[[0, 5, 6, 7]]).max() == 0.0 and np.abs(d[1:5, 1:]).max() < 1e-9
    a = argparse.Namespace(pivot="wrist", pitch_deg="0", roll_deg="0", yaw_deg="0", dy_mm="0",
                           drag_mm="-6,0")
    assert cal._turns(a) == [(0.0, 0.0, 0.0, "-", 0.0, -6.0), (0.0, 0.0, 0.0, "-", 0.0, 0.0)]
