"""The benchmark scripts that replay the shipped template on fresh copies of sessions/sample
(benchmarks/fresh_copies.sh), on a handful of trials. fresh_accuracy.sh, the loop
BENCHMARKS.md's accuracy tables come from: real `teachtool trials` and `teachtool eval` runs,
one summary line per seed whose outcome counts add up to the trials run, the shipped session
left as it was, and a missing model refused before any trial. paper_experiment.sh, the
alternating experiment: its summary line per seed from real trials of all three groups."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "fresh_accuracy.sh"


def _run(tmp_path: Path, script: Path = SCRIPT, **env: str) -> subprocess.CompletedProcess:
    full = {**os.environ, "N_EVAL": "4", "WORKERS": "1", "OUT": str(tmp_path / "out"),
            "KEEP_SESSIONS": str(tmp_path / "sessions"), **env}
    return subprocess.run(["bash", str(script)], cwd=ROOT, env=full, capture_output=True,
                          text=True, timeout=600)


def _tree(p: Path) -> dict[str, bytes]:
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


def test_one_line_per_seed_from_real_trials_and_the_sample_untouched(tmp_path):
    before = _tree(ROOT / "sessions" / "sample")
    out = _run(tmp_path, SEEDS="3 4")
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("seed ")]
    assert [ln.split(":")[0] for ln in lines] == ["seed 3", "seed 4"]
    for ln, seed in zip(lines, (3, 4)):
        m = re.search(r"(\d+) trials evaluated; accuracy at 8 s ([\d.]+), at 15 s ([\d.]+)", ln)
        assert m and int(m.group(1)) == 4, ln
        rep = json.loads((tmp_path / "out" / f"fresh_eval_{seed}.json").read_text())
        acc = dict(zip(rep["lengths_s"], rep["accuracy"]))
        assert float(m.group(2)) == pytest.approx(acc[8.0], abs=5e-4)
        assert float(m.group(3)) == pytest.approx(acc[15.0], abs=5e-4)
        counts = [int(c) for c in re.findall(r"(?:S1|F1|F2|F3|F4|X) (\d+) \(", ln)]
        assert sum(counts) == 4, ln
        trials = tmp_path / "sessions" / f"fresh_eval_{seed}" / "trials"
        assert len(list(trials.glob("*/trial.toml"))) == 4
    assert _tree(ROOT / "sessions" / "sample") == before


def test_a_missing_model_is_refused_before_any_trial(tmp_path):
    out = _run(tmp_path, SEEDS="3", MODEL=str(tmp_path / "nope.pt"))
    assert out.returncode == 2
    assert "no model at" in out.stderr and "nope.pt" in out.stderr
    assert not (tmp_path / "sessions").exists()


def test_paper_experiment_runs_all_three_groups_on_a_fresh_copy(tmp_path):
    before = _tree(ROOT / "sessions" / "sample")
    out = _run(tmp_path, ROOT / "benchmarks" / "paper_experiment.sh", N_ALT="6", SEEDS="5")
    assert out.returncode == 0, out.stderr[-2000:]
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("seed 5, rule lab:"))
    for group in ("baseline", "intervention", "blind"):
        m = re.search(group + r" (\d+)/(\d+) \(", line)
        assert m and int(m.group(2)) == 2, line  # 6 trials in turn: 2 per group
    trials = tmp_path / "sessions" / "exp_lab_5" / "trials"
    assert len(list(trials.glob("*/trial.toml"))) == 6
    assert (tmp_path / "out" / "experiment_lab_5.txt").read_text().startswith("Session exp_lab_5")
    assert _tree(ROOT / "sessions" / "sample") == before
