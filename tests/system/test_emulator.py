"""Recording through the firmware emulator: a real pty, real pyserial, the real parser."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rtde_standin import FakeController
from teachtool.rig.base import Rig, WallClock
from teachtool.rig.emulator import (CORRUPTIONS, ArraySource, SkinEmulator, load_session_skin)
from teachtool.rig.skin_serial import SerialSkin
from teachtool.rig.ur5 import UR5Arm

from fakes import REAL_DATA

LEGACY = REAL_DATA
RATE_HZ = 100.0


def _wait(pred, timeout_s=15.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not pred():
        time.sleep(0.01)
    return pred()


def stream_all(counts, corrupt_rate=0.0, seed=0, kinds=CORRUPTIONS):
    """Stream every row once through emulator -> pty -> SerialSkin; return (frames, skin
    counters, emulator)."""
    emu = SkinEmulator(ArraySource(counts, loop=False), rate_hz=RATE_HZ,
                       corrupt_rate=corrupt_rate, seed=seed, keep_log=True, kinds=kinds)
    with emu:
        with SerialSkin(emu.path, clock=WallClock()) as skin:
            skin.start_stream()
            assert emu.finished.wait(30)
            n_expected = emu.stats.good_lines
            assert _wait(lambda: skin.counters.received + skin.counters.bad
                         >= n_expected + emu.stats.bad_lines)
            frames = skin.read_frames()
            skin.stop_stream()
            counters = skin.counters
    return frames, counters, emu


@pytest.fixture(scope="module")
def counts():
    return np.random.default_rng(11).integers(6000, 7000, size=(300, 32))


def test_uncorrupted_stream_is_recorded_exactly(counts):
    frames, c, emu = stream_all(counts)
    got = np.stack([f.counts for f in frames])
    np.testing.assert_array_equal(got, counts)
    assert (c.received, c.bad, c.dropped) == (300, 0, 0)
    assert emu.stats.overflowed == 0


def _check_against_source(frames, counts, emu):
    period = emu.device_period_ms
    for f in frames:
        i = int(round(f.device_t / period))
        np.testing.assert_array_equal(f.counts, counts[i], err_msg=f"frame {f.seq} (row {i})")
    # Sequence numbers leave a gap exactly where a frame was lost without a bad line.
    assert all(b.seq > a.seq for a, b in zip(frames, frames[1:]))


def test_one_percent_corruption_is_counted_and_never_recorded(counts):
    frames, c, emu = stream_all(counts, corrupt_rate=0.01, seed=5)
    st = emu.stats
    assert st.bad_lines >= 2, "seed should corrupt a few lines"  # fixed seed: deterministic
    assert c.bad == st.bad_lines
    assert c.received == st.good_lines == len(frames)
    # A merged line holds two readings: one bad line, one frame lost on top of it. (Overflowed:
    # readings the emulator could not write because the host stalled; normally 0.)
    assert c.dropped == st.frames_in_bad_lines - st.bad_lines + st.overflowed
    assert c.received + c.bad + c.dropped == st.frames_sent + st.overflowed == 300
    _check_against_source(frames, counts, emu)


def test_every_corruption_kind_is_caught(counts):
    frames, c, emu = stream_all(counts, corrupt_rate=0.25, seed=2)
    st = emu.stats
    assert all(st.corrupted[k] > 0 for k in CORRUPTIONS), st.corrupted
    assert c.bad == st.bad_lines and c.received == st.good_lines
    assert c.dropped == st.frames_in_bad_lines - st.bad_lines + st.overflowed
    _check_against_source(frames, counts, emu)


def test_record_demo_through_ur5_standin_and_emulator(tmp_path):
    """The whole real-rig path minus hardware: UR5Arm (stand-in controller) in free drive and a
    SerialSkin on the emulator's pty, recorded by the session recorder."""
    from teachtool.record import record_demo
    from teachtool.session import Session

    src = np.random.default_rng(3).integers(6400, 6700, size=(400, 32))
    clock = WallClock()
    ctrl = FakeController()
    with SkinEmulator(ArraySource(src, loop=False), rate_hz=20.0, corrupt_rate=0.05,
                      seed=1) as emu:
        arm = UR5Arm("192.0.2.10", interfaces=ctrl.interfaces(), clock=clock, stale_timeout_s=2.0)
        rig = Rig(arm=arm, skin=SerialSkin(emu.path, clock=clock), clock=clock,
                  kind=f"ur5:192.0.2.10+serial:{emu.path}")
        session = Session.create(tmp_path, "demo1")
        with rig:
            st = record_demo(rig, session, rate_hz=10.0, duration_s=1.5)
    rec = Session.open(tmp_path / "demo1").load_demo()
    assert len(rec) == st.samples >= 10
    names = ctrl.names("control")
    assert names.index("teachMode") < names.index("endTeachMode")
    ok = ~rec.missing_skin
    assert ok.sum() >= 5
    rows = {tuple(r) for r in src.tolist()}
    for r in rec.skin[ok]:
        assert tuple(int(v) for v in r) in rows  # every recorded value came from the source
    np.testing.assert_allclose(rec.pose[0], ctrl.pose)


