"""A firmware emulator for the skin on a pseudo-terminal, so the serial path (pyserial, a real tty,
the parser, the counters) can be exercised without the hardware.

``SkinEmulator(source).start()`` opens a pty (``os.openpty``, raw mode), and on its own thread
answers ``R0``/``S1``/``S0`` like the firmware (``serial_protocol``) and, while streaming, writes
one reading per period from ``source``. With ``corrupt_rate`` > 0 it garbles that fraction of the
lines, choosing among ``CORRUPTIONS``, and counts exactly what it did in ``stats`` so a test can
compare them with the host's counters. Every corruption it makes is detectable by the host's
checks (it never cuts a line inside its last number: see ``serial_protocol`` on the missing
checksum).

Sources: ``ArraySource`` (rows of counts, e.g. a session's demo.csv), ``TwinSource`` (the twin's
skin during scripted grasps, stepped in simulated time). Pure standard library + numpy; the twin is
imported only by ``TwinSource``. Must not import pyserial (the emulator is the device side), torch
or Textual.

Reset behaviour: ``R0`` is answered with ``received``, then (as if the board had rebooted)
streaming stops and ``Skin Sense`` is sent; there is no ``done`` for a reset.
"""

from __future__ import annotations

import csv
import errno
import math
import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from teachtool.rig import serial_protocol as proto
from teachtool.types import N_CHANNELS

#: Ways a line can be garbled.
CORRUPTIONS = ("truncate", "field_count", "non_numeric", "out_of_range", "merged")


@dataclass
class EmulatorStats:
    """What the emulator did. ``frames_sent``: readings taken from the source and put on the
    wire (good or garbled); ``good_lines``: readings sent intact; ``bad_lines``: garbled lines
    (a merged line counts once); ``frames_in_bad_lines``: readings inside garbled lines (a merged
    line holds two); ``corrupted``: bad lines by kind; ``overflowed``: readings not written
    because the pty buffer was full (nobody reading)."""

    frames_sent: int = 0
    good_lines: int = 0
    bad_lines: int = 0
    frames_in_bad_lines: int = 0
    overflowed: int = 0
    commands: list = field(default_factory=list)
    corrupted: dict = field(default_factory=lambda: {k: 0 for k in CORRUPTIONS})

    def to_dict(self) -> dict:
        return {"frames_sent": self.frames_sent, "good_lines": self.good_lines,
                "bad_lines": self.bad_lines, "frames_in_bad_lines": self.frames_in_bad_lines,
                "overflowed": self.overflowed, "commands": list(self.commands),
                "corrupted": dict(self.corrupted)}


class ArraySource:
    """Rows of (32,) counts, played in order (looping when ``loop``)."""

    def __init__(self, counts: np.ndarray, loop: bool = True):
        counts = np.asarray(counts)
        if counts.ndim != 2 or counts.shape[1] != N_CHANNELS or len(counts) == 0:
            raise ValueError(f"source counts must be (N, {N_CHANNELS}) with N > 0, got "
                             f"{counts.shape}")
        ok = np.all(np.isfinite(counts), axis=1)
        self.counts = np.rint(counts[ok]).astype(np.int64)
        if len(self.counts) == 0:
            raise ValueError("source has no rows with all 32 skin values")
        self.loop = loop
        self._i = 0

    def next(self) -> np.ndarray | None:
        if self._i >= len(self.counts):
            if not self.loop:
                return None
            self._i = 0
        row = self.counts[self._i]
        self._i += 1
        return row

    def close(self) -> None:
        pass


