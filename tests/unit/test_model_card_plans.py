"""What a model card says of the plans its training trials replayed (``predict.card``), and the
warning a batch gets when its plan is not among them. Core: TOML files only, no torch."""

from __future__ import annotations

from teachtool.predict.card import trained_plans, untrained_plan_warning

A, B = "a" * 40, "b" * 40


def test_trained_plans_reads_every_session_entry_and_ignores_what_is_not_a_plan_list():
    card = {"training": {"sessions": [{"name": "x", "plans": [B[:12], A[:12]]},
                                      {"name": "y", "plans": [A[:12]]},
                                      {"name": "old card"},                 # no plans key
                                      {"name": "odd", "plans": "abc"},      # not a list
                                      "not a table"]}}
    assert trained_plans(card) == [A[:12], B[:12]]
    for shapeless in (None, {}, {"training": []}, {"training": {"sessions": {}}}):
        assert trained_plans(shapeless) == []


def test_a_batch_of_another_plan_is_warned_its_own_plan_and_cards_without_plans_are_not(tmp_path):
    model = tmp_path / "m.pt"
    card = tmp_path / "m.toml"
    assert untrained_plan_warning(model, A) is None                      # no card at all
    card.write_text('[[training.sessions]]\nname = "t"\nplans = ["%s"]\n' % B[:12])
    w = untrained_plan_warning(model, A)
    assert w and f"plan {B[:12]}" in w and f"replays plan {A[:12]}" in w and "m.pt" in w
    assert untrained_plan_warning(model, B) is None                      # its own plan
    card.write_text('[[training.sessions]]\nname = "t"\nplans = []\n')   # synthetic trials
    assert untrained_plan_warning(model, A) is None


def test_a_card_that_cannot_be_read_is_no_warning_and_no_error(tmp_path):
    model = tmp_path / "m.pt"
    card = tmp_path / "m.toml"
    card.write_text("[training\n")                                      # not TOML
    assert untrained_plan_warning(model, A) is None
    card.write_bytes(b"\xff\xfe[training]")                              # not UTF-8
    assert untrained_plan_warning(model, A) is None
    card.unlink()
    card.mkdir()                                                         # not a file
    assert untrained_plan_warning(model, A) is None
