"""Predictor network, weights-only files (refusing corrupt, foreign and tampered files) and
streaming inference equal to batch inference on every prefix."""

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from teachtool.errors import UserError
from teachtool.predict.config import ModelConfig
from teachtool.predict.dataset import Normaliser
from teachtool.predict.io import load_model, save_model
from teachtool.predict.model import FailureNet, Predictor
from teachtool.predict.stream import StreamingPredictor
from teachtool.predict.synthetic import synthetic_dataset

from fakes import REAL_DATA


def _predictor(seed=0, cfg=None, codes=()):
    cfg = cfg or ModelConfig()
    seqs = synthetic_dataset(6, seed=seed)
    norm = Normaliser.fit(seqs, cfg.channels, cfg.baseline_samples)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = FailureNet(cfg, n_codes=len(codes))
        # larger weights than the default init so the outputs move visibly with the input
        for p in net.parameters():
            p.data.mul_(3.0)
    return Predictor(net, norm, list(codes))


def test_forward_shapes_and_defaults():
    p = _predictor()
    assert p.net.lstm1.hidden_size == 60 and p.net.lstm2.hidden_size == 15
    assert p.net.drop.p == 0.2 and p.net.mode is None
    z, logits = p.net(torch.zeros(3, 7, 32))
    assert z.shape == (3, 7) and logits is None
    pm = _predictor(cfg=ModelConfig(mode_head=True), codes=("F1", "F2", "S1"))
    z, logits = pm.net(torch.zeros(2, 5, 32))
    assert logits.shape == (2, 5, 3)


def test_save_load_roundtrip(tmp_path):
    p = _predictor(cfg=ModelConfig(mode_head=True), codes=("F1", "S1"))
    p.info = {"seed": 4, "sources": ["a", "b"]}
    f = save_model(p, tmp_path / "m" / "x.pt")
    q = load_model(f, expect_channels=32)
    s = synthetic_dataset(1, seed=9)[0]
    assert np.array_equal(p.predict_sequence(s.skin), q.predict_sequence(s.skin))
    assert q.codes == ["F1", "S1"] and q.info["sources"] == ["a", "b"]
    assert q.config == p.config
    assert np.array_equal(q.norm.scale_counts, p.norm.scale_counts)
    assert [f.name for f in (tmp_path / "m").iterdir()] == ["x.pt"]  # no temp file left


def test_running_extrema_inputs_are_causal_and_saved(tmp_path):
    """The option feeds the first LSTM each channel, its max so far and its min so far: three
    inputs per channel, computed from samples 0..k only; a file keeps the option, and a file
    written before it existed (no key) reads as off."""
    p = _predictor(seed=3, cfg=ModelConfig(running_extrema=True))
    assert p.net.lstm1.input_size == 96 and p.config.n_inputs == 32
    x = torch.randn(2, 30, 32)
    z, _ = p.net(x)
    y = x.clone()
    y[:, 20:] += 5.0          # a later change cannot move an earlier output
    z2, _ = p.net(y)
    assert torch.equal(z[:, :20], z2[:, :20]) and not torch.allclose(z[:, 20:], z2[:, 20:])
    q = load_model(save_model(p, tmp_path / "e.pt"))
    assert q.config.running_extrema is True
    s = synthetic_dataset(1, seed=5)[0]
    assert np.array_equal(p.predict_sequence(s.skin), q.predict_sequence(s.skin))
    d = ModelConfig().to_dict()
    del d["running_extrema"]
    assert ModelConfig.from_dict(d).running_extrema is False
    with pytest.raises(UserError, match="running_extrema"):
        ModelConfig(running_extrema="yes").validate()


def test_missing_corrupt_and_truncated_files_are_refused(tmp_path):
    with pytest.raises(UserError, match="no such model file"):
        load_model(tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"this is not a model\x00\x01" * 10)
    with pytest.raises(UserError, match="junk.pt"):
        load_model(junk)
    good = save_model(_predictor(), tmp_path / "good.pt")
    cut = tmp_path / "cut.pt"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(UserError, match="cut.pt"):
        load_model(cut)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(UserError, match="not a teachtool failure-predictor"):
        load_model(other)


class _Evil:
    """Unpickling this would create a file: weights-only loading must refuse it."""

    marker: Path = Path("unused")

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_pickled_code_is_not_executed(tmp_path):
    marker = tmp_path / "pwned"
    _Evil.marker = marker
    evil = tmp_path / "evil.pt"
    payload = {"format": "teachtool-failure-predictor", "version": 1, "x": _Evil()}
    torch.save(payload, evil)
    assert not marker.exists()
    with pytest.raises(UserError, match="refused"):
        load_model(evil)
    assert not marker.exists()
    # the same with a plain pickle file
    plain = tmp_path / "plain.pt"
    plain.write_bytes(pickle.dumps(payload))
    with pytest.raises(UserError):
        load_model(plain)
    assert not marker.exists()


