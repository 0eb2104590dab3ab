"""Pilot tests of the terminal UI flows: sessions, recording on a rig, authoring a template.

Runs headless on the MuJoCo twin in fast mode (simulated time, fixed seeds) with a temporary
sessions folder; a small stand-in rig (``tui_fakes``) covers the failure paths."""

from __future__ import annotations

import asyncio
import datetime as dt

import pytest

from teachtool.session import Session
from teachtool.tui.app import make_app
from teachtool.tui.help import key_label
from teachtool.tui.settings import UiSettings

from fakes import REAL_DATA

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
        app = make_app(st)  # the twin, built by the app's own factory from the settings
        async with app.run_test(size=(120, 40)) as pilot:
            await record_demo(pilot, app)
            sess = Session.open(app.session.path)
            assert sess.meta["status"] == "complete"
            assert sess.meta["samples"] > 50
            assert len(sess.load_demo()) == sess.meta["samples"]
            assert sess.meta["rig"] == "twin" and sess.meta.get("demo") == "scripted"
            # the twin judged its scripted demonstration, and the operator was told
            label = sess.meta["demo_outcome"]["label"]
            notes = [n.message for n in app._notifications]
            assert any(f"judge on the demonstration: {label} (" in m for m in notes), notes
            # free drive was ended by the recorder; the twin stays connected
            assert app.rigctl.rig.arm.free_drive_active is False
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
        app2 = make_app(settings(tmp_path, session=str(path)))
        async with app2.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            assert app2.session.path == path
            await pilot.press("3")
            await pilot.pause()
            m2 = app2.screen.model
            assert [(kp.index, c) for kp, c in zip(m2.keypoints, m2.classes)] == saved
            assert not m2.dirty

    asyncio.run(run())


def test_jog_in_free_drive_moves_the_recorded_wrist(tmp_path):
    async def run():
        app = make_app(settings(tmp_path))
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("n")
            await pilot.pause()
            await pilot.press("enter")
            await pilot.press("c")
            await wait_for(pilot, lambda: app.rigctl.connected)
            await pilot.press("r")
            await wait_for(pilot, lambda: app.rigctl.live().samples > 5)
            for _ in range(4):  # +x four steps of 5 mm
                await pilot.press("l")
                await pilot.pause(0.05)
            await wait_for(pilot, lambda: app.rigctl.live().samples > 200)
            await pilot.press("r")
            await wait_for(pilot, lambda: app.rigctl._rec_result is not None)
            rec = Session.open(app.session.path).load_demo()
            dx_mm = (rec.pose[-1, 0] - rec.pose[0, 0]) * 1000
            assert 15.0 < dx_mm < 25.0
            assert abs(rec.pose[-1, 1] - rec.pose[0, 1]) < 0.002

    asyncio.run(run())


def test_reset_scene_puts_the_object_back_after_a_demonstration(tmp_path):
    """o on the Teach screen: the twin's scene as a trial starts it (the sphere the dowel
    knocked off the plate back in its recess, the wrist at home); refused while recording and on
    a rig that is not the twin."""
    import numpy as np

    from teachtool.rig.base import RigError
    from teachtool.tui.rigctl import RigController

    from fakes import make_fake_rig

    async def run():
        app = make_app(settings(tmp_path))
        async with app.run_test(size=(120, 40)) as pilot:
            await record_demo(pilot, app)
            rig = app.rigctl.rig
            home = rig.home_pose()
            assert np.linalg.norm(rig.sim.object_pos()[:2]) > 0.05  # off the plate
            await pilot.press("o")
            await pilot.pause(0.2)
            assert np.linalg.norm(rig.sim.object_pos()[:2]) < 1e-3
            assert np.allclose(rig.arm.latest_pose().pose[:3], home[:3], atol=2e-3)
            assert any("scene reset" in n.message for n in app._notifications)
            await pilot.press("n")  # a new session, recorded in free drive: no reset then
            await pilot.pause()
            await pilot.press("enter")
            await pilot.pause()
            await pilot.press("r")
            await wait_for(pilot, lambda: app.rigctl.recording)
            await pilot.press("o")
            await pilot.pause(0.1)
            assert any("stop it before resetting" in n.message for n in app._notifications)
            await pilot.press("r")
            await wait_for(pilot, lambda: app.rigctl._rec_result is not None
                           and not app.rigctl.recording)

    asyncio.run(run())
    ctl = RigController(make_fake_rig, seed=0)
    ctl.connect()
    try:
        with pytest.raises(RigError, match="reset by hand"):
            ctl.reset_scene()
    finally:
        ctl.disconnect()


