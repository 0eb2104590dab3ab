"""benchmarks/repin_twin_tests.py, the search the twin tests' seeds are pinned from: it runs the
test module's own tuning replay, so its rows agree with what the pinned tests assert."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[2]


def test_rows_agree_with_the_pinned_tests():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "repin_twin_tests.py"),
                          "--n", "4", "--workers", "1"], cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = {int(r[0]): r[1:] for r in ([c.strip() for c in ln.strip("|").split("|")]
                                       for ln in out.stdout.splitlines()[2:])}
    assert sorted(rows) == [0, 1, 2, 3]
    labels = {"S1", "F1", "F2", "F3", "F4", "X"}
    for cells in rows.values():
        assert len(cells) == 8 and set(cells[:7]) <= labels
    # test_twin_rig.py: seed 1 succeeds unperturbed, F3 at (+2, +4) mm, F1 at (-3, 0) mm for
    # seed 0; seed 3 is the index trap that the +10 mm recovery rescues
    assert rows[1][0] == "S1" and rows[1][3] == "F3" and rows[0][1] == "F1"
    assert rows[3][0] == "F1" and rows[3][6] == "S1"
    assert rows[1][7].count("/") == 1  # lift / dowel times of a success
