"""Every number on the command line is checked once, at the edge (issue 12, section 3).

A property-style walk over the real parser: every subcommand, every option whose ``type`` is
one of ``teachtool.commands.argtypes``' number types, fed NaN, ±inf, a negative, zero (where
zero is outside the range), a value just past each bound and a fraction where a whole number is
meant. Each must end with exit 2 and exactly one line on stderr, ``teachtool CMD: OPTION: must
be ...`` with the documented range in it, nothing on stdout, no traceback, and nothing written
to the sessions folder (so no work started). The parser prints no usage block on a mistake
(``argtypes.Parser``): the one line is the whole of stderr.

The walk fails on a numeric option with a plain ``type=float``/``type=int`` (or a numeric
default and no type), so a new option cannot skip the layer; and every accepted value is
checked to parse, so a type that refuses everything would not pass either.
"""

from __future__ import annotations

import argparse
import math

import pytest

from teachtool.cli import build_parser, main
from teachtool.commands.argtypes import NumberListType, NumberType, PoseType
from teachtool.ranges import Range

RANGE_TYPES = (NumberType, NumberListType, PoseType)


def _subparsers(parser):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            seen = set()
            for name, p in a.choices.items():
                if id(p) not in seen:
                    seen.add(id(p))
                    yield name, p


def _parsers():
    top = build_parser()
    return [("", top)] + list(_subparsers(top))


def _fillers(p, skip=None) -> tuple[list[str], list[str]]:
    """(options, positionals) that satisfy ``p``'s required arguments with harmless values."""
    opts, pos = [], []
    for a in p._actions:
        if a is skip or isinstance(a, argparse._SubParsersAction):
            continue
        if not a.option_strings:
            pos.append(_valid_text(a))  # nargs="+" (train's sessions): one is enough
        elif a.required:
            opts += [f"{a.option_strings[-1]}={_valid_text(a)}"]
    return opts, pos


def _valid_text(a) -> str:
    t = a.type
    if isinstance(t, NumberType):
        return _fmt(_inside(t.range))
    if isinstance(t, NumberListType):
        return ",".join([_fmt(_inside(t.range))] * t.counts[0])
    if isinstance(t, PoseType):
        return ",".join([_fmt(_inside(t.pos))] * 3 + [_fmt(_inside(t.rot))] * 3)
    return "x"


def _inside(r: Range) -> float:
    v = max(r.lo, min(r.hi, 1.0))
    if not r.contains(v):
        v = (r.lo + r.hi) / 2
    return math.floor(v) if r.integer and r.contains(math.floor(v)) else v


