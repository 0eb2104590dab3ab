"""The trials → label → report chain on the twin through the CLI, including a tiny predictor
with recovery in alternating mode. Small N: the figures live in benchmarks/."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from teachtool.cli import main
from teachtool.session import Session


def run_json(capsys, argv):
    capsys.readouterr()
    rc = main(argv)
    out = capsys.readouterr().out
    assert rc == 0, out
    return json.loads(out)


@pytest.fixture(scope="module")
def base_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("sessions")
    assert main(["--sessions-dir", str(root), "record", "--rig", "twin", "--demo", "scripted",
                 "--session", "demo", "--seed", "1", "--json"]) == 0
    assert main(["--sessions-dir", str(root), "keypoints", "demo", "--k", "7", "--json"]) == 0
    return root


def clone(base_root, tmp_path, name="s"):
    dst = tmp_path / "sessions"
    shutil.copytree(base_root / "demo", dst / name)
    return dst


def test_trials_label_report_chain(base_session, tmp_path, capsys):
    root = clone(base_session, tmp_path)
    a = run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "4", "--seed", "3",
                          "--workers", "2", "--json"])
    assert a["trials"] == 4 and sum(a["counts"].values()) == 4
    assert a["seconds_per_trial"] > 0
    s = Session.open(root / "s")
    assert s.trial_indices() == [0, 1, 2, 3]
    t = s.load_trial(0)
    assert t.meta["label_source"] == "auto" and t.meta["label"] in ("S1", "F1", "F2", "F3", "F4")
    assert len(t.recording) >= 150 and t.recording.skin.shape[1] == 32
    assert "cmd_x" in t.recording.extra
    # the same seed in one worker gives the same outcomes, trial for trial
    root2 = clone(base_session, tmp_path / "b")
    run_json(capsys, ["--sessions-dir", str(root2), "trials", "s", "--n", "4", "--seed", "3",
                      "--workers", "1", "--json"])
    s2 = Session.open(root2 / "s")
    assert [s2.load_trial(i).meta["label"] for i in range(4)] == \
        [s.load_trial(i).meta["label"] for i in range(4)]
    assert [s2.load_trial(i).meta["perturbation"] for i in range(4)] == \
        [s.load_trial(i).meta["perturbation"] for i in range(4)]
    # operator label overrides the judge, history kept
    run_json(capsys, ["--sessions-dir", str(root), "label", "s", "1", "f4", "--json"])
    t1 = Session.open(root / "s").load_trial(1)
    assert t1.meta["label"] == "F4" and t1.meta["label_source"] == "operator"
    assert main(["--sessions-dir", str(root), "label", "s", "1", "S7"]) == 2  # not a code
    assert Session.open(root / "s").load_trial(1).meta["label"] == "F4"
    rep = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--json"])
    assert rep["trials"] == 4 and rep["labelled"] == 4
    assert sum(sum(p.values()) for a in rep["outcome_by_prediction"].values()
               for p in a.values()) == 4


def test_until_keyframes_then_replays_the_recording_on_the_twin(base_session, tmp_path, capsys):
    # keypoints --until 12s -> trials on the twin: up to B the keypoints are interpolated, after
    # B the commanded poses are the demonstration's own, the perturbation tapered over 1 s.
    import numpy as np

    root = clone(base_session, tmp_path)
    k = run_json(capsys, ["--sessions-dir", str(root), "keypoints", "s", "--k", "5", "--until",
                          "12s", "--json"])
    b = k["until"]
    assert k["indices"][-1] == b and len(k["indices"]) == 6
    assert "end of the keyframed part" in k["keypoints"][-1]["reason"]
    run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "1", "--seed", "3",
                      "--workers", "1", "--json"])
    s = Session.open(root / "s")
    demo = s.load_demo()
    assert s.load_template()["until"] == b
    t = s.load_trial(0)
    n = len(demo)
    assert len(t.recording) == n  # one trial sample per demo sample: the time base is kept
    cmd = np.c_[[t.recording.extra[c] for c in ("cmd_x", "cmd_y", "cmd_z")]].T
    p = t.meta["perturbation"]
    shift = np.array([p["dx_m"], p["dy_m"]])
    after = demo.t_s[b + 1:] - demo.t_s[b]
    gain = np.clip(1.0 - after / 1.0, 0.0, 1.0)
    np.testing.assert_allclose(cmd[b + 1:, :2], demo.pose[b + 1:, :2] + gain[:, None] * shift,
                               atol=1e-9)
    np.testing.assert_allclose(cmd[b + 1:, 2], demo.pose[b + 1:, 2], atol=1e-9)
    # Up to B: through the keypoints with the full shift.
    for i in k["indices"]:
        np.testing.assert_allclose(cmd[i, :2], demo.pose[i, :2] + shift, atol=1e-9)
    assert t.meta["label"] in ("S1", "F1", "F2", "F3", "F4")


def test_trials_refuses_bad_arguments(base_session, tmp_path, capsys):
    root = clone(base_session, tmp_path)
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "2", "--recover"]) == 2
    assert "--predict" in capsys.readouterr().err
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "2", "--predict",
                 str(tmp_path / "nope.pt")]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a model")
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "2", "--predict",
                 str(bad)]) == 2
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "2", "--object",
                 "pyramid:3"]) == 2
    assert "object spec" in capsys.readouterr().err
    # a recovery shift beyond its bound, or not numbers, is refused before any trial runs
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--recover-step-mm",
                 "10,0", "--recover-steps", "4"]) == 2
    assert "exceeds the bound" in capsys.readouterr().err
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--recover-step-mm",
                 "15,15"]) == 2  # one step (the default), each component in range: 21.2 mm
    assert "recovery shift 21.2 mm exceeds the bound" in capsys.readouterr().err
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--recover-step-mm",
                 "a,b"]) == 2
    assert "DX,DY" in capsys.readouterr().err
    assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())
    assert main(["--sessions-dir", str(root), "label", "s", "9", "S1"]) == 2
    capsys.readouterr()
    # an outcome code the project does not define: one line naming the allowed ones
    assert main(["--sessions-dir", str(root), "label", "s", "0", "F9"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'F9'" in err and "S1, F1, F2, F3, F4, X" in err
    assert main(["--sessions-dir", str(root), "report", "s"]) == 2  # no trials yet
    # a session without a template
    assert main(["--sessions-dir", str(root), "record", "--rig", "twin", "--demo", "scripted",
                 "--session", "bare", "--seed", "2", "--json"]) == 0
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "trials", "bare", "--n", "1"]) == 2
    assert "keypoints" in capsys.readouterr().err


@pytest.mark.slow
def test_alternating_trials_with_a_tiny_model(base_session, tmp_path, capsys):
    root = clone(base_session, tmp_path)
    run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "8", "--seed", "5",
                      "--json"])
    s = Session.open(root / "s")
    labels = [s.load_trial(i).meta["label"] for i in s.trial_indices()]
    if len({lab[0] for lab in labels}) < 2:
        # train needs both classes; make one by hand, as an operator would after review
        main(["--sessions-dir", str(root), "label", "s", "0",
              "F4" if labels[0].startswith("S") else "S1"])
    model = tmp_path / "m.pt"
    run_json(capsys, ["--sessions-dir", str(root), "train", "s", "--out", str(model), "--epochs",
                      "1", "--held-out", "2", "--seed", "0", "--json"])
    # the card names the plan (template and demonstration, as replayed) its trials came from
    import tomllib

    rec = tomllib.loads((root / "s" / "batches" / "0.toml").read_text())
    card = tomllib.loads(model.with_suffix(".toml").read_text())
    [entry] = card["training"]["sessions"]
    assert entry["plans"] == [rec["plan_sha1"][:12]] and entry["trials_without_plan"] == 0
    out = run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "2", "--seed",
                            "7", "--predict", str(model), "--alternate", "--warmup", "10",
                            "--json"])
    assert out["mode"] == "alternate"
    assert not any("was trained on trials of plan" in w for w in out["warnings"])
    assert set(out["by_group"]) == {"baseline", "intervention"}
    s = Session.open(root / "s")
    new = [s.load_trial(i) for i in s.trial_indices()[-2:]]
    for t in new:
        assert {"pred_z", "pred_zf", "pred_dzf", "decision"} <= set(t.recording.extra)
        assert "decision" in t.meta and "recovery" in t.meta
    assert new[0].meta["mode"] == "baseline" and not new[0].meta["recovery"]["fired"]
    rep = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--json", "--plot",
                            str(tmp_path / "plots")])
    assert rep["plots"] and all((tmp_path / "plots").exists() for _ in rep["plots"])
    # the intervention trial is in the whole map, not in the unshifted one (the rest are)
    unshifted = sum(x["n"] for x in rep["outcome_by_perturbation_unshifted"]["sectors"])
    assert unshifted == sum(x["n"] for x in rep["outcome_by_perturbation"]["sectors"]) - 1
    # eval on the template the model was trained on: nothing to note; on trials of a nudged
    # template: a note naming the session and the plan the model never saw
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "eval", str(model), "s"]) == 0
    assert "note:" not in capsys.readouterr().err
    tpl = s.load_template()
    tpl["keypoints"][2]["index"] += 1
    s.save_template(tpl)
    # gating with it on the nudged template: the batch warns before it runs, and goes on
    out = run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "1", "--seed",
                            "8", "--predict", str(model), "--warmup", "10", "--json"])
    new_sha = tomllib.loads((root / "s" / "batches" / "2.toml").read_text())["plan_sha1"][:12]
    [w] = [w for w in out["warnings"] if "was trained on trials of plan" in w]
    assert f"this batch replays plan {new_sha}" in w and out["trials"] == 1
    assert main(["--sessions-dir", str(root), "eval", str(model), "s", "--json"]) == 0
    cap = capsys.readouterr()
    plans = json.loads(cap.out)["plans"]
    assert plans["trained"] == [rec["plan_sha1"][:12]] and plans["not_trained"] == [new_sha]
    assert sorted(plans["evaluated"]["s"]) == sorted([rec["plan_sha1"][:12], new_sha])
    [note] = [ln for ln in cap.err.splitlines() if "note:" in ln]
    assert f"the trials of s (plan {new_sha}) replay another template" in note and "m.pt" in note
    # the report says which gated batch ran on a plan the model never saw (batch 2, not 1)
    rep = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--json"])
    [w] = rep["warnings"]
    assert w.startswith("batch 2: m.pt was trained on trials of plan") and new_sha in w
    assert main(["--sessions-dir", str(root), "report", "s"]) == 0
    assert "  warning: batch 2: m.pt" in capsys.readouterr().out


def test_a_closed_pipe_is_not_a_traceback(tmp_path):
    """`teachtool report S | head -1`: the reader goes away; teachtool ends quietly."""
    import subprocess
    import sys

    # A command with far more output than a pipe holds, so the write must hit the closed pipe.
    code = ("import sys\n"
            "import teachtool.commands.keypoints as k\n"
            "def big(args):\n"
            "    for _ in range(100000):\n"
            "        print('x' * 60)\n"
            "k.run_classes = big\n"
            "from teachtool.cli import main\n"
            "sys.exit(main(['classes']))\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.read(10)
    p.stdout.close()  # like `head`: stop reading after the first bytes
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 0, err
    assert "Traceback" not in err


def _sample_copy(tmp_path):
    """A fresh copy of the shipped session without trials."""
    from pathlib import Path

    src = Path(__file__).resolve().parents[2] / "sessions" / "sample"
    root = tmp_path / "sessions"
    shutil.copytree(src, root / "s", ignore=shutil.ignore_patterns("trials"))
    return root


def test_no_adapt_replays_exactly_the_taught_keypoints(tmp_path, capsys):
    """--no-adapt on another object: every keypoint sample commands the taught keypoint pose,
    and each trial records adapted = false; without it the keypoints move."""
    root = _sample_copy(tmp_path)
    s = Session.open(root / "s")
    demo = s.load_demo()
    idx = [kp["index"] for kp in s.load_template()["keypoints"]]
    taught = np.asarray(demo.pose)[idx]
    out = run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--object", "sphere:50",
                            "--no-adapt", "--n", "1", "--perturb-mm", "0", "--workers", "1",
                            "--json"])
    assert out["adapted"] is False and out["object"].startswith("sphere:50")
    t = Session.open(root / "s").load_trial(0)
    assert t.meta["adapted"] is False and t.meta["taught_object"] == "sphere:60:34"
    cmd = np.column_stack([t.recording.extra[c] for c in
                           ("cmd_x", "cmd_y", "cmd_z", "cmd_rx", "cmd_ry", "cmd_rz")])
    k = np.asarray(idx) - idx[0]
    np.testing.assert_allclose(cmd[k], taught, rtol=0, atol=1e-12)
    out = run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--object", "sphere:50",
                            "--n", "1", "--perturb-mm", "0", "--workers", "1", "--json"])
    assert out["adapted"] is True
    t = Session.open(root / "s").load_trial(1)
    assert t.meta["adapted"] is True
    cmd = np.column_stack([t.recording.extra[c] for c in
                           ("cmd_x", "cmd_y", "cmd_z", "cmd_rx", "cmd_ry", "cmd_rz")])
    assert np.abs(cmd[k[1:4], :3] - taught[1:4, :3]).max() > 0.003  # the grasp moved
    # The report groups the two; report A --compare B puts two sessions side by side.
    rep = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--json"])
    assert set(rep["by_object_and_adaptation"]) == {"sphere:50:34 adapted",
                                                    "sphere:50:34 as taught"}
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "report", "s"]) == 0
    text = capsys.readouterr().out
    assert "Success by object and adaptation" in text and "sphere:50:34 as taught" in text
    shutil.copytree(root / "s", root / "t")
    cmp_ = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--compare", "t",
                             "--json"])
    assert cmp_["names"] == ["s", "t"] and cmp_["groups"]["s"]["n"] == 2
    # Both trials of s are trial 0 of a batch with the default seed: one draw twice, so no
    # trial pairs up unambiguously with t's and there is no paired test.
    assert cmp_["a_vs_b"]["paired"] is None
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "report", "s", "--compare", "t"]) == 0
    text = capsys.readouterr().out
    assert "s against t" in text and "s / t = " in text and "success" in text
    # A second session without trials: a one-line usage error, not a traceback.
    shutil.copytree(root / "s", root / "u", ignore=shutil.ignore_patterns("trials"))
    assert main(["--sessions-dir", str(root), "report", "s", "--compare", "u"]) == 2
    assert main(["--sessions-dir", str(root), "report", "s", "--compare", "nosuch"]) == 2


# --------------------------------------------------------------------------- the rig's limits


def _count_motion(monkeypatch):
    """Every servo / move_waypoints the twin's arm gets in this process."""
    from teachtool.rig.twin.rig import TwinArm

    calls = []
    real_servo, real_move = TwinArm.servo, TwinArm.move_waypoints
    monkeypatch.setattr(TwinArm, "servo",
                        lambda self, *a, **k: calls.append("servo") or real_servo(self, *a, **k))
    monkeypatch.setattr(TwinArm, "move_waypoints",
                        lambda self, *a, **k: calls.append("move") or real_move(self, *a, **k))
    return calls


