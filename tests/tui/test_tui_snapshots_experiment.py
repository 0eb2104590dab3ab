"""Snapshots of the experiment screens (Replay, Label, Train, Results) at 80x24 and 120x40
(pytest-textual-snapshot ``snap_compare``).

Deterministic content: a session written with fixed dates, trials run on the seeded fake rig
with a scripted predictor (so decisions land on known samples), a training result injected as
fixed numbers (torch numerics differ between machines), no wall clock on screen, notifications
cleared before the picture. Regenerate with ``pytest tests/tui/test_tui_snapshots_experiment.py
--snapshot-update`` after a deliberate layout change."""

from __future__ import annotations

import asyncio
import datetime as dt

import pytest

from teachtool.session import Session
from teachtool.tui.app import make_app
from teachtool.tui.replay_runner import ReplayRunner, ReplaySetup
from teachtool.tui.train_job import TrainLive
from teachtool.tui.settings import UiSettings

from fakes import make_session, replay_factory, scripted_hooks
from test_tui_experiment import set_replay

FIXED_NOW = dt.datetime(2026, 12, 13, 9, 30, 0, tzinfo=dt.timezone.utc)
SIZES = [(80, 24), (120, 40)]
ids = lambda s: f"{s[0]}x{s[1]}"  # noqa: E731


def _app(tmp_path, n_trials=8):
    root = tmp_path / "sessions"
    sess = make_session(root)
    r = ReplayRunner(sess, ReplaySetup(n_trials=n_trials, mode="alternate", model_path="scripted",
                                       warmup_samples=30), replay_factory(),
                     hook_factory=scripted_hooks())
    assert r.run()["done"] == n_trials
    sess = Session.open(sess.path)
    sess.set_trial_label(n_trials - 1, "F3", source="operator")  # one operator override
    st = UiSettings(sessions_dir=root, realtime=False, session="s1", now=lambda: FIXED_NOW,
                    hangup_exit=False)
    models = tmp_path / "models"
    models.mkdir()
    (models / "scripted.pt").write_bytes(b"")  # picked by name; the hooks are scripted
    return make_app(st, replay_rig_factory=replay_factory(), replay_hook_factory=scripted_hooks(),
                    models_dir=models)


async def _settle(pilot, cond=None):
    for _ in range(400):
        if cond is None or cond():
            break
        await asyncio.sleep(0.02)
    await pilot.pause()
    pilot.app.clear_notifications()
    await pilot.pause()


@pytest.mark.parametrize("size", SIZES, ids=ids)
def test_replay_screen_after_a_batch(snap_compare, tmp_path, size):
    app = _app(tmp_path, n_trials=2)

    async def before(pilot):
        await pilot.press("4")
        await pilot.pause()
        scr = pilot.app.screen
        await set_replay(pilot, pilot.app, trials="3", warmup="30")
        await pilot.press("m", "2")  # the (scripted) model: mode becomes recover
        await pilot.pause()
        await pilot.press("o", "4")  # mode: alternate baseline / intervention
        await pilot.pause()
        await pilot.press("g")
        await _settle(pilot, lambda: scr.runner is not None and scr.runner.summary is not None)
        scr.poll()
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=before)


@pytest.mark.parametrize("size", SIZES, ids=ids)
def test_label_screen(snap_compare, tmp_path, size):
    app = _app(tmp_path)

    async def before(pilot):
        await pilot.press("5")
        await _settle(pilot)
        await pilot.press("j")  # trial 1: an intervention with its recovery
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=before)


@pytest.mark.parametrize("size", SIZES, ids=ids)
def test_train_screen_with_a_result(snap_compare, tmp_path, size):
    app = _app(tmp_path)

    class DoneJob:
        running = False
        session_paths = []

        def live(self):
            return TrainLive(status="done", epoch=6, epochs=6,
                             train_loss=[0.31, 0.24, 0.19, 0.16, 0.14, 0.13],
                             held_out_loss=[0.33, 0.27, 0.23, 0.21, 0.2, 0.2],
                             held_out_acc=[0.5, 0.6, 0.7, 0.7, 0.8, 0.8], n_trials=8,
                             card={"held_out": {"lengths_s": [5.0, 6.0, 7.0, 8.0, 9.0, 10.0,
                                                              11.0, 12.0],
                                                "accuracy": [0.5, 0.5, 0.62, 0.75, 0.75, 0.88,
                                                             0.88, 0.88]}})

    async def before(pilot):
        await pilot.press("6")
        await pilot.pause()
        scr = pilot.app.screen
        scr.setup.threads = 1
        scr._update_dataset()
        scr.job = DoneJob()
        scr.poll()
        await _settle(pilot)

    assert snap_compare(app, terminal_size=size, run_before=before)


@pytest.mark.parametrize("size", SIZES, ids=ids)
@pytest.mark.parametrize("page", ["o", "m"])
def test_results_screen(snap_compare, tmp_path, size, page):
    app = _app(tmp_path)

    async def before(pilot):
        await pilot.press("7")
        scr = pilot.app.screen
        await _settle(pilot, lambda: scr.report is not None)
        await pilot.press(page)
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=before)
