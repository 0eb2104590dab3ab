"""Pilot tests of the part-2 screens (Replay, Label, Train, Results) in the real app, headless:
run trials with the model and recovery on, stop a batch, label by hand with undo, train a small
model for one epoch and save it, open the report.

The replay rig is the fast kinematic stand-in of ``fakes`` (seeded synthetic skin,
a judge that returns the scripted outcome), so these tests do not depend on the MuJoCo twin's
physics and stay fast."""

from __future__ import annotations

import asyncio
import datetime as dt
import math
import threading
import time

import numpy as np
import pytest

from teachtool.session import Session
from teachtool.tui.app import make_app
from teachtool.tui.replay_runner import (ReplayRunner, ReplaySetup, group_rates,
                                         stop_background_work)
from teachtool.tui.screen_replay import is_real_rig
from teachtool.tui.settings import UiSettings

from fakes import (OUTCOMES, make_session, replay_factory, scripted_hooks,
                   train_tiny_model)

FIXED_NOW = dt.datetime(2026, 12, 13, 9, 30, 0, tzinfo=dt.timezone.utc)

def settings(tmp_path, **kw) -> UiSettings:
    kw.setdefault("realtime", False)
    kw.setdefault("session", "s1")
    return UiSettings(sessions_dir=tmp_path / "sessions", now=lambda: FIXED_NOW,
                      hangup_exit=False, **kw)


async def wait_for(pilot, cond, timeout_s=30.0):
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while not cond():
        if loop.time() > end:
            notes = [n.message for n in pilot.app._notifications]
            raise AssertionError(f"condition not reached; notifications: {notes}")
        await pilot.pause(0.05)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    return train_tiny_model(tmp_path_factory.mktemp("models") / "tiny.pt")


def build_app(tmp_path, models=None, hooks=None, replay_rig=None, **kw):
    """The app on a fresh session, with the fakes injected through ``make_app``."""
    make_session(tmp_path / "sessions")
    return make_app(settings(tmp_path, **kw), replay_rig_factory=replay_rig or replay_factory(),
                    replay_hook_factory=hooks, models_dir=models)


async def set_replay(pilot, app, trials="5", radius="5", seed="0", warmup="30", blind=None):
    await pilot.press("e")
    await pilot.pause()
    dlg = app.screen
    fields = [("radius", radius), ("trials", trials), ("seed", seed), ("warmup", warmup)]
    for key, val in fields + ([("blind", blind)] if blind is not None else []):
        dlg.query_one(f"#f-{key}").value = val
    await pilot.press("ctrl+s")
    await pilot.pause()


async def open_replay(pilot, app, trials="5", model_key=None, blind=None):
    """The Replay screen with the batch set up (set_replay) and, with model_key, the model at
    that place in the model dialog picked (1: none, 2: the first model file)."""
    await pilot.press("4")
    await pilot.pause()
    scr = app.screen
    await set_replay(pilot, app, trials=trials, blind=blind)
    if model_key is not None:
        await pilot.press("m")
        await pilot.pause()
        await pilot.press(model_key)
        await pilot.pause()
    return scr


# --------------------------------------------------------------------------- replay


def test_replay_five_trials_with_model_and_recovery(tmp_path, tiny_model):
    async def run():
        app = build_app(tmp_path, models=tiny_model.parent)
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await open_replay(pilot, app, model_key="2")  # 2: the tiny model
            assert scr.MODE == "replay"
            assert scr.setup.model_path == str(tiny_model)
            assert scr.setup.mode == "recover"  # picking a model turns prediction on
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None and scr.runner.summary)
            await pilot.pause(0.1)
            s = scr.runner.summary
            assert s["done"] == 5 and not s["error"] and not s["stopped"]
            sess = Session.open(app.session.path)
            trials = sess.trials()
            assert [t.index for t in trials] == [0, 1, 2, 3, 4]
            for t in trials:
                assert t.meta["mode"] == "intervention" and t.meta["model"] == "tiny.pt"
                assert t.meta["label_source"] == "auto"
                z = t.recording.extra.get("pred_z", t.recording.extra.get("z"))
                assert np.isfinite(z[5:]).all()  # the predictor ran on every sample
                assert "decision" in t.meta and "recovery" in t.meta
            # labels come from the (fake) judge, per trial seed
            labels = [t.meta["label"] for t in trials]
            assert set(labels) <= set(OUTCOMES)
            # the screen shows the running success rate of the arm
            live = scr.runner.live()
            rates = group_rates(live.finished)
            assert rates["intervention"]["n"] == 5
            assert rates["intervention"]["s"] == sum(lab.startswith("S") for lab in labels)
            rig = app.replay_rig_factory.made[0]
            assert rig.disconnected_count == 1  # the replay's own rig is let go at the end
            # the tiny model's card lists no plans (synthetic trials): no plan warning
            assert scr.runner.live().warning is None

    asyncio.run(run())


