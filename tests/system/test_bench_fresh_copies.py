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
import shutil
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
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("seed 5, rule threshold:"))
    for group in ("baseline", "intervention", "blind"):
        m = re.search(group + r" (\d+)/(\d+) \(", line)
        assert m and int(m.group(2)) == 2, line  # 6 trials in turn: 2 per group
    trials = tmp_path / "sessions" / "exp_threshold_5" / "trials"
    assert len(list(trials.glob("*/trial.toml"))) == 6
    assert (tmp_path / "out" / "experiment_threshold_5.txt").read_text().startswith(
        "Session exp_threshold_5")
    assert _tree(ROOT / "sessions" / "sample") == before



def test_train_variants_keeps_its_models_and_reports_the_lab_rule_at_7_s(tmp_path):
    """benchmarks/train_variants.sh on a tiny training session: one table row per variant,
    each with the lab rule's failure decisions counted on the validation trials, the models
    kept under KEEP, and a KEEP folder that exists refused (nothing overwritten)."""
    from teachtool.predict.dataset import as_sequences
    from teachtool.session import Session

    sessions = tmp_path / "sessions"
    sessions.mkdir()
    shutil.copytree(ROOT / "sessions" / "sample", sessions / "tr",
                    ignore=shutil.ignore_patterns("trials", "batches", ".lock"))
    env = {**os.environ, "TEACHTOOL_SESSIONS": str(sessions)}
    subprocess.run(["teachtool", "trials", "tr", "--n", "6", "--seed", "5", "--workers", "1"],
                   cwd=ROOT, env=env, capture_output=True, check=True, timeout=600)
    keep = tmp_path / "keep"
    script = ROOT / "benchmarks" / "train_variants.sh"
    full = {**env, "TRAIN": str(sessions / "tr"), "VAL_N": "4", "VAL_SEED": "6",
            "WORKERS": "1", "KEEP": str(keep), "VARIANTS": "|--epochs 1"}
    out = subprocess.run(["bash", str(script)], cwd=ROOT, env=full, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [ln for ln in out.stdout.splitlines()
            if ln.startswith("| (shipped recipe) |") or ln.startswith("| --epochs 1 |")]
    assert len(rows) == 2, out.stdout
    seqs, _ = as_sequences(list(Session.open(keep / "val").trials()), 32)
    assert len(seqs) == 4
    n_fail = sum(q.failure for q in seqs)
    for row in rows:
        m = re.search(r"\| (\d+) / (\d+); (\d+) / (\d+) \(of (\d+) failures\) \|", row)
        assert m, row
        at7_f, at7_s, by9_f, by9_s, fails = map(int, m.groups())
        assert fails == n_fail
        assert at7_f <= by9_f <= fails and at7_s <= by9_s <= 4 - fails
    assert (keep / "m1.pt").is_file() and (keep / "m2.pt").is_file()
    before = (keep / "m1.pt").read_bytes()
    again = subprocess.run(["bash", str(script)], cwd=ROOT, env=full, capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 2 and "exists" in again.stderr
    assert (keep / "m1.pt").read_bytes() == before


def test_paper_experiment_passes_the_warm_up_and_blind_time_to_the_trials(tmp_path):
    """WARMUP / BLIND_AT reach `teachtool trials` (recorded with the batch) and name the
    session, so a later warm-up's run never mixes with the default one's."""
    from teachtool.batches import batch_ids, load_batch
    from teachtool.session import Session

    out = _run(tmp_path, ROOT / "benchmarks" / "paper_experiment.sh", N_ALT="6", SEEDS="5",
               WARMUP="75", BLIND_AT="7.5")
    assert out.returncode == 0, out.stderr[-2000:]
    assert any(ln.startswith("seed 5, rule threshold_w75_b7p5:") for ln in out.stdout.splitlines())
    s = Session.open(tmp_path / "sessions" / "exp_threshold_w75_b7p5_5")
    (b,) = batch_ids(s)
    rec = load_batch(s, b)
    opts = rec["options"]
    assert opts["warmup"] == 75 and opts["blind_at"] == pytest.approx(7.5)