def _read_line_with_timeout(stream, timeout_s=20.0):
    import select

    r, _, _ = select.select([stream], [], [], timeout_s)
    assert r, "no output from the emulator"
    return stream.readline().strip()


def test_cli_emulator_from_session_file(tmp_path):
    """``teachtool skin-emulator --from FILE`` in a subprocess: path on stdout, stats at exit."""
    src = np.random.default_rng(4).integers(6000, 7000, size=(40, 32))
    csv = tmp_path / "demo.csv"
    header = ",".join(["n", "t", "x", "y", "z", "rx", "ry", "rz"] + [f"s{i}" for i in range(32)])
    lines = [header] + [",".join([str(i), f"{i / 10:.1f}"] + ["0"] * 6 + [f"{v}.0" for v in row])
                        for i, row in enumerate(src)]
    csv.write_text("\n".join(lines) + "\n")
    stats = tmp_path / "stats.json"
    p = subprocess.Popen([sys.executable, "-m", "teachtool", "skin-emulator", "--from", str(csv),
                          "--rate-hz", "100", "--frames", "40", "--no-loop",
                          "--stats", str(stats)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = _read_line_with_timeout(p.stdout)
        assert path.startswith("/dev/")
        with SerialSkin(path) as skin:
            skin.start_stream()
            assert _wait(lambda: skin.counters.received >= 40)
            frames = skin.read_frames()
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=10) == 0
    finally:
        if p.poll() is None:
            p.kill()
    np.testing.assert_array_equal(np.stack([f.counts for f in frames]), src)
    got = json.loads(stats.read_text())
    assert got["good_lines"] == 40 and got["bad_lines"] == 0
    assert got["commands"] == ["R0", "S1", "S0"]


def test_session_source_reads_demo_csv(tmp_path):
    from teachtool.session import SampleWriter, Session
    from teachtool.types import Sample

    s = Session.create(tmp_path, "s1")
    skin = np.random.default_rng(9).integers(6000, 7000, size=(5, 32)).astype(float)
    with s.demo_writer() as w:
        assert isinstance(w, SampleWriter)
        for i in range(5):
            w.append(Sample(i, i / 10, np.zeros(6), skin[i]))
    np.testing.assert_array_equal(load_session_skin("s1", tmp_path), skin)


@pytest.mark.skipif(not (LEGACY / "test_1629809747_data.csv").exists(),
                    reason="the real recordings in ../shared/data/sensing_hand are not present")
def test_legacy_recording_replays_exactly():
    counts = load_session_skin(str(LEGACY / "test_1629809747_data.csv"))
    assert counts.shape == (69, 32)  # 76 rows, the first 7 without skin
    frames, c, _ = stream_all(counts)
    np.testing.assert_array_equal(np.stack([f.counts for f in frames]), counts.astype(int))
    assert c.bad == 0


def test_emulator_refuses_bad_options():
    src = ArraySource(np.zeros((2, 32)))
    with pytest.raises(ValueError, match="corrupt_rate"):
        SkinEmulator(src, corrupt_rate=1.5)
    with pytest.raises(ValueError, match="rate_hz"):
        SkinEmulator(src, rate_hz=0)
    with pytest.raises(ValueError, match="unknown corruption"):
        SkinEmulator(src, kinds=("bitflip",))
    with pytest.raises(ValueError, match=r"\(N, 32\)"):
        ArraySource(np.zeros((3, 31)))


def test_pty_is_raw():
    import termios

    with SkinEmulator(ArraySource(np.zeros((2, 32)))) as emu:
        fd = os.open(emu.path, os.O_RDWR | os.O_NOCTTY)
        try:
            lflag = termios.tcgetattr(fd)[3]
            assert not lflag & termios.ECHO and not lflag & termios.ICANON
        finally:
            os.close(fd)


def test_twin_source_streams_the_twins_skin():
    from teachtool.rig.emulator import TwinSource

    src = TwinSource(seed=0)
    try:
        rows = [src.next() for _ in range(40)]
    finally:
        src.close()
    assert all(r is not None and r.shape == (32,) for r in rows)
    arr = np.stack(rows)
    assert np.all((arr >= 0) & (arr <= 65535))
    with SkinEmulator(ArraySource(arr, loop=False), rate_hz=RATE_HZ) as emu:  # valid on the wire
        with SerialSkin(emu.path) as skin:
            skin.start_stream()
            assert emu.finished.wait(10)
            assert _wait(lambda: skin.counters.received == 40)
            assert skin.counters.bad == 0


def test_cli_record_twin_arm_serial_skin_through_emulator(tmp_path):
    """``teachtool record --arm twin --skin serial:/dev/pts/N`` records through pyserial."""
    src = np.random.default_rng(8).integers(6400, 6700, size=(200, 32))
    with SkinEmulator(ArraySource(src), rate_hz=20.0) as emu:
        r = subprocess.run([sys.executable, "-m", "teachtool", "record", "--arm", "twin",
                            "--skin", f"serial:{emu.path}", "--session", "viaserial",
                            "--sessions-dir", str(tmp_path), "--duration", "1.0", "--json"],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from teachtool.session import Session

    rec = Session.open(tmp_path / "viaserial").load_demo()
    rows = {tuple(x) for x in src.tolist()}
    ok = ~rec.missing_skin
    assert ok.sum() >= 5
    assert all(tuple(int(v) for v in row) in rows for row in rec.skin[ok])


def test_check_rig_skin_through_emulator(capsys):
    from teachtool.cli import main

    src = np.random.default_rng(5).integers(6400, 6700, size=(100, 32))
    with SkinEmulator(ArraySource(src), rate_hz=50.0, corrupt_rate=0.2, seed=4) as emu:
        rc = main(["check-rig", "--skin", f"serial:{emu.path}", "--seconds", "0.5", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["skin"]["banner"] is True and out["skin"]["frames"] > 5
    assert out["skin"]["bad"] > 0 and rc == 1 and not out["ok"]
    assert any("bad line" in p for p in out["problems"])


def test_check_rig_needs_a_device(capsys):
    from teachtool.cli import main

    assert main(["check-rig"]) == 2
    assert "needs --arm" in capsys.readouterr().err
    assert main(["check-rig", "--skin", "serial:/dev/nonexistent-skin"]) == 1


def test_cli_record_json_reports_the_bad_lines(tmp_path):
    """``record --json`` says how many serial lines failed their checks, so the figure can be
    compared with the emulator's --stats."""
    src = np.random.default_rng(8).integers(6400, 6700, size=(200, 32))
    with SkinEmulator(ArraySource(src), rate_hz=20.0, corrupt_rate=0.3, seed=4) as emu:
        r = subprocess.run([sys.executable, "-m", "teachtool", "record", "--arm", "twin",
                            "--skin", f"serial:{emu.path}", "--session", "bad",
                            "--sessions-dir", str(tmp_path), "--duration", "1.0", "--json"],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["bad_frames"] > 0
