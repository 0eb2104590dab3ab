"""benchmarks/template_variants.sh, the what-if runner most twin levers in BENCHMARKS.md were
measured with, on a handful of trials: every variant gets its perturbed and unperturbed row from
real `teachtool trials` runs, a variant that needs a scene change gets (and loses) a scratch
worktree, the shipped session is left as it was, and a SCENE_SED that changes nothing is
refused rather than measured as if it had."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "template_variants.sh"

pytestmark = pytest.mark.skipif(
    shutil.which("git") is None or not (ROOT / ".git").exists(),
    reason="template_variants.sh makes git worktrees: needs a git checkout")


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                          check=True).stdout


def _run(variants: str, **env: str) -> subprocess.CompletedProcess:
    full = {**os.environ, "N_PERT": "2", "N_UNPERT": "1", "WORKERS": "1", **env}
    return subprocess.run(["bash", str(SCRIPT), variants], cwd=ROOT, env=full,
                          capture_output=True, text=True, timeout=600)


def _shares(cell: str) -> dict[str, float]:
    return {k: float(v) for k, v in re.findall(r"(S1|F1|F2|F3|F4) ([\d.]+) %", cell)}


def test_each_variant_gets_both_rows_from_real_trials_and_leaves_no_worktree():
    worktrees = _git("worktree", "list")
    sample = _git("status", "--porcelain", "--", "sessions/sample")
    out = _run("+1 0^1")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "perturbed r <= 5 mm, n 2 | unperturbed, n 1 |" in out.stdout
    rows = {line.split("|")[1].strip(): line.split("|")[2:4] for line in out.stdout.splitlines()
            if line.startswith("| +1 ") or line.startswith("| 0^1 ")}
    assert set(rows) == {"+1", "0^1"}
    for name, (pert, unpert) in rows.items():
        p, u = _shares(pert), _shares(unpert)
        assert list(p) == list(u) == ["S1", "F1", "F2", "F3", "F4"], name
        # 2 and 1 judged trials: the shares are whole trials of them
        assert sum(p.values()) == pytest.approx(100.0) and set(p.values()) <= {0, 50, 100}
        assert sum(u.values()) == pytest.approx(100.0) and set(u.values()) <= {0, 100}
    assert _git("worktree", "list") == worktrees  # the ^1 variant's worktree is gone
    assert _git("status", "--porcelain", "--", "sessions/sample") == sample


def test_a_scene_edit_that_changes_nothing_is_refused():
    worktrees = _git("worktree", "list")
    out = _run("0", SCENE_SED="s/no such text in scene.py/x/")
    assert out.returncode == 2
    assert "SCENE_SED changed nothing in scene.py" in out.stderr
    assert _git("worktree", "list") == worktrees


def test_blind_adds_the_shifted_draws_and_a_ceiling_no_lower_than_the_open_loop():
    """BLIND=1: a third batch on the perturbed draws, every trial shifted blind, and the gated
    ceiling (open-loop successes plus the draws only the shift made succeed), read from
    `report --compare`'s pairing: between the open loop's successes and all the draws."""
    out = _run("0", BLIND="1", N_PERT="3")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| blind shift, the same 3 draws; gated ceiling |" in out.stdout
    row = next(line for line in out.stdout.splitlines() if line.startswith("| 0 "))
    pert, blind = row.split("|")[2], row.split("|")[4]
    m = re.search(r"S1 ([\d.]+) %; ceiling (\d)/3 = ([\d.]+) % \((\S+) the open loop\)", blind)
    assert m, blind
    open_ok = round(_shares(pert)["S1"] * 3 / 100)
    ceiling = int(m[2])
    assert open_ok <= ceiling <= 3
    assert round(float(m[1]) * 3 / 100) <= ceiling  # the blind shift's own successes too
    assert m[4] == ("-" if open_ok == 0 else f"{ceiling / open_ok:.2f}x")