def test_replay_warns_once_when_the_model_was_trained_on_another_plan(tmp_path, tiny_model):
    """A model whose card lists the plans its training trials replayed, none of them this
    batch's: the screen says so once when the batch starts (a toast), the batch still runs, and
    Results says it of the recorded batch once. The tiny model's card lists no plans (synthetic
    trials): nothing is said for it."""
    import shutil
    import tomllib

    import tomli_w

    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(tiny_model, models / "other.pt")
    card = tomllib.loads(tiny_model.with_suffix(".toml").read_text())
    card["training"]["sessions"] = [{"name": "elsewhere", "plans": ["0123456789ab"]}]
    (models / "other.toml").write_text(tomli_w.dumps(card))

    async def run():
        app = build_app(tmp_path, models=models)
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await open_replay(pilot, app, trials="2", model_key="2")
            assert scr.setup.model_path == str(models / "other.pt")
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None and scr.runner.summary)
            await pilot.pause(0.1)
            assert scr.runner.summary["done"] == 2
            notes = [n.message for n in app._notifications
                     if "was trained on trials of plan 0123456789ab" in n.message]
            assert len(notes) == 1 and "this batch replays plan" in notes[0]
            assert scr.runner.live().warning == notes[0]
            # Results (7) says it of the recorded batch once, not again at each refresh
            await pilot.press("7")
            res = app.screen
            await wait_for(pilot, lambda: getattr(res, "report", None) is not None)
            first = res.report
            assert first["warnings"] and first["warnings"][0].startswith("batch 0: other.pt")
            await pilot.press("2", "7")  # away and back: the report is built again
            await wait_for(pilot, lambda: app.screen is res and res.report is not first)
            await pilot.pause(0.1)
            said = [n.message for n in app._notifications if n.message.startswith("batch 0: ")]
            assert said == first["warnings"]

    asyncio.run(run())


def test_replay_screen_runs_a_batch_of_blind_controls(tmp_path, tiny_model):
    """o on the Replay screen, "blind": every trial is a blind control (the recovery at the
    blind time whatever the prediction), recorded as a blind batch that --resume can finish.
    The fake session's release begins before 7 s, so the blind time is set to 2 s here."""
    from teachtool import batches
    from teachtool.recovery import RecoveryConfig
    from teachtool.tui.replay_render import MODE_TEXT

    async def run():
        app = build_app(tmp_path, models=tiny_model.parent)
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await open_replay(pilot, app, trials="3", model_key="2",  # the tiny model
                                    blind="2")
            await pilot.press("o")
            await pilot.pause()
            await pilot.press(str(list(MODE_TEXT).index("blind") + 1))
            await pilot.pause()
            assert scr.setup.mode == "blind"
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None and scr.runner.summary)
            s = scr.runner.summary
            assert s["done"] == 3 and not s["error"]
            assert {t.group for t in scr.runner.live().finished} == {"blind"}
        sess = Session.open(app.session.path)
        opts = batches.load_batch(sess, 0)["options"]
        assert batches.mode_of(opts) == "blind"
        for k in sess.trial_indices():
            m = sess.load_trial_meta(k)
            assert m["mode"] == "blind" and m["blind_at_s"] == 2.0
            # a --resume rebuilds the same shift: from the record, or the CLI's default where
            # the record leaves it out
            d = RecoveryConfig()
            assert opts.get("recover_ramp_out_s", d.ramp_out_s) == m["recovery_config"][
                "ramp_out_s"]
            assert opts.get("recover_steps", d.steps) == m["recovery_config"]["steps"]
            rec = m["recovery"]
            assert rec["fired"] and rec["blind"] and rec["t_s"] == pytest.approx(2.0)

    asyncio.run(run())


def test_replay_decision_and_recovery_are_shown(tmp_path):
    async def run():
        app = build_app(tmp_path, hooks=scripted_hooks())
        async with app.run_test(size=(100, 30)) as pilot:
            scr = await open_replay(pilot, app, trials="2")
            scr.setup.model_path = "scripted"  # the hook factory ignores the path
            scr.setup.mode = "alternate"
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None and scr.runner.summary)
            live = scr.runner.live()
            base, inter = live.finished
            assert base.group == "baseline" and base.decision == 0 and not base.recovered
            assert inter.group == "intervention" and inter.decision == 1 and inter.recovered
            # the last trial's trace: Zf sits in the failure band when the warm-up (30 samples)
            # ends, so failure is decided at sample 30; recovery starts the sample after
            assert live.decision_value == 1 and live.decision_sample == 30
            assert live.z[-1] == 1.0 and np.isfinite(live.zf).all()  # the trace is drawn
            assert live.recovery_sample == live.decision_sample + 1
            text = str(app.screen.query_one("#replay-pred").render())
            assert "FAILURE" in text and "recovery FIRED" in text
            meta = Session.open(app.session.path).load_trial_meta(1)
            assert meta["recovery"]["fired"] is True
            assert meta["decision"]["sample"] == live.decision_sample

    asyncio.run(run())