def _edit_demo_times(session_dir, edit):
    """Rewrite demo.csv's t column with ``edit(t)`` (a demonstration with a gap, a tiny step)."""
    f = session_dir / "demo.csv"
    lines = f.read_text().splitlines()
    head = lines[0].split(",")
    ti = head.index("t")
    rows = [ln.split(",") for ln in lines[1:]]
    t = edit([float(r[ti]) for r in rows])
    for r, v in zip(rows, t):
        r[ti] = repr(float(v))
    f.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")


@pytest.mark.parametrize("table, demo_edit, argv, match", [
    ("max_speed_m_s = 0.01", None, [], r"trial 0 refused before any motion: sample \d+ "
     r"\(t = [\d.]+ s, demo.csv sample \d+\): max_speed_m_s limit"),
    ("max_accel_m_s2 = 0.01", None, [], r"sample \d+ .*max_accel_m_s2 limit"),
    ("max_angular_speed_rad_s = 0.001", None, [], r"sample \d+ .*max_angular_speed_rad_s limit"),
    ("max_angular_accel_rad_s2 = 0.001", None, [], r"max_angular_accel_rad_s2 limit"),
    ("workspace_max_m = [0.8, 0.8, 0.12]", None, [], r"workspace limit: z"),
    ("max_servo_step_s = 0.05\nmin_step_s = 0.001", None, [],
     r"sample 1 .*max_servo_step_s limit: step duration 0\.100 s exceeds 0\.050 s"),
    ("", lambda t: [v + (0.5 if i >= 40 else 0.0) for i, v in enumerate(t)], [],
     r"demo.csv sample 40\): max_servo_step_s limit: step duration 0\.600 s exceeds 0\.250 s: "
     r"the demonstration's t has a gap"),
    ("", lambda t: [v - (0.0995 if i >= 40 else 0.0) for i, v in enumerate(t)], [],
     r"demo.csv sample 40\): min_step_s limit"),
    # times that go back: the reader refuses the file, naming the line
    ("", lambda t: [v - (0.3 if i == 40 else 0.0) for i, v in enumerate(t)], [],
     r"demo.csv:42: column 't': t=3\.7 does not increase \(previous row t=3\.9\)"),
    ("max_perturbation_m = 0.002", None, ["--perturb-mm", "3"], r"max_perturbation_m limit"),
])
def test_trials_refuses_a_plan_beyond_each_limit_before_anything_moves(
        base_session, tmp_path, capsys, monkeypatch, table, demo_edit, argv, match):
    """A test per limit through the CLI: exit 2, one line naming the limit (and the trial and
    demo sample), no trial written, and the twin's arm never commanded."""
    import re

    root = clone(base_session, tmp_path)
    cfg = tmp_path / "cell.toml"
    cfg.write_text(f"[twin.safety]\n{table}\n")
    if demo_edit is not None:
        _edit_demo_times(root / "s", demo_edit)
    calls = _count_motion(monkeypatch)
    capsys.readouterr()
    rc = main(["--sessions-dir", str(root), "trials", "s", "--n", "3", "--seed", "0",
               "--workers", "1", "--rig-config", str(cfg), *argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("teachtool: error: ") and err.count("\n") == 1, err
    assert re.search(match, err), err
    assert calls == []
    assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    from fakes import train_tiny_model

    return train_tiny_model(tmp_path_factory.mktemp("models") / "tiny.pt")


@pytest.mark.parametrize("mode", ["--recover", "--alternate", "--alternate-blind", "--blind"])
def test_trials_refuses_a_recovery_beyond_the_limits_before_anything_moves(
        base_session, tmp_path, capsys, monkeypatch, tiny_model, mode):
    """The recovery shift (its size, and its envelope: the plan with the shift of every
    possible decision) is part of the plan: exit 2, one line, nothing moved."""
    import re

    from teachtool.replay import make_plan, plan_inputs_from_session
    from teachtool.types import Perturbation

    root = clone(base_session, tmp_path)
    plan = make_plan(plan_inputs_from_session(Session.open(root / "s")), Perturbation())
    z_top = float(plan.poses[:, 2].max())
    cfg = tmp_path / "cell.toml"
    for table, match in (("max_recovery_shift_m = 0.004", r"max_recovery_shift_m limit"),
                         # the plan fits under the lid; 8 mm up from an early decision does not
                         (f"workspace_max_m = [0.8, 0.8, {z_top + 0.001}]",
                          r"with the recovery shift decided at sample \d+: workspace limit: z")):
        cfg.write_text(f"[twin.safety]\n{table}\n")
        calls = _count_motion(monkeypatch)
        capsys.readouterr()
        rc = main(["--sessions-dir", str(root), "trials", "s", "--n", "3", "--workers", "1",
                   "--perturb-mm", "0", "--predict", str(tiny_model), mode,
                   "--recover-step-mm", "0,0,2", "--recover-steps", "4",
                   "--rig-config", str(cfg)])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and re.search(match, err), err
        assert calls == []
        assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())


def test_blind_batches_need_a_model_and_stand_alone(base_session, tmp_path, capsys,
                                                    tiny_model):
    """--blind (every trial a blind control) needs --predict, and is its own batch: with
    --recover or an alternating mode it is a one-line usage error before anything runs."""
    root = clone(base_session, tmp_path)
    for extra, needle in (([], "need --predict MODEL"),
                          (["--predict", str(tiny_model), "--recover"],
                           "--blind is a batch of blind controls only"),
                          (["--predict", str(tiny_model), "--alternate-blind"],
                           "--blind is a batch of blind controls only")):
        capsys.readouterr()
        rc = main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--workers", "1",
                   "--blind", *extra])
        err = capsys.readouterr().err
        assert rc == 2 and needle in err and err.count("\n") == 1, err
        assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())