def test_hangup_while_recording_keeps_data_and_ends_free_drive(tmp_path):
    async def run():
        app = make_app(settings(tmp_path))
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("n")
            await pilot.pause()
            await pilot.press("enter")
            await pilot.press("r")  # connects, then records free drive until stopped
            await wait_for(pilot, lambda: app.rigctl.live().samples > 30)
            rig = app.rigctl.rig
            assert rig.arm.free_drive_active
            app.hangup("SIGHUP")  # what the SIGHUP handler runs
            assert not rig.arm.free_drive_active
            assert not app.rigctl.connected
            path = app.session.path
        sess = Session.open(path)
        ui_exit = sess.meta["ui_exit"]
        assert ui_exit["reason"] == "sighup" and ui_exit["was_recording"]
        assert ui_exit["free_drive_was_on"] and ui_exit["free_drive_ended"]
        assert sess.meta["status"] == "stopped"
        rec = sess.load_demo()
        assert len(rec) == sess.meta["samples"] > 30

    asyncio.run(run())


def test_rig_and_file_errors_are_notifications(tmp_path):
    from teachtool.rig.base import RigError

    def broken():
        raise RigError("twin: scene failed to load (test)")

    async def run():
        root = tmp_path / "sessions"
        (root / "broken").mkdir(parents=True)
        (root / "broken" / "session.toml").write_text("name = [unclosed\n")
        app = make_app(settings(tmp_path), rig_factory=broken)
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            await pilot.press("enter")  # open the broken session: refused with a message
            await pilot.pause()
            assert any("broken" in n.message for n in app._notifications)
            assert app.session is None
            await pilot.press("2", "c")
            await wait_for(pilot, lambda: any("scene failed" in n.message
                                              for n in app._notifications))
            assert app.is_running and not app.rigctl.connected
            await pilot.press("l")  # jog while disconnected: a message, not a crash
            await pilot.pause()
            assert any("not connected" in n.message for n in app._notifications)

    asyncio.run(run())


def test_quit_asks_about_unsaved_template(tmp_path):
    src = _recorded_session(tmp_path)

    async def run():
        app = make_app(settings(tmp_path, session=str(src)))
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("3", "A")  # automatic proposal: unsaved
            await pilot.pause()
            assert app.screen.dirty
            await pilot.press("q")
            await pilot.pause()
            assert type(app.screen).__name__ == "AskDialog"
            await pilot.press("n")  # stay
            await pilot.pause()
            assert app.is_running and type(app.screen).__name__ == "AuthorScreen"
            await pilot.press("q")
            await pilot.pause()
            await pilot.press("s")  # save and quit
            await pilot.pause()
        assert Session.open(src).load_template()["keypoints"]

    asyncio.run(run())


def test_help_lists_every_key_of_each_screen(tmp_path):
    async def run():
        app = make_app(settings(tmp_path))
        async with app.run_test(size=(80, 24)) as pilot:
            for key, mode in (("1", "sessions"), ("2", "teach"), ("3", "author")):
                await pilot.press(key)
                await pilot.pause()
                scr = app.screen
                await pilot.press("question_mark")
                await pilot.pause()
                help_scr = app.screen
                assert type(help_scr).__name__ == "HelpScreen"
                listed = {d for _, d in help_scr._screen_rows}
                for b in scr.BINDINGS:
                    assert b.description in listed, (mode, b.key)
                    # every action has a one-byte key (a letter or a printable character)
                    assert any(len(key_label(k.strip())) == 1 for k in b.key.split(",")), \
                        (mode, b.key)
                await pilot.press("escape")
                await pilot.pause()

    asyncio.run(run())


