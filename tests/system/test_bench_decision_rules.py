"""benchmarks/decision_rules.py on a handful of real twin trials: one line per rule and band,
each rule's decisions compared with the threshold rule's, and a malformed --bands refused."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import decision_rules  # noqa: E402


@pytest.fixture(scope="module")
def trials_session(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sessions")
    shutil.copytree(ROOT / "sessions" / "sample", root / "e",
                    ignore=shutil.ignore_patterns("trials", "batches", ".lock"))
    subprocess.run([sys.executable, "-m", "teachtool", "--sessions-dir", str(root), "trials", "e",
                    "--n", "4", "--seed", "5", "--workers", "1"], cwd=ROOT, check=True,
                   capture_output=True, timeout=600)
    return root / "e"


def test_each_rule_and_band_gets_a_line_compared_with_the_threshold_rule(trials_session, capsys):
    rc = decision_rules.main([str(trials_session), "--model", str(ROOT / "models" / "sample.pt"),
                              "--bands", "0.2,0.5"])
    out = capsys.readouterr().out
    assert rc == 0, out
    lines = {ln.split()[0]: ln for ln in out.splitlines()[1:]}
    assert set(lines) == {"lab/0.2", "lab/0.5", "paper/0.2", "paper/0.5", "threshold"}
    for name, ln in lines.items():
        fails, succ, undec, same = map(int, re.search(
            r"failure decisions +(\d+) .*success decisions (\d+) .*undecided (\d+) \| as the "
            r"threshold rule (\d+)$", ln).groups())
        assert fails + succ + undec == 4, ln
        assert same <= 4
    # the threshold rule is itself on every trial, and decides every one at the warm-up's end
    assert lines["threshold"].endswith("as the threshold rule 4")
    assert "| undecided 0 |" in lines["threshold"]
    n_fail = int(re.search(r"failure decisions +(\d+)", lines["threshold"]).group(1))
    assert n_fail == 0 or "mean 7.00 s, median 7.00 s" in lines["threshold"]


@pytest.mark.parametrize("bands", ["0", "0.2,x", "1.5"])
def test_malformed_bands_are_refused_in_one_line(trials_session, capsys, bands):
    assert decision_rules.main([str(trials_session), "--bands", bands]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--bands" in err and repr(bands) in err