def test_stop_key_halts_at_once_and_keeps_finished_trials(tmp_path):
    async def run():
        factory = replay_factory(pace_s=0.004)  # lets the UI run between samples
        app = build_app(tmp_path, replay_rig=factory)
        async with app.run_test(size=(80, 24)) as pilot:
            scr = await open_replay(pilot, app, trials="20")
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None
                           and len(scr.runner.live().finished) >= 1
                           and scr.runner.live().sample > 10)
            await pilot.press("s")
            await wait_for(pilot, lambda: scr.runner.summary is not None)
            s = scr.runner.summary
            assert s["stopped"] and s["stop_reason"] == "operator" and not s["error"]
            # The key can land between two trials (then nothing is running to abort) on a
            # loaded machine; either way every finished trial is kept.
            assert 1 <= s["done"] < 20 and s["aborted"] in (0, 1)
            rig = factory.made[0]
            assert rig.arm.stops >= 1 and rig.disconnected_count == 1
            sess = Session.open(app.session.path)
            metas = [sess.load_trial_meta(i) for i in sess.trial_indices()]
            assert [m["status"] for m in metas] == ["done"] * s["done"] + ["aborted"] * s["aborted"]
            if s["aborted"]:
                assert "stopped" in metas[-1]["abort_reason"]

    asyncio.run(run())


def test_hangup_stops_the_replay_and_keeps_trials(tmp_path):
    """SIGHUP → the app's shutdown path → stop event → StopRequested → rig disconnected."""
    async def run():
        factory = replay_factory(pace_s=0.004)  # lets the UI run between samples
        app = build_app(tmp_path, replay_rig=factory)
        async with app.run_test(size=(80, 24)) as pilot:
            scr = await open_replay(pilot, app, trials="20")
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None
                           and len(scr.runner.live().finished) >= 1)
            app.hangup("SIGHUP")
            assert scr.runner.summary is not None  # stopped before the hangup returned
            s = scr.runner.summary
            assert s["stopped"] and s["stop_reason"] == "sighup" and s["done"] >= 1
            assert factory.made[0].disconnected_count == 1

    asyncio.run(run())


def test_real_rig_asks_before_the_first_motion(tmp_path):
    async def run():
        app = build_app(tmp_path, rig="ur5:10.0.0.2", skin="serial:/dev/null",
                        replay_rig=replay_factory(kind="ur5:10.0.0.2+serial:/dev/null"))
        async with app.run_test(size=(80, 24)) as pilot:
            scr = await open_replay(pilot, app, trials="1")
            await pilot.press("g")
            await pilot.pause()
            assert "AskDialog" in type(app.screen).__name__
            assert scr.runner is None  # nothing moves before the answer
            await pilot.press("n")
            await pilot.pause()
            assert scr.runner is None
            await pilot.press("g")
            await pilot.pause()
            await pilot.press("y")
            await wait_for(pilot, lambda: scr.runner is not None and scr.runner.summary)
            assert scr.runner.summary["done"] == 1
            meta = Session.open(app.session.path).load_trial_meta(0)
            assert "label" not in meta  # no judge on a real rig: the operator labels

    asyncio.run(run())


def test_is_real_rig():
    assert not is_real_rig("twin")
    assert is_real_rig("ur5:1.2.3.4+serial:/dev/ttyACM0")
    assert is_real_rig("twin+serial:/dev/ttyACM0")


# --------------------------------------------------------------------------- label


def run_batch_headless(sess, n=4, mode="open-loop", hooks=None, model=None):
    r = ReplayRunner(sess, ReplaySetup(n_trials=n, mode=mode, model_path=model,
                                       warmup_samples=30), replay_factory(), hook_factory=hooks)
    s = r.run()
    assert s["done"] == n, s
    return s


def test_label_by_hand_override_and_undo(tmp_path):
    async def run():
        app = build_app(tmp_path)
        run_batch_headless(Session.open(tmp_path / "sessions" / "s1"), n=4, mode="alternate",
                           hooks=scripted_hooks(), model="scripted")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("5")
            await pilot.pause()
            scr = app.screen
            assert scr.MODE == "label"
            sess = app.session
            judge0 = sess.load_trial_meta(0)["label"]
            assert judge0 in OUTCOMES
            detail = str(scr.query_one("#label-detail").render())
            assert f"judge (twin): {judge0}" in detail and "perturbation r" in detail
            await pilot.press("d")  # F2 on trial 0 (every trial has the judge's label)
            await pilot.pause()
            m = sess.load_trial_meta(0)
            assert m["label"] == "F2" and m["label_source"] == "operator"
            assert m["label_history"][-1]["label"] == judge0
            assert m["label_history"][-1]["label_source"] == "auto"
            await pilot.press("j")
            await pilot.press("s")  # S1 on trial 1
            await pilot.pause()
            assert sess.load_trial_meta(1)["label"] == "S1"
            assert sess.load_trial_meta(1)["label_source"] == "operator"
            await pilot.press("u")  # undo the last (trial 1)
            await pilot.pause()
            m1 = sess.load_trial_meta(1)
            assert m1["label_source"] == "auto" and m1.get("label_history", []) == \
                Session.open(sess.path).load_trial_meta(1).get("label_history", [])
            assert m1["label"] == OUTCOMES[0] or m1["label"] in OUTCOMES
            await pilot.press("u")  # undo trial 0 too: back to the judge's label
            await pilot.pause()
            m0 = sess.load_trial_meta(0)
            assert m0["label"] == judge0 and m0["label_source"] == "auto"
            assert not m0.get("label_history")
            await pilot.press("u")
            await pilot.pause()
            assert any("nothing to undo" in n.message for n in app._notifications)

    asyncio.run(run())


