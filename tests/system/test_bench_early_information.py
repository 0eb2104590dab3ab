"""The two benchmarks of what is known early on the twin. outcome_sensitivity.py: its trials
are the product's (the drawn runs end as the same trials of ``teachtool trials`` do), and its
parting time reads the physics logs as it says (the sphere's gap or a contact force, whichever
parts first). skin_ideal_probe.py: its calibrated reading is the trial loop's own, the
noise-free one has no noise, the receptors' one is the physics' inputs."""

from __future__ import annotations

import json
import shutil
import tomllib

import numpy as np
from fakes import REPO, load_bench

from teachtool.cli import main


def _log(t, obj, force):
    return {"t_s": np.asarray(t, float), "obj_m": np.asarray(obj, float),
            "force_n": np.asarray(force, float)}


def test_parting_time_is_the_first_sample_where_position_or_force_differ():
    os_ = load_bench("outcome_sensitivity")
    t = np.arange(6) * 0.5
    still = np.zeros((6, 3))
    none = np.zeros((6, 7))
    a = _log(t, still, none)
    moved = still.copy()
    moved[4:, 0] = 0.003  # 3 mm from t = 2.0 s
    assert os_.parting_time_s(a, _log(t, moved, none), 0.002, 0.02) == 2.0
    assert os_.parting_time_s(a, _log(t, moved, none), 0.004, 0.02) is None
    pressed = none.copy()
    pressed[2:, 3] = 0.05  # 0.05 N more on one partner from t = 1.0 s
    assert os_.parting_time_s(a, _log(t, moved, pressed), 0.002, 0.02) == 1.0
    assert os_.parting_time_s(a, _log(t, still, pressed), 0.002, 0.1) is None
    # a shorter log is compared over its length only
    assert os_.parting_time_s(a, _log(t[:3], moved[:3], none[:3]), 0.002, 0.02) is None


def _trials_command(tmp_path, capsys, n: int):
    """A fresh copy "chk" of sessions/sample with ``teachtool trials chk --n N --seed 950``
    run in it: (the sessions folder, the labels in trial order)."""
    sessions = tmp_path / "sessions"
    (sessions / "chk").mkdir(parents=True)
    for f in ("session.toml", "template.toml", "demo.csv"):
        shutil.copy(REPO / "sessions" / "sample" / f, sessions / "chk" / f)
    assert main(["--sessions-dir", str(sessions), "trials", "chk", "--n", str(n), "--seed",
                 "950", "--workers", "1", "--json"]) == 0
    capsys.readouterr()
    trials = sessions / "chk" / "trials"
    return sessions, [tomllib.loads((d / "trial.toml").read_text())["label"]
                      for d in sorted(trials.iterdir(), key=lambda d: int(d.name))]


