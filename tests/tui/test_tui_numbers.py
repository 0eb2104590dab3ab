"""The UI's number fields take the same documented ranges as the CLI's options
(``teachtool.ranges``): NaN, infinities, negative counts and values beyond the maximum become
one notification naming the field and the range, and the settings stay as they were (issue 12,
section 3)."""

from __future__ import annotations

import asyncio
import datetime as dt

import pytest

from teachtool.tui.app import make_app
from teachtool.tui.replay_runner import ReplaySetup
from teachtool.tui.settings import UiSettings

from fakes import make_session, replay_factory

FIXED_NOW = dt.datetime(2026, 12, 13, 9, 30, tzinfo=dt.timezone.utc)


def build_app(tmp_path):
    make_session(tmp_path / "sessions")
    st = UiSettings(sessions_dir=tmp_path / "sessions", now=lambda: FIXED_NOW, hangup_exit=False,
                    realtime=False, session="s1")
    return make_app(st, replay_rig_factory=replay_factory(), models_dir=tmp_path / "models")


async def fill(pilot, app, values: dict) -> None:
    await pilot.press("e")
    await pilot.pause()
    for key, val in values.items():
        app.screen.query_one(f"#f-{key}").value = val
    await pilot.press("ctrl+s")
    await pilot.pause()


async def to_replay(pilot, app):
    """The Replay screen (key 4), once it is up."""
    await pilot.press("4")
    await pilot.pause()
    assert app.screen.MODE == "replay"
    return app.screen


def notes(app) -> str:
    return " | ".join(str(n.message) for n in app._notifications)


REPLAY_CASES = [
    ({"radius": "nan"}, "perturbation radius: must be a finite number in [0, 100] mm (got nan)"),
    ({"radius": "-1"}, "perturbation radius: must be a finite number in [0, 100] mm (got -1)"),
    ({"radius": "inf"}, "(got inf)"),
    ({"trials": "0"}, "number of trials: must be a whole number in [1, 10000] (got 0)"),
    ({"trials": "1e9"}, "number of trials: must be a whole number in [1, 10000]"),
    ({"seed": "-3"}, "batch seed: must be a whole number in [0, 4294967295] (got -3)"),
    ({"seed": "1.5"}, "batch seed: must be a whole number"),
    ({"warmup": "-5"}, "warm-up samples: must be a whole number in [0, 10000] samples (got -5)"),
    ({"rule": "matlab"}, "decision rule: expected one of lab, paper, threshold (got 'matlab')"),
    ({"blind": "61"}, "blind control's time: must be a finite number in [0, 60] s (got 61)"),
    ({"blind": "soon"}, "blind control's time: must be a finite number in [0, 60] s (got 'soon')"),
    ({"rstep": "30,0"}, "recovery shift per step: expected DX,DY[,DZ] (e.g. 2.5,0): item 1 must "
                        "be a finite number in [-20, 20] mm (got 30)"),
    ({"rstep": "1"}, "recovery shift per step: expected DX,DY[,DZ], 2 or 3 comma-separated"),
    ({"rsteps": "0"}, "recovery ramp-in steps: must be a whole number in [1, 50] samples (got 0)"),
    ({"rout": "nan"}, "recovery ramp-out: must be a finite number in [0, 10] s (got nan)"),
    ({"rlate": "-1"}, "latest failure decision that still recovers: must be a finite number in "
                      "[0, 60] s (got -1)"),
    # each step in range, the whole shift beyond the safety limits' 20 mm
    ({"rstep": "10,0", "rsteps": "4"},
     "recovery shift 40.0 mm exceeds the bound 20.0 mm (step 10,0,0 mm × 4)"),
    ({"rstep": "15,15"}, "recovery shift 21.2 mm exceeds the bound 20.0 mm (step 15,15,0 mm × 1)"),
]