def test_label_lab_defined_code(tmp_path):
    async def run():
        app = build_app(tmp_path)
        sess = Session.open(tmp_path / "sessions" / "s1")
        sess.meta["outcomes"] = {"F5": "slipped out sideways"}
        sess.save_meta()
        run_batch_headless(Session.open(sess.path), n=1)
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("5")
            await pilot.pause()
            keys = str(app.screen.query_one("#label-keys").render())
            assert "F5" in keys
            await pilot.press("a")  # first spare key
            await pilot.pause()
            assert Session.open(sess.path).load_trial_meta(0)["label"] == "F5"

    asyncio.run(run())


def test_label_screen_offers_every_allowed_code_x_included(tmp_path):
    """Every code ``outcome_codes`` allows has a key in the legend; x sets X ("none of the
    rules"), as 'teachtool label SESSION TRIAL X' does."""
    from teachtool.session import outcome_codes

    async def run():
        app = build_app(tmp_path)
        sess = Session.open(tmp_path / "sessions" / "s1")
        run_batch_headless(sess, n=1)
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("5")
            await pilot.pause()
            keys = str(app.screen.query_one("#label-keys").render())
            for code in outcome_codes(sess.meta):
                assert f" {code} " in keys, (code, keys)
            assert " x  X none" in keys
            await pilot.press("x")
            await pilot.pause()
            m = Session.open(sess.path).load_trial_meta(0)
            assert m["label"] == "X" and m["label_source"] == "operator"

    asyncio.run(run())


# --------------------------------------------------------------------------- train


def test_train_one_epoch_in_background_and_save(tmp_path):
    async def run():
        app = build_app(tmp_path, models=tmp_path / "models")
        run_batch_headless(Session.open(tmp_path / "sessions" / "s1"), n=12)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("6")
            await pilot.pause()
            scr = app.screen
            assert scr.MODE == "train"
            assert scr._picked == {"s1"}  # the current session is picked
            ds = scr._summary
            assert ds["n"] == 12 and sum(ds["counts"].values()) == 12
            await pilot.press("e")
            await pilot.pause()
            dlg = app.screen
            dlg.query_one("#f-epochs").value = "1"
            dlg.query_one("#f-held_out").value = "3"
            dlg.query_one("#f-augment").value = "10"
            dlg.query_one("#f-threads").value = "1"
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert scr.setup.epochs == 1 and scr._summary["n_held_out"] == 3
            await pilot.press("g")
            # the UI keeps answering while the worker trains
            await pilot.press("j", "k")
            await wait_for(pilot, lambda: scr.job is not None and not scr.job.running,
                           timeout_s=60)
            live = scr.job.live()
            assert live.status == "done", live.error
            assert live.epoch == 1 and len(live.train_loss) == 1
            assert math.isfinite(live.train_loss[0])
            assert live.card["training"]["n_held_out"] == 3
            await pilot.pause(0.1)
            await pilot.press("w")
            await pilot.pause()
            app.screen.query_one("#f-name").value = "ui-model"
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert (tmp_path / "models" / "ui-model.pt").exists()
            assert (tmp_path / "models" / "ui-model.toml").exists()
            from teachtool.predict.stream import StreamingPredictor

            StreamingPredictor(tmp_path / "models" / "ui-model.pt")  # loads back

    asyncio.run(run())


def test_train_preview_refuses_a_held_out_share_as_training_does(tmp_path):
    """The dataset preview used to shrink a held-out share the trials cannot give (10 of 12
    with three outcome codes showed "held out 9"), while training refused it. Now the preview
    says training's own words, g starts nothing, and a share that fits is previewed again."""
    from teachtool.tui.train_job import TrainJob

    async def run():
        app = build_app(tmp_path)
        run_batch_headless(Session.open(tmp_path / "sessions" / "s1"), n=12)
        async with app.run_test(size=(120, 30)) as pilot:
            await pilot.press("6")
            await pilot.pause()
            scr = app.screen
            assert scr.MODE == "train" and scr._summary["n"] == 12
            await pilot.press("e")
            await pilot.pause()
            app.screen.query_one("#f-held_out").value = "10"
            await pilot.press("ctrl+s")
            await pilot.pause()
            preview = str(scr.query_one("#train-dataset").render())
            why = scr._summary["held_out_refused"]
            assert why == ("held-out 10 asks for 10 of the 12 usable trials; with 3 outcome "
                           "codes at most 9 can be held out (each code keeps one training "
                           "trial)"), why
            assert f"refused: {why}" in " ".join(preview.split()), preview
            assert "held out 9" not in preview
            # training itself (the job the g key starts) refuses with the very same words
            job = TrainJob(scr._picked_paths(), scr.setup)
            live = job.run()
            assert live.status == "failed" and live.error == why
            app.clear_notifications()
            await pilot.press("g")
            await pilot.pause()
            assert scr.job is None
            assert any(f"training refused: {why}" in str(n.message)
                       for n in app._notifications)
            await pilot.press("e")
            await pilot.pause()
            app.screen.query_one("#f-held_out").value = "9"
            await pilot.press("ctrl+s")
            await pilot.pause()
            assert scr._summary["held_out_refused"] is None
            assert scr._summary["n_held_out"] == 9
            assert "held out 9" in str(scr.query_one("#train-dataset").render())

    asyncio.run(run())


