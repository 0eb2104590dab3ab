"""The session lock (issue 12, section 5): two processes changing a session at once lose
neither change (``tag``, ``label``), and two processes numbering trials get distinct ids."""

from __future__ import annotations

import multiprocessing as mp
import sys
import threading
import time

import pytest

from fakes import make_session, sample_row, trial_meta
from teachtool.cli import main
from teachtool.files import read_toml
from teachtool.session import Session
from teachtool.session.lock import LOCK_FILE, session_lock

#: fork: the children start at once with everything imported (a spawned interpreter would take
#: a second per round to import numpy and scipy, and the two would rarely overlap).
CTX = mp.get_context("fork")
ROUNDS = 10


def _cli_after(barrier, argv):
    barrier.wait()
    sys.exit(main(argv))


def _both(argv_a, argv_b):
    barrier = CTX.Barrier(2)
    ps = [CTX.Process(target=_cli_after, args=(barrier, a)) for a in (argv_a, argv_b)]
    for p in ps:
        p.start()
    for p in ps:
        p.join(120)
    assert [p.exitcode for p in ps] == [0, 0]


def test_two_tags_at_once_lose_neither_change(tmp_path):
    s = make_session(tmp_path)
    base = ["--sessions-dir", str(tmp_path), "tag", s.name]
    classes = ["approach", "finger_contact", "thumb_contact", "lift", "carry", "release"]
    for r in range(ROUNDS):
        a, b = classes[r % 6], classes[(r + 3) % 6]
        _both(base + ["1", a], base + ["2", b])
        kps = read_toml(s.template_path)["keypoints"]
        assert (kps[1]["class"], kps[2]["class"]) == (a, b), f"round {r}: a change was lost"


def test_two_labels_at_once_lose_neither_change(tmp_path):
    s = make_session(tmp_path)
    with s.new_trial(trial_meta(0, r_m=0.0)) as w:
        w.append(sample_row(0))
        w.finish({})
    base = ["--sessions-dir", str(tmp_path), "label", s.name, "0"]
    for r in range(ROUNDS):
        # Two codes the session defines, never the ones the round before left: every write is
        # a change that the history must keep.
        a, b = ("S1", "F1") if r % 2 == 0 else ("F2", "F3")
        _both(base + [a], base + [b])
        meta = Session.open(s.path).load_trial_meta(0)
        seen = [h["label"] for h in meta.get("label_history", [])] + [meta["label"]]
        assert {a, b} <= set(seen[-2:]), f"round {r}: a label was lost ({seen[-3:]})"
    assert len(meta["label_history"]) == 2 * ROUNDS - 1  # every change kept, none lost


def _make_trials(barrier, path, tag, n):
    s = Session.open(path)
    barrier.wait()
    for k in range(n):
        with s.new_trial(trial_meta(tag * 100 + k, r_m=0.0)) as w:
            w.append(sample_row(0))
            w.finish({})


def test_two_processes_numbering_trials_get_distinct_ids(tmp_path):
    s = make_session(tmp_path)
    barrier = CTX.Barrier(2)
    ps = [CTX.Process(target=_make_trials, args=(barrier, s.path, tag, 10)) for tag in (1, 2)]
    for p in ps:
        p.start()
    for p in ps:
        p.join(120)
    assert [p.exitcode for p in ps] == [0, 0]
    s = Session.open(s.path)
    assert s.trial_indices() == list(range(20))
    metas = [s.load_trial_meta(i) for i in range(20)]
    assert [m["index"] for m in metas] == list(range(20))
    assert sorted(m["seed"] for m in metas) == sorted([100 + k for k in range(10)]
                                                      + [200 + k for k in range(10)])
    assert all(m["status"] == "done" for m in metas)


def test_the_lock_is_reentrant_and_excludes_other_threads(tmp_path):
    order = []
    about_to_lock = threading.Event()

    def other():
        about_to_lock.set()
        with session_lock(tmp_path):
            order.append("other")

    with session_lock(tmp_path):
        with session_lock(tmp_path):  # a nested section does not wait for itself
            t = threading.Thread(target=other)
            t.start()
            about_to_lock.wait(30)
            time.sleep(0.05)  # give the other thread the chance to (wrongly) get in
            order.append("first")
    t.join(30)
    assert order == ["first", "other"]
    assert (tmp_path / LOCK_FILE).exists()


def _hold(path, ready, release):
    with session_lock(path):
        ready.set()
        release.wait(60)


def test_a_lock_held_by_another_process_makes_us_wait_and_then_proceed(tmp_path):
    ready, release = CTX.Event(), CTX.Event()
    p = CTX.Process(target=_hold, args=(tmp_path, ready, release))
    p.start()
    try:
        assert ready.wait(60)
        from teachtool.errors import UserError

        with pytest.raises(UserError, match="another teachtool"):
            with session_lock(tmp_path, wait_s=0.0):
                pass
        release.set()
        with session_lock(tmp_path):  # released by the other process: we get it
            pass
    finally:
        release.set()
        p.join(60)


def test_ui_save_refuses_a_template_changed_since_it_was_read(tmp_path, capsys):
    from teachtool.errors import UserError
    from teachtool.tui.author_model import AuthorModel

    s = make_session(tmp_path)
    m = AuthorModel.from_session(s)
    assert main(["--sessions-dir", str(tmp_path), "tag", s.name, "1", "lift"]) == 0
    before = s.template_path.read_bytes()
    with pytest.raises(UserError, match="changed by another program"):
        m.save(s)
    assert s.template_path.read_bytes() == before  # the tag is not overwritten
    m2 = AuthorModel.from_session(Session.open(s.path))
    m2.save(s)  # read after the change: saves, and saves again
    m2.save(s)
    assert read_toml(s.template_path)["keypoints"][1]["class"] == "lift"