def test_start_opens_sample_else_newest_twin_session(tmp_path):
    from teachtool.tui.app import pick_start_session

    root = tmp_path / "sessions"
    st = settings(tmp_path)
    assert pick_start_session(st) is None
    for name, created, rig in (("old", "2026-01-01T00:00:00+00:00", "twin"),
                               ("new", "2026-06-01T00:00:00+00:00", "twin"),
                               ("real", "2026-07-01T00:00:00+00:00", "ur5:10.0.0.2")):
        s = Session.create(root, name, {"created": created, "rig": rig, "samples": 10})
    assert pick_start_session(st).name == "new"
    Session.create(root, "sample", {"created": "2025-01-01T00:00:00+00:00", "rig": "twin"})
    assert pick_start_session(st).name == "sample"
    assert pick_start_session(settings(tmp_path, session="old")).name == "old"
    del s


def _recorded_session(tmp_path, name="taught"):
    """A session with a scripted twin demonstration, recorded without the UI (fast mode)."""
    from teachtool.record import record_demo
    from teachtool.rig.factory import RigOptions, make_rig

    sess = Session.create(tmp_path / "sessions", name,
                          {"created": FIXED_NOW.isoformat(), "object": "sphere:60:34"})
    rig = make_rig("twin", options=RigOptions(seed=0, realtime=False))
    with rig:
        record_demo(rig, sess, scripted_seed=0)
    return sess.path


LEGACY = REAL_DATA


@pytest.mark.skipif(not (LEGACY / "test_1629809747_data.csv").exists(),
                    reason="real legacy recordings (../shared/data/sensing_hand) not present")
def test_import_legacy_recording_from_sessions_screen(tmp_path):
    from textual.widgets import Input

    async def run():
        app = make_app(settings(tmp_path))
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("i")
            await pilot.pause()
            dlg = app.screen
            dlg.query_one("#f-data", Input).value = str(LEGACY / "test_1629809747_data.csv")
            dlg.query_one("#f-name", Input).value = "legacy-1"
            await pilot.press("enter")
            await pilot.pause()
            assert app.session is not None and app.session.name == "legacy-1"
            assert (app.session.path / "demo.csv").exists()
            table = app.screen.query_one("#sessions-table")
            assert table.row_count == 1
            await pilot.press("3")  # author it: the timeline and proposal work on it too
            await pilot.pause()
            assert app.screen.model is not None and app.screen.model.n > 50
            await pilot.press("A")
            await pilot.pause()
            assert len(app.screen.model.keypoints) >= 2

    asyncio.run(run())


def test_an_error_in_a_key_action_is_a_notification(tmp_path, monkeypatch):
    from teachtool.tui.screen_sessions import SessionsScreen

    def boom(self, step):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(SessionsScreen, "action_cursor", boom, raising=True)

    async def run():
        app = make_app(settings(tmp_path))
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            await pilot.press("j")
            await pilot.pause()
            assert app.is_running
            assert any("simulated bug" in n.message for n in app._notifications)

    asyncio.run(run())


def test_free_drive_toggle_and_quit_while_recording_asks(tmp_path):
    async def run():
        # Paced like the real rig (the UI's default): an unpaced twin recorder holds the GIL,
        # and every key press then waits seconds for the UI to catch up.
        app = make_app(settings(tmp_path, realtime=True))
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("n")
            await pilot.pause()
            await pilot.press("enter", "c")
            await wait_for(pilot, lambda: app.rigctl.connected)
            arm = app.rigctl.rig.arm
            await pilot.press("f")
            assert arm.free_drive_active
            await pilot.press("f")
            assert not arm.free_drive_active
            await pilot.press("r")
            await wait_for(pilot, lambda: app.rigctl.live().samples > 10)
            # While the recorder runs the process is never idle, so a bare pause() waits its
            # whole second-long cap: short fixed pauses and conditions instead.
            await pilot.press("f")  # refused while recording: free drive stays on
            await pilot.pause(0.2)
            assert arm.free_drive_active
            await pilot.press("q")
            await wait_for(pilot, lambda: type(app.screen).__name__ == "AskDialog")
            assert app.rigctl.recording
            await pilot.press("n")
            await wait_for(pilot, lambda: type(app.screen).__name__ != "AskDialog")
            assert app.rigctl.recording
            await pilot.press("q")
            await wait_for(pilot, lambda: type(app.screen).__name__ == "AskDialog")
            await pilot.press("y")  # quit: the recording is stopped and kept
            await pilot.pause(0.2)
            path = app.session.path
        meta = Session.open(path).meta
        assert meta["status"] == "stopped" and meta["ui_exit"]["reason"] == "quit"
        assert meta["ui_exit"]["free_drive_ended"] is True
        assert len(Session.open(path).load_demo()) == meta["samples"] > 10

    asyncio.run(run())


