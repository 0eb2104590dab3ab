"""Training on synthetic labelled trials: it learns, it is seeded, it reports and can be
cancelled, and its card says what it was trained on."""

import threading

import numpy as np
import pytest
import torch

from teachtool.errors import UserError
from teachtool.predict.card import card_path, read_card, write_card
from teachtool.predict.config import TrainConfig
from teachtool.predict.evaluate import evaluate
from teachtool.predict.synthetic import synthetic_dataset
from teachtool.predict.train import TrainingCancelled, train_model


def _small(**kw):
    base = dict(epochs=3, augment_factor=20, clips_per_draw=10, batch_size=16, held_out=8)
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def trained():
    seqs = synthetic_dataset(100, seed=5, nan_fraction=0.1)
    reports = []
    pred, card = train_model(seqs, _small(epochs=4), seed=1, progress_cb=reports.append,
                             sources=["synthA"])
    return seqs, pred, card, reports


def test_learns_on_unseen_trials(trained):
    _, pred, _, _ = trained
    fresh = synthetic_dataset(60, seed=99)
    rep = evaluate(pred, fresh)
    assert rep["lengths_s"] == [float(s) for s in range(5, 16)]
    assert rep["n_trials"] == 60
    # after the outcome-defining events (by ~11 s) it is clearly better than guessing
    assert rep["accuracy"][-1] >= 0.85
    assert rep["accuracy"][-1] > rep["accuracy"][0] - 0.05  # longer data does not hurt
    assert set(rep["by_label"]) <= {"S1", "F1", "F2", "F4"}
    m = rep["by_label"]
    assert m["F1"]["mean_z"][-1] > 0.6 and m["S1"]["mean_z"][-1] < 0.4


def test_progress_and_card(trained, tmp_path):
    seqs, pred, card, reports = trained
    assert [r.epoch for r in reports] == [1, 2, 3, 4]
    assert all(r.epochs == 4 and r.held_out_loss is not None for r in reports)
    assert reports[-1].train_loss < reports[0].train_loss
    tr = card["training"]
    assert tr["n_train"] == 92 and tr["n_held_out"] == 8
    assert sum(tr["train_labels"].values()) + sum(tr["held_out_labels"].values()) == 100
    assert tr["sources"] == ["synthA"] and tr["seed"] == 1 and tr["epochs"] == 4
    assert len(tr["loss_curve"]) == 4
    assert card["inputs"]["rate_hz"] == 10.0 and card["inputs"]["channels"] == list(range(32))
    assert len(card["normalisation"]["scale_counts"]) == 32
    assert card["architecture"]["hidden1"] == 60 and card["architecture"]["hidden2"] == 15
    assert card["held_out"]["lengths_s"][0] == 5.0 and len(card["held_out"]["accuracy"]) == 11
    f = write_card(card, card_path(tmp_path / "m.pt"))
    back = read_card(tmp_path / "m.pt")
    assert f.name == "m.toml"
    assert back["training"]["train_labels"] == tr["train_labels"]
    assert back["held_out"]["accuracy"] == pytest.approx(card["held_out"]["accuracy"])


def test_same_seed_same_model_and_global_rng_untouched():
    seqs = synthetic_dataset(24, seed=7)
    cfg = _small(epochs=1, augment_factor=10, held_out=4)
    state = torch.get_rng_state()
    a, _ = train_model(seqs, cfg, seed=3)
    assert torch.equal(state, torch.get_rng_state())
    b, _ = train_model(seqs, cfg, seed=3)
    c, _ = train_model(seqs, cfg, seed=4)
    sa, sb, sc = (m.net.state_dict() for m in (a, b, c))
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)


def test_cancel_stops_training():
    seqs = synthetic_dataset(24, seed=7)
    ev = threading.Event()
    ev.set()
    with pytest.raises(TrainingCancelled):
        train_model(seqs, _small(epochs=5, held_out=4), seed=0, cancel_event=ev)


def test_cancel_from_progress_callback():
    seqs = synthetic_dataset(24, seed=7)
    ev = threading.Event()
    seen = []

    def cb(rep):
        seen.append(rep.epoch)
        ev.set()

    with pytest.raises(TrainingCancelled, match="epoch 2"):
        train_model(seqs, _small(epochs=5, held_out=4), seed=0, progress_cb=cb, cancel_event=ev)
    assert seen == [1]


def test_mode_head_trains_and_reports():
    seqs = synthetic_dataset(40, seed=8)
    cfg = _small(epochs=1, held_out=6)
    cfg.model.mode_head = True
    pred, card = train_model(seqs, cfg, seed=0)
    assert pred.codes == sorted(card["training"]["train_labels"])
    assert pred.net.mode.out_features == len(pred.codes)
    assert card["architecture"]["mode_head"] is True
    assert "mode_accuracy" in card["held_out"]


def test_refuses_one_class_and_bad_settings():
    seqs = [s for s in synthetic_dataset(30, seed=1) if s.label == "S1"]
    with pytest.raises(UserError, match="successes and failures"):
        train_model(seqs, _small(epochs=1), seed=0)
    with pytest.raises(UserError, match="training settings"):
        train_model(synthetic_dataset(10, seed=1), TrainConfig(augment_factor=15), seed=0)


def test_no_held_out():
    seqs = synthetic_dataset(20, seed=2)
    pred, card = train_model(seqs, _small(epochs=1, held_out=0), seed=0)
    assert card["training"]["n_held_out"] == 0 and "held_out" not in card
    assert np.isfinite(pred.predict(seqs[0].skin))