def test_wrong_channel_count_is_refused(tmp_path):
    cfg = ModelConfig(channels=tuple(range(16)), n_skin_channels=16)
    seqs = synthetic_dataset(3, seed=1)
    for s in seqs:
        s.skin = s.skin[:, :16]
    p = Predictor(FailureNet(cfg), Normaliser.fit(seqs, cfg.channels))
    f = save_model(p, tmp_path / "sixteen.pt")
    with pytest.raises(UserError, match="16-channel skin, this skin has 32"):
        load_model(f, expect_channels=32)
    with pytest.raises(UserError, match="16-channel"):
        StreamingPredictor(f, expect_channels=32)
    load_model(f, expect_channels=16)


def test_weights_not_matching_config_are_refused(tmp_path):
    p = _predictor()
    f = save_model(p, tmp_path / "m.pt")
    payload = torch.load(f, weights_only=True)
    payload["model_config"]["hidden1"] = 30   # says 30 units, weights have 60
    torch.save(payload, f)
    with pytest.raises(UserError, match="weights do not fit"):
        load_model(f)
    payload["model_config"]["hidden1"] = 60
    payload["normaliser"]["scale_counts"] = [1.0] * 31
    torch.save(payload, f)
    with pytest.raises(UserError, match="normalisation"):
        load_model(f)


def _stream_all(sp, skin):
    sp.reset()
    return np.array([sp.step(r) for r in skin])


@pytest.mark.parametrize("mode_head,extrema", [(False, False), (True, False), (False, True),
                                               (True, True)])
def test_streaming_equals_batch_on_every_prefix(mode_head, extrema):
    cfg = ModelConfig(mode_head=mode_head, running_extrema=extrema)
    p = _predictor(seed=2, cfg=cfg, codes=("F1", "S1") if mode_head else ())
    s = synthetic_dataset(1, seed=11)[0]
    skin = s.skin[:160].copy()
    skin[:4] = np.nan          # legacy rows before the stream started
    skin[40, 7] = np.nan       # one missing reading
    skin[90] = np.nan          # one missing row
    sp = StreamingPredictor(p)
    zs = _stream_all(sp, skin)
    assert np.isnan(zs[:4]).all() and np.isfinite(zs[4:]).all()
    zb = p.predict_sequence(skin)
    assert np.allclose(zs[4:], zb[4:], atol=1e-5, rtol=0)
    assert np.std(zb[4:]) > 1e-3  # the comparison is not between constants
    for n in range(5, len(skin) + 1):   # batch inference on each prefix separately
        assert abs(p.predict(skin[:n]) - zs[n - 1]) < 1e-5, n
    # the first 20 samples use the running-mean baseline in both
    assert abs(p.predict(skin[:10]) - zs[9]) < 1e-5
    if mode_head:
        probs = sp.mode_probs()
        _, pp = p.predict_inputs(p.norm.transform(skin))
        assert np.allclose([probs["F1"], probs["S1"]], pp[-1], atol=1e-5)
    # reset starts the trial afresh
    assert np.allclose(_stream_all(sp, skin)[4:], zs[4:], atol=0)


def test_streaming_from_file_and_bad_row(tmp_path):
    p = _predictor(seed=1)
    f = save_model(p, tmp_path / "m.pt")
    sp = StreamingPredictor(str(f))
    s = synthetic_dataset(1, seed=3)[0]
    assert np.allclose(_stream_all(sp, s.skin[:50]), p.predict_sequence(s.skin[:50]), atol=1e-5)
    with pytest.raises(ValueError, match="expected 32"):
        sp.step(np.zeros(31))
    # a sample without skin (None) holds the previous reading
    other = StreamingPredictor(p)
    rows = s.skin[:30]
    _stream_all(sp, rows)
    _stream_all(other, rows)
    assert sp.step(None) == other.step(rows[-1])
    sp.reset()
    assert np.isnan(sp.step(None)) and sp.n == 0


_REAL = REAL_DATA


@pytest.mark.skipif(not (_REAL / "test_1629809747_data.csv").exists(),
                    reason="real recordings (../shared/data/sensing_hand) not present")
def test_streaming_on_real_legacy_recording_with_missing_skin_rows():
    from teachtool.legacy import read_legacy_csv

    rec = read_legacy_csv(_REAL / "test_1629809747_data.csv").recording
    assert np.isnan(rec.skin[:7]).all()          # the file starts without skin
    p = _predictor(seed=5)
    zs = _stream_all(StreamingPredictor(p), rec.skin)
    zb = p.predict_sequence(rec.skin)
    assert np.isnan(zs[:7]).all() and np.isnan(zb[:7]).all()
    assert np.allclose(zs[7:], zb[7:], atol=1e-5)
    x = p.norm.transform(rec.skin)
    assert x.shape[0] == rec.skin.shape[0] - 7
    assert np.abs(x[:20]).max() < 5   # the baseline removes the ~7800-count resting level
