"""teachtool.ranges: the one check of a number at the edge (issue 12, section 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachtool import ranges
from teachtool.errors import UserError
from teachtool.ranges import Range, RangeError, parse_list


def test_describe_shows_open_and_closed_bounds_and_the_unit():
    assert Range(0, 100, "mm").describe() == "[0, 100] mm"
    assert Range(0, 1000, "Hz", lo_open=True).describe() == "(0, 1000] Hz"
    assert Range(0, 1, hi_open=True).describe() == "[0, 1)"
    assert ranges.SEED.describe() == "[0, 4294967295]"
    assert ranges.TEMPERATURE_C.describe() == "[-40, 125] °C"


@pytest.mark.parametrize("text", ["nan", "NaN", "inf", "-inf", "-0.5", "100.01", "1e400", "abc",
                                  "", "1,5"])
def test_parse_refuses_what_is_not_a_finite_number_in_range(text):
    with pytest.raises(RangeError) as e:
        ranges.PERTURB_MM.parse(text, "--perturb-mm")
    msg = str(e.value)
    assert msg.startswith("--perturb-mm: must be a finite number in [0, 100] mm (got ")
    assert "\n" not in msg
    assert isinstance(e.value, UserError) and isinstance(e.value, ValueError)


def test_parse_quotes_what_was_typed():
    with pytest.raises(RangeError, match=r"\(got nan\)$"):
        ranges.PERTURB_MM.parse("nan", "r")
    with pytest.raises(RangeError, match=r"\(got 'abc'\)$"):
        ranges.PERTURB_MM.parse("abc", "r")
    with pytest.raises(RangeError, match=r"\(got 1e6\)$"):
        ranges.TEMPERATURE_C.parse("1e6", "t")


def test_bounds_themselves_follow_open_and_closed():
    assert ranges.PERTURB_MM.parse("0") == 0.0 and ranges.PERTURB_MM.parse("100") == 100.0
    with pytest.raises(RangeError):
        ranges.RATE_HZ.parse("0")
    assert ranges.RATE_HZ.parse("1000") == 1000.0


def test_whole_numbers():
    n = ranges.N_TRIALS
    assert n.parse("12") == 12 and isinstance(n.parse("12"), int)
    assert n.parse("1e3") == 1000 and isinstance(n.parse("1e3"), int)
    for bad in ("1.5", "0", "-3", "nan", "10001"):
        with pytest.raises(RangeError, match="must be a whole number in"):
            n.parse(bad, "--n")


def test_check_takes_numbers_from_files_and_widgets_not_text_or_bools():
    assert ranges.N_TRIALS.check(np.int64(5)) == 5
    assert ranges.PERTURB_MM.check(np.float32(2.5)) == 2.5
    for bad in ("5", True, None, [1], float("nan"), math.inf):
        with pytest.raises(RangeError):
            ranges.PERTURB_MM.check(bad, "field")
    with pytest.raises(RangeError, match=r"field: must be a finite number .* \(got '5'\)"):
        ranges.PERTURB_MM.check("5", "field")


def test_parse_list_checks_count_and_every_item():
    r = ranges.RECOVER_STEP_MM
    assert parse_list("2,0", r, (2, 3)) == [2.0, 0.0]
    assert parse_list("2,0,-1", r, (2, 3)) == [2.0, 0.0, -1.0]
    with pytest.raises(RangeError, match="expected DX,DY, 2 or 3 comma-separated numbers"):
        parse_list("1", r, (2, 3), "--x", form="DX,DY")
    with pytest.raises(RangeError, match=r"item 2 must be a finite number in \[-20, 20\] mm "
                                         r"\(got nan\)"):
        parse_list("1,nan", r, (2, 3), "--x", form="DX,DY")


def test_every_shared_range_is_finite_and_not_empty():
    """A documented maximum for everything: no range is unbounded or empty."""
    for name in dir(ranges):
        r = getattr(ranges, name)
        if isinstance(r, Range):
            assert math.isfinite(r.lo) and math.isfinite(r.hi) and r.lo < r.hi, name
            assert r.contains((r.lo + r.hi) / 2), name
