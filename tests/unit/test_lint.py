"""The repository lints clean: pyflakes' checks (ruff's ``F`` rules: unused imports and names,
undefined names, ...) and no line longer than 100 characters (``E501``), over every Python file
ruff finds from the repository root (it skips what ``.gitignore`` ignores). ruff comes with the
``test`` extra (``pip install -e .[test]``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COMMAND = [sys.executable, "-m", "ruff", "check", "--select", "F,E501", "--line-length", "100",
           "--output-format", "concise", "--no-cache"]


def test_ruff_finds_nothing():
    r = subprocess.run([*COMMAND, str(ROOT)], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, (
        f"ruff check --select F,E501 --line-length 100 found problems (exit {r.returncode}):\n"
        f"{r.stdout}{r.stderr}")