def test_a_blind_batch_shifts_every_trial_at_blind_at_with_the_draws_of_its_seed(
        base_session, tmp_path, capsys, tiny_model):
    """--blind: every trial is a blind control (the recovery fired at --blind-at whatever the
    prediction), recorded as such in the batch, with the draws a --recover batch of the same
    seed gets, so 'report G --compare B' pairs them; --recover-ramp-out-s shapes the shift and
    is recorded with the batch."""
    from teachtool.batches import load_batch, mode_of

    root = clone(base_session, tmp_path)
    shutil.copytree(root / "s", root / "g", ignore=shutil.ignore_patterns("trials", "batches"))
    common = ["--n", "2", "--seed", "5", "--workers", "1", "--predict", str(tiny_model),
              "--blind-at", "0.5", "--recover-ramp-out-s", "2", "--json"]
    run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--blind", *common])
    run_json(capsys, ["--sessions-dir", str(root), "trials", "g", "--recover", *common])
    blind, gated = Session.open(root / "s"), Session.open(root / "g")
    assert mode_of(load_batch(blind, 0)["options"]) == "blind"
    assert load_batch(blind, 0)["options"]["recover_ramp_out_s"] == 2.0
    for k in range(2):
        m = blind.load_trial_meta(k)
        assert m["mode"] == "blind" and m["blind_at_s"] == 0.5
        assert m["recovery"]["fired"] and m["recovery"]["blind"]
        assert m["recovery_config"]["ramp_out_s"] == 2.0
        assert m["seed"] == gated.load_trial_meta(k)["seed"]
        assert m["perturbation"] == gated.load_trial_meta(k)["perturbation"]
    cmp_ = run_json(capsys, ["--sessions-dir", str(root), "report", "g", "--compare", "s",
                             "--json"])
    assert cmp_["a_vs_b"]["paired"]["pairs"] == 2
    # The default rule (threshold) decides every trial at the end of the warm-up (sample 70),
    # so the comparison splits the pairs by that decision; the split's pairs are all the pairs.
    for k in range(2):
        dec = gated.load_trial_meta(k)["decision"]
        assert dec["value"] in (0, 1) and dec["sample"] == 70
    cats = cmp_["a_vs_b"]["paired_by_decision"]
    assert cats and sum(c["pairs"] for c in cats) == 2


