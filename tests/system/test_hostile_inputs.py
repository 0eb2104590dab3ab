"""Inputs a hostile new user gives the CLI (issue 12's loose ends): each ends in one clear line
(or a correct result), never a traceback, a duplicated message or a silently wrong result."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from teachtool.cli import main

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def sessions(tmp_path):
    root = tmp_path / "sessions"
    shutil.copytree(ROOT / "sessions" / "sample", root / "s")
    return root


def _tear_last_line(csv: Path) -> None:
    """Cut the file inside its last row: a torn write (no line end)."""
    data = csv.read_bytes()
    csv.write_bytes(data[:-10])


def test_show_prints_the_torn_line_warning_once(sessions, capsys):
    _tear_last_line(sessions / "s" / "demo.csv")
    capsys.readouterr()
    assert main(["--sessions-dir", str(sessions), "show", "s"]) == 0
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert text.count("last line has no line end (torn write)") == 1, text
    assert main(["--sessions-dir", str(sessions), "show", "s", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    found = d["demo"]["warnings"] + d["warnings"]
    assert len([w for w in found if "torn write" in w]) == 1, found
    assert "demo.csv:" in d["demo"]["warnings"][0]


# ---------------------------------------------------------------------- the UI's start
def test_ui_log_in_a_missing_folder_is_one_line(tmp_path, capsys):
    missing = tmp_path / "no" / "ui.log"
    for argv in (["ui", "--log", str(missing)], ["ui", "--rig-config", str(missing)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("teachtool: error: ") and err.count("\n") == 1, err
        assert str(missing) in err, err


def _storage_error():
    import errno

    from teachtool.errors import StorageError

    return StorageError("/x/meta.toml", OSError(errno.ENOSPC, "No space left on device"))


@pytest.mark.parametrize("argv", [["ui"], []], ids=["ui", "no command"])
@pytest.mark.parametrize("exc, code, line", [
    (lambda: __import__("teachtool.errors").errors.UserError("bad setting"), 2,
     "teachtool: error: bad setting"),
    (_storage_error, 2, "teachtool: error: /x/meta.toml: cannot write: No space left on device "
                        "(ENOSPC)"),
    (lambda: PermissionError(13, "Permission denied", "/x/sessions"), 2,
     "teachtool: error: /x/sessions: Permission denied (EACCES)"),
    (lambda: __import__("teachtool.rig.base").rig.base.RigFault("arm: link lost"), 3,
     "teachtool: rig error: arm: link lost"),
    (KeyboardInterrupt, 130, "teachtool: interrupted"),
], ids=["user", "storage", "oserror", "rig", "ctrl-c"])
def test_an_error_while_the_ui_starts_is_the_clis_one_line_and_code(monkeypatch, capsys, argv,
                                                                     exc, code, line):
    """``teachtool ui`` and ``teachtool`` with no command run under cli.main's error handling:
    the same one line and exit code as any command, never a traceback."""
    import teachtool.commands.ui as ui

    def fail(args):
        raise exc()

    monkeypatch.setattr(ui, "settings_from_args", fail)
    assert main(argv) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.strip() == line, err


# ---------------------------------------------------------------------- files that are not folders
def test_a_session_that_is_a_file_says_so(sessions, capsys):
    (sessions / "notes").write_text("not a session\n")
    assert main(["--sessions-dir", str(sessions), "show", "notes"]) == 2
    err = capsys.readouterr().err
    assert err == f"teachtool: error: {sessions / 'notes'}: is a file, not a session folder\n"


def test_a_sessions_dir_that_is_a_file_is_an_error_not_an_empty_lab(tmp_path, capsys):
    f = tmp_path / "sessions.txt"
    f.write_text("x\n")
    for argv in (["sessions"], ["sessions", "--json"]):
        assert main(["--sessions-dir", str(f), *argv]) == 2
        cap = capsys.readouterr()
        assert cap.out == "" and cap.err == (f"teachtool: error: {f}: is a file, not a sessions "
                                             "folder (--sessions-dir or TEACHTOOL_SESSIONS)\n")
    (tmp_path / "empty").mkdir()
    assert main(["--sessions-dir", str(tmp_path / "empty"), "sessions"]) == 0
    assert "no sessions in" in capsys.readouterr().out


# ---------------------------------------------------------------------- a hand-edited template
def _edit_template(session: Path, old: str, new: str) -> None:
    f = session / "template.toml"
    text = f.read_text()
    assert old in text
    f.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("old, new, match", [
    ("index = 49", "index = 5000", "keypoint 1: sample 5000 is outside the demonstration "
                                   "(0..200)"),
    ("index = 49", "index = 49.5", "keypoints[1].index must be a whole sample index, got 49.5"),
    ('class = "lift"', 'class = "bogus"', "unknown interaction class 'bogus'"),
])
def test_a_broken_template_is_named_by_its_file_in_trials_and_flagged_by_show(
        sessions, capsys, old, new, match):
    """Trials named the template only as "template"; show said "template yes" for a template
    replay refuses. Now both name the file, and nothing is run."""
    _edit_template(sessions / "s", old, new)
    path = sessions / "s" / "template.toml"
    capsys.readouterr()
    rc = main(["--sessions-dir", str(sessions), "trials", "s", "--n", "1", "--seed", "0",
               "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith(f"teachtool: error: {path}: ") and match in err, err
    assert not (sessions / "s" / "trials").exists() or not any((sessions / "s" / "trials")
                                                              .iterdir())
    assert main(["--sessions-dir", str(sessions), "show", "s"]) == 0
    out = capsys.readouterr().out
    assert "template         yes  (NOT USABLE: see the warning)" in out
    assert f"warning: template not usable: {path}: " in out and match in out
    assert main(["--sessions-dir", str(sessions), "show", "s", "--json"]) == 0
    assert match in json.loads(capsys.readouterr().out)["template_problem"]


def test_show_flags_no_problem_in_a_good_template(sessions, capsys):
    assert main(["--sessions-dir", str(sessions), "show", "s", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["template"] is True and "template_problem" not in d


# ---------------------------------------------------------------------- Ctrl-C during train
def test_ctrl_c_during_train_keeps_the_old_model_and_leaves_no_temporary_file(
        tmp_path, capsys, monkeypatch):
    """Ctrl-C mid-training (here raised from the epoch callback, where a real one lands between
    batches): exit 130, one line, the model that --force would replace untouched, no card and
    no temporary file."""
    pytest.importorskip("torch")
    import numpy as np

    import teachtool.predict.train as train_mod
    from teachtool.predict.synthetic import synthetic_dataset
    from teachtool.session import Session
    from teachtool.types import Sample

    root = tmp_path / "sessions"
    s = Session.create(root, "syn", {"rate_hz": 10.0, "rig": "synthetic"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for i, q in enumerate(synthetic_dataset(8, seed=1)):
        w = s.new_trial({"seed": i})
        for k in range(q.skin.shape[0]):
            w.append(Sample(k, float(q.t_s[k]), pose, q.skin[k]))
        w.finish({"label": q.label, "label_source": "auto"})
    models = tmp_path / "models"
    models.mkdir()
    old = models / "m.pt"
    old.write_bytes(b"the previous model")
    real = train_mod.train_model
    epochs = []

    def interrupted(*a, progress_cb=None, **kw):
        def cb(rep):
            progress_cb(rep)
            epochs.append(rep.epoch)
            raise KeyboardInterrupt

        return real(*a, progress_cb=cb, **kw)

    monkeypatch.setattr(train_mod, "train_model", interrupted)
    rc = main(["--sessions-dir", str(root), "train", "syn", "--out", str(old), "--force",
               "--epochs", "3", "--held-out", "2", "--threads", "1"])
    err = capsys.readouterr().err
    assert rc == 130, err
    assert epochs == [1]  # training really ran, and stopped at the interrupt
    assert err.splitlines()[-1] == "teachtool: interrupted" and "Traceback" not in err
    assert old.read_bytes() == b"the previous model"
    assert sorted(p.name for p in models.iterdir()) == ["m.pt"]


# ---------------------------------------------------------------------- a hand-edited session
def test_a_bad_object_spec_in_session_toml_is_named_at_the_edge(sessions, capsys):
    """session.toml's object was only checked to be a string: trials then failed with "bad
    object spec" naming neither the file nor the field. Now the session reader refuses it."""
    f = sessions / "s" / "session.toml"
    f.write_text(f.read_text().replace('object = "sphere:60:34"', 'object = "sphere:abc"', 1))
    for argv in (["trials", "s", "--n", "1", "--workers", "1"], ["show", "s"]):
        assert main(["--sessions-dir", str(sessions), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert err.startswith(f"teachtool: error: {f}:5: column 'object': field 'object' must "
                              "be an object spec like sphere:60:34"), err
        assert "got 'sphere:abc'" in err
    assert main(["--sessions-dir", str(sessions), "sessions", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["sessions"]
    assert "field 'object'" in rows[0]["error"]


@pytest.mark.parametrize("keep", ["header", "a torn first row"])
def test_an_emptied_demonstration_is_blamed_not_the_template(sessions, capsys, keep):
    """demo.csv cut to its header (or to a torn first row) made trials say the template
    "belongs to another recording"; now it says the demonstration has 0 samples."""
    f = sessions / "s" / "demo.csv"
    text = f.read_text()
    f.write_text(text.splitlines(keepends=True)[0] if keep == "header" else text[:300])
    rc = main(["--sessions-dir", str(sessions), "trials", "s", "--n", "1", "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.splitlines()[-1] == (f"teachtool: error: {f}: the demonstration has 0 sample(s) "
                                    "(cut short or emptied?); a replay needs at least 2: record "
                                    "it again"), err
    assert "another recording" not in err


@pytest.mark.parametrize("value", ["nan", "inf", "-0.004"])
def test_a_non_finite_or_negative_perturbation_in_trial_toml_is_left_out_with_its_reason(
        tmp_path, capsys, value):
    """A hand-edited trial.toml with r_m = nan was binned into a ring of the report's table as
    if it were a real radius. Now the trial is left out, and the report says which and why."""
    import numpy as np

    from teachtool.session import Session
    from teachtool.types import Sample

    root = tmp_path / "sessions"
    s = Session.create(root, "p", {"rate_hz": 10.0, "rig": "synthetic"})
    for i, lab in enumerate(("S1", "F1")):
        w = s.new_trial({"seed": i, "perturbation": {"r_m": 0.004, "theta_rad": 0.5,
                                                     "dx_m": 0.0035, "dy_m": 0.0019}})
        for k in range(5):
            w.append(Sample(k, 0.1 * k, np.array([0.4, 0.1, 0.2, 0, 3.1, 0]),
                            np.full(32, 6500.0)))
        w.finish({"label": lab, "label_source": "auto"})
    f = s.path / "trials" / "0" / "trial.toml"
    text = f.read_text()
    assert "r_m = 0.004\n" in text
    f.write_text(text.replace("r_m = 0.004\n", f"r_m = {value}\n", 1))
    assert main(["--sessions-dir", str(root), "report", "p", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["trials"] == 1 and d["outcome_counts"] == {"F1": 1}, d
    why = " ".join(str(v) for v in d["skipped"])
    assert "trial.toml" in why and "field 'perturbation' must be a table of finite numbers" in why
    assert main(["--sessions-dir", str(root), "report", "p"]) == 0
    assert "1 left out: trial 0 skipped" in capsys.readouterr().out
