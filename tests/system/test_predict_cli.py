"""``teachtool train`` and ``teachtool eval`` on synthetic labelled trials written as real session
folders; the CLI stays torch-free until a predictor command runs."""

import json

import numpy as np
import pytest

from teachtool.cli import main
from teachtool.predict.synthetic import synthetic_dataset
from teachtool.session import Session
from teachtool.types import Sample


def _write_session(root, name, n, seed, unlabelled=0):
    s = Session.create(root, name, {"rate_hz": 10.0, "rig": "synthetic"})
    seqs = synthetic_dataset(n + unlabelled, seed=seed, nan_fraction=0.2)
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for i, q in enumerate(seqs):
        w = s.new_trial({"seed": i})
        for k in range(q.skin.shape[0]):
            w.append(Sample(k, float(q.t_s[k]), pose, q.skin[k]))
        w.finish({"label": q.label, "label_source": "auto"} if i < n else {})
    return s.path


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("sessions")
    a = _write_session(root, "synthA", 50, seed=1, unlabelled=2)
    b = _write_session(root, "synthB", 30, seed=2)
    return root, a, b


def test_train_then_eval(sessions, tmp_path, capsys):
    root, a, b = sessions
    out = tmp_path / "models" / "synth.pt"
    rc = main(["train", "synthA", "--sessions-dir", str(root), "--out", str(out),
               "--epochs", "2", "--held-out", "4", "--seed", "3", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    summary = json.loads(cap.out)
    assert summary["n_train"] == 46 and summary["n_held_out"] == 4
    assert summary["n_skipped"] == 2        # the unlabelled trials
    assert summary["sessions"] == ["synthA"] and summary["seed"] == 3
    assert len(summary["held_out_accuracy"]) == 11
    assert out.exists() and out.with_suffix(".toml").exists()
    import tomllib
    card = tomllib.loads(out.with_suffix(".toml").read_text())
    assert card["training"]["sources"] == ["synthA"]
    # synthetic trials come from no batch: the card says it has no plan for them
    [entry] = card["training"]["sessions"]
    assert entry["plans"] == [] and entry["trials_without_plan"] == entry["trials"] > 0
    assert card["inputs"]["n_skin_channels"] == 32

    rc = main(["eval", str(out), str(b), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    rep = json.loads(cap.out)
    assert rep["n_trials"] == 30 and rep["lengths_s"][0] == 5.0 and rep["lengths_s"][-1] == 15.0
    assert len(rep["accuracy"]) == 11 and set(rep["by_label"]) <= {"S1", "F1", "F2", "F4"}
    assert sum(r["n"] for r in rep["by_label"].values()) == 30
    # the accuracy to beat: always guessing the commoner outcome
    n_fail = sum(r["n"] for r in rep["by_label"].values() if r["failure"])
    share = n_fail / 30
    assert rep["majority_class"] == ("failure" if share >= 0.5 else "success")
    assert rep["majority_accuracy"] == pytest.approx(max(share, 1 - share))
    # no fingerprints on either side (synthetic trials): nothing to compare, no note
    assert rep["plans"] == {"trained": [], "evaluated": {"synthB": []}, "not_trained": [],
                            "note": None}

    # text output
    rc = main(["eval", str(out), str(b)])
    cap = capsys.readouterr()
    assert rc == 0 and "data length s" in cap.out and "accuracy" in cap.out
    assert (f"always guessing {rep['majority_class']} would score "
            f"{rep['majority_accuracy']:.2f}") in cap.out
    assert "with 30 trials each accuracy has a standard error of at most" in cap.out
    assert "note:" not in cap.err

    # a card that is not TOML does not stop the evaluation; the note says why nothing is compared
    card_text = out.with_suffix(".toml").read_text()
    out.with_suffix(".toml").write_text("[training\n")
    rc = main(["eval", str(out), str(b)])
    cap = capsys.readouterr()
    assert rc == 0 and "accuracy" in cap.out
    assert "note: cannot compare the plans" in cap.err and "synth.toml" in cap.err
    out.with_suffix(".toml").write_text(card_text)

    # an existing model is not overwritten without --force
    rc = main(["train", str(a), "--out", str(out), "--epochs", "1"])
    cap = capsys.readouterr()
    assert rc == 2 and "exists" in cap.err


def test_running_extrema_reaches_the_file_and_the_card(sessions, tmp_path, capsys):
    """``train --running-extrema``: the model file and its card say so, the network reads three
    inputs per channel, and ``eval`` reads the file back."""
    import tomllib

    from teachtool.predict.io import load_model

    root, a, b = sessions
    out = tmp_path / "ext.pt"
    assert main(["train", "synthB", "--sessions-dir", str(root), "--out", str(out), "--epochs",
                 "1", "--held-out", "0", "--running-extrema"]) == 0, capsys.readouterr().err
    pred = load_model(out)
    assert pred.config.running_extrema is True and pred.net.lstm1.input_size == 96
    arch = tomllib.loads(out.with_suffix(".toml").read_text())["architecture"]
    assert arch["running_extrema"] is True and arch["layers"].startswith("channels, running max")
    assert "LSTM(96->60" in arch["layers"]
    capsys.readouterr()
    assert main(["eval", str(out), str(b), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_trials"] == 30


def test_user_errors(sessions, tmp_path, capsys):
    root, a, b = sessions
    assert main(["train", "nosuch", "--sessions-dir", str(root), "--out",
                 str(tmp_path / "x.pt")]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    assert main(["eval", str(bad), str(b)]) == 2
    assert "bad.pt" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "none.pt"), str(b)]) == 2
    assert main(["train", str(a), "--out", str(tmp_path / "x.onnx")]) == 2


def test_a_session_named_twice_is_trained_on_once(sessions, tmp_path, capsys):
    """`train S S` used to train on every trial twice (and hold out copies of training trials);
    a copy of a session with the same samples is used but warned about."""
    import shutil

    root, a, b = sessions
    out = tmp_path / "twice.pt"
    rc = main(["train", "synthB", str(b), "--sessions-dir", str(root), "--out", str(out),
               "--epochs", "1", "--held-out", "4", "--seed", "3", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    summary = json.loads(cap.out)
    assert summary["n_train"] + summary["n_held_out"] == 30
    assert "the same session as 'synthB'; used once" in cap.err
    shutil.copytree(b, root / "synthB_copy")
    rc = main(["train", "synthB", "synthB_copy", "--sessions-dir", str(root), "--out",
               str(tmp_path / "copy.pt"), "--epochs", "1", "--held-out", "4", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "synthB_copy: trial 0 has the same samples as synthB trial 0" in cap.err


def test_a_trial_marked_done_but_cut_short_is_left_out_with_a_warning(sessions, tmp_path,
                                                                       capsys):
    """train and eval leave out a trial whose samples.csv stops short of its trial.toml's count
    and say so: a warning naming it on stderr, and 'skipped' / 'warnings' in --json."""
    import shutil

    root, a, b = sessions
    work = tmp_path / "sessions"
    shutil.copytree(b, work / "cut")
    f = work / "cut" / "trials" / "3" / "samples.csv"
    lines = f.read_text().splitlines(keepends=True)
    n = len(lines) - 1
    f.write_text("".join(lines[:1 + 49]))
    out = tmp_path / "m.pt"
    rc = main(["train", "cut", "--sessions-dir", str(work), "--out", str(out), "--epochs", "1",
               "--held-out", "4", "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    why = f"trial 3 skipped: marked done but cut short: 49 of {n} rows (trial.toml's samples)"
    assert f"teachtool: warning: cut: {why}" in cap.err
    summary = json.loads(cap.out)
    assert summary["n_train"] + summary["n_held_out"] == 29
    assert f"cut: {why}" in summary["warnings"]
    assert any(s.startswith("cut trial 3: marked done but cut short") for s in summary["skipped"])
    rc = main(["eval", str(out), "cut", "--sessions-dir", str(work), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    rep = json.loads(cap.out)
    assert rep["n_trials"] == 29 and rep["n_skipped"] == 1
    assert f"cut: {why}" in rep["warnings"] and f"cut: {why}" in cap.err
    assert rep["skipped"] == [f"cut trial 3: marked done but cut short: 49 of {n} rows "
                              "(trial.toml's samples)"]


def test_eval_standard_error_is_the_largest_of_the_row():
    from teachtool.commands.predict import _accuracy_se

    # 0.6 is nearest 0.5: sqrt(0.6 * 0.4 / 100) = 0.049; the 0.95 column's would be 0.022
    assert _accuracy_se({"accuracy": [0.95, 0.6, None, 0.8], "n_trials": 100}) \
        == pytest.approx(0.04899, abs=1e-4)
    assert _accuracy_se({"accuracy": [1.0, 1.0], "n_trials": 10}) == 0.0
    assert _accuracy_se({"accuracy": [None], "n_trials": 4}) == pytest.approx(0.25)
