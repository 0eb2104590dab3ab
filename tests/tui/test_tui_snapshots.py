"""Snapshots of each screen at 80x24 and 120x40 (pytest-textual-snapshot ``snap_compare``).

Deterministic content: the twin in fast mode with fixed seeds, fixed creation dates, no wall
clock in the frame, notifications cleared before the picture. Regenerate the baseline with
``pytest tests/test_tui_snapshots.py --snapshot-update`` after a deliberate layout change."""

from __future__ import annotations

import datetime as dt
import shutil
from pathlib import Path

import pytest

from teachtool.session import Session
from teachtool.tui.app import make_app
from teachtool.tui.settings import UiSettings

FIXED_NOW = dt.datetime(2026, 12, 13, 9, 30, 0, tzinfo=dt.timezone.utc)
SIZES = [(80, 24), (120, 40)]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A sessions folder: one scripted twin demonstration with a k=7 template, one empty."""
    from teachtool.record import record_demo
    from teachtool.rig.factory import RigOptions, make_rig
    from teachtool.tui.author_model import AuthorModel

    root = tmp_path_factory.mktemp("snap") / "sessions"
    sess = Session.create(root, "sphere-60", {"created": "2026-12-12T14:05:00+00:00",
                                              "object": "sphere:60:34", "seed": 0})
    rig = make_rig("twin", options=RigOptions(seed=0, realtime=False))
    with rig:
        record_demo(rig, sess, scripted_seed=0)
    sess = Session.open(sess.path)
    m = AuthorModel.from_session(sess)
    m.propose(7)
    m.save(sess)
    Session.create(root, "empty", {"created": "2026-12-13T08:00:00+00:00", "rig": "twin",
                                   "object": "sphere:70:34"})
    return root


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    # Paths on screen are relative to the working directory: no pytest tmp path in the frame.
    monkeypatch.chdir(tmp_path)


def _app(tmp_path, recorded, session="sphere-60"):
    root = tmp_path / "sessions"
    shutil.copytree(recorded, root)
    st = UiSettings(sessions_dir=Path("sessions"), realtime=False, session=session,
                    now=lambda: FIXED_NOW, hangup_exit=False, cursor_blink=False)
    return make_app(st)


async def _settle(pilot):
    await pilot.pause()
    pilot.app.clear_notifications()
    await pilot.pause()


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_sessions_screen(snap_compare, tmp_path, recorded, size):
    async def before(pilot):
        await _settle(pilot)

    assert snap_compare(_app(tmp_path, recorded), terminal_size=size, run_before=before)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_teach_screen_after_scripted_recording(snap_compare, tmp_path, recorded, size):
    async def before(pilot):
        app = pilot.app
        await pilot.press("2", "n")
        await pilot.pause()
        await pilot.press("enter")  # new session demo-1213-0930
        await pilot.press("p")  # connect the twin and record its scripted demonstration
        for _ in range(600):
            if app.session.has_demo() and app.rigctl._rec_result is not None:
                break
            await pilot.pause(0.05)
        await pilot.pause(0.3)
        await _settle(pilot)

    assert snap_compare(_app(tmp_path, recorded), terminal_size=size, run_before=before)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_author_screen_with_template(snap_compare, tmp_path, recorded, size):
    async def before(pilot):
        await pilot.press("3")
        await pilot.pause()
        await pilot.press("j", "j", "t")  # cursor to keypoint 2, open the class list
        await pilot.pause()
        await pilot.press("2")  # pick the second class
        await _settle(pilot)

    assert snap_compare(_app(tmp_path, recorded), terminal_size=size, run_before=before)


def test_author_preview_80x24(snap_compare, tmp_path, recorded):
    async def before(pilot):
        await pilot.press("3")
        await pilot.pause()
        await pilot.press("v")
        await pilot.pause()
        await pilot.press("enter")  # sphere:70:34, not moved
        await _settle(pilot)

    assert snap_compare(_app(tmp_path, recorded), terminal_size=(80, 24), run_before=before)


def test_teach_help_80x24(snap_compare, tmp_path, recorded):
    async def before(pilot):
        await pilot.press("2", "question_mark")
        await _settle(pilot)

    assert snap_compare(_app(tmp_path, recorded), terminal_size=(80, 24), run_before=before)
