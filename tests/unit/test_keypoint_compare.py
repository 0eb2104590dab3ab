"""Scoring a proposal against hand-picked keypoints (``compare_keypoints``): one-to-one, within
the tolerance, interior only."""

import pytest

from teachtool.errors import UserError
from teachtool.keypoints import compare_keypoints


def test_exact_and_within_tolerance_match():
    c = compare_keypoints([0, 10, 23, 40, 99], [0, 13, 20, 44, 99], last=99)
    assert c["of"] == 3
    assert c["pairs"] == [[13, 10], [20, 23]]  # 44 vs 40 is 4 samples: out
    assert c["matched"] == 2 and c["missed"] == [44] and c["extra"] == [40]


def test_first_and_last_do_not_count():
    # 0 and last are forced on every proposal; picks listing them are not scored either.
    c = compare_keypoints([0, 50, 99], [0, 99], last=99)
    assert c["of"] == 0 and c["matched"] == 0 and c["extra"] == [50]
    # With --until B the last is B, not the demonstration's end.
    c = compare_keypoints([0, 30, 60], [30, 60], last=60)
    assert c["of"] == 1 and c["matched"] == 1


def test_one_to_one_two_proposals_near_one_pick_count_once():
    c = compare_keypoints([0, 20, 21, 99], [0, 21, 99], last=99)
    assert c["matched"] == 1 and c["extra"] in ([20], [21])
    # Two picks near one proposal: only one of them is matched.
    c = compare_keypoints([0, 20, 99], [18, 22], last=99)
    assert c["matched"] == 1 and len(c["missed"]) == 1


def test_greedy_is_maximal_where_a_naive_nearest_match_is_not():
    # Nearest-first would pair 12 with 11 and leave 9 without a partner; both can be matched.
    c = compare_keypoints([0, 11, 15, 99], [9, 12], last=99)
    assert c["matched"] == 2 and sorted(c["pairs"]) == [[9, 11], [12, 15]]


def test_tolerance_is_a_parameter():
    assert compare_keypoints([0, 10, 99], [14], last=99, tol_samples=4)["matched"] == 1
    assert compare_keypoints([0, 10, 99], [14], last=99, tol_samples=3)["matched"] == 0
    with pytest.raises(UserError):
        compare_keypoints([0, 99], [5], last=99, tol_samples=-1)