def test_train_cancel(tmp_path):
    async def run():
        app = build_app(tmp_path)
        run_batch_headless(Session.open(tmp_path / "sessions" / "s1"), n=8)
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("6")
            await pilot.pause()
            scr = app.screen
            scr.setup.epochs = 200
            scr.setup.threads = 1
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.job is not None
                           and scr.job.live().status == "training")
            await pilot.press("c")
            await wait_for(pilot, lambda: not scr.job.running, timeout_s=60)
            assert scr.job.live().status == "cancelled"
            assert scr.job.live().epoch < 200

    asyncio.run(run())


# --------------------------------------------------------------------------- results


def test_results_pages(tmp_path):
    async def run():
        app = build_app(tmp_path)
        run_batch_headless(Session.open(tmp_path / "sessions" / "s1"), n=6, mode="alternate",
                           hooks=scripted_hooks(), model="scripted")
        async with app.run_test(size=(100, 34)) as pilot:
            await pilot.press("7")
            scr = app.screen
            await wait_for(pilot, lambda: scr.report is not None)
            await pilot.pause()
            assert scr.report["trials"] == 6
            body = lambda: str(scr.query_one("#results-body").render())  # noqa: E731
            await pilot.press("c")
            await pilot.pause()
            assert scr.page == "rates"
            await pilot.press("h")
            await pilot.pause()
            assert scr.page == "times"
            await pilot.press("m")
            await pilot.pause()
            assert scr.page == "map"
            await pilot.press("n")
            await pilot.pause()
            assert scr.page == "outcome"
            assert body() is not None

    asyncio.run(run())


def test_stop_background_work_with_nothing_running():
    assert stop_background_work("quit") == {"replays_stopped": 0, "trainings_cancelled": 0}


# --------------------------------------------------------------------------- on the twin


@pytest.fixture(scope="module")
def twin_sessions(tmp_path_factory):
    """A twin session made the way an operator would: ``teachtool record --rig twin --demo
    scripted`` then ``teachtool keypoints --k 7``."""
    import os
    import subprocess
    import sys

    pytest.importorskip("mujoco")
    root = tmp_path_factory.mktemp("twin") / "sessions"
    env = dict(os.environ, TEACHTOOL_SESSIONS=str(root))
    for cmd in (["record", "--rig", "twin", "--session", "tw", "--demo", "scripted",
                 "--seed", "0"], ["keypoints", "tw", "--k", "7"]):
        r = subprocess.run([sys.executable, "-m", "teachtool", *cmd], env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
    return root


@pytest.mark.slow
def test_twin_flow_replay_label_train_results(tmp_path, twin_sessions, tiny_model):
    """On the MuJoCo twin (fast mode): 5 trials with the model and recovery on, one labelled by
    hand, a small model trained for one epoch, the report opened."""
    import shutil

    async def run():
        root = tmp_path / "sessions"
        shutil.copytree(twin_sessions, root)
        st = UiSettings(sessions_dir=root, realtime=False, session="tw", now=lambda: FIXED_NOW,
                        hangup_exit=False)
        app = make_app(st, models_dir=tiny_model.parent)  # the default rig factory: the twin
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("4")
            await pilot.pause()
            scr = app.screen
            await set_replay(pilot, app, trials="5", warmup="")
            await pilot.press("m")
            await pilot.pause()
            await pilot.press("2")
            await pilot.pause()
            assert scr.setup.mode == "recover"
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None and scr.runner.summary,
                           timeout_s=150)
            s = scr.runner.summary
            assert s["done"] == 5 and not s["error"], s
            sess = Session.open(app.session.path)
            metas = [sess.load_trial_meta(i) for i in sess.trial_indices()]
            assert all(m["label_source"] == "auto" and m["mode"] == "intervention"
                       for m in metas)
            assert all(m["rig"] == "twin" and m["model"] == "tiny.pt" for m in metas)
            # label trial 0 by hand, overriding the judge (with a code it did not give)
            # (a trial and code such that successes and failures both remain, whatever the
            # twin's judge said: training needs both)
            judge = [m["label"] for m in metas]

            def both(labels):
                return any(c.startswith("S") for c in labels) and \
                    any(c.startswith("F") for c in labels)

            t, code, key = next((t, c, k) for t in range(5)
                                for c, k in (("F4", "m"), ("S1", "s"), ("F2", "d"))
                                if c != judge[t] and both(judge[:t] + [c] + judge[t + 1:]))
            final = judge[:t] + [code] + judge[t + 1:]
            await pilot.press("5")
            await pilot.pause()
            lab = app.screen
            lab.query_one("DataTable").move_cursor(row=t)
            await pilot.pause()
            await pilot.press(key)
            await pilot.pause()
            mt = Session.open(sess.path).load_trial_meta(t)
            assert mt["label"] == code and mt["label_source"] == "operator"
            assert mt["label_history"][-1] == {**mt["label_history"][-1], "label": judge[t],
                                               "label_source": "auto"}
            expect: dict = {}
            for lab_code in final:
                expect[lab_code] = expect.get(lab_code, 0) + 1
            # train for one epoch on these 5 trials
            await pilot.press("6")
            await pilot.pause()
            tr = app.screen
            tr.setup.epochs = 1
            tr.setup.threads = 1
            tr._update_dataset()
            assert tr._summary["n"] == 5 and tr._summary["counts"] == expect
            await pilot.press("g")
            await wait_for(pilot, lambda: tr.job is not None and not tr.job.running,
                           timeout_s=120)
            live = tr.job.live()
            assert live.status == "done", live.error
            assert live.epoch == 1 and live.card["training"]["n_train"] == 5
            # the report
            await pilot.press("7")
            res = app.screen
            await wait_for(pilot, lambda: res.report is not None)
            assert res.report["trials"] == 5 and res.report["labelled"] == 5
            groups = res.report["success_rates"]["groups"]
            assert groups["intervention"]["n"] == 5

    asyncio.run(run())