@pytest.mark.parametrize("values,message", REPLAY_CASES)
def test_replay_settings_refuse_out_of_range_numbers(tmp_path, values, message):
    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await to_replay(pilot, app)
            await fill(pilot, app, {"radius": "3", "trials": "7", "seed": "4", "warmup": "30"})
            good = scr.setup
            assert (good.perturb_mm, good.n_trials, good.seed) == (3.0, 7, 4)
            app.clear_notifications()
            await fill(pilot, app, values)
            assert message in notes(app)
            assert scr.setup is good  # unchanged

    asyncio.run(run())


TRAIN_CASES = [
    ({"epochs": "0"}, "epochs: must be a whole number in [1, 1000] (got 0)"),
    ({"held_out": "nan"}, "held out: must be a finite number in [0, 100000] (got nan)"),
    ({"augment": "-10"}, "augmented copies: must be a whole number in [1, 10000] (got -10)"),
    ({"seed": "inf"}, "seed: must be a whole number in [0, 4294967295] (got inf)"),
    ({"threads": "1000"}, "torch threads: must be a whole number in [0, 256] (got 1000)"),
]


@pytest.mark.parametrize("values,message", TRAIN_CASES)
def test_training_settings_refuse_out_of_range_numbers(tmp_path, values, message):
    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("6")
            await pilot.pause()
            scr = app.screen
            assert scr.MODE == "train"
            before = scr.setup
            app.clear_notifications()
            await fill(pilot, app, values)
            assert message in notes(app)
            assert scr.setup is before

    asyncio.run(run())


@pytest.mark.parametrize("field,value,message", [
    ("n_trials", 0, "number of trials: must be a whole number in [1, 10000] (got 0)"),
    ("perturb_mm", float("nan"), "perturbation radius: must be a finite number in [0, 100] mm"),
    ("seed", -1, "batch seed: must be a whole number"),
    ("warmup_samples", -2, "warm-up samples: must be a whole number"),
    ("blind_at_s", float("inf"), "blind control's time: must be a finite number in [0, 60] s"),
])
def test_replay_setup_validate_uses_the_same_ranges(field, value, message):
    """Every front end builds a ReplaySetup: its validate() applies the ranges too."""
    from teachtool.errors import UserError

    st = ReplaySetup(**{field: value})
    with pytest.raises(UserError) as e:
        st.validate()
    assert message in str(e.value)


@pytest.mark.parametrize("key,values,message", [
    ("p", {"k": "-3"}, "segments k: must be a whole number in [1, 1000] (got -3)"),
    ("p", {"k": "nan"}, "segments k: must be a whole number in [1, 1000] (got nan)"),
    ("v", {"dx": "nan"}, "moved by x: must be a finite number in [-100, 100] mm (got nan)"),
    ("v", {"dy": "1e9"}, "moved by y: must be a finite number in [-100, 100] mm (got 1e9)"),
    ("v", {"object": "sphere:0.001"}, "diameter: must be a finite number in [10, 150] mm"),
])
def test_author_fields_refuse_out_of_range_numbers(tmp_path, key, values, message):
    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("3")
            await pilot.pause()
            scr = app.screen
            assert scr.MODE == "author"
            before = [kp.index for kp in scr.model.keypoints]
            app.clear_notifications()
            await pilot.press(key)
            await pilot.pause()
            for k, val in values.items():
                app.screen.query_one(f"#f-{k}").value = val
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert message in notes(app)
            assert [kp.index for kp in scr.model.keypoints] == before

    asyncio.run(run())


