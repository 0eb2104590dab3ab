"""Decision filter (paper equations 5-6, and the original lab code's rule) against hand-computed
values."""


import numpy as np
import pytest

from teachtool.predict.decision import (DEFAULT_RULE, LAB_TAPS, PAPER_TAPS, DecisionConfig,
                                        DecisionFilter, filter_series)


def test_taps_are_the_papers():
    assert PAPER_TAPS == (0.5, 0.25, 0.025, 0.03125, 0.03125, 0.03125)
    assert sum(PAPER_TAPS) == pytest.approx(0.86875)


def test_step_response_by_hand():
    # Z: three zeros then ones; history before the start repeats Z(0) = 0.
    f = DecisionFilter(rule="paper", warmup_samples=0)
    z = [0, 0, 0] + [1] * 8
    got = [f.step(v) for v in z]
    zf = [g[0] for g in got]
    dzf = [g[1] for g in got]
    dec = [g[2] for g in got]
    want_zf = [0, 0, 0, 0.5, 0.75, 0.775, 0.80625, 0.8375, 0.86875, 0.86875, 0.86875]
    assert zf == pytest.approx(want_zf, abs=1e-12)
    want_dzf = [0, 0, 0, 0.5, 0.25, 0.025, 0.03125, 0.03125, 0.03125, 0, 0]
    assert dzf == pytest.approx(want_dzf, abs=1e-12)
    # success while Zf ~ 0 and steady; nothing during the jump (slope 0.5, 0.25), nothing at
    # 0.775 (below the failure band), failure from Zf = 0.80625 on.
    assert dec == [0, 0, 0, None, None, None, 1, 1, 1, 1, 1]
    # the first decision is latched: success at sample 0, t = 0 s
    assert f.decision.value == 0 and f.decision.index == 0 and f.decision.t_s == 0.0


def test_history_before_start_is_first_value():
    f = DecisionFilter(rule="paper", warmup_samples=0)
    zf, dzf, d = f.step(0.9)
    assert zf == pytest.approx(0.9 * 0.86875)
    assert dzf == 0.0
    assert d is None  # 0.781875 is below the failure band 0.8


def test_steep_slope_blocks_decision():
    f = DecisionFilter(rule="paper", warmup_samples=0)
    f.step(0.0)
    zf, dzf, d = f.step(2.0)       # Zf = 1.0 but the slope is 1.0 per sample
    assert zf == pytest.approx(1.0)
    assert dzf == pytest.approx(1.0)
    assert d is None


def test_warmup_and_latched_time():
    f = DecisionFilter(rule="paper")  # warm-up 70 samples at 10 Hz by default
    out = [f.step(1.2) for _ in range(100)]  # Zf = 1.0425, steady
    assert all(o[2] is None for o in out[:70])
    assert all(o[2] == 1 for o in out[70:])
    assert f.decision.index == 70
    assert f.decision.t_s == pytest.approx(7.0)
    assert f.decision.failure


def test_first_decision_latched_and_timestamps_used():
    f = DecisionFilter(DecisionConfig(rule="paper", warmup_samples=2))
    seq = [1.1] * 5 + [0.0] * 20
    for i, v in enumerate(seq):
        f.step(v, t_s=100 + 0.1 * i)
    assert f.decision.value == 1 and f.decision.index == 2
    assert f.decision.t_s == pytest.approx(100.2)
    f.reset()
    assert f.decision is None and f.index == -1


def test_nan_is_skipped_but_counts_as_a_sample():
    f = DecisionFilter(rule="paper", warmup_samples=0)
    a = f.step(float("nan"))
    assert np.isnan(a[0]) and np.isnan(a[1]) and a[2] is None
    zf, dzf, d = f.step(1.0)  # first finite Z fills the history
    assert zf == pytest.approx(0.86875) and dzf == 0.0 and d == 1
    assert f.decision.index == 1


def test_filter_series_matches_stepping():
    rng = np.random.default_rng(3)
    z = np.clip(np.cumsum(rng.normal(0, 0.1, 200)), -0.5, 1.5)
    zf, dzf, zd, first = filter_series(z, DecisionConfig(rule="paper", warmup_samples=10))
    f = DecisionFilter(rule="paper", warmup_samples=10)
    for i, v in enumerate(z):
        a, b, d = f.step(v)
        assert a == zf[i] and b == dzf[i]
        assert (d is None and np.isnan(zd[i])) or d == zd[i]
    assert first == f.decision
    # direct FIR check with Z(-k) = Z(0)
    pad = np.concatenate([np.full(5, z[0]), z])
    direct = np.array([sum(PAPER_TAPS[j] * pad[5 + i - j] for j in range(6))
                       for i in range(len(z))])
    assert np.allclose(zf, direct, atol=1e-12)


# --------------------------------------------------------------------------- the lab's rule


def test_threshold_rule_is_the_default_and_the_lab_taps_sum_to_one():
    assert DecisionConfig().rule == "threshold" == DEFAULT_RULE
    assert DecisionFilter().config.rule == "threshold"
    assert LAB_TAPS == (0.5, 0.25, 0.125, 0.0625, 0.03125, 0.03125)
    assert sum(LAB_TAPS) == pytest.approx(1.0)


