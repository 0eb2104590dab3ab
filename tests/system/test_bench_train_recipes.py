"""benchmarks/train_recipes.py: a recipe trained by the CLI's trainer (the shipped recipe gives
the weights `teachtool train` gives), scored on validation sessions as `teachtool eval` scores
them; the focus recipe's clip points in its window; bad input refused before any training."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
torch = pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "train_recipes.py"
sys.path.insert(0, str(ROOT / "benchmarks"))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    sessions = tmp_path_factory.mktemp("sessions")
    shutil.copytree(ROOT / "sessions" / "sample", sessions / "tr",
                    ignore=shutil.ignore_patterns("trials", "batches", ".lock"))
    env = {**os.environ, "TEACHTOOL_SESSIONS": str(sessions)}
    subprocess.run(["teachtool", "trials", "tr", "--n", "6", "--seed", "5", "--workers", "1"],
                   cwd=ROOT, env=env, capture_output=True, check=True, timeout=600)
    return sessions, env


def _recipes(*args, env=None):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


def test_shipped_recipe_is_the_cli_trainer_and_scored_as_eval(tiny, tmp_path):
    from teachtool.predict.io import load_model

    sessions, env = tiny
    tr = str(sessions / "tr")
    out = _recipes("--train", tr, "--val", tr, "--recipe", '{"epochs": 1, "held_out": 0}',
                   "--out", str(tmp_path / "r.pt"), "--json", env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    rep = json.loads(out.stdout)
    cli = subprocess.run(["teachtool", "--models-dir", str(tmp_path), "train", "tr", "--epochs",
                          "1", "--held-out", "0", "--out", str(tmp_path / "c.pt"), "--json"],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert cli.returncode == 0, cli.stderr[-2000:]
    a, b = load_model(tmp_path / "r.pt"), load_model(tmp_path / "c.pt")
    sa, sb = a.net.state_dict(), b.net.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    ev = subprocess.run(["teachtool", "eval", str(tmp_path / "c.pt"), "tr", "--json"],
                        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert ev.returncode == 0, ev.stderr[-2000:]
    e = json.loads(ev.stdout)
    by_len = dict(zip(e["lengths_s"], e["accuracy"]))
    assert np.allclose(rep["accuracy"][tr], [by_len[t] for t in rep["lengths_s"]])
    assert rep["n_train"] == 6 and rep["lengths_s"] == [6.0, 7.0, 8.0, 9.0, 15.0]


def test_focus_puts_the_share_of_clip_points_in_its_window():
    from train_recipes import focus_clips

    from teachtool.predict.dataset import Augmenter

    inputs = [np.zeros((150, 2), np.float32) for _ in range(40)]
    aug = Augmenter(inputs, np.zeros(40, np.float32), np.zeros(40, np.int64), 10.0, 50, 150)
    undo = focus_clips(6.0, 10.0, 1.0)
    try:
        b = aug._make(np.arange(40), np.random.default_rng(0))
    finally:
        undo()
    length = b.clip_idx + 1
    assert length.min() >= 60 and length.max() <= 100
    plain = aug._make(np.arange(40), np.random.default_rng(0))  # undone: 5-15 s again
    assert (plain.clip_idx + 1).max() > 100


def test_bad_recipe_and_session_are_refused(tmp_path, capsys):
    """In-process (the script's main; a subprocess per case would spend its time importing
    torch): each bad input exits 2 with the field or folder named, before any training."""
    import train_recipes

    def refused(*args) -> str:
        capsys.readouterr()
        assert train_recipes.main(list(args)) == 2, args
        return capsys.readouterr().err

    d = str(tmp_path)
    assert "not a JSON object" in refused("--train", d, "--val", d, "--recipe", "[1]")
    assert "none" in refused("--train", str(tmp_path / "none"), "--val", d)
    assert "no_such" in refused("--train", d, "--val", d, "--recipe", '{"model": {"no_such": 1}}')
    for bad in ('{"focus": [10, 6, 0.5]}', '{"focus": [6, 10]}', '{"model": [1]}'):
        assert "--recipe" in refused("--train", d, "--val", d, "--recipe", bad), bad