def test_stop_key_works_from_another_screen(tmp_path):
    async def run():
        factory = replay_factory(pace_s=0.004)  # lets the UI run between samples
        app = build_app(tmp_path, replay_rig=factory)
        async with app.run_test(size=(80, 24)) as pilot:
            scr = await open_replay(pilot, app, trials="20")
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None
                           and scr.runner.live().sample > 5)
            await pilot.press("1")  # Sessions screen: s is not one of its keys
            await pilot.pause()
            await pilot.press("s")
            await wait_for(pilot, lambda: scr.runner.summary is not None)
            assert scr.runner.summary["stopped"] and scr.runner.summary["done"] < 20

    asyncio.run(run())


# --------------------------------------------------------------------------- the rig's limits


def limited_factory(**limits):
    """A replay factory whose rigs' arms carry small ``SafetyLimits``."""
    from teachtool.rig.safety import SafetyLimits

    base = replay_factory()

    def build(object_spec: str):
        rig = base(object_spec)
        rig.arm.limits = SafetyLimits(**limits)
        return rig

    build.made = base.made
    return build


def test_replay_screen_refuses_a_batch_beyond_the_rigs_limits(tmp_path, tiny_model):
    """The UI's replays go through experiment's trial loop, which checks the rig's limits before
    the first motion: a batch beyond them is refused with the limit named and the arm never
    moves. First a radius over the perturbation limit, then (radius within it) the default 6 mm
    recovery over the recovery-shift limit."""
    async def run():
        factory = limited_factory(max_perturbation_m=0.002, max_recovery_shift_m=0.004)
        app = build_app(tmp_path, models=tiny_model.parent, hooks=scripted_hooks(),
                        replay_rig=factory)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("4")
            await pilot.pause()
            scr = app.screen
            for radius, pick_model, limit in (("5", False, "max_perturbation_m"),
                                              ("1", True, "max_recovery_shift_m")):
                await set_replay(pilot, app, trials="2", radius=radius)
                if pick_model:
                    await pilot.press("m", "2")  # the tiny model: mode becomes recover
                    await pilot.pause()
                    assert scr.setup.mode == "recover"
                app.clear_notifications()
                before = scr.runner
                await pilot.press("g")
                await wait_for(pilot, lambda: scr.runner is not before
                               and scr.runner.summary is not None)
                await pilot.pause(0.1)
                s = scr.runner.summary
                assert s["done"] == 0 and s["error"]
                assert limit in s["error"] and "exceeds" in s["error"]
                notes = " ".join(str(n.message) for n in app._notifications)
                assert "replay failed" in notes and limit in notes
                rig = factory.made[-1]
                assert rig.arm.servos == 0 and rig.trials == 0  # the arm never moved
                assert Session.open(app.session.path).trial_indices() == []

    asyncio.run(run())


def test_train_screen_defaults_are_the_predictors():
    """The Train screen starts from the predictor's own defaults (4 epochs: 24 over-fits)."""
    from teachtool.predict.config import TrainConfig
    from teachtool.tui.train_job import TrainSetup

    st, cfg = TrainSetup(), TrainConfig()
    assert (st.epochs, st.augment_factor) == (cfg.epochs, cfg.augment_factor) == (4, 80)


def _gap_times(at: int, gap_s: float):
    from fakes import DEMO_N

    t = np.arange(DEMO_N) / 10.0
    t[at:] += gap_s
    return t