def test_replay_settings_take_the_decision_rule_and_the_batch_records_it(tmp_path):
    """The rule picked in the Replay settings reaches the trials and the batch record, and the
    setup line names it when it is not the default."""
    import tomllib

    from teachtool.session import Session
    from teachtool.tui.replay_runner import ReplayRunner

    from fakes import scripted_hooks

    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await to_replay(pilot, app)
            await fill(pilot, app, {"rule": "paper"})
            assert scr.setup.decision_rule == "paper"
            scr.setup.model_path = "scripted"
            scr._refresh_setup()
            await pilot.pause()
            assert "decision rule paper" in str(scr.query_one("#replay-setup").render())

    asyncio.run(run())
    sess = make_session(tmp_path / "other")
    r = ReplayRunner(sess, ReplaySetup(n_trials=2, mode="alternate", model_path="scripted",
                                       warmup_samples=30, decision_rule="paper"),
                     replay_factory(), hook_factory=scripted_hooks())
    assert r.run()["done"] == 2
    sess = Session.open(sess.path)
    assert {sess.load_trial_meta(i)["decision_rule"] for i in sess.trial_indices()} == {"paper"}
    rec = tomllib.loads((sess.path / "batches" / "0.toml").read_text())
    assert rec["options"]["decision_rule"] == "paper"


def test_replay_settings_take_the_blind_time_and_the_batch_records_it(tmp_path):
    """The blind control's time typed in the Replay settings reaches the trials and the batch
    record (what --resume reruns), and the setup line shows it in the modes with blind
    controls; a blank field is the default 7 s."""
    import tomllib

    from teachtool.session import Session
    from teachtool.tui.replay_runner import ReplayRunner

    from fakes import scripted_hooks

    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await to_replay(pilot, app)
            assert scr.setup.blind_at_s == 7.0
            await fill(pilot, app, {"blind": "2.5"})
            assert scr.setup.blind_at_s == 2.5
            line = lambda: str(scr.query_one("#replay-setup").render())  # noqa: E731
            assert "blind at" not in line()  # open loop: no blind controls
            scr.setup.model_path, scr.setup.mode = "scripted", "blind"
            scr._refresh_setup()
            await pilot.pause()
            assert "blind at 2.5 s" in line()
            await fill(pilot, app, {"blind": ""})
            assert scr.setup.blind_at_s == 7.0

    asyncio.run(run())
    sess = make_session(tmp_path / "other")
    r = ReplayRunner(sess, ReplaySetup(n_trials=2, mode="blind", model_path="scripted",
                                       blind_at_s=1.5),
                     replay_factory(), hook_factory=scripted_hooks())
    assert r.run()["done"] == 2
    sess = Session.open(sess.path)
    rec = tomllib.loads((sess.path / "batches" / "0.toml").read_text())
    assert rec["options"]["blind_at"] == 1.5
    # (the trials' own blind recovery at that time: test_tui_experiment's blind-mode test)


def test_a_ui_batch_records_the_whole_shape_of_its_recovery_shift(tmp_path):
    """The Replay screen's batch record keeps the recovery's step, steps and ramp-out, so that
    `teachtool trials --resume` reshapes the shift as the UI did."""
    from teachtool.commands.trials import recovery_from_args
    from teachtool.recovery import RecoveryConfig
    from teachtool.tui.replay_runner import ReplayRunner
    import argparse

    cfg = RecoveryConfig(step_m=(0.003, 0.0005, 0.0), steps=3, ramp_out_s=1.5)
    r = ReplayRunner(make_session(tmp_path / "s"),
                     ReplaySetup(n_trials=2, mode="recover", model_path="scripted",
                                 recovery=cfg), replay_factory())
    opts = r.batch_options()
    assert opts["recover_ramp_out_s"] == 1.5 and opts["recover_steps"] == 3
    back = recovery_from_args(argparse.Namespace(**opts))
    assert back.steps == 3 and back.ramp_out_s == 1.5
    assert back.step_m == pytest.approx(cfg.step_m)