def _fmt(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else repr(float(v))


def _bad_numbers(r: Range) -> list[str]:
    """Texts ``r`` must refuse: non-finite, negative, zero where excluded, past each bound."""
    bad = ["nan", "inf", "-inf", "NaN"]
    if not r.contains(-1.0):
        bad.append("-1")
    if not r.contains(0.0):
        bad.append("0")
    step = 1.0 if r.integer else max(abs(r.hi - r.lo) * 1e-3, 1e-6)
    bad += [_fmt(r.hi + step), _fmt(r.lo - step), _fmt(r.hi * 10 + 1)]
    if r.integer:
        bad.append(_fmt(_inside(r) + 0.5))
    return list(dict.fromkeys(bad))


def _cases():
    for cmd, p in _parsers():
        for a in p._actions:
            t = a.type
            if not isinstance(t, RANGE_TYPES):
                continue
            name = a.option_strings[-1] if a.option_strings else a.metavar or a.dest
            if isinstance(t, NumberType):
                texts = _bad_numbers(t.range)
                expect = t.range.describe()
            elif isinstance(t, NumberListType):
                ok = [_fmt(_inside(t.range))] * t.counts[0]
                texts = [",".join(ok[:j] + [b] + ok[j + 1:]) for j in range(len(ok))
                         for b in _bad_numbers(t.range)]
                texts.append(",".join(ok + ok + ok))  # too many items
                expect = None
            else:
                ok = _valid_text(a).split(",")
                texts = [",".join(ok[:j] + [b] + ok[j + 1:]) for j in range(6)
                         for b in ("nan", "inf", "-inf", "100")]
                texts.append(",".join(ok[:5]))
                expect = None
            for text in texts:
                yield pytest.param(cmd, name, text, expect,
                                   id=f"{cmd or 'teachtool'} {name}={text}")


CASES = list(_cases())


def test_the_walk_finds_the_numeric_options():
    """Guards the walk itself: it reaches every command's numbers."""
    names = {(c.values[0], c.values[1]) for c in CASES}
    for want in [("trials", "--perturb-mm"), ("trials", "--n"), ("trials", "--seed"),
                 ("trials", "--warmup"), ("trials", "--temperature-c"), ("record", "--duration"),
                 ("record", "--rate-hz"), ("train", "--held-out"), ("keypoints", "--k"),
                 ("keypoints", "--tol-mm"), ("skin-emulator", "--frames"), ("label", "TRIAL"),
                 ("trials", "--recover-step-mm"), ("ur-emulator", "--pose"), ("ui", "--seed")]:
        assert want in names, want


def test_no_numeric_option_skips_the_validation_layer():
    """A plain ``type=float``/``type=int``, or a numeric default with no type (a number parsed
    by hand later), would let NaN or a negative count through: refuse it here."""
    offenders = []
    for cmd, p in _parsers():
        for a in p._actions:
            if a.type in (int, float, complex):
                offenders.append(f"{cmd} {a.option_strings or a.dest}: type={a.type.__name__}")
            elif (a.type is None and isinstance(a, argparse._StoreAction)
                  and isinstance(a.default, (int, float)) and not isinstance(a.default, bool)):
                offenders.append(f"{cmd} {a.option_strings}: numeric default, no range type")
    assert offenders == [], offenders


def test_every_numeric_option_documents_its_range_and_its_default_lies_in_it():
    for cmd, p in _parsers():
        for a in p._actions:
            if not isinstance(a.type, RANGE_TYPES):
                continue
            assert "(allowed: " in (a.help or ""), (cmd, a.option_strings)
            assert a.type.allowed() in a.help
            if isinstance(a.type, NumberType) and a.default not in (None, argparse.SUPPRESS):
                assert a.type.range.contains(a.default), (cmd, a.option_strings, a.default)
        # and --help shows it
        for a in p._actions:
            if isinstance(a.type, NumberType) and a.help != argparse.SUPPRESS:
                assert f"(allowed: {a.type.range.describe()})" in \
                    " ".join(p.format_help().split())


def _argv(cmd: str, name: str, text: str) -> list[str]:
    parsers = dict(_parsers())
    p = parsers[cmd]
    target = next(a for a in p._actions
                  if (a.option_strings and a.option_strings[-1] == name)
                  or (not a.option_strings and (a.metavar or a.dest) == name))
    opts, pos = _fillers(p, skip=target)
    head = [cmd] if cmd else []
    if target.option_strings:
        # --opt=VALUE: argparse would take "-inf" for an option of its own otherwise.
        return head + opts + [f"{name}={text}"] + (["--"] + pos if pos else [])
    # a numeric positional: after "--", so "-1" is a value; the others keep their order
    vals = []
    for a in p._actions:
        if not a.option_strings and not isinstance(a, argparse._SubParsersAction):
            vals.append(text if a is target else _valid_text(a))
    return head + opts + ["--"] + vals


@pytest.fixture
def no_work(monkeypatch):
    """Every command's handler replaced by one that records the call: a refused number must
    never reach it (and a broken check cannot start an emulator that serves forever)."""
    import teachtool.cli as cli

    started: list[str] = []
    real = cli.build_parser

    def build():
        parser = real()
        for name, p in _subparsers(parser):
            if p.get_default("func") is not None:
                p.set_defaults(func=lambda args, name=name: started.append(name) or 99)
        return parser

    monkeypatch.setattr(cli, "build_parser", build)
    return started


@pytest.mark.parametrize("cmd,name,text,expect", CASES)
def test_out_of_range_numbers_exit_2_with_one_line(tmp_path, capsys, no_work, cmd, name, text,
                                                   expect):
    sessions = tmp_path / "sessions"
    argv = ["--sessions-dir", str(sessions), "--models-dir", str(tmp_path / "models")] + \
        _argv(cmd, name, text)
    rc = main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2, (argv, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    prog = f"teachtool {cmd}" if cmd else "teachtool"
    assert lines[0].startswith(f"{prog}: {name}: "), lines[0]
    if expect is not None:
        assert "must be a" in lines[0] and expect in lines[0], lines[0]
    assert out == ""
    assert no_work == []  # the command's handler never ran
    assert not sessions.exists() and not (tmp_path / "models").exists()


@pytest.mark.parametrize("cmd,name", sorted({(c.values[0], c.values[1]) for c in CASES}))
def test_values_in_range_are_accepted(cmd, name):
    """The other side: a value inside the range parses (so the refusals above are about the
    values, not a type that refuses everything). Parses only; runs nothing."""
    p = build_parser()
    argv = _argv(cmd, name, "__VALID__")
    parsers = dict(_parsers())
    target = next(a for a in parsers[cmd]._actions
                  if (a.option_strings and a.option_strings[-1] == name)
                  or (not a.option_strings and (a.metavar or a.dest) == name))
    good = _valid_text(target)
    ns = p.parse_args([good if v == "__VALID__" else v.replace("__VALID__", good)
                       for v in argv])
    assert getattr(ns, target.dest) is not None


@pytest.mark.parametrize("argv,needle", [
    (["record"], "teachtool record: the following arguments are required: --session"),
    (["trials", "s", "--bogus"], "teachtool: unrecognized arguments: --bogus"),
    (["nosuch"], "teachtool: COMMAND: invalid choice: 'nosuch'"),
    (["trials", "s", "--n"], "teachtool trials: --n: expected one argument"),
])
def test_other_usage_mistakes_are_one_line_too(tmp_path, capsys, argv, needle):
    rc = main(["--sessions-dir", str(tmp_path / "sessions"), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip().splitlines() == [err.strip()] and needle in err, err


def test_help_still_exits_0(capsys):
    assert main(["trials", "--help"]) == 0
    assert "(allowed: [0, 100] mm)" in " ".join(capsys.readouterr().out.split())