def test_author_preview_shows_taught_adapted_and_delta():
    """The preview (v on Author): per keypoint the taught pose R, the adapted T and Δ in mm and
    degrees, every row within 80 columns."""
    from pathlib import Path

    from teachtool.tui.author_model import AuthorModel
    from teachtool.tui.screen_author import preview_text
    from teachtool.types import ObjectSpec

    sample = Path(__file__).resolve().parents[2] / "sessions" / "sample"
    m = AuthorModel.from_session(Session.open(sample))
    taught, target = ObjectSpec.parse("sphere:60:34"), ObjectSpec.parse("sphere:50:34")
    poses = m.adapted(taught, target)
    lines = preview_text(m, poses, taught.spec, target.spec, (0.0, 0.0)).plain.splitlines()
    assert len(lines) == 2 + len(m.keypoints) and all(len(ln) <= 80 for ln in lines)
    row = lines[2 + 2].split()  # keypoint 2, finger_contact
    assert row[1].startswith("finger_con")
    r_x, t_x = float(row[2]), float(row[5])
    # a smaller sphere: (-2, -0.4), 2 * 5 mm away from the thumb, 0.4 * 5 mm above the centre's
    # height (its rest height -5.19 mm)
    assert t_x - r_x == pytest.approx(10.0, abs=0.11)
    dx, dy, dz, drot = (float(v) for v in row[8:12])
    # "away from the thumb" is the taught tool's axis in the plate plane, a fraction of a degree
    # off base x: 10 mm along it may show as 0.1 mm in y
    assert (dx, dz, drot) == pytest.approx((10.0, -3.2, 0.0), abs=0.06) and abs(dy) <= 0.15
    assert lines[2 + 6].split()[8:12] == ["0.0", "0.0", "0.0", "0.0"]  # release: fixed place


def test_author_sets_the_end_of_the_keyframed_part(tmp_path):
    # b on the Author screen makes the cursor B (--until): shown in the info line, saved in
    # the template, kept on reopening; b at the last sample goes back to the whole demo.
    from teachtool.synthetic_demo import synthetic_demo
    from teachtool.types import Sample

    d = synthetic_demo(200, seed=2)
    root = tmp_path / "sessions"
    s = Session.create(root, "syn", {"rig": "synthetic", "object": "sphere:60:34",
                                     "source": "test"})
    with s.demo_writer() as w:
        for i in range(200):
            w.append(Sample(n=i, t_s=float(d.t_s[i] - d.t_s[0]), pose=d.pose[i], skin=d.skin[i]))

    async def run():
        app = make_app(settings(tmp_path, session=str(s.path)))
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.press("3")
            await pilot.pause()
            m = app.screen.model
            await pilot.press("p")
            await pilot.pause()
            await pilot.press("enter")  # k = 7
            await pilot.pause()
            m.cursor = 130
            await pilot.press("b")
            await pilot.pause()
            assert m.until == 130 and m.keypoints[-1].index == 130
            info = str(app.screen.query_one("#author-info").render())
            assert "keyframed 0..130, then as recorded" in info
            await pilot.press("s")
            await pilot.pause()
        assert Session.open(s.path).load_template()["until"] == 130
        app2 = make_app(settings(tmp_path, session=str(s.path)))
        async with app2.run_test(size=(120, 40)) as pilot:
            await pilot.press("3")
            await pilot.pause()
            m2 = app2.screen.model
            assert m2.until == 130
            await pilot.press("G")  # cursor to the end
            await pilot.press("b")
            await pilot.pause()
            assert m2.until is None and m2.keypoints[-1].index == 199

    asyncio.run(run())
