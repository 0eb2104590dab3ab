"""A full, read-only or forbidden disk under the long commands (issue 12, section 2): `record`
and `trials` on the twin, `train` with torch. Refused at the probe, they stop before the rig,
the trials or the training start; refused mid-way, they end with one error line, exit 2, and
leave no running/recording marker (as the readers see it) and no temp file. The disk is
``fakes.FakeDisk``; the cheaper commands are in tests/unit/test_disk_errors.py."""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

from fakes import FakeDisk, clone_session
from teachtool.cli import main
from teachtool.files import PROBE_BYTES
from teachtool.session import Session, list_sessions
from teachtool.types import Sample

ERRNOS = [errno.ENOSPC, errno.EROFS, errno.EACCES]


def _error_line(err: str, root, code: int) -> None:
    """Progress lines may come first; the error is one line, the last, with no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("teachtool: error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], err
    assert str(root) in errors[0] and os.strerror(code) in errors[0], errors[0]


def _clean(root) -> None:
    tmps = [os.path.join(d, n) for d, _, ns in os.walk(root) for n in ns if n.endswith(".tmp")]
    assert tmps == []
    for summ in list_sessions(root):
        assert summ.get("status") != "recording", summ
        s = Session.open(summ["path"])
        assert [t.index for t in s.trials() if t.status == "running"] == []


def _must_not_run(what):
    def refuse(*a, **kw):
        raise AssertionError(f"{what} started although the disk was refused")
    return refuse


@pytest.fixture(scope="module")
def base_session(tmp_path_factory):
    root = tmp_path_factory.mktemp("sessions")
    assert main(["--sessions-dir", str(root), "record", "--rig", "twin", "--demo", "scripted",
                 "--session", "demo", "--seed", "1", "--json"]) == 0
    assert main(["--sessions-dir", str(root), "keypoints", "demo", "--k", "7", "--json"]) == 0
    assert main(["--sessions-dir", str(root), "trials", "demo", "--n", "1", "--workers", "1",
                 "--json"]) == 0
    return root


def _snapshot(root):
    return {os.path.relpath(os.path.join(d, n), root): open(os.path.join(d, n), "rb").read()
            for d, _, ns in os.walk(root) for n in ns}


@pytest.mark.parametrize("code", ERRNOS)
def test_record_refused_before_the_rig_connects(tmp_path, monkeypatch, capsys, code):
    import teachtool.rig.factory

    monkeypatch.setattr(teachtool.rig.factory, "make_rig", _must_not_run("the rig"))
    FakeDisk(code).install(monkeypatch)
    rc = main(["--sessions-dir", str(tmp_path), "record", "--demo", "scripted",
               "--session", "new"])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert rc == 2
    _error_line(err, tmp_path, code)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("budget", [PROBE_BYTES + 300, PROBE_BYTES + 20000])
def test_record_cut_by_a_full_disk(tmp_path, monkeypatch, capsys, budget):
    disk = FakeDisk(errno.ENOSPC, budget=budget).install(monkeypatch)
    rc = main(["--sessions-dir", str(tmp_path), "record", "--demo", "scripted",
               "--session", "new"])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert disk.refused and rc == 2
    _error_line(err, tmp_path, errno.ENOSPC)
    _clean(tmp_path)
    if (tmp_path / "new").exists():  # rows were recorded: kept, and read as aborted
        s = Session.open(tmp_path / "new")
        assert s.meta["status"] == "aborted" and len(s.load_demo()) > 0
    else:
        assert budget < PROBE_BYTES + 2000  # refused before the first row: nothing left


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("code", ERRNOS)
def test_trials_refused_before_the_first_trial(base_session, tmp_path, monkeypatch, capsys,
                                               code, workers):
    import teachtool.experiment

    root = clone_session(base_session, "demo", tmp_path)
    before = _snapshot(root)
    monkeypatch.setattr(teachtool.experiment, "run_batch", _must_not_run("the batch"))
    FakeDisk(code).install(monkeypatch)
    rc = main(["--sessions-dir", str(root), "trials", "demo", "--n", "2",
               "--workers", str(workers)])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert rc == 2
    _error_line(err, root, code)
    assert _snapshot(root) == before


@pytest.mark.parametrize("workers", [1, 2])
def test_trials_cut_by_a_full_disk(base_session, tmp_path, monkeypatch, capsys, workers):
    root = clone_session(base_session, "demo", tmp_path)
    before = _snapshot(root)
    disk = FakeDisk(errno.ENOSPC, budget=PROBE_BYTES + 20000).install(monkeypatch)
    rc = main(["--sessions-dir", str(root), "trials", "demo", "--n", "2",
               "--workers", str(workers), "--json"])
    cap = capsys.readouterr()
    monkeypatch.undo()
    assert disk.refused and rc == 2 and cap.out == ""
    _error_line(cap.err, root, errno.ENOSPC)
    _clean(root)
    after = _snapshot(root)
    assert {p: b for p, b in after.items() if p in before} == before  # old trial intact
    s = Session.open(root / "demo")
    new = [i for i in s.trial_indices() if i > 0]
    assert len(new) <= 1  # at most the trial the disk cut, kept and aborted
    for i in new:
        assert s.load_trial_meta(i)["status"] == "aborted"


def _synthetic_session(root, n=16):
    from teachtool.predict.synthetic import synthetic_dataset

    s = Session.create(root, "synth", {"rate_hz": 10.0, "rig": "synthetic"})
    pose = np.array([0.4, 0.1, 0.2, 0.0, 3.1, 0.0])
    for i, q in enumerate(synthetic_dataset(n, seed=1)):
        with s.new_trial({"seed": i}) as w:
            for k in range(q.skin.shape[0]):
                w.append(Sample(k, float(q.t_s[k]), pose, q.skin[k]))
            w.finish({"label": q.label, "label_source": "auto"})
    return s


@pytest.mark.parametrize("code", ERRNOS)
def test_train_refused_before_training(tmp_path, monkeypatch, capsys, code):
    import teachtool.predict.train

    _synthetic_session(tmp_path / "sessions")
    models = tmp_path / "models"
    monkeypatch.setattr(teachtool.predict.train, "train_model", _must_not_run("training"))
    FakeDisk(code).install(monkeypatch)
    rc = main(["--sessions-dir", str(tmp_path / "sessions"), "--models-dir", str(models),
               "train", "synth", "--epochs", "1"])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert rc == 2
    _error_line(err, tmp_path, code)
    assert not models.exists() or list(models.iterdir()) == []


def test_train_whose_weights_do_not_fit_leaves_no_model(tmp_path, monkeypatch, capsys):
    _synthetic_session(tmp_path / "sessions")
    out = tmp_path / "models" / "m.pt"
    out.parent.mkdir()
    disk = FakeDisk(errno.ENOSPC, budget=PROBE_BYTES + 100).install(monkeypatch)
    rc = main(["--sessions-dir", str(tmp_path / "sessions"), "train", "synth", "--epochs", "1",
               "--held-out", "2", "--out", str(out)])
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert disk.refused and rc == 2
    _error_line(err, tmp_path, errno.ENOSPC)
    assert "m.pt" in err and list(out.parent.iterdir()) == []
