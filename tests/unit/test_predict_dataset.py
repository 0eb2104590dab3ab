"""Predictor inputs: NaN rule, causal baseline, normalisation, held-out split, augmentation,
trial adapters and settings. numpy only (no torch needed)."""

from types import SimpleNamespace

import numpy as np
import pytest

from teachtool.errors import UserError
from teachtool.predict.config import ModelConfig, TrainConfig
from teachtool.predict.dataset import (Augmenter, LabelledSequence, Normaliser, as_sequences,
                                       causal_baseline, check_rate, clean_skin, split_held_out)
from teachtool.predict.synthetic import synthetic_dataset


def test_clean_skin_drops_leading_nan_and_holds_gaps():
    skin = np.arange(6 * 32, dtype=float).reshape(6, 32)
    skin[:2] = np.nan          # legacy rows before the stream started
    skin[3, 5] = np.nan        # a single missing reading
    skin[4, :] = np.nan        # a whole row missing later
    x, first = clean_skin(skin, range(32))
    assert first == 2 and x.shape == (4, 32)
    assert np.isfinite(x).all()
    assert x[1, 5] == skin[2, 5]          # held from the previous row
    assert np.array_equal(x[2], np.where(np.isnan(skin[3]), skin[2], skin[3]))
    assert np.array_equal(x[3], skin[5])
    x, first = clean_skin(np.full((3, 32), np.nan), range(32))
    assert x.shape == (0, 32) and first == 3


def test_causal_baseline_is_running_mean_then_fixed():
    x = np.arange(30, dtype=float)[:, None] * np.ones((1, 2))
    b = causal_baseline(x, 20)
    assert b[0, 0] == 0.0
    assert b[4, 0] == pytest.approx(np.mean(np.arange(5)))
    assert np.all(b[19:, 0] == pytest.approx(np.mean(np.arange(20))))
    # shorter than the baseline window: running mean all the way
    b = causal_baseline(x[:5], 20)
    assert b[-1, 0] == pytest.approx(2.0)


def test_normaliser_removes_temperature_offset_and_floors_scale():
    seqs = synthetic_dataset(10, seed=2)
    norm = Normaliser.fit(seqs, range(32), min_scale_counts=5.0)
    assert norm.scale_counts.shape == (32,)
    assert (norm.scale_counts >= 5.0).all()
    s = seqs[0]
    warm = s.skin + 350.0   # same trial on a warmer day: a constant offset on every channel
    assert np.allclose(norm.transform(s.skin), norm.transform(warm), atol=1e-5)
    # a channel that never moves (a dead receptor: resting noise only) gets the floor
    rng = np.random.default_rng(0)
    for q in seqs:
        q.skin[:, 31] = 6400.0 + rng.normal(0, 1.0, q.skin.shape[0])
    assert Normaliser.fit(seqs, range(32), min_scale_counts=5.0).scale_counts[31] == 5.0
    # contact channels have a scale of tens of counts
    assert norm.scale_counts[10:20].min() > 10
    z = norm.transform(s.skin)
    assert z.dtype == np.float32 and np.abs(z).max() <= norm.input_clip
    d = Normaliser.from_dict(norm.to_dict())
    assert np.array_equal(d.scale_counts, norm.scale_counts) and d.channels == norm.channels


def test_normaliser_channel_subset():
    seqs = synthetic_dataset(4, seed=2)
    norm = Normaliser.fit(seqs, (10, 11, 0))
    assert norm.transform(seqs[0].skin).shape == (seqs[0].skin.shape[0], 3)


def test_split_is_stratified_seeded_and_disjoint():
    labels = ["S1"] * 300 + ["F1"] * 250 + ["F2"] * 90 + ["F3"] * 10
    tr, te = split_held_out(labels, 40, seed=1)
    assert len(te) == 40 and len(tr) == 610
    assert not set(tr) & set(te)
    got = {c: sum(labels[i] == c for i in te) for c in ("S1", "F1", "F2", "F3")}
    assert got == {"S1": 18, "F1": 15, "F2": 6, "F3": 1}  # 40 * share, largest remainder
    tr2, te2 = split_held_out(labels, 40, seed=1)
    assert np.array_equal(te, te2)
    _, te3 = split_held_out(labels, 40, seed=2)
    assert not np.array_equal(te, te3)
    # a fraction, and the default of about 6 %
    _, te4 = split_held_out(labels, 40 / 650, seed=0)
    assert len(te4) == 40
    _, te5 = split_held_out(labels, 0, seed=0)
    assert len(te5) == 0


def test_split_keeps_a_lonely_label_in_training():
    labels = ["S1"] * 10 + ["F1"] * 10 + ["F4"]
    tr, te = split_held_out(labels, 0.5, seed=0)
    assert 20 in tr


