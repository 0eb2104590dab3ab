"""The skin through pyserial: ``SerialSkin(port, baud)`` speaks the firmware protocol
(``serial_protocol``), validates every line, and queues good frames with host timestamps.

Implements ``teachtool.rig.base.Skin``. Must not import MuJoCo, ur_rtde, torch or Textual.

* **The device thread owns the port**: it reads every line, routes command replies to whoever
  sent the command, checks readings, and pushes good ones to a ``FrameQueue`` stamped with the
  rig clock's time of arrival. Commands are written from the caller's thread (pyserial allows one
  reader and one writer at a time on POSIX ports).
* **Bad lines** (failing any check in ``serial_protocol.parse_reading``) are counted in
  ``counters.bad``, logged, and skipped; the next good line is recorded as usual (lines end at
  ``\\n``, so the stream resynchronises by itself).
* **Sequence numbers** count good frames, plus the frames known to be missing: ``dropped`` is the
  sum of (a) frames the device timestamps say never arrived and were not a bad line (e.g. bytes
  lost in the USB/UART buffers; learnt from the device's own period, see ``DropCounter``), and
  (b) frames the queue discarded because nobody drained it for ``maxlen`` frames. A bad line is
  counted once, in ``bad``, never also in ``dropped``.
* **Unplugging** (a port error while reading) stops the thread. Frames already queued are still
  returned by ``read_frames``; once they are gone, ``read_frames`` raises ``RigFault`` saying the
  device was lost.
* **Zeroing**: ``record_baseline(seconds)`` averages the resting frames that arrive in that time,
  without consuming them, and returns the (32,) baseline in ADC counts for the session to store.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
import time

import numpy as np

from teachtool.rig import serial_protocol as proto
from teachtool.rig.base import Clock, FrameQueue, RigError, RigFault, RigTimeout, Skin, WallClock
from teachtool.types import SkinCounters, SkinFrame

log = logging.getLogger(__name__)


def _open_serial(port: str, baud: int, timeout_s: float):
    import serial  # lazy: pyserial only when a serial skin is used

    try:
        # serial_for_url takes plain device paths and pyserial URLs (loop://, socket://, rfc2217://).
        # exclusive (flock) is POSIX-only; Windows opens COM ports exclusively anyway.
        extra = {"exclusive": True} if os.name == "posix" and "://" not in port else {}
        return serial.serial_for_url(port, baudrate=baud, bytesize=8, parity="N", stopbits=1,
                                     timeout=timeout_s, **extra)
    except (serial.SerialException, OSError, ValueError) as e:
        raise RigFault(f"serial:{port}: cannot open the skin's port ({e}); check the cable, the "
                       "port name, and that no other program holds it") from None


class SerialSkin(Skin):
    """The 32-channel skin on a serial port.

    port: device path or pyserial URL. baud: line rate (115200 for the firmware).
    clock: the rig clock for host timestamps. reply_timeout_s: how long a command may take to be
    answered (``received``/``done``, or ``Skin Sense`` after a reset). device_period: the device
    timestamp step between frames, if known (else learnt). maxlen: frames kept when nobody
    drains. serial_factory: ``(port, baud, timeout_s) -> serial-like`` (tests).
    """

    def __init__(self, port: str, baud: int = proto.BAUD, *, clock: Clock | None = None,
                 reply_timeout_s: float = 3.0, device_period: float | None = None,
                 maxlen: int = 10_000, reset_on_connect: bool = True,
                 serial_factory=None) -> None:
        self.port = port
        self.baud = int(baud)
        self.spec = f"serial:{port}" + (f"@{self.baud}" if self.baud != proto.BAUD else "")
        self._clock = clock or WallClock()
        self.reply_timeout_s = float(reply_timeout_s)
        self.device_period = device_period
        self.maxlen = maxlen
        self.reset_on_connect = reset_on_connect
        self._factory = serial_factory or _open_serial
        self._ser = None
        self._thread: threading.Thread | None = None
        self._stop_evt = threading.Event()
        self._write_lock = threading.Lock()
        self._replies: "queue.Queue[str]" = queue.Queue()
        self._queue = FrameQueue(maxlen)
        self._drops = proto.DropCounter(device_period)
        self._seq = 0
        self._streaming = False
        self._fault: str | None = None
        self._baseline_lock = threading.Lock()
        self._baseline: list[np.ndarray] | None = None
        self.last_bad: str | None = None

    # ------------------------------------------------------------------ connection
    @property
    def is_connected(self) -> bool:
        return self._ser is not None

    def connect(self) -> None:
        if self._ser is not None:
            return
        self._fault = None
        self._ser = self._factory(self.port, self.baud, 0.05)
        try:
            self._ser.reset_input_buffer()
            self._stop_evt.clear()
            self._thread = threading.Thread(target=self._run, name=f"skin-{self.port}",
                                            daemon=True)
            self._thread.start()
            if self.reset_on_connect:
                self._command(proto.CMD_RESET, expect=(proto.BANNER,))
        except BaseException:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        """Stop streaming (best effort) and close the port. Idempotent."""
        ser = self._ser
        if ser is None:
            return
        if self._streaming and self._fault is None:
            try:
                self.stop_stream()
            except RigError as e:
                log.warning("%s: stopping the stream at disconnect: %s", self.spec, e)
        self._stop_evt.set()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)
        try:
            ser.close()
        except Exception as e:
            log.warning("%s: closing the port: %s", self.spec, e)
        self._ser = None
        self._streaming = False

    # ------------------------------------------------------------------ commands
    def _write(self, data: bytes) -> None:
        try:
            with self._write_lock:
                self._ser.write(data)
                self._ser.flush()
        except Exception as e:
            self._set_fault(f"{self.spec}: writing to the skin failed ({e}); is it unplugged?")
            raise RigFault(self._fault) from None

    def _command(self, cmd: str, expect=(proto.ACK_RECEIVED, proto.ACK_DONE)) -> None:
        """Send ``cmd`` and wait for the ``expect`` replies in order (other replies in between
        are ignored: e.g. a reset's ``received`` before the banner)."""
        self._require()
        while not self._replies.empty():  # replies to earlier commands are stale now
            self._replies.get_nowait()
        self._write(proto.encode_command(cmd))
        deadline = time.monotonic() + self.reply_timeout_s
        for want in expect:
            while True:
                left = deadline - time.monotonic()
                if self._fault:
                    raise RigFault(self._fault)
                if left <= 0:
                    raise RigTimeout(f"{self.spec}: no {want!r} from the skin within "
                                     f"{self.reply_timeout_s} s after {cmd}; is the firmware "
                                     "running at this baud rate?")
                try:
                    got = self._replies.get(timeout=min(left, 0.05))
                except queue.Empty:
                    continue
                if got == want:
                    break

    def start_stream(self) -> None:
        self._require()
        self._drops.reset()
        self._command(proto.CMD_START)
        self._streaming = True

    def stop_stream(self) -> None:
        if self._ser is None or not self._streaming:
            return
        self._streaming = False
        self._command(proto.CMD_STOP)
        self._drops.reset()

    # ------------------------------------------------------------------ device thread
    def _run(self) -> None:
        ser = self._ser
        buf = b""
        while not self._stop_evt.is_set():
            try:
                chunk = ser.read(ser.in_waiting or 1)
            except Exception as e:  # SerialException / OSError: unplugged, or port closed under us
                if not self._stop_evt.is_set():
                    self._set_fault(f"{self.spec}: the skin stopped answering ({e}); it was "
                                    "probably unplugged. Frames received before this are kept.")
                return
            if not chunk:
                continue
            t_host = self._clock.now()
            buf += chunk
            while True:
                i = buf.find(b"\n")
                if i < 0:
                    break
                line, buf = buf[: i + 1], buf[i + 1:]
                self._handle(line, t_host)
            if len(buf) > 4096:  # a line that never ends is garbage; count it and move on
                self._bad(buf, "no line end in 4096 bytes")
                buf = b""

    def _handle(self, line: bytes, t_host: float) -> None:
        kind = proto.classify(line)
        if kind == "empty":
            return
        if kind != "reading":
            self._replies.put(line.decode("ascii").strip())
            return
        try:
            r = proto.parse_reading(line)
        except proto.BadLine as e:
            self._bad(line, e.reason)
            return
        missing = self._drops.good(r.device_t)
        self._seq += 1 + missing
        frame = SkinFrame(seq=self._seq, t_s=t_host, counts=r.counts, device_t=r.device_t)
        self._queue.push(frame)
        with self._baseline_lock:
            if self._baseline is not None:
                self._baseline.append(r.counts)

    def _bad(self, line: bytes, reason: str) -> None:
        self._queue.count_bad()
        self._drops.saw_bad()
        self.last_bad = reason
        log.debug("%s: bad line skipped (%s): %r", self.spec, reason, line[:80])

    def _set_fault(self, msg: str) -> None:
        if self._fault is None:
            self._fault = msg
            log.error(msg)

    # ------------------------------------------------------------------ frames
    def read_frames(self) -> list[SkinFrame]:
        """Every good frame since the last call, oldest first. After the device is lost, the
        frames received before are still returned; then RigFault."""
        frames = self._queue.drain()
        if not frames and self._fault:
            raise RigFault(self._fault)
        if not frames:
            self._require()
        return frames

    def latest_frame(self) -> SkinFrame | None:
        return self._queue.latest()

    @property
    def counters(self) -> SkinCounters:
        return self._queue.snapshot_counters()

    @property
    def fault(self) -> str | None:
        return self._fault

    def record_baseline(self, seconds: float = 2.0) -> np.ndarray:
        """Average the frames arriving over ``seconds`` (the hand at rest, nothing touching it):
        the (32,) resting baseline in ADC counts. Starts and stops the stream if it was off.
        Frames stay queued for the recorder."""
        self._require()
        was_streaming = self._streaming
        with self._baseline_lock:
            self._baseline = []
        try:
            if not was_streaming:
                self.start_stream()
            end = self._clock.now() + float(seconds)
            self._clock.sleep_until(end)
        finally:
            with self._baseline_lock:
                got, self._baseline = self._baseline, None
            if not was_streaming and self._streaming:
                self.stop_stream()
        if self._fault:
            raise RigFault(self._fault)
        if not got:
            raise RigTimeout(f"{self.spec}: no skin frames in {seconds} s; cannot record a "
                             "baseline")
        return np.mean(np.stack(got), axis=0)


def probe_serial(port: str, baud: int = proto.BAUD, seconds: float = 1.0,
                 clock: Clock | None = None) -> dict:
    """Reset the skin, stream for ``seconds`` and report what arrived (for ``check-rig``):
    banner seen, frames, bad lines, dropped frames, measured rate (Hz), count range. Nothing is
    recorded."""
    clock = clock or WallClock()
    skin = SerialSkin(port, baud, clock=clock)
    skin.connect()  # raises RigFault / RigTimeout with the reason
    try:
        skin.start_stream()
        t0 = clock.now()
        clock.sleep_until(t0 + seconds)
        frames = skin.read_frames() if skin.counters.received else []
        skin.stop_stream()
        c = skin.counters
    finally:
        skin.disconnect()
    out = {"port": port, "baud": baud, "banner": True, "frames": c.received, "bad": c.bad,
           "dropped": c.dropped, "rate_hz": None, "counts_min": None, "counts_max": None}
    if len(frames) >= 2:
        span = frames[-1].t_s - frames[0].t_s
        out["rate_hz"] = round((len(frames) - 1) / span, 2) if span > 0 else None
    if frames:
        allc = np.stack([f.counts for f in frames])
        out["counts_min"], out["counts_max"] = int(allc.min()), int(allc.max())
    if not frames:
        out["problem"] = f"no readings in {seconds} s after S1"
    return out