def test_recover_latest_s_reaches_each_trials_recovery_config_and_the_batch_record(
        base_session, tmp_path, capsys, tiny_model):
    """--recover-latest-s: the latest failure decision that still shifts, recorded with the
    batch (so --resume keeps it) and in each trial's recovery_config; out of range is a usage
    error naming the option, before any trial."""
    from teachtool.batches import load_batch

    root = clone(base_session, tmp_path)
    run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "1", "--seed", "5",
                      "--workers", "1", "--predict", str(tiny_model), "--recover",
                      "--recover-latest-s", "7.5", "--json"])
    sess = Session.open(root / "s")
    assert load_batch(sess, 0)["options"]["recover_latest_s"] == 7.5
    assert sess.load_trial_meta(0)["recovery_config"]["latest_decision_s"] == 7.5
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--predict",
                 str(tiny_model), "--recover", "--recover-latest-s", "61"]) == 2
    err = capsys.readouterr().err
    assert "--recover-latest-s: must be a finite number in [0, 60] s (got 61)" in err
    assert len(list((root / "s" / "trials").iterdir())) == 1


# --------------------------------------------------------------------------- batches


def _interrupt_after(monkeypatch, n_done):
    """Ctrl-C once ``n_done`` trials of the batch have finished (as an operator would)."""
    import teachtool.experiment as ex

    real = ex.TrialRunner.run

    def run(self, session, specs, *, progress=None, **kw):
        def prog(done, total, info):
            if progress:
                progress(done, total, info)
            if done >= n_done:
                raise KeyboardInterrupt
        return real(self, session, specs, progress=prog, **kw)

    monkeypatch.setattr(ex.TrialRunner, "run", run)


