"""The skin firmware's serial line protocol: commands, replies, reading lines, and the checks every
line must pass before it counts as a frame. Pure: numpy only (no pyserial, no threads), shared by
the host (``skin_serial``) and the firmware emulator (``emulator``).

The protocol (kg398/sensing_hand firmware): 115200 baud 8N1, lines end with ``\\r\\n``. After a
reset (``R0\\n``) the device announces ``Skin Sense``. A command is a letter and a digit then
``\\n`` (``S1`` start streaming, ``S0`` stop); the device answers each with ``received``, then
``done`` once carried out. A reading is one line: ``S``, the device timestamp, then 32 values,
tab-separated; the values are ADC counts, integers that may be written as floats (``6529.0``).

The protocol has no checksum: a line cut inside its last number (``...\\t65`` for ``6529.0``) is
indistinguishable from a good one. Every other corruption the checks below catch: wrong field
count (short, long, or two lines run together), non-numbers, non-integers, values outside
0..65535, a bad device timestamp, bytes that are not ASCII.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from teachtool.types import N_CHANNELS

BAUD = 115200
LINE_END = b"\r\n"
BANNER = "Skin Sense"
ACK_RECEIVED = "received"
ACK_DONE = "done"
READING_TAG = "S"
#: Tag, device timestamp, 32 values.
N_FIELDS = 2 + N_CHANNELS
ADC_MIN, ADC_MAX = 0, 65535

CMD_RESET = "R0"
CMD_START = "S1"
CMD_STOP = "S0"


@dataclass(frozen=True)
class Reading:
    """A line that passed every check: device timestamp (firmware units) and (32,) int64 ADC
    counts."""

    device_t: float
    counts: np.ndarray


class BadLine(ValueError):
    """A line that failed a check; ``reason`` says which (for the log and the tests)."""

    def __init__(self, reason: str, line: bytes | str):
        self.reason = reason
        self.line = line
        shown = line if isinstance(line, str) else line.decode("ascii", "replace")
        super().__init__(f"{reason}: {shown[:80]!r}")


def encode_command(cmd: str) -> bytes:
    """``"S1"`` -> ``b"S1\\n"``; a command is one letter and one digit."""
    if len(cmd) != 2 or not cmd[0].isalpha() or not cmd[1].isdigit():
        raise ValueError(f"a command is a letter and a digit (e.g. S1), got {cmd!r}")
    return cmd.encode("ascii") + b"\n"


def decode_command(line: bytes | str) -> str | None:
    """The command in a host line (``b"S1\\n"`` -> ``"S1"``), or None if it is not one."""
    text = line.decode("ascii", "replace") if isinstance(line, bytes) else line
    text = text.strip()
    if len(text) == 2 and text[0].isalpha() and text[1].isdigit():
        return text
    return None


def format_reading(device_t: float, counts, float_style: bool = True) -> bytes:
    """One reading line as the firmware writes it (values as ``6529.0`` when ``float_style``)."""
    vals = np.asarray(counts).reshape(-1)
    if vals.shape != (N_CHANNELS,):
        raise ValueError(f"a reading has {N_CHANNELS} values, got {vals.shape}")
    if float_style:
        body = "\t".join(f"{int(v)}.0" for v in vals)
    else:
        body = "\t".join(str(int(v)) for v in vals)
    t = f"{int(device_t)}" if float(device_t).is_integer() else f"{device_t}"
    return f"{READING_TAG}\t{t}\t{body}".encode("ascii") + LINE_END


def classify(line: bytes | str) -> str:
    """``"empty"``, ``"banner"``, ``"received"``, ``"done"`` or ``"reading"`` (a candidate, still
    to be checked by ``parse_reading``)."""
    if isinstance(line, bytes):
        line = line.decode("ascii", "replace")
    text = line.strip()
    if not text:
        return "empty"
    if text == BANNER:
        return "banner"
    if text == ACK_RECEIVED:
        return "received"
    if text == ACK_DONE:
        return "done"
    return "reading"


def parse_reading(line: bytes | str) -> Reading:
    """Check one reading line and return it; raise ``BadLine`` naming the first failed check."""
    raw = line
    if isinstance(line, bytes):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError:
            raise BadLine("not ASCII", raw) from None
    text = line.rstrip("\r\n")
    if "\r" in text or "\n" in text:
        raise BadLine("line break inside the line", raw)
    fields = text.split("\t")
    if len(fields) != N_FIELDS:
        raise BadLine(f"{len(fields)} fields, expected {N_FIELDS}", raw)
    if fields[0] != READING_TAG:
        raise BadLine(f"first field {fields[0][:10]!r}, expected {READING_TAG!r}", raw)
    try:
        device_t = float(fields[1])
    except ValueError:
        raise BadLine(f"device timestamp {fields[1][:12]!r} is not a number", raw) from None
    if not math.isfinite(device_t) or device_t < 0:
        raise BadLine(f"device timestamp {fields[1][:12]!r} is not a finite number >= 0", raw)
    counts = np.empty(N_CHANNELS, dtype=np.int64)
    for i, tok in enumerate(fields[2:]):
        # float() accepts "nan", "inf", "1e3", "_" separators and surrounding spaces; the firmware
        # writes none of them, so only plain decimal digits with an optional ".0..." pass.
        if not _plain_number(tok):
            raise BadLine(f"value {i} ({tok[:12]!r}) is not a number", raw)
        v = float(tok)
        if not v.is_integer():
            raise BadLine(f"value {i} ({tok[:12]!r}) is not a whole ADC count", raw)
        if not ADC_MIN <= v <= ADC_MAX:
            raise BadLine(f"value {i} ({tok[:12]!r}) outside {ADC_MIN}..{ADC_MAX}", raw)
        counts[i] = int(v)
    return Reading(device_t=device_t, counts=counts)


def _plain_number(tok: str) -> bool:
    if not tok:
        return False
    body = tok[1:] if tok[0] == "-" else tok
    whole, dot, frac = body.partition(".")
    return (whole.isdigit() and whole.isascii()
            and (not dot or (frac.isdigit() and frac.isascii())))


class DropCounter:
    """Counts frames the device sent that never arrived, from gaps in its timestamps.

    The device period is the smallest step seen between consecutive good readings with no bad
    line between them (or ``period`` if given): lost frames only make steps longer, so the
    smallest step is the period, learnt from the first two readings on. A step of k periods
    between two good readings means k - 1 frames are missing; those accounted for by bad lines
    seen in between are not counted again (they are already in ``bad``). A timestamp that goes
    backwards (device reset) counts nothing. Until a period is known nothing is counted.
    """

    def __init__(self, period: float | None = None):
        self.fixed = period
        self.period = period
        self._last_t: float | None = None
        self._bad_since = 0

    def saw_bad(self) -> None:
        self._bad_since += 1

    def reset(self) -> None:
        """Forget the last timestamp (streaming stopped; the next start is not a gap)."""
        self._last_t = None
        self._bad_since = 0

    def good(self, device_t: float) -> int:
        """A good reading arrived; returns how many frames are missing before it."""
        last, self._last_t = self._last_t, device_t
        bad, self._bad_since = self._bad_since, 0
        if last is None:
            return 0
        step = device_t - last
        if step <= 0:
            return 0
        if self.fixed is None and bad == 0 and (self.period is None or step < self.period):
            self.period = step
        if self.period is None:
            return 0
        k = int(round(step / self.period))
        return max(0, k - 1 - bad)
