"""Batch records (``teachtool.batches``): ids claimed once, a bad record named, done trials and
repeated draws found from the trial files."""

from __future__ import annotations

import pytest

from teachtool import batches
from teachtool.errors import FileFormatError, UserError
from teachtool.experiment import batch_specs, trial_specs
from teachtool.session import Session


def test_ids_options_status_and_a_bad_record(tmp_path):
    s = Session.create(tmp_path, "s", {"rig": "twin"})
    with pytest.raises(UserError, match="no batch recorded to resume"):
        batches.latest_batch(s)
    assert batches.new_batch(s, {"n": 4, "seed": 3, "predict": None}) == 0
    assert batches.new_batch(s, {"n": 2, "seed": 5}) == 1
    bid, rec = batches.latest_batch(s)
    assert bid == 1 and rec["status"] == "running" and rec["options"] == {"n": 2, "seed": 5}
    batches.set_batch_status(s, 0, "interrupted")
    assert batches.load_batch(s, 0)["status"] == "interrupted"
    assert batches.load_batch(s, 0)["options"] == {"n": 4, "seed": 3}  # None left out
    for body, match in (('n = 2\nseed = "five"', r"options.seed must be an integer"),
                        ("n = 2", r"options.seed is missing"),
                        ("n = 2\nseed = 1\nperturb_mm = \"5\"",
                         r"options.perturb_mm must be a number"),
                        ("n = 2\nseed = 1\nsede = 1", r"unknown option 'sede'")):
        batches.batch_path(s, 1).write_text(f"id = 1\n[options]\n{body}\n")
        with pytest.raises(FileFormatError, match=r"1.toml: column 'options\.\w+': " + match):
            batches.latest_batch(s)


def test_done_numbers_and_repeated_draws(tmp_path):
    s = Session.create(tmp_path, "s", {"rig": "twin"})
    specs = trial_specs(4, 3, 0.005, "open-loop")
    for sp, status in zip(specs[:3], ("done", "aborted", "done")):
        w = s.new_trial({"batch": 0, "number_in_batch": sp.number, "seed": sp.seed})
        w.finish() if status == "done" else w.abort("test")
    assert batches.done_numbers(s, 0) == {0: 0, 2: 2}
    assert batches.done_numbers(s, 1) == {}
    again = trial_specs(4, 3, 0.005, "open-loop")
    assert batches.repeated_draws(s, again) == [(0, 0), (1, 1), (2, 2)]
    assert batches.repeated_draws(s, again, exclude_batch=0) == []
    assert batches.repeated_draws(s, trial_specs(4, 4, 0.005, "open-loop")) == []


def test_ranges():
    assert batches.ranges([5, 0, 1, 2, 7, 8]) == "0-2, 5, 7-8"
    assert batches.ranges([]) == ""


def test_modes_round_trip_and_first_number(tmp_path):
    from teachtool.experiment import MODES

    for mode in MODES:
        opts = batches.mode_options(mode, "m.pt")
        assert batches.mode_of(opts) == mode
        assert (opts["predict"] is None) == (mode == "open-loop")
    s = Session.create(tmp_path, "s", {"rig": "twin"})
    specs = batch_specs({"n": 2, "seed": 3, "perturb_mm": 4.0, "first_number": 5})
    want = trial_specs(2, 3, 0.004, "open-loop", first_number=5)
    assert [(sp.number, sp.seed) for sp in specs] == [(sp.number, sp.seed) for sp in want]
    batches.batch_path(s, 0).parent.mkdir()
    batches.batch_path(s, 0).write_text("id = 0\n[options]\nn = 2\nseed = 1\nfirst_number = -1\n")
    with pytest.raises(FileFormatError, match=r"options.first_number must be ≥ 0"):
        batches.load_batch(s, 0)


def test_recorded_marks_the_batch_by_the_trials_on_disk(tmp_path):
    s = Session.create(tmp_path, "s", {"rig": "twin"})
    opts = {"n": 2, "seed": 3, "first_number": 4}
    with batches.recorded(s, opts) as bid:
        s.new_trial({"batch": bid, "number_in_batch": 4}).finish()
    assert batches.load_batch(s, bid)["status"] == "interrupted"
    with pytest.raises(RuntimeError):
        with batches.recorded(s, opts, bid):
            s.new_trial({"batch": bid, "number_in_batch": 5}).finish()
            raise RuntimeError("after the last trial")
    assert batches.load_batch(s, bid)["status"] == "done"
    assert batches.remaining(s, bid, batch_specs(opts)) == ([], {4: 0, 5: 1})


def test_records_of_the_trials_batches_each_read_once_a_bad_one_none(tmp_path, monkeypatch):
    s = Session.create(tmp_path, "s", {"rig": "twin"})
    assert batches.new_batch(s, {"n": 2, "seed": 3}, plan_sha1="ab" * 20) == 0
    assert batches.new_batch(s, {"n": 1, "seed": 4}) == 1
    batches.batch_path(s, 1).write_text("id = 1\n[options]\nn = 1\n")  # seed missing

    class T:
        def __init__(self, meta):
            self.meta = meta

    trials = [T({"batch": 0}), T({"batch": 0}), T({"batch": 1}), T({"batch": 7}), T({}),
              T({"batch": True}), T({"batch": "0"})]
    assert [batches.trial_batch(t.meta) for t in trials] == [0, 0, 1, 7, None, None, None]
    reads = []
    load = batches.load_batch
    monkeypatch.setattr(batches, "load_batch", lambda ss, b: reads.append(b) or load(ss, b))
    recs = batches.records_of(s, trials)
    assert sorted(recs) == [0, 1, 7] and reads == [0, 1, 7]  # each batch read once
    assert recs[0]["plan_sha1"] == "ab" * 20
    assert recs[1] is None and recs[7] is None  # unreadable, missing