def test_resume_continues_an_interrupted_batch_with_the_same_draws(base_session, tmp_path,
                                                                   capsys, monkeypatch):
    from teachtool.experiment import trial_specs

    root = clone(base_session, tmp_path)
    argv = ["--sessions-dir", str(root), "trials", "s", "--workers", "1"]
    _interrupt_after(monkeypatch, 2)
    capsys.readouterr()
    assert main(argv + ["--n", "4", "--seed", "3", "--perturb-mm", "4"]) == 130
    monkeypatch.undo()
    s = Session.open(root / "s")
    assert s.trial_indices() == [0, 1]
    rec = tomllib_load(root / "s" / "batches" / "0.toml")
    assert rec["status"] == "interrupted"
    assert rec["options"]["seed"] == 3 and rec["options"]["n"] == 4
    assert rec["options"]["perturb_mm"] == 4.0

    # options given with --resume must be the recorded ones
    capsys.readouterr()
    assert main(argv + ["--resume", "--seed", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--resume continues batch 0" in err and "--seed 5" in err

    out = run_json(capsys, argv + ["--resume", "--json"])
    assert out["batch"] == 0 and out["resumed"] and out["already_done"] == 2
    assert out["trials"] == 2 and out["warnings"] == []
    s = Session.open(root / "s")
    metas = [s.load_trial_meta(i) for i in s.trial_indices()]
    assert [m["number_in_batch"] for m in metas] == [0, 1, 2, 3]
    assert all(m["batch"] == 0 for m in metas)
    want = trial_specs(4, 3, 0.004, "open-loop")
    assert [m["seed"] for m in metas] == [sp.seed for sp in want]
    assert [m["perturbation"]["r_m"] for m in metas] == \
        pytest.approx([sp.perturbation.r_m for sp in want])
    assert tomllib_load(root / "s" / "batches" / "0.toml")["status"] == "done"

    # a complete batch: nothing to do
    out = run_json(capsys, argv + ["--resume", "--json"])
    assert out["trials"] == 0 and out["already_done"] == 4
    assert Session.open(root / "s").trial_indices() == [0, 1, 2, 3]


def test_resume_refuses_a_batch_whose_template_changed_since(base_session, tmp_path, capsys,
                                                            monkeypatch):
    """A batch records the fingerprint of what its trials replay; a keypoint moved between the
    interruption and --resume would make the batch two experiments in one: refused with one
    line, nothing run. The template put back, the resume goes on."""
    root = clone(base_session, tmp_path)
    argv = ["--sessions-dir", str(root), "trials", "s", "--workers", "1"]
    _interrupt_after(monkeypatch, 1)
    assert main(argv + ["--n", "3", "--seed", "3"]) == 130
    monkeypatch.undo()
    rec = tomllib_load(root / "s" / "batches" / "0.toml")
    assert isinstance(rec["plan_sha1"], str) and len(rec["plan_sha1"]) == 40

    s = Session.open(root / "s")
    original = s.template_path.read_bytes()
    tpl = s.load_template()
    tpl["keypoints"][2]["index"] += 1  # the operator nudged one keypoint
    s.save_template(tpl)
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "batch 0 was started with another template or demonstration" in err
    assert rec["plan_sha1"][:12] in err
    assert Session.open(root / "s").trial_indices() == [0]

    s.template_path.write_bytes(original)
    out = run_json(capsys, argv + ["--resume", "--json"])
    assert out["trials"] == 2 and out["already_done"] == 1 and out["warnings"] == []
    assert out["plan_sha1"] == rec["plan_sha1"]


def test_a_new_batch_that_repeats_existing_draws_is_warned_about(base_session, tmp_path, capsys):
    root = clone(base_session, tmp_path)
    argv = ["--sessions-dir", str(root), "trials", "s", "--workers", "1", "--json"]
    first = run_json(capsys, argv + ["--n", "2", "--seed", "3"])
    assert first["warnings"] == [] and first["batch"] == 0
    capsys.readouterr()
    assert main(argv + ["--n", "3", "--seed", "3"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["batch"] == 1 and len(out["warnings"]) == 1
    w = out["warnings"][0]
    assert w.startswith("trials 0-1 of this batch repeat the draws") and "existing trials 0-1" in w
    assert f"teachtool: warning: {w}" in cap.err
    # another seed: new draws, no warning
    assert run_json(capsys, argv + ["--n", "1", "--seed", "4"])["warnings"] == []


def test_resume_without_a_recorded_batch_is_a_usage_error(base_session, tmp_path, capsys):
    root = clone(base_session, tmp_path)
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "trials", "s", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no batch recorded to resume" in err


def tomllib_load(path):
    import tomllib

    return tomllib.loads(path.read_text())


def test_resume_checks_the_recorded_numbers_like_typed_ones(base_session, tmp_path, capsys):
    """A hand-edited batch record goes through the same range checks as the command line."""
    root = clone(base_session, tmp_path)
    d = root / "s" / "batches"
    d.mkdir()
    (d / "0.toml").write_text("id = 0\nstatus = \"running\"\n[options]\nn = 2\nseed = 1\n"
                              "perturb_mm = 500.0\n")
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "trials", "s", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "0.toml: column 'options.perturb_mm': options.perturb_mm: must be a finite number " \
           "in [0, 100] mm" in err
    assert not (root / "s" / "trials").exists()


def test_resume_of_a_batch_recorded_before_the_decision_rule_keeps_the_printed_rule(
        base_session, tmp_path, capsys, tiny_model):
    """A batch record without ``decision_rule`` was started when equation 5 as printed decided:
    its resume goes on deciding that way. A new batch decides by the default rule (threshold,
    since 2026-12-25), a batch recorded under the lab's rule (the default before) resumes under
    it, and a record with an unknown rule is refused with the field named."""
    root = clone(base_session, tmp_path)
    d = root / "s" / "batches"
    d.mkdir()
    (d / "0.toml").write_text(f"id = 0\nstatus = \"running\"\n[options]\nn = 1\nseed = 1\n"
                              f"perturb_mm = 0.0\npredict = {json.dumps(str(tiny_model))}\n")
    argv = ["--sessions-dir", str(root), "trials", "s", "--workers", "1"]
    out = run_json(capsys, argv + ["--resume", "--json"])
    assert out["trials"] == 1
    # an old record has no plan fingerprint: said, not refused
    assert len(out["warnings"]) == 1 and "has no plan fingerprint" in out["warnings"][0]
    s = Session.open(root / "s")
    assert s.load_trial_meta(0)["decision_rule"] == "paper"
    run_json(capsys, argv + ["--n", "1", "--seed", "2", "--predict", str(tiny_model), "--json"])
    assert Session.open(root / "s").load_trial_meta(1)["decision_rule"] == "threshold"
    assert tomllib_load(d / "1.toml")["options"]["decision_rule"] == "threshold"
    (d / "2.toml").write_text("id = 2\nstatus = \"running\"\n[options]\nn = 1\nseed = 4\n"
                              f"perturb_mm = 0.0\npredict = {json.dumps(str(tiny_model))}\n"
                              "decision_rule = \"lab\"\n")
    run_json(capsys, argv + ["--resume", "--json"])
    assert Session.open(root / "s").load_trial_meta(2)["decision_rule"] == "lab"
    (d / "3.toml").write_text("id = 3\nstatus = \"running\"\n[options]\nn = 1\nseed = 3\n"
                              "decision_rule = \"matlab\"\n")
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "options.decision_rule: expected one of lab, paper, threshold" in err
