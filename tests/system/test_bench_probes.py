"""benchmarks/prefix_probe.py's networks learn what is in the prefix and nothing that is not:
a channel that rises before the cut-off for the successes only is found; labels unrelated to
the skin stay near chance. Small synthetic data, fixed seeds (torch on CPU, a few seconds)."""

import numpy as np
import pytest
from fakes import load_bench

pytest.importorskip("torch")


_load = load_bench


def _skins(rng, ok, rise_at, n=24, channels=8):
    skins = []
    for success in ok:
        s = 6500.0 + rng.normal(0.0, 4.0, (n, channels))
        if success:
            s[rise_at:, 7] += 60.0
        skins.append(s)
    return skins


@pytest.mark.parametrize("kind", ["cnn", "gru"])
def test_prefix_probe_finds_a_signal_before_the_cut_off_and_none_after_it(kind):
    pp = _load("prefix_probe")
    rng = np.random.default_rng(0)
    ok = rng.random(120) < 0.4
    folds = np.random.default_rng(0).permutation(len(ok)) % 5
    early = pp.prefixes(_skins(rng, ok, rise_at=15), 20)
    assert pp.cv_network(early, ok.astype(float), kind, folds, epochs=8, seed=0) > 0.95
    # the same rise after the prefix ends: the probe cannot see it
    late = pp.prefixes(_skins(rng, ok, rise_at=22), 20)
    acc = pp.cv_network(late, ok.astype(float), kind, folds, epochs=8, seed=0)
    assert acc < 0.75  # the base rate here is ~0.6; 120 trials give chance a few points


def test_prefix_probe_lstm_is_the_shipped_predictor_trained_on_clips_of_exactly_t():
    pp = _load("prefix_probe")
    rng = np.random.default_rng(1)
    ok = rng.random(100) < 0.4
    folds = np.random.default_rng(0).permutation(len(ok)) % 5
    labels = ["S1" if s else "F1" for s in ok]
    # 32 channels, as the predictor reads them; the rise on channel 7 starts at 1.5 s
    early = [np.asarray(s) for s in _skins(rng, ok, rise_at=15, n=30, channels=32)]
    assert pp.cv_predictor(early, labels, ok, 2.0, folds, seed=0) > 0.8  # 0.86 measured
    late = [np.asarray(s) for s in _skins(rng, ok, rise_at=25, n=30, channels=32)]
    assert pp.cv_predictor(late, labels, ok, 2.0, folds, seed=0) < 0.72  # base rate 0.63
