"""How the command line reads its options: never by prefix, and ``teachtool`` with options but
no command opens the UI with them (it opens the UI with none)."""

from __future__ import annotations

import pytest

from teachtool.cli import build_parser, main, ui_when_no_command


@pytest.mark.parametrize("argv,line", [
    # a prefix of --perturb-mm would have been taken for it, silently
    (["trials", "S", "--perturb", "3"], "teachtool: unrecognized arguments: --perturb 3"),
    # before, the top level read a prefix of --sessions-dir as it; now X is no command
    (["--sessions", "X", "sessions"], "teachtool: COMMAND: invalid choice: 'X' (choose from"),
])
def test_an_option_prefix_is_refused_not_guessed(tmp_path, capsys, argv, line):
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(line)


def test_options_without_a_command_are_the_uis():
    p = build_parser()
    argv = ui_when_no_command(p, ["--sessions-dir", "/tmp/s", "--session", "sample", "--fast"])
    assert argv[0] == "ui"
    args = p.parse_args(argv)
    assert (args.command, args.session, args.sessions_dir, args.fast) == \
        ("ui", "sample", "/tmp/s", True)
    # a command anywhere, help, version and nothing at all are left to the top level
    assert ui_when_no_command(p, ["--session=x", "--fast"])[0] == "ui"
    for keep in ([], ["--sessions-dir", "/tmp/s", "sessions"], ["--help"], ["--version"],
                 ["-h"], ["ui", "--session", "x"], ["nosuch"], ["--sessions-dir", "d", "nosuch"],
                 ["--session=x", "nosuch"]):
        assert ui_when_no_command(p, keep) == keep


def test_an_unknown_option_without_a_command_is_one_line(capsys):
    assert main(["--no-such-option"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "teachtool: unrecognized arguments: --no-such-option"]