def test_lab_rule_step_response_by_hand():
    # Z: three zeros then ones. dZ = 0 0 0 1 0 0 ...; its filtered value is the taps in turn,
    # and Zf (unit gain) climbs to 1.
    f = DecisionFilter(rule="lab", warmup_samples=0)
    got = [f.step(v) for v in [0, 0, 0] + [1] * 8]
    zf = [g[0] for g in got]
    slope = [g[1] for g in got]
    dec = [g[2] for g in got]
    assert zf == pytest.approx([0, 0, 0, 0.5, 0.75, 0.875, 0.9375, 0.96875, 1, 1, 1], abs=1e-12)
    assert slope == pytest.approx([0, 0, 0, 0.5, 0.25, 0.125, 0.0625, 0.03125, 0.03125, 0, 0],
                                  abs=1e-12)
    # success while Z = 0 and steady; nothing while the filtered slope is 0.5 or 0.25; failure
    # from the third sample at Z = 1 (slope 0.125), three samples before the printed rule's.
    assert dec == [0, 0, 0, None, None, 1, 1, 1, 1, 1, 1]


def test_lab_rule_decides_a_steady_082_as_failure_where_the_paper_rule_cannot():
    # A network 0.82 sure: inside the band under the lab's rule (the bands test Z); Zf = 0.712
    # under the printed taps, never a failure.
    lab = DecisionFilter(rule="lab", warmup_samples=0)
    paper = DecisionFilter(rule="paper", warmup_samples=0)
    for _ in range(20):
        _, _, d_lab = lab.step(0.82)
        zf, _, d_paper = paper.step(0.82)
    assert d_lab == 1 and lab.decision.index == 0
    assert d_paper is None and zf == pytest.approx(0.82 * 0.86875)


def test_lab_rule_warmup_nan_and_slope_block():
    f = DecisionFilter(rule="lab", warmup_samples=3)
    assert f.step(float("nan"))[2] is None
    out = [f.step(v) for v in (0.0, 1.0, 1.0, 1.0, 1.0)]
    # index 1: Z 0 (first finite, dZ 0); index 2: jump, slope 0.5; index 3: slope 0.25 (blocked,
    # and index 3 is the first after the warm-up); index 4: slope 0.125, failure.
    assert [o[2] for o in out] == [None, None, None, 1, 1]
    assert f.decision.index == 4 and f.decision.t_s == pytest.approx(0.4)
    assert f.decision.dzf == pytest.approx(0.125)


def test_lab_filter_series_matches_stepping_and_direct_sum():
    rng = np.random.default_rng(4)
    z = np.clip(np.cumsum(rng.normal(0, 0.1, 200)), -0.5, 1.5)
    lvl, slope, zd, first = filter_series(z, DecisionConfig(rule="lab", warmup_samples=10))
    pad_z = np.concatenate([np.full(5, z[0]), z])
    assert np.allclose(lvl, [sum(LAB_TAPS[j] * pad_z[5 + i - j] for j in range(6))
                             for i in range(len(z))], atol=1e-12)
    # the lab's code filtered the derivative: the same as the derivative of the filtered Z
    dz = np.concatenate([[0.0], np.diff(z)])
    pad = np.concatenate([np.zeros(5), dz])
    direct = np.array([sum(LAB_TAPS[j] * pad[5 + i - j] for j in range(6)) for i in range(len(z))])
    assert np.allclose(slope, direct, atol=1e-12)
    f = DecisionFilter(rule="lab", warmup_samples=10)
    for i, v in enumerate(z):
        a, b, d = f.step(v)
        assert a == lvl[i] and b == slope[i]
        want = None
        if i >= 10 and abs(b) < 0.2:
            want = 1 if abs(v - 1) < 0.2 else 0 if abs(v) < 0.2 else None
        assert d == want and ((d is None and np.isnan(zd[i])) or d == zd[i])
    assert first == f.decision


def test_unknown_rule_is_refused():
    with pytest.raises(ValueError, match="decision rule 'matlab'"):
        DecisionFilter(rule="matlab")


# --------------------------------------------------------------------------- the threshold rule


def test_threshold_rule_decides_once_at_the_first_sample_after_the_warmup():
    # Z ramps through 0.5 during the warm-up and wobbles (steep slopes) after it: the band rules
    # would wait, the threshold rule decides at sample 3 from Z alone.
    z = [0.1, 0.4, 0.6, 0.55, 0.9, 0.2, 0.95]
    f = DecisionFilter(rule="threshold", warmup_samples=3)
    got = [f.step(v)[2] for v in z]
    assert got == [None, None, None, 1, 1, 0, 1]
    assert f.decision.value == 1 and f.decision.index == 3
    assert f.decision.t_s == pytest.approx(0.3)
    lab = DecisionFilter(rule="lab", warmup_samples=3)
    for v in z:
        lab.step(v)
    assert lab.decision is None  # never within 0.2 of a class while steady


def test_threshold_rule_boundary_nan_and_zf_as_the_lab_rule():
    # exactly 0.5 is not a failure; a NaN at the first allowed sample defers the decision; Zf
    # and dZf are the lab's (the replay stores them).
    f = DecisionFilter(rule="threshold", warmup_samples=1)
    assert f.step(0.5)[2] is None                      # warm-up
    assert f.step(float("nan"))[2] is None              # index 1: no Z yet
    zf, dzf, d = f.step(0.5)
    assert d == 0 and f.decision.index == 2
    g = DecisionFilter(rule="threshold", threshold=0.3, warmup_samples=0)
    assert g.step(0.31)[2] == 1
    rng = np.random.default_rng(7)
    z = rng.uniform(0, 1, 50)
    a = filter_series(z, DecisionConfig(rule="threshold", warmup_samples=20))
    b = filter_series(z, DecisionConfig(rule="lab", warmup_samples=20))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert np.array_equal(a[2][20:], (z[20:] > 0.5).astype(float))
    assert np.all(np.isnan(a[2][:20]))
    assert a[3].index == 20 and a[3].value == int(z[20] > 0.5)