def _aug(inputs, seed=0, **kw):
    n = len(inputs)
    return Augmenter(inputs, np.ones(n, np.float32), np.zeros(n, np.int64), rate_hz=10.0,
                     clip_min=50, clip_max=150, **kw)


def test_augmenter_clip_points_and_copies():
    rng = np.random.default_rng(0)
    inputs = [np.zeros((150, 4), np.float32), np.zeros((120, 4), np.float32),
              np.zeros((30, 4), np.float32)]
    aug = _aug(inputs, augment_factor=80, clips_per_draw=10)
    assert aug.draws == 8 and aug.n_copies() == 24
    seen = 0
    for b in aug.batches(5, rng):
        assert b.x.shape[0] == b.clip_idx.shape[0] == len(b.target)
        assert b.clip_idx.shape[1] == 10
        for row, idx in zip(b.x, b.clip_idx):
            assert idx.min() >= 0 and idx.max() < row.shape[0]
        seen += len(b.target)
    assert seen == 24
    # clip lengths uniform on [50, min(150, trial length)]; a trial shorter than 5 s is read
    # at its last sample
    by_len = {150: [], 120: [], 30: []}
    for b in _aug(inputs, augment_factor=800, clips_per_draw=10).batches(16,
                                                                       np.random.default_rng(1)):
        # 80 copies per length and batches of 16: bucketing by length puts one length per batch
        by_len[b.x.shape[1]].extend((b.clip_idx + 1).ravel().tolist())
    long = np.array(by_len[150])
    assert long.min() == 50 and long.max() == 150
    assert long.mean() == pytest.approx(100, abs=3)
    mid = np.array(by_len[120])
    assert mid.min() >= 50 and mid.max() == 120
    assert set(by_len[30]) == {30}


def test_augmenter_noise_decays_with_time_and_is_seeded():
    inputs = [np.zeros((150, 32), np.float32)] * 40
    aug = _aug(inputs, noise_std=0.5, noise_tau_s=3.0, augment_factor=10, clips_per_draw=10)
    b = next(aug.batches(40, np.random.default_rng(5)))
    early = b.x[:, :10].std()
    late = b.x[:, 140:].std()
    assert early == pytest.approx(0.5 * np.exp(-0.45 / 3.0), rel=0.1)
    assert late < 0.05 * early
    b2 = next(aug.batches(40, np.random.default_rng(5)))
    assert np.array_equal(b.x, b2.x) and np.array_equal(b.clip_idx, b2.clip_idx)


def test_as_sequences_skips_unlabelled_and_unfinished():
    rec = SimpleNamespace(skin=np.zeros((5, 32)), t_s=np.arange(5) * 0.1)
    trials = [
        SimpleNamespace(index=0, meta={"label": "S1", "status": "done"}, recording=rec, path="a/0"),
        SimpleNamespace(index=1, meta={"status": "done"}, recording=rec, path="a/1"),
        SimpleNamespace(index=2, meta={"label": "F1", "status": "aborted"}, recording=rec,
                        path="a/2"),
        LabelledSequence(np.zeros((5, 32)), np.arange(5) * 0.1, "F2", "mem"),
    ]
    seqs, skipped = as_sequences(trials)
    assert [s.label for s in seqs] == ["S1", "F2"]
    assert skipped == ["a/1", "a/2"]
    assert not seqs[0].failure and seqs[1].failure
    bad = SimpleNamespace(index=3, meta={"label": "S1"}, path="a/3",
                          recording=SimpleNamespace(skin=np.zeros((5, 16)), t_s=np.zeros(5)))
    with pytest.raises(UserError, match="a/3"):
        as_sequences([bad])


def test_check_rate_refuses_other_rates():
    s = LabelledSequence(np.zeros((10, 32)), np.arange(10) * 0.2, "S1", "slow")
    with pytest.raises(UserError, match="5.00 Hz"):
        check_rate([s], 10.0)
    check_rate([LabelledSequence(np.zeros((10, 32)), np.arange(10) * 0.101, "S1")], 10.0)


def test_config_roundtrip_and_validation():
    cfg = TrainConfig(epochs=3, model=ModelConfig(channels=(1, 2, 3), mode_head=True))
    back = TrainConfig.from_dict(cfg.to_dict())
    assert back == cfg
    assert ModelConfig().n_inputs == 32 and ModelConfig().hidden1 == 60
    with pytest.raises(ValueError, match="multiple"):
        TrainConfig(augment_factor=80, clips_per_draw=7).validate()
    with pytest.raises(ValueError, match="channels"):
        TrainConfig(model=ModelConfig(channels=(40,))).validate()
    TrainConfig().validate()
