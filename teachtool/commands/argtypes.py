"""argparse types for every number on the command line, and the parser that reports a usage
mistake on one line.

Every numeric option of every command takes its ``type`` from here (``number(RANGE)`` for one
number, ``numbers(RANGE, counts)`` for a comma-separated list), so a NaN, an infinity, a
negative count or a value beyond the documented maximum is refused by argparse, before the
command's work starts, with exit 2 and one line:

    teachtool trials: --perturb-mm: must be a finite number in [0, 100] mm (got nan)

``document_ranges`` appends each option's allowed range to its ``--help`` text, so the help
and the check cannot disagree. ``tests/system/test_cli_numbers.py`` walks every parser and
fails on a numeric option with a plain ``type=float`` or ``type=int``.
"""

from __future__ import annotations

import argparse
import re
import sys

from teachtool.ranges import Range, RangeError, parse_list


class NumberType:
    """``type=`` for one number in ``range``."""

    def __init__(self, rng: Range) -> None:
        self.range = rng
        self.__name__ = "number"  # argparse names the type in some messages

    def __call__(self, text: str):
        try:
            return self.range.parse(text)
        except RangeError as e:
            raise argparse.ArgumentTypeError(e.detail) from None

    def allowed(self) -> str:
        return self.range.describe()


class NumberListType:
    """``type=`` for comma-separated numbers (``DX,DY[,DZ]``), each in ``range``."""

    def __init__(self, rng: Range, counts: tuple[int, ...], form: str, example: str) -> None:
        self.range = rng
        self.counts = counts
        self.form = form
        self.example = example
        self.__name__ = "numbers"

    def __call__(self, text: str) -> list:
        try:
            return parse_list(text, self.range, self.counts, form=self.form,
                              example=self.example)
        except RangeError as e:
            raise argparse.ArgumentTypeError(e.detail) from None

    def allowed(self) -> str:
        return f"each in {self.range.describe()}"


class PoseType:
    """``type=`` for a tool pose ``X,Y,Z,RX,RY,RZ``: position in metres, rotation vector in
    radians, each in its range."""

    def __init__(self, pos: Range, rot: Range) -> None:
        self.pos, self.rot = pos, rot
        self.__name__ = "pose"

    def __call__(self, text: str) -> list:
        parts = str(text).split(",")
        if len(parts) != 6:
            raise argparse.ArgumentTypeError(f"expected six comma-separated numbers x,y,z (m), "
                                             f"rx,ry,rz (rad) (got {text!r})")
        out = []
        for j, (name, p) in enumerate(zip(("x", "y", "z", "rx", "ry", "rz"), parts)):
            try:
                out.append((self.pos if j < 3 else self.rot).parse(p))
            except RangeError as e:
                raise argparse.ArgumentTypeError(f"{name}: {e.detail}") from None
        return out

    def allowed(self) -> str:
        return f"x, y, z in {self.pos.describe()}; rx, ry, rz in {self.rot.describe()}"


def number(rng: Range) -> NumberType:
    return NumberType(rng)


def numbers(rng: Range, counts: tuple[int, ...], form: str, example: str = "") -> NumberListType:
    """Comma-separated numbers in the shape ``form`` (e.g. ``DX,DY[,DZ]``), ``counts`` of them."""
    return NumberListType(rng, counts, form, example)


def finite_float(lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
                 hi_open: bool = False) -> NumberType:
    """A finite float in [lo, hi] (an option-specific range; shared ones are in
    ``teachtool.ranges``)."""
    return NumberType(Range(lo, hi, unit, lo_open=lo_open, hi_open=hi_open))


def int_range(lo: int, hi: int, unit: str = "") -> NumberType:
    """A whole number in [lo, hi]."""
    return NumberType(Range(lo, hi, unit, integer=True))


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage mistakes are one line on stderr, exit 2:
    ``teachtool trials: --n: must be a whole number in [1, 10000] (got 0)``. The usage block
    argparse prints by default is left out (``--help`` shows it), so the error is the only line
    and a script's log shows what was wrong without a wall of options.

    Options are never abbreviated: argparse would take ``teachtool --session S`` (an option of
    ``teachtool ui``) for ``--sessions-dir S``, and ``trials --perturb 3`` for
    ``--perturb-mm 3``, silently; a prefix is refused as unrecognised instead."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        # argparse says "argument --n: ..."; the option name alone reads better.
        message = re.sub(r"^argument ([^:]+): ", r"\1: ", message)
        self.exit(2, f"{self.prog}: {message}\n")

    def exit(self, status: int = 0, message: str | None = None):  # type: ignore[override]
        if message:
            sys.stderr.write(message)
        raise SystemExit(status)


def document_ranges(parser: argparse.ArgumentParser) -> None:
    """Append ``(allowed: RANGE)`` to the help of every numeric option of ``parser`` and its
    subcommands (once)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                document_ranges(sub)
            continue
        allowed = getattr(action.type, "allowed", None)
        if allowed is None or action.help == argparse.SUPPRESS:
            continue
        note = f"(allowed: {allowed()})"
        if action.help is None:
            action.help = note
        elif note not in action.help:
            action.help = f"{action.help} {note}"
