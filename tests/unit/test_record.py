"""Recorder tests on a fake rig (no MuJoCo): pairing rule, missing/late/dropped frames, stopping,
callbacks, metadata, and crash safety under kill -9."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from teachtool.record import JitterStats, Recorder, phase_boundaries_to_samples, record_demo
from teachtool.session import SampleWriter, Session, read_samples_csv

from fakes import make_fake_rig


def _record(tmp_path, duration_s=3.0, rate_hz=10.0, **skin_kw):
    rig = make_fake_rig(**skin_kw)
    rig.connect()
    rec = Recorder(rig, rate_hz)
    with SampleWriter(tmp_path / "d.csv") as w:
        st = rec.run(w, duration_s=duration_s)
    return rig, st, read_samples_csv(tmp_path / "d.csv")


def test_aligned_stream_every_row_has_its_own_frame(tmp_path):
    rig, st, r = _record(tmp_path)
    assert st.samples == len(r) == 31  # t = 0.0 .. 3.0 inclusive
    assert st.missing_frames == 0 and st.superseded_frames == 0 and st.dropped_frames == 0
    assert st.stopped_by == "duration"
    np.testing.assert_allclose(r.t_s, np.arange(31) / 10.0, atol=1e-9)
    for k in range(31):
        np.testing.assert_array_equal(r.skin[k], rig.skin.counts_for(k))
    assert list(r.n) == list(range(31))


def test_missing_frame_writes_empty_skin_and_is_counted(tmp_path):
    rig, st, r = _record(tmp_path, missing={5, 6})
    assert st.missing_frames == 2
    assert np.isnan(r.skin[5]).all() and np.isnan(r.skin[6]).all()
    np.testing.assert_array_equal(r.skin[7], rig.skin.counts_for(7))
    assert r.missing_skin.sum() == 2
    assert any("without a skin reading" in w for w in r.warnings)


def test_late_frame_is_not_repeated_and_superseded_is_counted(tmp_path):
    # frame 5 arrives 50 ms late (at 0.55 s): tick 5 has nothing, tick 6 gets frames 5 and 6
    rig, st, r = _record(tmp_path, late={5: 0.05})
    assert st.missing_frames == 1 and st.superseded_frames == 1
    assert np.isnan(r.skin[5]).all()
    np.testing.assert_array_equal(r.skin[6], rig.skin.counts_for(6))
    # no frame content appears in two rows
    good = r.skin[~r.missing_skin]
    assert len({tuple(x) for x in good}) == len(good)


def test_out_of_order_frame_is_ignored(tmp_path):
    # frame 5 arrives after frame 6 was already used at tick 6
    rig, st, r = _record(tmp_path, late={5: 0.15})
    assert st.out_of_order_frames == 1
    assert st.missing_frames == 1
    np.testing.assert_array_equal(r.skin[7], rig.skin.counts_for(7))


def test_dropped_frames_come_from_the_stream_counters(tmp_path):
    rig, st, r = _record(tmp_path, dropped={10, 11, 12})
    assert st.dropped_frames == 3
    assert st.missing_frames == 3


def test_fast_stream_uses_newest_frame(tmp_path):
    rig = make_fake_rig(rate_hz=30.0)
    rig.connect()
    with SampleWriter(tmp_path / "f.csv") as w:
        st = Recorder(rig, 10.0).run(w, duration_s=2.0)
    r = read_samples_csv(tmp_path / "f.csv")
    assert st.missing_frames == 0
    assert st.superseded_frames == 2 * (st.samples - 1)
    np.testing.assert_array_equal(r.skin[4], rig.skin.counts_for(12))


def test_tick_phase_follows_first_frame(tmp_path):
    # frames at 0.05, 0.15, ...: the ticks follow them, so every row gets its own frame
    rig, st, r = _record(tmp_path, offset_s=0.05)
    assert st.synced and st.missing_frames == 0 and st.samples == 31
    np.testing.assert_array_equal(r.skin[0], rig.skin.counts_for(0))
    np.testing.assert_array_equal(r.skin[3], rig.skin.counts_for(3))


def test_without_sync_first_tick_has_no_frame(tmp_path):
    rig = make_fake_rig(offset_s=0.05)
    rig.connect()
    with SampleWriter(tmp_path / "d.csv") as w:
        st = Recorder(rig, 10.0).run(w, duration_s=3.0, sync_timeout_s=None)
    r = read_samples_csv(tmp_path / "d.csv")
    assert st.missing_frames == 1 and np.isnan(r.skin[0]).all()  # nothing had arrived at t=0
    np.testing.assert_array_equal(r.skin[3], rig.skin.counts_for(2))


def test_realtime_phase_tolerates_arrival_jitter(tmp_path):
    # a real-time clock: ticks sit half a period after the frames, so frames arriving up to
    # 45 ms late still land in their own tick
    rng = np.random.default_rng(5)
    late = {k: float(rng.uniform(0, 0.045)) for k in range(1, 40)}
    rig = make_fake_rig(late=late)
    rig.clock.realtime = True
    rig.connect()
    with SampleWriter(tmp_path / "d.csv") as w:
        st = Recorder(rig, 10.0).run(w, duration_s=3.0)
    r = read_samples_csv(tmp_path / "d.csv")
    assert st.missing_frames == 0 and st.superseded_frames == 0
    for k in range(len(r)):
        np.testing.assert_array_equal(r.skin[k], rig.skin.counts_for(k))


def test_silent_skin_times_out_and_counts_every_tick(tmp_path):
    rig = make_fake_rig(missing=set(range(1000)))
    rig.connect()
    with SampleWriter(tmp_path / "d.csv") as w:
        st = Recorder(rig, 10.0).run(w, duration_s=1.0, sync_timeout_s=0.5)
    assert not st.synced and st.samples == 11 and st.missing_frames == 11


def test_rate_is_configurable(tmp_path):
    rig, st, r = _record(tmp_path, duration_s=1.0, rate_hz=20.0)
    assert st.samples == 21
    np.testing.assert_allclose(np.diff(r.t_s), 0.05, atol=1e-9)


def test_stop_event_from_callback_and_latest(tmp_path):
    rig = make_fake_rig()
    rig.connect()
    ev = threading.Event()
    seen = []

    def cb(sample, st):
        seen.append(sample.n)
        if st.samples == 7:
            ev.set()

    rec = Recorder(rig, 10.0, stop_event=ev, on_sample=cb)
    with SampleWriter(tmp_path / "d.csv") as w:
        st = rec.run(w)
    assert st.samples == 7 and st.stopped_by == "stop"
    assert seen == list(range(7)) and rec.latest.n == 6


def test_worker_thread_stops_on_event(tmp_path):
    rig = make_fake_rig(realtime=True)
    rig.connect()
    ev = threading.Event()
    got = threading.Event()
    rec = Recorder(rig, 50.0, stop_event=ev, on_sample=lambda s, st: got.set())
    w = SampleWriter(tmp_path / "d.csv")
    out = {}
    th = threading.Thread(target=lambda: out.update(st=rec.run(w)))
    th.start()
    assert got.wait(10.0)
    ev.set()
    th.join(10.0)
    w.close()
    assert not th.is_alive()
    assert out["st"].stopped_by == "stop" and out["st"].realtime
    assert len(read_samples_csv(tmp_path / "d.csv")) == out["st"].samples >= 1


def test_jitter_stats_percentiles():
    j = JitterStats()
    for ms in range(1, 101):  # 1..100 ms
        j.add(ms / 1000.0)
    s = j.summary()
    assert 49.9 <= s["jitter_p50_ms"] <= 50.02
    assert 98.9 <= s["jitter_p99_ms"] <= 99.02
    assert s["jitter_max_ms"] == pytest.approx(100.0)
    assert JitterStats().summary()["jitter_p99_ms"] == 0.0


def test_phase_boundaries_conversion():
    pb = {"reach": 0, "grasp": 40, "lift": 100}
    assert phase_boundaries_to_samples(pb, 10.0, 10.0) == pb
    assert phase_boundaries_to_samples(pb, 10.0, 20.0) == {"reach": 0, "grasp": 80, "lift": 200}
    assert phase_boundaries_to_samples(pb, 10.0, 10.0, samples=50)["lift"] == 49


def test_record_demo_scripted_writes_meta(tmp_path):
    rig = make_fake_rig()
    rig.connect()
    s = Session.create(tmp_path, "s1", {"rig": "fake", "object": "sphere:60:34", "seed": 3})
    st = record_demo(rig, s, scripted_seed=3)
    assert rig.demo_seed == 3
    assert st.samples == 31
    assert rig.arm.free_drive_starts == 1 and not rig.arm.free_drive_active
    s2 = Session.open(s.path)
    assert s2.meta["samples"] == 31 and s2.meta["status"] == "complete"
    assert s2.meta["phase_boundaries"] == {"reach": 0, "grasp": 10, "release": 25}
    assert s2.meta["duration_s"] == pytest.approx(3.0)
    assert s2.meta["rig_info"] == {"fake": True}
    assert len(s2.load_demo()) == 31


def test_record_demo_error_in_callback_still_closes_and_ends_free_drive(tmp_path):
    rig = make_fake_rig()
    rig.connect()
    s = Session.create(tmp_path, "s1", {})

    def boom(sample, st):
        if st.samples == 4:
            raise RuntimeError("ui went away")

    with pytest.raises(RuntimeError):
        record_demo(rig, s, duration_s=10.0, on_sample=boom)
    assert not rig.arm.free_drive_active
    s2 = Session.open(s.path)
    assert s2.meta["status"] == "error" and s2.meta["samples"] == 4
    assert len(s2.load_demo()) == 4


def test_record_demo_without_script_on_rig_without_one(tmp_path):
    from teachtool.errors import UserError
    from teachtool.rig.base import Rig

    fr = make_fake_rig()
    rig = Rig(arm=fr.arm, skin=fr.skin, clock=fr.clock, kind="plain")
    rig.connect()
    s = Session.create(tmp_path, "s1", {})
    with pytest.raises(UserError, match="scripted"):
        record_demo(rig, s, scripted_seed=1)
    assert not rig.arm.free_drive_active


_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from fakes import make_fake_rig
    from teachtool.record import record_demo
    from teachtool.session import Session
    rig = make_fake_rig(realtime=True)
    rig.connect()
    s = Session.create({root!r}, "crash", {{"rig": "fake"}})
    def cb(sample, st):
        print(st.samples, flush=True)
    record_demo(rig, s, rate_hz=50.0, on_sample=cb)
""")


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")
def test_kill_9_leaves_readable_session(tmp_path):
    code = _CHILD.format(tests=str(Path(__file__).parents[1]), root=str(tmp_path))
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    last = 0
    try:
        for line in p.stdout:
            last = int(line)
            if last >= 40:
                break
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(30)
    assert last >= 40
    s = Session.open(tmp_path / "crash")
    # the metadata never got its final update; its recorder is gone, so it reads as aborted
    assert 'status = "recording"' in (s.path / "session.toml").read_text()
    assert s.meta["status"] == "aborted" and s.stale_marker
    assert "is gone" in s.meta["abort_reason"]
    rec = s.load_demo()
    # every row the child reported as written is there (flushed per row; at 50 Hz a second is
    # 50 rows, so "missing at most the last second" holds with a wide margin)
    assert len(rec) >= last
    assert list(rec.n) == list(range(len(rec)))
    from teachtool.session import list_sessions
    summ = list_sessions(tmp_path)[0]
    assert summ["incomplete"] and summ["samples"] >= len(rec)