class TwinSource:
    """Counts from the MuJoCo twin's skin, one per twin frame (the twin's skin runs at 10 Hz of
    simulated time; the emulator's ``rate_hz`` only sets how fast they go out on the wire).

    With ``scripted`` the twin's scripted operator performs a grasp, then the next one with the
    next seed, so the stream shows contact; otherwise the hand rests at its home pose."""

    def __init__(self, seed: int = 0, scripted: bool = True):
        from teachtool.rig.factory import RigOptions, make_rig

        self.rig = make_rig("twin", options=RigOptions(seed=seed))
        self.rig.connect()
        self.rig.skin.start_stream()
        self.seed = int(seed)
        self.scripted = scripted and hasattr(self.rig, "start_scripted_demo")
        self._demo_end = None
        self._buf: list[np.ndarray] = []

    def _start_demo(self) -> None:
        self.rig.prepare_trial(self.seed)
        demo = self.rig.start_scripted_demo(self.seed)
        self._demo_end = self.rig.clock.now() + float(demo.duration_s)
        self.seed += 1

    def next(self) -> np.ndarray | None:
        clock = self.rig.clock
        for _ in range(1000):  # at most 10 s of simulated time without a frame
            if self._buf:
                return self._buf.pop(0)
            if self.scripted and (self._demo_end is None or clock.now() >= self._demo_end):
                self._start_demo()
            clock.sleep_until(clock.now() + 0.01)
            self._buf.extend(np.asarray(f.counts, dtype=np.int64)
                             for f in self.rig.skin.read_frames())
        return None

    def close(self) -> None:
        try:
            self.rig.disconnect()
        except Exception:
            pass


def load_session_skin(arg: str, sessions_dir=None) -> np.ndarray:
    """Skin counts (N, 32) of a session's demonstration, or of a demo/legacy CSV file.

    Uses ``teachtool.session`` when it is available; otherwise reads the CSV directly: a header
    with columns ``s0``..``s31``, or the legacy ``_data.csv`` layout (skin in the last 32 of 46
    columns; short rows skipped)."""
    from teachtool.errors import UserError

    p = Path(arg)
    if p.is_file():
        return _read_skin_csv(p)
    from teachtool import config

    sess = config.resolve_session(arg, sessions_dir)
    try:
        from teachtool.session import Session
    except ImportError:
        Session = None
    if Session is not None and sess.is_dir():
        rec = Session.open(sess).load_demo()
        return np.asarray(rec.skin)
    csv_path = sess / "demo.csv"
    if not csv_path.is_file():
        raise UserError(f"{arg}: no session folder with a demo.csv and no such CSV file")
    return _read_skin_csv(csv_path)


def _read_skin_csv(path: Path) -> np.ndarray:
    from teachtool.errors import FileFormatError

    with open(path, "rb") as fb:
        head = fb.read(8192)
    if b"\0" in head:
        raise FileFormatError(path, "binary data (NUL bytes), not a CSV text file; expected a "
                                    "session's demo.csv or a legacy _data.csv")
    try:
        return _parse_skin_csv(path)
    except UnicodeDecodeError as e:
        raise FileFormatError(path, f"not UTF-8 text at byte {e.start}; expected a CSV text "
                                    "file (a session's demo.csv or a legacy _data.csv)") from None
    except csv.Error as e:
        raise FileFormatError(path, f"not a readable CSV file ({e})") from None


def _parse_skin_csv(path: Path) -> np.ndarray:
    from teachtool.errors import FileFormatError

    rows: list[list[float]] = []
    with open(path, newline="", encoding="utf-8") as fh:
        lines = (ln for ln in fh if not ln.startswith("#"))
        reader = csv.reader(lines)
        header = next(reader, None)
        if header is None:
            raise FileFormatError(path, "empty file")
        names = [h.strip() for h in header]
        skin_cols = [names.index(f"s{i}") for i in range(N_CHANNELS)] \
            if all(f"s{i}" in names for i in range(N_CHANNELS)) else None
        for lineno, row in enumerate(reader, start=2):
            if skin_cols is not None:
                vals = [row[c] for c in skin_cols if c < len(row)]
            elif len(row) == 46:  # legacy _data.csv: 14 leading columns then 32 skin values
                vals = row[14:]
            else:
                continue
            if len(vals) != N_CHANNELS or any(v.strip() == "" for v in vals):
                continue
            try:
                row_vals = [float(v) for v in vals]
            except ValueError as e:
                raise FileFormatError(path, f"skin value is not a number ({e})",
                                      line=lineno) from None
            if not all(math.isfinite(v) for v in row_vals):
                raise FileFormatError(path, "skin value is not a finite number", line=lineno)
            rows.append(row_vals)
    if not rows:
        raise FileFormatError(path, "no rows with 32 skin values")
    return np.array(rows)


