"""The serial protocol's line checks (pure) and SerialSkin over a real pty with the emulator."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from teachtool.rig import serial_protocol as proto
from teachtool.rig.base import NotConnectedError, RigFault, RigTimeout, WallClock
from teachtool.rig.emulator import ArraySource, SkinEmulator
from teachtool.rig.skin_serial import SerialSkin, probe_serial

GOOD = ("S\t1234\t" + "\t".join(f"{6500 + i}.0" for i in range(32))).encode() + b"\r\n"


def _fields(line: bytes) -> list[str]:
    return line.decode().rstrip("\r\n").split("\t")


def _join(fields) -> bytes:
    return "\t".join(fields).encode() + b"\r\n"


# ---------------------------------------------------------------------- protocol
def test_good_line_parses_float_and_int_styles():
    r = proto.parse_reading(GOOD)
    assert r.device_t == 1234.0
    assert r.counts.dtype == np.int64 and r.counts.tolist() == [6500 + i for i in range(32)]
    f = _fields(GOOD)
    f[2:] = [str(6500 + i) for i in range(32)]
    assert proto.parse_reading(_join(f)).counts[0] == 6500
    assert proto.parse_reading(GOOD.decode().replace("\r\n", "\n")).counts[31] == 6531


def _with(i, tok):
    f = _fields(GOOD)
    f[i] = tok
    return _join(f)


@pytest.mark.parametrize("line,reason", [
    (GOOD[:40] + b"\r\n", "fields, expected 34"),
    (_join(_fields(GOOD)[:-1]), "33 fields"),
    (_join(_fields(GOOD) + ["6500.0"]), "35 fields"),
    (GOOD.rstrip(b"\r\n") + GOOD, "fields, expected 34"),  # two readings run together
    (_with(0, "X"), "first field"),
    (_with(1, "12a4"), "device timestamp"),
    (_with(1, "-5"), "device timestamp"),
    (_with(1, "nan"), "device timestamp"),
    (_with(5, "65x9.0"), "not a number"),
    (_with(5, "nan"), "not a number"),
    (_with(5, "inf"), "not a number"),
    (_with(5, "1e3"), "not a number"),
    (_with(5, " 6529"), "not a number"),
    (_with(5, ""), "not a number"),
    (_with(5, "6529.5"), "not a whole ADC count"),
    (_with(5, "65536"), "outside 0..65535"),
    (_with(5, "-1"), "outside 0..65535"),
    (GOOD.replace(b"6510", b"65\xff0"), "not ASCII"),
    (GOOD.replace(b"\t6510", b"\r6510"), "line break inside"),
])
def test_bad_lines_are_rejected_with_a_reason(line, reason):
    with pytest.raises(proto.BadLine, match=reason):
        proto.parse_reading(line)


def test_boundaries_of_the_range_pass():
    assert proto.parse_reading(_with(5, "0")).counts[3] == 0
    assert proto.parse_reading(_with(5, "65535.0")).counts[3] == 65535


def test_classify_commands_and_format_roundtrip():
    assert proto.classify(b"Skin Sense\r\n") == "banner"
    assert proto.classify("received\r\n") == "received"
    assert proto.classify(b"done\r\n") == "done"
    assert proto.classify(b"\r\n") == "empty"
    assert proto.classify(GOOD) == "reading"
    assert proto.encode_command("S1") == b"S1\n"
    assert proto.decode_command(b"R0\n") == "R0" and proto.decode_command(b"hello\n") is None
    with pytest.raises(ValueError):
        proto.encode_command("S10")
    counts = np.arange(32) * 1000
    r = proto.parse_reading(proto.format_reading(40, counts))
    assert r.device_t == 40 and r.counts.tolist() == counts.tolist()


def test_drop_counter_counts_gaps_but_not_bad_lines_twice():
    d = proto.DropCounter()
    assert [d.good(t) for t in (0, 10, 20)] == [0, 0, 0]  # period learnt: 10
    assert d.good(50) == 2  # 30 and 40 never arrived
    d.saw_bad()
    assert d.good(70) == 0  # 60 was the bad line: already counted as bad
    d.saw_bad()
    assert d.good(100) == 1  # merged line: 80 and 90 in one bad line -> one more lost
    assert d.good(5) == 0  # device reset: timestamps restart
    d.reset()
    assert d.good(1000) == 0  # a new stream is not a gap


# ---------------------------------------------------------------------- over a pty
@pytest.fixture
def source_counts():
    rng = np.random.default_rng(7)
    return rng.integers(6300, 6800, size=(120, 32))


def _wait(pred, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not pred():
        time.sleep(0.01)
    return pred()


def test_handshake_commands_and_stream(source_counts):
    with SkinEmulator(ArraySource(source_counts, loop=False), rate_hz=100.0,
                      keep_log=True) as emu:
        skin = SerialSkin(emu.path, clock=WallClock())
        with skin:
            skin.start_stream()
            assert emu.finished.wait(10)
            assert _wait(lambda: skin.counters.received == 120)
            frames = skin.read_frames()
            skin.stop_stream()
        assert emu.stats.commands == ["R0", "S1", "S0"]
    assert [f.seq for f in frames] == list(range(1, 121))
    assert all(f.t_s >= 0 for f in frames)
    np.testing.assert_array_equal(np.stack([f.counts for f in frames]), source_counts)
    assert skin.counters.bad == 0 and skin.counters.dropped == 0


def test_silent_device_times_out_with_a_clear_message():
    master, slave = os.openpty()
    try:
        skin = SerialSkin(os.ttyname(slave), reply_timeout_s=0.3)
        with pytest.raises(RigTimeout, match="no 'Skin Sense' from the skin"):
            skin.connect()
        assert not skin.is_connected
    finally:
        os.close(master)
        os.close(slave)


def test_missing_port_is_a_fault():
    with pytest.raises(RigFault, match="cannot open the skin's port"):
        SerialSkin("/dev/nonexistent-skin-port").connect()
    with pytest.raises(NotConnectedError):
        SerialSkin("/dev/nonexistent-skin-port").read_frames()


def test_unplug_mid_recording_keeps_what_arrived_then_faults(source_counts):
    emu = SkinEmulator(ArraySource(source_counts), rate_hz=100.0, keep_log=True)
    emu.start()
    skin = SerialSkin(emu.path)
    try:
        skin.connect()
        skin.start_stream()
        assert _wait(lambda: skin.counters.received >= 30)
        emu.unplug()
        assert _wait(lambda: skin.fault is not None)
        frames = skin.read_frames()
        assert len(frames) == skin.counters.received >= 30
        assert "unplugged" in skin.fault
        sent = {t: c for t, c in emu.sent}
        for f in frames:
            np.testing.assert_array_equal(f.counts, sent[f.device_t])
        with pytest.raises(RigFault, match="unplugged"):
            skin.read_frames()
    finally:
        skin.disconnect()
        emu.stop()
    assert not skin.is_connected


def test_record_baseline_averages_resting_frames_without_consuming_them():
    rest = np.tile(np.arange(6400, 6432), (50, 1))
    rest[::2] += 2  # alternate +2: the mean is +1
    with SkinEmulator(ArraySource(rest), rate_hz=100.0) as emu:
        with SerialSkin(emu.path) as skin:
            base = skin.record_baseline(0.4)
            frames = skin.read_frames()
    assert base.shape == (32,)
    assert np.all(np.abs(base - (np.arange(6400, 6432) + 1)) <= 1.0)
    assert len(frames) >= 2  # still there for the recorder
    assert emu.stats.commands == ["R0", "S1", "S0"]


def test_queue_overflow_counts_dropped(source_counts):
    with SkinEmulator(ArraySource(source_counts, loop=False), rate_hz=100.0) as emu:
        with SerialSkin(emu.path, maxlen=50) as skin:
            skin.start_stream()
            assert emu.finished.wait(10)
            assert _wait(lambda: skin.counters.received == 120)
            frames = skin.read_frames()
    assert len(frames) == 50 and skin.counters.dropped == 70


def test_probe_serial_reports_rate_and_counters(source_counts):
    with SkinEmulator(ArraySource(source_counts), rate_hz=50.0, corrupt_rate=0.0) as emu:
        info = probe_serial(emu.path, seconds=0.5)
    assert info["banner"] and info["frames"] > 5 and info["bad"] == 0
    assert 6300 <= info["counts_min"] <= info["counts_max"] < 6800
