"""Pilot tests of the terminal UI flows: sessions, recording on a rig, authoring a template.

Runs headless with a fast rig (the MuJoCo twin in fast mode when it is built, else a small
deterministic stand-in) and a temporary sessions folder."""

from __future__ import annotations

import asyncio
import datetime as dt

import numpy as np
import pytest

from teachtool.session import Session
from teachtool.tui.app import make_app
from teachtool.tui.settings import UiSettings

from tui_fakes import fake_factory

FIXED_NOW = dt.datetime(2026, 12, 13, 9, 30, 0, tzinfo=dt.timezone.utc)


def settings(tmp_path, **kw) -> UiSettings:
    kw.setdefault("realtime", False)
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


async def record_demo(pilot, app):
    """New session (defaults), then p: connect and record the scripted demonstration."""
    await pilot.press("n")
    await pilot.pause()
    await pilot.press("enter")
    await pilot.pause()
    assert app.session is not None and app.current_mode == "teach"
    await pilot.press("p")
    await wait_for(pilot, lambda: app.session.has_demo() and not app.rigctl.recording
                   and app.rigctl._rec_result is not None)
    await pilot.pause(0.2)


def test_new_session_record_author_save_reopen(tmp_path):
    async def run():
        st = settings(tmp_path)
        factory = fake_factory(seed=3)
        app = make_app(st, rig_factory=factory)
        async with app.run_test(size=(120, 40)) as pilot:
            await record_demo(pilot, app)
            sess = Session.open(app.session.path)
            assert sess.meta["status"] == "complete"
            assert sess.meta["samples"] > 50
            assert len(sess.load_demo()) == sess.meta["samples"]
            # free drive was ended by the recorder
            assert factory.made[0].arm.free_drive_active is False
            await pilot.press("3")
            await pilot.pause()
            author = app.screen
            assert author.model is not None
            await pilot.press("p")
            await pilot.pause()
            await pilot.press("enter")  # k = 7
            await pilot.pause()
            m = author.model
            assert len(m.keypoints) == 8 and m.dirty
            # pick an interior keypoint with room after it, jump to it, nudge it one later
            idx = [kp.index for kp in m.keypoints]
            pos = next(j for j in range(1, len(idx) - 1) if idx[j + 1] - idx[j] > 1)
            await pilot.press(*["j"] * pos)
            assert m.selected() == pos and m.cursor == idx[pos]
            await pilot.press("full_stop")
            assert m.keypoints[pos].index == idx[pos] + 1
            assert m.cursor == idx[pos] + 1
            await pilot.press("t")
            await pilot.pause()
            names = [n for n, _ in m.class_names()]
            await pilot.press(str(names.index("lift") + 1))
            await pilot.pause()
            assert m.classes[pos] == "lift"
            await pilot.press("s")
            await pilot.pause()
            assert not m.dirty
            saved = [(kp.index, c) for kp, c in zip(m.keypoints, m.classes)]
            path = app.session.path
        # reopen in a new app: the same template comes back
        app2 = make_app(settings(tmp_path, session=str(path)), rig_factory=fake_factory())
        async with app2.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            assert app2.session.path == path
            await pilot.press("3")
            await pilot.pause()
            m2 = app2.screen.model
            assert [(kp.index, c) for kp, c in zip(m2.keypoints, m2.classes)] == saved
            assert not m2.dirty

    asyncio.run(run())
