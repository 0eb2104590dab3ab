"""``teachtool import-legacy-experiment`` on the committed lab-format fixture folders
(tests/fixtures/legacy_experiment, written by make_legacy_experiment.py), then ``report``,
``eval models/sample.pt`` and ``train`` on the imported sessions; malformed folders."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from teachtool.cli import main
from teachtool.session import Session

from fakes import REPO

FIX = REPO / "tests" / "fixtures" / "legacy_experiment"


def _run(capsys, *argv):
    capsys.readouterr()
    rc = main(list(argv))
    o = capsys.readouterr()
    return rc, o.out, o.err


def _import(capsys, root, which="ok", name=None):
    return _run(capsys, "import-legacy-experiment", str(FIX / which), "--demo", "exp", "--log",
                str(FIX / which / "log.csv"), "--session", name or which,
                "--sessions-dir", str(root), "--json")


def test_fixture_experiment_imports(tmp_path, capsys):
    rc, out, err = _import(capsys, tmp_path)
    assert rc == 0, err
    obj = json.loads(out)
    assert obj["trials"] == 5
    assert obj["labels"] == {"F1": 1, "F2": 1, "F4": 1, "S1": 2}
    assert obj["perturbation_kinds"] == {"kpnoise": 1, "noise": 1, "none": 1, "shift": 2}
    assert obj["with_prediction"] == 1 and obj["template"] == [0, 12, 25, 33, 40]
    s = Session.open(tmp_path / "ok")
    assert len(s.load_demo()) == 50 and np.isnan(s.load_demo().skin[:3]).all()
    by = {s.load_trial(i).meta["legacy_replay"]: s.load_trial(i) for i in s.trial_indices()}
    # Outcome from the log's code, by the operator.
    assert by[1].meta["label"] == "F2" and by[1].meta["label_source"] == "operator"
    assert by[1].meta["legacy_code"] == 2
    # Shift from the log (3, -2 mm), or from the replay trajectory's first pose (-4, 1 mm).
    p1, p2 = by[1].meta["perturbation"], by[2].meta["perturbation"]
    assert (p1["dx_m"], p1["dy_m"]) == pytest.approx((0.003, -0.002))
    assert by[1].meta["perturbation_source"] == "log xshift,yshift"
    assert (p2["dx_m"], p2["dy_m"]) == pytest.approx((-0.004, 0.001), abs=1e-6)
    assert p2["r_m"] == pytest.approx(math.hypot(0.004, 0.001), abs=1e-6)
    # Noise kinds carry no single shift; unperturbed is a zero shift.
    assert "perturbation" not in by[3].meta and by[3].meta["perturbation_kind"] == "noise"
    assert by[4].meta["perturbation_kind"] == "kpnoise" and "perturbation" not in by[4].meta
    assert by[0].meta["perturbation"]["r_m"] == 0.0
    # The first rows have no skin; the recorded prediction and decision are kept.
    r3 = by[3].recording
    assert np.isnan(r3.skin[:2]).all() and not np.isnan(r3.skin[2:]).any()
    assert r3.extra["decision"][29] == -1 and r3.extra["decision"][30] == 2
    assert np.isfinite(r3.extra["pred_z"]).all()
    d = by[3].meta["decision"]
    assert d["value"] == 1 and d["class"] == 2 and d["sample"] == 30
    assert by[3].meta["decision_rule"] == "lab"  # the lab's own code decided it
    # Commanded poses from the replay's trajectory where it was kept (not for replay 3).
    assert np.isfinite(by[1].recording.extra["cmd_x"]).all()
    assert np.isnan(r3.extra["cmd_x"]).all()
    np.testing.assert_allclose(by[1].recording.extra["cmd_x"], by[1].recording.pose[:, 0],
                               atol=1e-6)
    # The log's keypoint columns became the template, keyframed up to the last one.
    tpl = s.load_template()
    assert [k["index"] for k in tpl["keypoints"]] == [0, 12, 25, 33, 40] and tpl["until"] == 40


def test_report_counts_by_code_and_direction_and_eval_runs(tmp_path, capsys):
    assert _import(capsys, tmp_path)[0] == 0
    rc, out, err = _run(capsys, "report", "ok", "--json", "--sessions-dir", str(tmp_path))
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["outcome_counts"] == {"S1": 2, "F1": 1, "F2": 1, "F4": 1}
    kinds = rep["outcome_by_perturbation_kind"]
    assert kinds["noise"] == {"F1": 1} and kinds["shift"] == {"F2": 1, "F4": 1}
    sectors = {(s["from_deg"], s["to_deg"]): s["labels"]
               for s in rep["outcome_by_perturbation"]["sectors"] if s["n"]}
    # Replay 1 at (3, -2) mm: -34°; replay 2 at (-4, 1) mm: 166°; replay 0 unperturbed at 0°.
    assert sectors == {(-45.0, 0.0): {"F2": 1}, (135.0, 180.0): {"F4": 1}, (0.0, 45.0): {"S1": 1}}
    rc, out, _ = _run(capsys, "report", "ok", "--sessions-dir", str(tmp_path))
    assert "Outcomes by code: S1 2, F1 1, F2 1, F4 1" in out
    assert "Outcomes by perturbation direction" in out and "-45° to    +0°: F2 1" in out
    rc, out, err = _run(capsys, "eval", str(REPO / "models" / "sample.pt"), "ok", "--json",
                        "--sessions-dir", str(tmp_path))
    assert rc == 0, err
    ev = json.loads(out)
    assert ev["n_trials"] == 5 and set(ev["by_label"]) == {"S1", "F1", "F2", "F4"}


def test_malformed_folder_imports_the_rest_with_warnings(tmp_path, capsys):
    rc, out, err = _import(capsys, tmp_path, "bad")
    assert rc == 0, err
    obj = json.loads(out)
    assert sorted(t["replay"] for t in obj["replays"]) == [0, 1, 2, 5]
    w = "\n".join(obj["warnings"])
    log = FIX / "bad" / "log.csv"
    assert f"{log}:3: code '7' of replay 1 is not one of" in w
    assert f"{FIX / 'bad' / 'exp_traj_kp_kpnoise_replay3_data.csv'}:20: 41 fields" in w
    assert "replay 3 skipped" in w
    assert f"{FIX / 'bad' / 'exp_traj_kp_replay2_data.csv'}:51: last line is incomplete" in w
    assert f"{log}:6: replay 4 is logged but has no data file" in w
    assert "replay 5 has no row in the log" in w
    # Every warning is one line and also on stderr.
    assert all("\n" not in x for x in obj["warnings"])
    assert err.count("teachtool: warning:") == len(obj["warnings"])
    s = Session.open(tmp_path / "bad")
    labels = {s.load_trial(i).meta["legacy_replay"]: s.load_trial(i).meta.get("label")
              for i in s.trial_indices()}
    assert labels == {0: "S1", 1: None, 2: "F3", 5: None}
    assert len(s.load_trial(2).recording) == 49  # the torn last row dropped


@pytest.mark.parametrize("change,match", [
    ("nolog", "no such log file (--log)"),
    ("nodemo", "the demonstration of --demo exp is not in"),
    ("nocode", "the header has no 'code' column"),
])
def test_fatal_problems_are_one_line_errors_and_write_nothing(tmp_path, capsys, change, match):
    src = tmp_path / "exp"
    shutil.copytree(FIX / "ok", src)
    log = src / "log.csv"
    if change == "nolog":
        log.unlink()
    elif change == "nodemo":
        (src / "exp_data.csv").unlink()
    else:
        log.write_text("replay,result\n0,0\n")
    root = tmp_path / "sessions"
    rc, out, err = _run(capsys, "import-legacy-experiment", str(src), "--demo", "exp", "--log",
                        str(log), "--session", "x", "--sessions-dir", str(root))
    assert rc == 2 and match in err and len(err.strip().splitlines()) == 1
    assert not (root / "x").exists()


def test_eval_and_report_on_several_sessions_and_the_card_says_which(tmp_path, capsys):
    assert _import(capsys, tmp_path)[0] == 0
    assert _import(capsys, tmp_path, "bad")[0] == 0
    sd = str(tmp_path)
    rc, out, err = _run(capsys, "eval", str(REPO / "models" / "sample.pt"), "ok", "bad",
                        "--json", "--sessions-dir", sd)
    assert rc == 0, err
    ev = json.loads(out)
    assert ev["sessions"] == ["ok", "bad"] and ev["n_trials"] == 7
    assert ev["by_session"]["ok"]["n_trials"] == 5 and ev["by_session"]["bad"]["n_trials"] == 2
    rc, out, _ = _run(capsys, "report", "ok", "bad", "--json", "--sessions-dir", sd)
    rep = json.loads(out)
    assert rep["trials"] == 9 and set(rep["sessions"]) == {"ok", "bad"}
    assert _run(capsys, "report", "ok", "ok", "--sessions-dir", sd)[0] == 2
    model = tmp_path / "m.pt"
    rc, out, err = _run(capsys, "train", "ok", "bad", "--out", str(model), "--epochs", "1",
                        "--held-out", "0", "--json", "--sessions-dir", sd)
    assert rc == 0, err
    assert json.loads(out)["session_kinds"] == {"ok": "real", "bad": "real"}
    import tomllib
    card = tomllib.loads(model.with_suffix(".toml").read_text())
    assert [(d["name"], d["kind"], d["trials"]) for d in card["training"]["sessions"]] == \
        [("ok", "real", 5), ("bad", "real", 4)]


def test_session_kind_names_twin_and_real():
    from teachtool.commands.predict import session_kind

    assert session_kind("twin") == "twin"
    assert session_kind("legacy") == session_kind("ur5") == "real"