@pytest.mark.parametrize("limits, t_s, match", [
    (dict(max_speed_m_s=0.01), None, r"sample 1 .*max_speed_m_s limit"),
    # the demonstration turns the wrist by 0.5 rad over 12 s (make_session(turn_rad=0.5))
    (dict(max_angular_speed_rad_s=0.01), None, r"sample 1 .*max_angular_speed_rad_s limit"),
    (dict(max_angular_accel_rad_s2=0.1), None, r"sample 1 .*max_angular_accel_rad_s2 limit"),
    (dict(max_accel_m_s2=0.1), None, r"sample 1 .*max_accel_m_s2 limit"),
    (dict(workspace_max_m=(0.8, 0.8, 0.15)), None, r"workspace limit: z"),
    (dict(max_servo_step_s=0.05, min_step_s=0.001), None, r"max_servo_step_s limit"),
    ({}, _gap_times(50, 0.5), r"demo.csv sample 50\): max_servo_step_s limit: step duration "
                              r"0\.600 s exceeds 0\.250 s: the demonstration's t has a gap"),
    ({}, _gap_times(50, -0.0995), r"demo.csv sample 50\): min_step_s limit"),
])
def test_replay_screen_refuses_a_plan_beyond_each_limit(tmp_path, limits, t_s, match):
    """A test per limit through the UI: the Replay screen's run goes through the same plan check
    as the CLI; refused with the limit named, the arm never moves, no trial written."""
    import re

    from fakes import make_session as _make

    async def run():
        factory = limited_factory(**limits)
        _make(tmp_path / "sessions", t_s=t_s, turn_rad=0.5)
        app = make_app(settings(tmp_path), replay_rig_factory=factory)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("4")
            await pilot.pause()
            scr = app.screen
            await set_replay(pilot, app, trials="2", radius="1")
            app.clear_notifications()
            before = scr.runner
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not before
                           and scr.runner.summary is not None)
            await pilot.pause(0.1)
            s = scr.runner.summary
            assert s["done"] == 0 and s["error"]
            assert "refused before any motion" in s["error"] and re.search(match, s["error"]), \
                s["error"]
            notes = " ".join(str(n.message) for n in app._notifications)
            assert "replay failed" in notes
            rig = factory.made[-1]
            assert rig.arm.servos == 0 and rig.trials == 0  # the arm never moved
            assert Session.open(app.session.path).trial_indices() == []

    asyncio.run(run())


def test_replay_screen_refuses_a_recovery_whose_envelope_leaves_the_limits(tmp_path, tiny_model):
    """The plan fits the workspace (z up to 0.20 m), but a recovery of +8 mm z decided early
    would take the hand past its z bound: refused before the first motion, naming the decision
    sample."""
    from teachtool.recovery import RecoveryConfig

    async def run():
        factory = limited_factory(workspace_max_m=(0.8, 0.8, 0.2005))
        app = build_app(tmp_path, models=tiny_model.parent, hooks=scripted_hooks(),
                        replay_rig=factory)
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("4")
            await pilot.pause()
            scr = app.screen
            await set_replay(pilot, app, trials="2", radius="0")
            await pilot.press("m", "2")  # the tiny model: mode becomes recover
            await pilot.pause()
            assert scr.setup.mode == "recover"
            scr.setup.recovery = RecoveryConfig(step_m=(0.0, 0.0, 0.002), steps=4)  # no z field
            before = scr.runner
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not before
                           and scr.runner.summary is not None)
            s = scr.runner.summary
            assert s["done"] == 0
            assert "with the recovery shift decided at sample 0: workspace limit: z" in s["error"]
            rig = factory.made[-1]
            assert rig.arm.servos == 0 and rig.trials == 0
            assert Session.open(app.session.path).trial_indices() == []

    asyncio.run(run())


# --------------------------------------------------------------------------- batch records


def _hold_after_first_trial(monkeypatch):
    """The replay thread waits, after its first trial, until a stop is asked for: the stop key
    then lands between trials 1 and 2 however fast the twin runs (no race)."""
    real = ReplayRunner._trial_ended

    def ended(self, k, spec, writer, data, status):
        real(self, k, spec, writer, data, status)
        if k == 1:
            self.stop_event.wait(30.0)

    monkeypatch.setattr(ReplayRunner, "_trial_ended", ended)


def _cli_record(argv):
    """The options 'teachtool trials' would record for ``argv`` (None left out)."""
    from teachtool.cli import build_parser
    from teachtool.commands.trials import _resolved_options

    args = build_parser().parse_args(["trials", *argv])
    return {k: v for k, v in _resolved_options(args).items() if v is not None}