class SkinEmulator:
    """The firmware on a pty. ``start()`` returns the slave path (e.g. ``/dev/pts/5``) to open
    with pyserial; ``stop()`` closes it (``unplug()`` too, like pulling the cable: the host then
    sees a port error).

    rate_hz: readings per second while streaming. corrupt_rate: fraction of lines garbled.
    seed: seeds the corruption draws. device_period_ms: device timestamp step per reading
    (default 1000 / rate_hz, as a ``millis()`` clock). keep_log: keep (device_t, counts) of every
    intact reading in ``sent`` (for tests). max_frames: stop streaming after this many readings.
    """

    def __init__(self, source, rate_hz: float = 10.0, corrupt_rate: float = 0.0, seed: int = 0,
                 device_period_ms: float | None = None, keep_log: bool = False,
                 max_frames: int | None = None, kinds: tuple[str, ...] = CORRUPTIONS):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if not 0.0 <= corrupt_rate <= 1.0:
            raise ValueError(f"corrupt_rate must be in [0, 1], got {corrupt_rate}")
        unknown = set(kinds) - set(CORRUPTIONS)
        if unknown:
            raise ValueError(f"unknown corruption kinds {sorted(unknown)}; known {CORRUPTIONS}")
        self.source = source
        self.rate_hz = float(rate_hz)
        self.corrupt_rate = float(corrupt_rate)
        self.kinds = tuple(kinds)
        self.rng = np.random.default_rng(seed)
        self.device_period_ms = (1000.0 / rate_hz) if device_period_ms is None else device_period_ms
        self.keep_log = keep_log
        self.max_frames = max_frames
        self.stats = EmulatorStats()
        self.sent: list[tuple[float, np.ndarray]] = []
        self.path: str | None = None
        self._master = self._slave = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._streaming = False
        self._frame_i = 0
        self._pending = b""
        self._held: bytes | None = None  # first half of a merged line
        self.finished = threading.Event()  # set once max_frames readings went out

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> str:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing, no CR/LF translation
        tty.setraw(self._master)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        # The slave stays open here so the master never sees EIO between host opens.
        self._thread = threading.Thread(target=self._run, name="skin-emulator", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        for name in ("_master", "_slave"):
            fd = getattr(self, name)
            setattr(self, name, None)
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        try:
            self.source.close()
        except Exception:
            pass

    def unplug(self) -> None:
        """Pull the cable: close both ends; the host's next read fails."""
        self.stop()

    def __enter__(self) -> "SkinEmulator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ device loop
    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = time.monotonic()
        inbuf = b""
        while not self._stop.is_set():
            timeout = max(0.0, next_t - time.monotonic()) if self._streaming else 0.05
            try:
                r, _, _ = select.select([self._master], [], [], timeout)
            except (OSError, ValueError):
                return
            if r:
                try:
                    inbuf += os.read(self._master, 1024)
                except BlockingIOError:
                    pass
                except OSError as e:
                    if e.errno == errno.EIO:
                        time.sleep(0.01)
                        continue
                    return
                while b"\n" in inbuf:
                    line, inbuf = inbuf.split(b"\n", 1)
                    self._on_command(line)
            self._flush()
            if self._streaming and time.monotonic() >= next_t:
                self._emit_reading()
                next_t += period
                if time.monotonic() - next_t > 1.0:  # fell far behind (suspended): resync
                    next_t = time.monotonic() + period
            elif not self._streaming:
                next_t = time.monotonic()

    def _on_command(self, raw: bytes) -> None:
        cmd = proto.decode_command(raw)
        if cmd is None:
            return  # the firmware ignores what it cannot parse
        with self._lock:
            self.stats.commands.append(cmd)
        self._send(proto.ACK_RECEIVED.encode() + proto.LINE_END)
        if cmd == proto.CMD_RESET:
            self._streaming = False
            self._held = None
            self._frame_i = 0  # a reboot restarts the device clock
            self._send(proto.BANNER.encode() + proto.LINE_END)
            return
        if cmd == proto.CMD_START:
            self._streaming = True
        elif cmd == proto.CMD_STOP:
            self._streaming = False
            if self._held is not None:  # a half-merged line goes out as it was begun
                self._send(self._held + proto.LINE_END)
                self._held = None
        self._send(proto.ACK_DONE.encode() + proto.LINE_END)

    def _send(self, data: bytes) -> None:
        """Queue ``data`` behind anything still unwritten and write what the pty takes."""
        self._pending += data
        self._flush()

    def _flush(self) -> None:
        while self._pending:
            try:
                n = os.write(self._master, self._pending)
            except BlockingIOError:
                return
            except OSError:
                return
            self._pending = self._pending[n:]

    def _emit_reading(self) -> None:
        if self.max_frames is not None and self._frame_i >= self.max_frames:
            self._streaming = False
            self.finished.set()
            return
        counts = self.source.next()
        if counts is None:
            self._streaming = False
            self.finished.set()
            return
        device_t = round(self._frame_i * self.device_period_ms, 3)
        line = proto.format_reading(device_t, counts)
        corrupt = self.corrupt_rate > 0 and self.rng.random() < self.corrupt_rate
        kind = self.kinds[int(self.rng.integers(len(self.kinds)))] if corrupt else None
        if self._pending:  # nobody is reading: the line is lost, as on a full UART buffer
            self._flush()
            if self._pending:
                with self._lock:
                    self.stats.overflowed += 1
                self._frame_i += 1
                return
        with self._lock:
            self._frame_i += 1
            self.stats.frames_sent += 1
            if self._held is not None:
                # Second half of a merged line: the first reading lost its line end.
                self._send(self._held + line)
                self._held = None
                self.stats.frames_in_bad_lines += 1
                return
            if kind == "merged":
                self._held = line[: -len(proto.LINE_END)]
                self.stats.bad_lines += 1
                self.stats.frames_in_bad_lines += 1
                self.stats.corrupted["merged"] += 1
                if self.max_frames is not None and self._frame_i >= self.max_frames:
                    self._send(self._held + proto.LINE_END)  # no second half will come
                    self._held = None
                return
            if kind is not None:
                line = self._garble(line, kind)
                self.stats.bad_lines += 1
                self.stats.frames_in_bad_lines += 1
                self.stats.corrupted[kind] += 1
            else:
                self.stats.good_lines += 1
                if self.keep_log:
                    self.sent.append((device_t, np.asarray(counts, dtype=np.int64).copy()))
            self._send(line)

    def _garble(self, line: bytes, kind: str) -> bytes:
        body = line[: -len(proto.LINE_END)].decode("ascii")
        fields = body.split("\t")
        rng = self.rng
        if kind == "truncate":
            # Cut before the last tab, so the line is short of fields (detectable).
            last_tab = body.rfind("\t")
            cut = int(rng.integers(1, last_tab))
            out = body[:cut]
        elif kind == "field_count":
            i = int(rng.integers(2, len(fields)))
            if rng.random() < 0.5:
                del fields[i]
            else:
                fields.insert(i, fields[i])
            out = "\t".join(fields)
        elif kind == "non_numeric":
            i = int(rng.integers(1, len(fields)))
            tok = fields[i]
            j = int(rng.integers(0, len(tok)))
            fields[i] = tok[:j] + "x?#"[int(rng.integers(3))] + tok[j + 1:]
            out = "\t".join(fields)
        elif kind == "out_of_range":
            i = int(rng.integers(2, len(fields)))
            fields[i] = str(int(rng.choice([-1 - int(rng.integers(100)),
                                            65536 + int(rng.integers(10000))])))
            out = "\t".join(fields)
        else:  # pragma: no cover - merged is handled by the caller
            raise ValueError(kind)
        return out.encode("ascii") + proto.LINE_END