def test_recorder_memory_is_flat(tmp_path):
    import tracemalloc

    rig = make_fake_rig()
    rig.connect()
    s = Session.create(tmp_path, "m", {})
    snaps = {}

    def cb(sample, st):
        if st.samples in (200, 2000):
            snaps[st.samples] = tracemalloc.take_snapshot()

    tracemalloc.start()
    try:
        record_demo(rig, s, duration_s=250.0, on_sample=cb)
    finally:
        tracemalloc.stop()
    diff = snaps[2000].compare_to(snaps[200], "filename")
    ours = sum(d.size_diff for d in diff
               if d.traceback[0].filename.endswith(("record.py", "session.py")))
    assert ours < 4096, f"recorder/session memory grew {ours} B over 1800 samples"


def test_rig_fault_mid_recording_keeps_rows_and_ends_free_drive(tmp_path):
    from teachtool.rig.base import RigFault

    rig = make_fake_rig()
    rig.connect()
    real = rig.arm.latest_pose
    calls = {"n": 0}

    def flaky():
        calls["n"] += 1
        if calls["n"] > 12:
            raise RigFault("protective stop")
        return real()

    rig.arm.latest_pose = flaky
    s = Session.create(tmp_path, "f", {})
    with pytest.raises(RigFault):
        record_demo(rig, s, duration_s=10.0)
    assert not rig.arm.free_drive_active and rig.arm.free_drive_stops == 1
    s2 = Session.open(s.path)
    assert s2.meta["status"] == "error" and s2.meta["samples"] == 12
    assert len(s2.load_demo()) == 12