@pytest.mark.slow
def test_a_replay_screen_batch_is_recorded_and_resumed_by_the_cli(tmp_path, twin_sessions,
                                                                   monkeypatch, capsys):
    """On the MuJoCo twin (fast mode): a 3-trial batch started on the Replay screen and stopped
    after its first trial is recorded as 'teachtool trials' records one (the same options, the
    trials naming it), and 'teachtool trials SESSION --resume' runs its two other trials with
    the draws an uninterrupted batch would have had."""
    import json
    import shutil
    import tomllib

    from teachtool.cli import main
    from teachtool.experiment import trial_specs

    root = tmp_path / "sessions"
    shutil.copytree(twin_sessions, root)
    _hold_after_first_trial(monkeypatch)

    async def run():
        st = UiSettings(sessions_dir=root, realtime=False, session="tw", now=lambda: FIXED_NOW,
                        hangup_exit=False)
        app = make_app(st)  # the default rig factory: the twin
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.press("4")
            await pilot.pause()
            scr = app.screen
            await set_replay(pilot, app, trials="3", radius="4", seed="7", warmup="")
            await pilot.press("g")
            await wait_for(pilot, lambda: scr.runner is not None
                           and len(scr.runner.live().finished) >= 1, timeout_s=120)
            await pilot.press("s")
            await wait_for(pilot, lambda: scr.runner.summary is not None)
            s = scr.runner.summary
            assert s["stopped"] and s["done"] == 1 and s["aborted"] == 0 and not s["error"], s
            assert scr.runner.batch_id == 0
            return scr.setup.object_spec

    obj = asyncio.run(run())
    monkeypatch.undo()
    sess = Session.open(root / "tw")
    rec = tomllib.loads((sess.path / "batches" / "0.toml").read_text())
    assert rec["id"] == 0 and rec["status"] == "interrupted"
    assert set(rec) == {"id", "status", "started", "updated", "plan_sha1", "options"}
    # the fingerprint of what it replayed is the one the command line computes from the
    # session's files (else the resume below would be refused)
    from teachtool.replay import plan_fingerprint, plan_inputs_from_session
    from teachtool.types import ObjectSpec

    assert rec["plan_sha1"] == plan_fingerprint(plan_inputs_from_session(
        sess, ObjectSpec.parse(obj), on_twin=True))
    # what 'teachtool trials tw --n 3 --seed 7 --perturb-mm 4 --object OBJ' records, and where
    # its trial numbers start (after the session's trials: none here)
    want = _cli_record(["tw", "--n", "3", "--seed", "7", "--perturb-mm", "4", "--object", obj])
    assert rec["options"] == {**want, "first_number": 0}
    metas = [sess.load_trial_meta(i) for i in sess.trial_indices()]
    assert [(m["batch"], m["number_in_batch"], m["status"]) for m in metas] == [(0, 0, "done")]

    capsys.readouterr()
    assert main(["--sessions-dir", str(root), "trials", "tw", "--resume", "--workers", "1",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["batch"] == 0 and out["resumed"] and out["already_done"] == 1
    assert out["trials"] == 2 and out["warnings"] == []
    sess = Session.open(root / "tw")
    metas = [sess.load_trial_meta(i) for i in sess.trial_indices()]
    assert [(m["batch"], m["number_in_batch"]) for m in metas] == [(0, 0), (0, 1), (0, 2)]
    spec = trial_specs(3, 7, 0.004, "open-loop")
    assert [m["seed"] for m in metas] == [sp.seed for sp in spec]
    assert [m["perturbation"]["r_m"] for m in metas] == \
        pytest.approx([sp.perturbation.r_m for sp in spec])
    assert all(m["object"] == obj and m["rig"] == "twin" for m in metas)
    rec = tomllib.loads((sess.path / "batches" / "0.toml").read_text())
    assert rec["status"] == "done"


def test_a_replay_batch_after_existing_trials_resumes_with_its_own_numbers(tmp_path,
                                                                           monkeypatch):
    """A UI batch numbers its trials after the session's (new draws for the same seed); the
    record keeps where it started, so the core's resume path (the one 'trials --resume' takes:
    batch_specs, remaining, recorded) runs exactly its missing trials with their draws."""
    from teachtool import batches
    from teachtool.experiment import BatchConfig, TrialRunner, batch_specs, trial_specs
    from teachtool.replay import plan_inputs_from_session

    make_session(tmp_path / "sessions")
    sess = Session.open(tmp_path / "sessions" / "s1")
    run_batch_headless(sess, n=2)  # batch 0: trials 0-1
    _hold_after_first_trial(monkeypatch)
    r = ReplayRunner(Session.open(sess.path), ReplaySetup(n_trials=3, seed=5, perturb_mm=3.0),
                     replay_factory())
    t = threading.Thread(target=r.run)
    t.start()
    deadline = time.monotonic() + 30
    while not r.live().finished and time.monotonic() < deadline:
        time.sleep(0.01)
    r.stop("operator")
    t.join(30)
    monkeypatch.undo()
    assert r.summary["done"] == 1 and r.batch_id == 1
    bid, rec = batches.latest_batch(sess)
    assert bid == 1 and rec["status"] == "interrupted"
    assert rec["options"]["first_number"] == 2 and rec["options"]["n"] == 3
    specs, done = batches.remaining(sess, bid, batch_specs(rec["options"]))
    assert done == {2: 2}
    want = trial_specs(3, 5, 0.003, "open-loop", first_number=2)
    assert [(sp.number, sp.seed) for sp in specs] == [(sp.number, sp.seed) for sp in want[1:]]
    pi = plan_inputs_from_session(sess)
    cfg = BatchConfig(plan_inputs=pi, object_spec=rec["options"]["object"])
    runner = TrialRunner(cfg, rig_factory=lambda: replay_factory()(cfg.object_spec))
    with batches.recorded(sess, rec["options"], bid) as b:
        cfg.batch = b
        runner.run(sess, specs)
    runner.close()
    assert batches.load_batch(sess, bid)["status"] == "done"
    metas = [sess.load_trial_meta(i) for i in sess.trial_indices()]
    assert [(m.get("batch"), m["number_in_batch"]) for m in metas] == \
        [(0, 0), (0, 1), (1, 2), (1, 3), (1, 4)]
    assert [m["seed"] for m in metas[2:]] == [sp.seed for sp in want]
