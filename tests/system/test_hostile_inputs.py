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