def test_drawn_runs_end_as_the_trials_command_ends_them(tmp_path, capsys):
    os_ = load_bench("outcome_sensitivity")
    _, labels = _trials_command(tmp_path, capsys, 3)
    out = tmp_path / "s.json"
    assert os_.main([str(REPO / "sessions" / "sample"), "--n", "3", "--seed", "950",
                     "--nudges-mm", "0.001", "--workers", "1", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["drawn_codes"] == labels  # trial by trial
    assert len(r["nudges"][0]["codes"]) == 3
    assert [n["nudge_mm"] for n in r["nudges"]] == [0.001]
    assert "| 0.001 |" in capsys.readouterr().out


def test_skin_read_many_ways_from_one_trial():
    sp = load_bench("skin_ideal_probe")
    from teachtool.experiment import trial_specs

    spec = trial_specs(1, 950, 0.005, "open-loop")[0]
    sp._init(str(REPO / "sessions" / "sample"))
    t = sp._one((spec.seed, spec.perturbation))  # raises if a sample's counts are not its frame's
    assert set(sp.READINGS) <= set(t)
    n = len(t["calibrated"])
    assert n > 150 and all(len(t[k]) == n for k in sp.READINGS)
    assert t["receptors"].shape[1] == 64 and t["calibrated"].shape[1] == 32
    rest = slice(0, 20)  # the first 2 s: the hand still in the air
    assert np.abs(t["receptors"][rest]).max() < 1e-3  # no load, next to no bending (N, rad)
    assert np.abs(np.diff(t["noise-free"][rest], axis=0)).max() <= 1.0  # only rounding is left
    step = np.std(np.diff(t["calibrated"][rest], axis=0))
    assert step > 3.0  # ~3.5 counts of white noise, sqrt(2) more in a difference
    assert np.std(np.diff(t["without white"][rest], axis=0)) < 0.5 * step  # wander is slow
    # the contact shows in every reading
    assert np.abs(t["noise-free"] - t["noise-free"][0]).max() > 50
    assert t["label"] in ("S1", "F1", "F2", "F3", "F4", "X")


def test_causal_mean_uses_only_the_past_and_skips_missing_samples():
    sp = load_bench("skin_ideal_probe")
    x = np.array([[0.0, 1.0], [2.0, 3.0], [np.nan, 5.0], [6.0, 7.0], [8.0, 9.0]])
    assert np.array_equal(sp.causal_mean(x, 2), [[0, 1], [1, 2], [2, 4], [6, 6], [7, 8]])
    y = x.copy()
    y[4] = 1000.0  # the future does not move the past
    assert np.array_equal(sp.causal_mean(y, 3)[:4], sp.causal_mean(x, 3)[:4])
    assert np.array_equal(sp.causal_mean(x, 1), x, equal_nan=True)


def test_a_bad_session_or_object_is_one_clear_error(tmp_path, capsys):
    os_ = load_bench("outcome_sensitivity")
    sp = load_bench("skin_ideal_probe")
    missing = str(tmp_path / "nope")
    assert os_.main([missing, "--n", "2", "--seed", "1", "--workers", "2"]) == 2
    assert "no such session folder" in capsys.readouterr().err
    assert sp.main([missing, "--n", "20", "--seed", "1", "--workers", "2"]) == 2
    assert "no such session folder" in capsys.readouterr().err
    sample = str(REPO / "sessions" / "sample")
    assert os_.main([sample, "--n", "2", "--seed", "1", "--object", "cube:3"]) == 2
    assert "--object: bad object spec 'cube:3'" in capsys.readouterr().err


def test_quiet_skin_sessions_are_the_trials_commands_but_for_the_skin(tmp_path, capsys):
    qs = load_bench("quiet_skin_sessions")
    from teachtool.session import Session

    sessions, _ = _trials_command(tmp_path, capsys, 2)
    sample = str(REPO / "sessions" / "sample")
    for skin in ("calibrated", "quiet"):
        assert qs.main([sample, "--sessions-dir", str(sessions), "--batches", "950:2",
                        "--skin", skin, "--workers", "1"]) == 0
    chk, cal, quiet = (Session.open(sessions / n) for n in ("chk", "calibrated950", "quiet950"))
    for k in range(2):
        want = (sessions / "chk" / "trials" / str(k) / "samples.csv").read_bytes()
        # the control is the trials command's, to the byte
        assert (sessions / "calibrated950" / "trials" / str(k) / "samples.csv").read_bytes() \
            == want
    a, b, c = (s.trials() for s in (chk, cal, quiet))
    assert [t.label for t in a] == [t.label for t in b] == [t.label for t in c]
    assert [t.meta["batch"] for t in c] == [0, 0]  # recorded as a batch, with the plan
    from teachtool.batches import load_batch
    assert load_batch(quiet, 0)["plan_sha1"] == load_batch(chk, 0)["plan_sha1"]
    assert load_batch(quiet, 0)["status"] == "done"
    # the quiet skin: no noise while the hand is in the air, the same contacts later
    rest_q = np.asarray(c[0].recording.skin)[:20]
    rest_c = np.asarray(a[0].recording.skin)[:20]
    assert np.abs(np.diff(rest_q, axis=0)).max() <= 1.0 < np.abs(np.diff(rest_c, axis=0)).max()
    # a session is never added to or overwritten
    assert qs.main([sample, "--sessions-dir", str(sessions), "--batches", "950:2"]) == 2
    assert "exists" in capsys.readouterr().err
    assert len(quiet.trials()) == 2


def test_info_probe_held_out_scores_the_probe_fitted_on_other_trials():
    ip = load_bench("info_probe")
    rng = np.random.default_rng(0)
    y = rng.random(300) < 0.4
    X = rng.normal(0.0, 1.0, (300, 5))
    X[:, 2] += 3.0 * y  # one feature tells the class
    acc = ip.held_out_accuracy(X[:200], y[:200], X[200:], y[200:], 3.0)
    assert acc > 0.9
    noise = rng.normal(0.0, 1.0, (300, 5))  # nothing tells it
    assert ip.held_out_accuracy(noise[:200], y[:200], noise[200:], y[200:], 3.0) < 0.72
