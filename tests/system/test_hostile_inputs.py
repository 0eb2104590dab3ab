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
