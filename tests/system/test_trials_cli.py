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
    rep = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--json"])
    assert rep["trials"] == 4 and rep["labelled"] == 4
    assert sum(sum(p.values()) for a in rep["outcome_by_prediction"].values()
               for p in a.values()) == 4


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
                 "10,0"]) == 2
    assert "exceeds the bound" in capsys.readouterr().err
    assert main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--recover-step-mm",
                 "a,b"]) == 2
    assert "DX,DY" in capsys.readouterr().err
    assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())
    assert main(["--sessions-dir", str(root), "label", "s", "9", "S1"]) == 2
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
    out = run_json(capsys, ["--sessions-dir", str(root), "trials", "s", "--n", "2", "--seed",
                            "7", "--predict", str(model), "--alternate", "--warmup", "10",
                            "--json"])
    assert out["mode"] == "alternate"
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
    cmp_ = run_json(capsys, ["--sessions-dir", str(root), "report", "s", "--compare", "t", "--json"])
    assert cmp_["names"] == ["s", "t"] and cmp_["groups"]["s"]["n"] == 2
    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "report", "s", "--compare", "t"]) == 0
    text = capsys.readouterr().out
    assert "t against s" in text and "success" in text
    # A second session without trials: a one-line usage error, not a traceback.
    shutil.copytree(root / "s", root / "u", ignore=shutil.ignore_patterns("trials"))
    assert main(["--sessions-dir", str(root), "report", "s", "--compare", "u"]) == 2
    assert main(["--sessions-dir", str(root), "report", "s", "--compare", "nosuch"]) == 2