def test_replay_settings_take_the_recovery_shift_and_the_batch_records_it(tmp_path):
    """The recovery's step, ramp-in steps and ramp-out typed in the Replay settings become the
    setup's RecoveryConfig (the setup line shows it outside open loop), reach the batch record
    that --resume reruns, and blank fields go back to the defaults. On 80x24 the form is longer
    than the screen: tab still brings its last field into view."""
    import argparse

    from teachtool.commands.trials import recovery_from_args
    from teachtool.tui.replay_runner import ReplayRunner

    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(80, 24)) as pilot:
            scr = await to_replay(pilot, app)
            assert scr.setup.recovery is None
            await fill(pilot, app, {"rstep": "3,0.5,-1", "rsteps": "3", "rout": "1.5"})
            cfg = scr.setup.recovery
            assert cfg.step_m == pytest.approx((0.003, 0.0005, -0.001))
            assert (cfg.steps, cfg.ramp_out_s) == (3, 1.5)
            line = lambda: str(scr.query_one("#replay-setup").render())  # noqa: E731
            assert "recovery" not in line()  # open loop: no recovery
            scr.setup.model_path, scr.setup.mode = "scripted", "recover"
            scr._refresh_setup()
            await pilot.pause()
            assert "recovery 9.6 mm (3 × 3,0.5,-1 mm, out 1.5 s)" in line()
            # The form shows what is set; only the ramp-out changed: the rest stays.
            await pilot.press("e")
            await pilot.pause()
            form = app.screen
            assert form.query_one("#f-rstep").value == "3,0.5,-1"
            for _ in range(9):
                await pilot.press("tab")
            await pilot.pause()
            assert app.focused.id == "f-rout"
            assert 0 <= app.focused.region.y < 24  # scrolled into view
            app.focused.value = "0.2"
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert scr.setup.recovery.ramp_out_s == 0.2 and scr.setup.recovery.steps == 3
            await fill(pilot, app, {"rstep": "", "rsteps": "", "rout": ""})
            assert scr.setup.recovery is None
            await fill(pilot, app, {"rlate": "7.5"})
            assert scr.setup.recovery.latest_decision_s == 7.5
            assert scr.setup.recovery.steps == 1  # the rest the defaults
            scr._refresh_setup()
            await pilot.pause()
            assert "recovery 10 mm (1 × 10,0,0 mm, out 0.4 s, decided by 7.5 s)" in line()

    asyncio.run(run())
    from teachtool.recovery import RecoveryConfig

    cfg = RecoveryConfig(step_m=(0.003, 0.0005, -0.001), steps=3, ramp_out_s=1.5)
    r = ReplayRunner(make_session(tmp_path / "other"),
                     ReplaySetup(n_trials=1, mode="recover", model_path="scripted", recovery=cfg),
                     replay_factory())
    back = recovery_from_args(argparse.Namespace(**r.batch_options()))
    assert back.step_m == pytest.approx(cfg.step_m) and back.steps == 3
    assert back.latest_decision_s == 9.0
    cfg.latest_decision_s = 7.5
    back = recovery_from_args(argparse.Namespace(**r.batch_options()))
    assert back.latest_decision_s == 7.5


def test_a_form_longer_than_the_screen_opens_at_its_top_with_title_and_hint_in_view(tmp_path):
    """Replay settings on 80x24: its fields scroll between the title and the hint, which stay
    on the screen; it opens at the first field's label, with that field taking the keys."""
    from textual.containers import VerticalScroll

    async def run():
        app = build_app(tmp_path)
        async with app.run_test(size=(80, 24)) as pilot:
            await to_replay(pilot, app)
            await pilot.press("e")
            await pilot.pause()
            await pilot.pause()
            form = app.screen
            fields = form.query_one(".dialog-fields", VerticalScroll)
            assert fields.scroll_y == 0 and fields.max_scroll_y > 0  # longer than its room
            assert app.focused.id == "f-object"
            first_label = fields.children[0]
            for w in (form.query_one(".dialog-title"), first_label,
                      form.query_one(".dialog-hint")):
                assert 0 <= w.region.y and w.region.bottom <= 24 and w.region.height >= 1
            assert fields.region.contains_region(first_label.region)
            await pilot.press("x")
            assert app.focused.value.endswith("x")

    asyncio.run(run())
