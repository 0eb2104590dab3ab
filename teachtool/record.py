"""The recorder: a fixed sampling clock that pairs the arm's pose and the skin's frames into
samples and appends them, crash-safely, to a session.

Pairing rule (one row per tick, nothing repeated, nothing hidden):

* The recorder first waits (up to ``sync_timeout_s``) for the skin's first frame and sets the
  tick phase from it: ticks are at ``t0 + k / rate_hz`` on the rig's clock with ``t0`` the first
  frame's time on a simulated clock (the twin delivers each frame exactly at its tick), or half
  a period after it on a real-time clock (so arrival jitter of up to half a period never moves a
  frame into the wrong tick). That first frame is row 0's skin. No frame in time: it starts
  anyway and the ticks without frames are counted as below. At each tick the recorder takes the
  arm's newest pose and drains *every* skin frame that arrived since the previous tick.
* The row's skin is the newest of those frames. Each frame is used at most once: a frame is never
  repeated into a second row.
* Frames that arrived in the same tick interval but were superseded by a newer one are counted
  (``superseded_frames``). That is normal when the skin streams faster than the tick rate.
* A tick with no new frame (a late or missing frame) writes the row with empty skin fields and is
  counted (``missing_frames``); a late frame then shows up at the next tick, where it is used if
  it is the newest.
* Frames the stream itself lost (sequence gaps, queue overruns) come from the skin's counters
  (``dropped_frames``). A frame whose sequence number is not newer than one already used (it
  arrived out of order, after its successor) is ignored and counted (``out_of_order_frames``).
* At the first tick, frames older than one period are discarded: they predate the recording.
* If the loop falls behind by a whole period or more (a stalled machine), the missed ticks are
  skipped rather than crammed in late, and counted (``overrun_ticks``); ``t`` shows the gap.

``t`` in a row is the clock time (s since the first tick, rounded to microseconds) right after
the tick's wait returned: on a real rig (or the twin with --realtime) that is wall time and shows
the tick jitter; on the twin in fast mode the physics advances inside ``clock.sleep_until``.

Stopping: ``stop_event`` (a ``threading.Event``) ends the loop at the next tick, so the UI can run
the recorder in a worker thread. The CLI sets that event from its SIGINT/SIGTERM/SIGHUP handlers;
this module installs no handlers. On every exit path free drive is ended (if the recorder started
it) and the sample file is closed and its metadata written.

Must not import mujoco, textual or torch.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from teachtool.errors import StorageError, UserError
from teachtool.files import SpaceReserve, toml_safe
from teachtool.rig.base import Rig, RigError
from teachtool.session import SampleWriter, Session
from teachtool.session.trials import abort_reason
from teachtool.types import DEFAULT_RATE_HZ, N_CHANNELS, Sample

log = logging.getLogger(__name__)


class JitterStats:
    """Tick lateness (actual minus scheduled time) in a fixed histogram, so a long recording
    uses constant memory (160 KB). Resolution 0.01 ms up to 200 ms; later ticks land in the last
    bin (the max is kept exactly; a tick a whole period late is an overrun anyway)."""

    BIN_MS = 0.01
    NBINS = 20_000

    def __init__(self) -> None:
        self._hist = np.zeros(self.NBINS, dtype=np.int64)
        self.count = 0
        self.max_ms = 0.0
        self._sum_ms = 0.0

    def add(self, late_s: float) -> None:
        ms = abs(late_s) * 1000.0
        b = min(int(ms / self.BIN_MS), self.NBINS - 1)
        self._hist[b] += 1
        self.count += 1
        self._sum_ms += ms
        if ms > self.max_ms:
            self.max_ms = ms

    def percentile_ms(self, q: float) -> float:
        """Upper edge of the bin holding the q-th percentile (0..100)."""
        if not self.count:
            return 0.0
        c = np.cumsum(self._hist)
        b = int(np.searchsorted(c, math.ceil(self.count * q / 100.0)))
        return min((b + 1) * self.BIN_MS, self.max_ms) if b < self.NBINS - 1 else self.max_ms

    def summary(self) -> dict:
        return {
            "jitter_p50_ms": round(self.percentile_ms(50), 3),
            "jitter_p99_ms": round(self.percentile_ms(99), 3),
            "jitter_max_ms": round(self.max_ms, 3),
            "jitter_mean_ms": round(self._sum_ms / self.count, 3) if self.count else 0.0,
        }


@dataclass
class RecorderStats:
    """What a recording did. Counts of frames and ticks as described in the module docstring;
    ``duration_s`` from the first to the last sample; ``stopped_by`` "duration", "max_samples",
    "stop" (the stop event / a signal) or "error"."""

    samples: int = 0
    rate_hz: float = DEFAULT_RATE_HZ
    duration_s: float = 0.0
    frames_received: int = 0
    missing_frames: int = 0
    superseded_frames: int = 0
    out_of_order_frames: int = 0
    dropped_frames: int = 0
    bad_frames: int = 0
    overrun_ticks: int = 0
    realtime: bool = False
    stopped_by: str = ""
    synced: bool = False
    jitter: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(d.pop("jitter"))
        return d


class Recorder:
    """Samples a connected rig at ``rate_hz`` into a SampleWriter.

    ``on_sample(sample, stats)`` is called after each row is written (in the recorder's thread:
    keep it quick; a UI should just store the sample for its timer). ``latest`` is the newest
    sample, for polling."""

    def __init__(self, rig: Rig, rate_hz: float = DEFAULT_RATE_HZ, *,
                 stop_event: threading.Event | None = None,
                 on_sample: Callable[[Sample, RecorderStats], None] | None = None) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)) or rate_hz > 1000:
            raise ValueError(f"rate_hz must be in (0, 1000] Hz, got {rate_hz!r}")
        self.rig = rig
        self.rate_hz = float(rate_hz)
        self.stop_event = stop_event or threading.Event()
        self.on_sample = on_sample
        self.stats = RecorderStats(rate_hz=self.rate_hz, realtime=bool(rig.clock.realtime))
        self.jitter = JitterStats()
        self.latest: Sample | None = None

    def stop(self) -> None:
        self.stop_event.set()

    def _first_frames(self, timeout_s: float) -> list:
        """Wait (on the rig clock) for the skin's first frame; [] on timeout."""
        clock, skin = self.rig.clock, self.rig.skin
        end = clock.now() + timeout_s
        while not self.stop_event.is_set():
            frames = skin.read_frames()
            if frames:
                return frames
            if clock.now() >= end:
                return []
            clock.sleep_until(clock.now() + 0.001)
        return []

    def run(self, writer: SampleWriter, *, duration_s: float | None = None,
            max_samples: int | None = None, sync_timeout_s: float | None = 2.0,
            on_begin: Callable[[], float | None] | None = None) -> RecorderStats:
        """Record until the stop event, ``duration_s`` seconds (samples at t = 0 .. duration
        inclusive) or ``max_samples`` rows. Does not close ``writer``.

        ``sync_timeout_s``: first wait up to this long for a skin frame and set the tick phase
        from it (see the module docstring); None starts at once. ``on_begin()`` is called at the
        first tick's time, just before it is taken (the scripted operator starts there); if it
        returns a number, that is the duration."""
        rig, clock, st = self.rig, self.rig.clock, self.stats
        period = 1.0 / self.rate_hz
        c0 = rig.skin.counters
        last_seq: int | None = None
        carry: list = []
        if sync_timeout_s is not None:
            carry = self._first_frames(sync_timeout_s)
            st.synced = bool(carry)
        if carry:
            # Simulated clocks deliver a frame exactly at its tick; on a real-time clock put the
            # ticks half a period after the frame arrivals so arrival jitter cannot move a frame
            # into the wrong tick.
            t0 = carry[-1].t_s + (period / 2.0 if clock.realtime else 0.0)
            t0 = max(t0, clock.now())
        else:
            t0 = clock.now()
        clock.sleep_until(t0)
        if on_begin is not None:
            d = on_begin()
            if d is not None:
                duration_s = d if duration_s is None else min(duration_s, d)
        k = 0
        first_t = last_t = 0.0
        try:
            while True:
                if self.stop_event.is_set():
                    st.stopped_by = "stop"
                    break
                if max_samples is not None and st.samples >= max_samples:
                    st.stopped_by = "max_samples"
                    break
                if duration_s is not None and k * period > duration_s + 1e-9:
                    st.stopped_by = "duration"
                    break
                target = t0 + k * period
                clock.sleep_until(target)
                now = clock.now()
                late = now - target
                if late >= period:
                    skip = int(late // period)
                    st.overrun_ticks += skip
                    k += skip
                    target = t0 + k * period
                    late = now - target
                    if duration_s is not None and k * period > duration_s + 1e-9:
                        st.stopped_by = "duration"
                        break
                self.jitter.add(late)
                pose = rig.arm.latest_pose()
                frames = carry + rig.skin.read_frames()
                carry = []
                if st.samples == 0:
                    # Frames queued long before the recording began belong to no row.
                    frames = [f for f in frames if f.t_s >= t0 - period - 1e-9]
                fresh = []
                for f in frames:
                    if last_seq is not None and f.seq <= last_seq:
                        st.out_of_order_frames += 1
                        continue
                    last_seq = f.seq
                    fresh.append(f)
                st.frames_received += len(fresh)
                if fresh:
                    st.superseded_frames += len(fresh) - 1
                    skin = np.asarray(fresh[-1].counts, dtype=float).reshape(N_CHANNELS)
                else:
                    st.missing_frames += 1
                    skin = np.full(N_CHANNELS, np.nan)
                t_rel = round(now - t0, 6)
                sample = Sample(st.samples, t_rel, np.asarray(pose.pose, dtype=float).copy(),
                                skin)
                writer.append(sample)
                if st.samples == 0:
                    first_t = t_rel
                last_t = t_rel
                st.samples += 1
                st.duration_s = round(last_t - first_t, 6)
                self.latest = sample
                k += 1
                if self.on_sample is not None:
                    self.on_sample(sample, st)
        except BaseException:
            st.stopped_by = "error"
            raise
        finally:
            c1 = rig.skin.counters
            st.dropped_frames = max(0, c1.dropped - c0.dropped)
            st.bad_frames = max(0, c1.bad - c0.bad)
            st.jitter = self.jitter.summary()
        return st


def phase_boundaries_to_samples(phase_boundaries: dict, demo_rate_hz: float,
                                rate_hz: float, samples: int | None = None) -> dict[str, int]:
    """Convert a scripted demo's phase boundaries (indices at ``demo_rate_hz`` from the demo's
    start) into row indices of a recording at ``rate_hz`` that started with the demo."""
    out = {}
    for name, idx in phase_boundaries.items():
        r = int(round(int(idx) * float(rate_hz) / float(demo_rate_hz)))
        if samples is not None and samples > 0:
            r = min(max(r, 0), samples - 1)
        out[str(name)] = r
    return out


def record_demo(rig: Rig, session: Session, *, rate_hz: float = DEFAULT_RATE_HZ,
                duration_s: float | None = None, scripted_seed: int | None = None,
                scripted_offset_m: tuple[float, float] = (0.0, 0.0),
                stop_event: threading.Event | None = None,
                on_sample: Callable[[Sample, RecorderStats], None] | None = None,
                on_start: Callable[[dict], None] | None = None) -> RecorderStats:
    """Record a session's demonstration on a connected rig: start free drive, optionally run the
    twin's scripted operator (``scripted_seed``; the recording then lasts the script's duration
    unless ``duration_s`` is shorter; ``scripted_offset_m``: (x, y) m the operator teaches away
    from its nominal demonstration), sample into ``demo.csv`` and write the session metadata
    (samples, duration_s, dropped/missing frames, jitter, status, phase_boundaries).

    ``on_start(info)`` is called once the recording begins with {"duration_s": planned or None}.
    Free drive is ended and the files are closed on every exit path."""
    rec = Recorder(rig, rate_hz, stop_event=stop_event, on_sample=on_sample)
    meta = session.meta
    meta.update({"rate_hz": float(rate_hz), "rig": rig.kind})
    if rig.info:
        meta["rig_info"] = toml_safe(rig.info)
        # The hand's "toward the thumb" direction in the tool frame, when the rig knows it (the
        # twin does): template adaptation (thumb/finger contact classes) needs it.
        if "thumb_axis" in rig.info and "thumb_axis" not in meta:
            meta["thumb_axis"] = [float(v) for v in rig.info["thumb_axis"]]
    # demo.csv first: its writer's flock is what tells a reader that the "recording" marker
    # has a live recorder behind it.
    writer = session.demo_writer()
    try:
        session.mark_recording()
    except BaseException:
        writer.close_quietly()
        try:
            session.demo_path.unlink()  # header only: nothing recorded yet
        except OSError:
            pass
        raise
    reserve = SpaceReserve(session.path)  # room for the final session.toml on a full disk
    started_fd = False
    demo = None
    status = "error"
    error: BaseException | None = None
    close_error: StorageError | None = None
    try:
        if scripted_seed is not None and getattr(rig, "start_scripted_demo", None) is not None:
            # The scripted operator teaches on a reset scene (the object in its recess, the
            # wrist at home, the posture and skin noise drawn from the seed), as every trial
            # starts: on a rig kept connected (the UI's) a second demonstration would otherwise
            # start wherever the first one left the object.
            rig.prepare_trial(int(scripted_seed))
        rig.skin.start_stream()
        rig.arm.start_free_drive()
        started_fd = True
        begin = None
        if scripted_seed is not None:
            start = getattr(rig, "start_scripted_demo", None)
            if start is None:
                raise UserError(f"rig {rig.kind!r} has no scripted demonstration (twin only)")

            offset = (float(scripted_offset_m[0]), float(scripted_offset_m[1]))

            def begin():
                nonlocal demo
                demo = start(int(scripted_seed), offset)
                return float(demo.duration_s)

        def begin_and_report():
            d = begin() if begin is not None else None
            if on_start is not None:
                planned = duration_s if d is None else (d if duration_s is None
                                                        else min(d, duration_s))
                on_start({"duration_s": planned})
            return d

        st = rec.run(writer, duration_s=duration_s, on_begin=begin_and_report)
        status = "complete" if st.stopped_by in ("duration", "max_samples") else "stopped"
    except BaseException as e:
        error = e
        raise
    finally:
        try:
            if started_fd:
                rig.arm.stop_free_drive()
        finally:
            if error is None:
                try:
                    writer.close()
                except StorageError as e:  # the last rows did not reach the disk
                    error = close_error = e
            else:
                writer.close_quietly()  # the error in flight is the one to report
            if isinstance(error, StorageError):
                # A disk that refused a write: the recording is cut short, say why.
                status = "aborted"
                meta["abort_reason"] = abort_reason(error)
            meta.pop("writer", None)
            reserve.release()
            st = rec.stats
            meta.update({
                "samples": st.samples,
                "duration_s": st.duration_s,
                "dropped_frames": st.dropped_frames,
                "missing_frames": st.missing_frames,
                "superseded_frames": st.superseded_frames,
                "overrun_ticks": st.overrun_ticks,
                "realtime": st.realtime,
                "status": status,
                "stopped_by": st.stopped_by or "error",
                **(st.jitter or rec.jitter.summary()),
            })
            if demo is not None:
                meta["phase_boundaries"] = phase_boundaries_to_samples(
                    demo.phase_boundaries, getattr(demo, "rate_hz", rate_hz), rate_hz,
                    st.samples)
                meta["demo"] = "scripted"
            if error is None:
                session.save_meta()
            else:
                # On the way out of an error the final metadata may not be writable either (a
                # full disk): the recorder's lock is released, so readers see it as aborted.
                try:
                    session.save_meta()
                except (UserError, OSError):
                    pass
                if close_error is not None:
                    raise close_error
    return st


def judge_demonstration(rig: Rig, session: Session, st: RecorderStats):
    """The rig's own verdict on the demonstration just recorded, ``(code, reason, details)``,
    stored in the session's metadata as ``demo_outcome`` = {label, reason}. The twin only, on a
    scene reset for this recording (a scripted demonstration, or a fresh twin): a real arm and
    skin have no judge (a person says whether the grasp held), and an emulator operator's scene
    was not reset for it. None as well when the recording was cut short or the judge failed:
    the recording is kept either way. Times in the reason are from the twin's reset, which is
    where the recording starts (within its first sample)."""
    if rig.kind != "twin" or session.meta.get("status") != "complete" or not st.samples:
        return None
    try:
        verdict = rig.judge()
    except RigError as e:
        log.warning("the rig could not judge the demonstration: %s", e)
        return None
    if verdict is None:
        return None
    code, reason, _details = verdict
    session.meta["demo_outcome"] = {"label": str(code), "reason": str(reason)}
    try:
        session.save_meta()
    except (OSError, StorageError, UserError) as e:  # the recording itself is on disk
        log.warning("could not store the judge's verdict in %s: %s", session.path, e)
    return verdict
