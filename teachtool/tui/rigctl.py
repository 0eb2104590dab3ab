"""The UI's handle on the rig: connect, free drive, jog, scripted demonstration, recording, and a
clean shutdown on every exit path (quit, error, SIGHUP).

No Textual import: the app owns one ``RigController`` and calls it from thread workers (connect)
or directly (cheap calls); the screens poll ``live()`` from a timer. The recorder runs in its own
thread at the rig's full rate whatever the UI is doing; it never posts a message per sample — it
updates a small state object under a lock that the UI reads at 10-30 Hz.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from teachtool.tui.heat_scale import HEAT_FULL_SCALE, HeatScale

log = logging.getLogger("teachtool.tui")

#: Frames averaged to set the resting level of each channel after connecting (or on "zero").
BASELINE_FRAMES = 10
#: Length of the aggregate-activity history kept for the sparkline (samples).
HISTORY_LEN = 200
#: How long stopping the recorder may take before we give up waiting for its thread (s).
JOIN_TIMEOUT_S = 5.0


@dataclass
class LiveState:
    """What the Teach screen shows, read in one go under the controller's lock."""

    status: str = "disconnected"  # disconnected | connecting | connected | faulted
    rig_kind: str = ""
    free_drive: bool = False
    demo_playing: bool = False
    recording: bool = False
    session_name: str | None = None
    pose: np.ndarray | None = None  # (6,) m, rad
    counts: np.ndarray | None = None  # (32,) ADC counts, newest frame
    baseline: np.ndarray | None = None  # (32,) resting level, ADC counts
    elapsed_s: float = 0.0  # recording time, rig clock seconds
    samples: int = 0  # samples written in this recording
    received: int = 0  # skin frames received since connect
    dropped: int = 0  # skin frames dropped since connect
    bad: int = 0
    history: list[float] = field(default_factory=list)  # aggregate activity, one per sample
    heat_scale: float = HEAT_FULL_SCALE  # heatmap full colour, ADC counts (follows the data)
    error: str | None = None

    @property
    def delta(self) -> np.ndarray | None:
        """Counts relative to the resting level (ADC counts), or None before any frame."""
        if self.counts is None:
            return None
        base = self.baseline if self.baseline is not None else self.counts
        return np.asarray(self.counts, float) - np.asarray(base, float)


#: Per-channel departure from rest (ADC counts) ignored by the activity plot: resting noise and
#: slow drift on 32 channels would otherwise add up to a level that looks like touch.
DEAD_BAND_COUNTS = 10.0


def aggregate_activity(counts: np.ndarray, baseline: np.ndarray | None,
                       dead_band: float = DEAD_BAND_COUNTS) -> float:
    """One number for "how much is the skin touched": the sum over channels of the absolute
    departure from the resting level beyond ``dead_band``, ADC counts."""
    c = np.asarray(counts, float)
    b = c if baseline is None else np.asarray(baseline, float)
    return float(np.maximum(np.abs(c - b) - dead_band, 0.0).sum())


class RigController:
    """Owns the rig while the UI runs. Thread-safe; every method may be called from any thread.

    ``factory()`` builds an unconnected ``teachtool.rig.base.Rig``. ``on_recording_end`` is
    called (from the recorder thread) with a dict summary when a recording ends for any reason.
    """

    def __init__(self, factory: Callable[[], object], seed: int = 0) -> None:
        self._factory = factory
        self._seed = int(seed)
        self._lock = threading.RLock()
        self.rig = None
        self._state = LiveState()
        self._baseline_acc: list[np.ndarray] = []
        self._history: deque[float] = deque(maxlen=HISTORY_LEN)
        self._heat = HeatScale()
        self._rec_thread: threading.Thread | None = None
        self._rec_stop = threading.Event()
        self._rec_result: dict | None = None
        self._rec_session = None
        self._demo_runs = 0
        self._stop_reason: str | None = None
        self._last_seq: int | None = None  # newest skin frame the displays have seen
        self._rec_base: list[np.ndarray] = []  # first samples of the recording (resting level)
        self.on_recording_end: Callable[[dict], None] | None = None

    # --- connection -------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self.rig is not None

    def connect(self) -> str:
        """Build and connect the rig (blocking: run it in a thread worker; the twin imports
        MuJoCo here). Returns the rig kind. Raises the rig's error on failure."""
        with self._lock:
            if self.rig is not None:
                return self._state.rig_kind
            self._state.status = "connecting"
            self._state.error = None
        try:
            rig = self._factory()
            rig.connect()
            try:
                rig.skin.start_stream()
            except Exception:
                rig.disconnect()
                raise
        except BaseException as e:
            with self._lock:
                self._state.status = "disconnected"
                self._state.error = str(e)
            raise
        with self._lock:
            self.rig = rig
            self._state = LiveState(status="connected", rig_kind=str(getattr(rig, "kind", "rig")))
            self._baseline_acc = []
            self._history.clear()
            self._heat = HeatScale()
        return self._state.rig_kind

    def disconnect(self) -> None:
        """Stop recording, end free drive, disconnect. Idempotent; never raises for a half-open
        rig (errors are logged and kept in ``live().error``)."""
        self.stop_recording("disconnect")
        with self._lock:
            rig, self.rig = self.rig, None
        if rig is None:
            return
        try:
            rig.disconnect()  # ends free drive and stops motion first (Rig.disconnect)
        except Exception as e:  # the operator needs to know, but we are leaving anyway
            log.warning("disconnect: %s", e)
            with self._lock:
                self._state.error = str(e)
        with self._lock:
            err = self._state.error
            self._state = LiveState(status="disconnected", error=err)

    # --- free drive, jog, demo -------------------------------------------------------------------

    def _arm(self):
        if self.rig is None:
            from teachtool.rig.base import NotConnectedError

            raise NotConnectedError("rig not connected: press c to connect")
        return self.rig.arm

    def toggle_free_drive(self) -> bool:
        """Start or end free drive. Returns the new state."""
        arm = self._arm()
        if self.recording:
            from teachtool.rig.base import RigError

            raise RigError("free drive stays on while recording: press r to stop recording")
        if arm.free_drive_active:
            arm.stop_free_drive()
        else:
            arm.start_free_drive()
        on = bool(arm.free_drive_active)
        with self._lock:
            self._state.free_drive = on
        return on

    def jog(self, delta6: np.ndarray) -> None:
        """Move the twin's wrist by ``delta6`` (x, y, z m; rx, ry, rz rad) in free drive."""
        arm = self._arm()
        if not arm.free_drive_active:
            from teachtool.rig.base import RigError

            raise RigError("free drive is off: press f to start free drive, then jog")
        jog = getattr(arm, "jog", None)
        if jog is None:
            from teachtool.rig.base import RigError

            raise RigError(f"{self.rig.kind}: this arm is moved by hand in free drive, not jogged")
        jog(np.asarray(delta6, float))

    def reset_scene(self) -> None:
        """Put the twin's scene back as a trial starts it: the object in its recess, the wrist
        at home, the hand's posture and skin noise drawn from the UI's seed. Free drive keeps
        its state. A real rig's scene is reset by the person at it (RigError)."""
        from teachtool.rig.base import RigError

        self._arm()
        if self.recording:
            raise RigError("recording: press r to stop it before resetting the scene")
        if self.rig.kind != "twin":
            raise RigError(f"{self.rig.kind}: the scene of a real rig is reset by hand")
        self.rig.prepare_trial(self._seed)

    def zero(self) -> None:
        """Take the next frames as the resting level of every channel."""
        with self._lock:
            self._baseline_acc = []
            self._state.baseline = None
            self._heat = HeatScale()

    # --- recording -------------------------------------------------------------------------------

    @property
    def recording(self) -> bool:
        t = self._rec_thread
        return t is not None and t.is_alive()

    def start_recording(self, session, scripted_seed: int | None = None) -> None:
        """Record the rig into ``session``'s demonstration in a thread until stopped (or, with
        ``scripted_seed``, until the twin's scripted demonstration ends). Free drive is on while
        recording and ended by the recorder on every exit path."""
        from teachtool.rig.base import RigError

        if self.rig is None:
            self._arm()
        if self.recording:
            raise RigError("already recording")
        from teachtool.files import check_writable

        # a full or read-only disk is said now, before free drive starts
        check_writable(session.path, "session folder")
        if scripted_seed is not None and getattr(self.rig, "start_scripted_demo", None) is None:
            raise RigError(f"{self.rig.kind}: no scripted demonstration on a real rig; "
                           "press r and move the arm by hand in free drive")
        self._rec_stop = threading.Event()
        self._rec_result = None
        self._stop_reason = None
        with self._lock:
            self._state.recording = True
            self._state.demo_playing = scripted_seed is not None
            self._state.samples = 0
            self._state.elapsed_s = 0.0
            self._state.session_name = getattr(session, "name", None)
            self._history.clear()
            self._heat = HeatScale()
            self._rec_base = []
        t = threading.Thread(target=self._record_thread, args=(session, self._rec_stop,
                                                               scripted_seed),
                             name="teachtool-recorder", daemon=True)
        self._rec_thread = t
        t.start()

    def next_demo_seed(self) -> int:
        """Seed of the next scripted demonstration: settings seed + how many were played."""
        seed = self._seed + self._demo_runs
        self._demo_runs += 1
        return seed

    def stop_recording(self, reason: str = "operator") -> dict | None:
        """Stop the recorder and wait for it to close its files. Returns its summary (None if no
        recording was running). Idempotent."""
        t = self._rec_thread
        if t is None:
            return None
        self._stop_reason = reason
        self._rec_stop.set()
        if t is not threading.current_thread():
            t.join(JOIN_TIMEOUT_S)
        self._rec_thread = None
        with self._lock:
            self._state.recording = False
        return self._rec_result

    def _on_tick(self, sample, stats=None) -> None:
        """Recorder callback, once per sample, on the recorder thread: update counters only.

        The resting level is re-taken from the recording's own first ``BASELINE_FRAMES``
        samples (the operator starts at rest), so what the displays show during and after a
        recording depends on the samples alone, not on when the UI happened to poll."""
        skin = np.asarray(sample.skin, float)
        with self._lock:
            self._state.samples = int(sample.n) + 1
            self._state.elapsed_s = float(sample.t_s)
            if np.isnan(skin).any():
                return
            if len(self._rec_base) < BASELINE_FRAMES:
                self._rec_base.append(skin)
                self._state.baseline = np.mean(self._rec_base, axis=0)
            self._history.append(aggregate_activity(skin, self._state.baseline))
            self._heat.update(skin - self._state.baseline)

    def _record_thread(self, session, stop: threading.Event, scripted_seed: int | None) -> None:
        from teachtool.record import judge_demonstration, record_demo

        summary: dict = {"ok": False, "session": getattr(session, "name", None)}
        try:
            st = record_demo(self.rig, session, scripted_seed=scripted_seed, stop_event=stop,
                             on_sample=self._on_tick)
            summary.update(st.as_dict())
            summary["ok"] = True
            if scripted_seed is not None:
                # Only a scripted demonstration starts on a reset scene here: a free-drive
                # recording on a kept connection starts wherever the last one left the object.
                verdict = judge_demonstration(self.rig, session, st)
                if verdict is not None:
                    summary["demo_outcome"] = {"label": verdict[0], "reason": verdict[1]}
        except Exception as e:  # shown by the UI; the thread must end cleanly either way
            log.exception("recorder failed")
            summary["error"] = str(e)
            with self._lock:
                self._state.error = f"recording stopped: {e}"
        try:
            # Frames up to the end of the recording are in the history already; between
            # recordings the displays only add frames that arrive after it.
            last = self.rig.skin.latest_frame()
            with self._lock:
                self._last_seq = last.seq if last is not None else self._last_seq
        except Exception:  # a faulted skin: the poll will report it
            pass
        summary["stopped_by_ui"] = self._stop_reason or (
            "end of scripted demonstration" if scripted_seed is not None else "end")
        with self._lock:
            self._state.recording = False
            self._state.demo_playing = False
        self._rec_result = summary
        cb = self.on_recording_end
        if cb is not None:
            try:
                cb(summary)
            except Exception:  # a UI callback must not take the recorder down with it
                log.exception("on_recording_end callback failed")

    # --- polling -------------------------------------------------------------------------------

    def live(self) -> LiveState:
        """A copy of what the displays need, reading the rig's newest pose and frame (cheap,
        never blocks on I/O)."""
        rig = self.rig
        pose = counts = None
        fresh = False
        counters = None
        fd = False
        err = None
        if rig is not None:
            try:
                pose = np.asarray(rig.arm.latest_pose().pose, float)
                fr = rig.skin.latest_frame()
                if fr is not None and fr.seq != self._last_seq:
                    counts = np.asarray(fr.counts, float)
                    self._last_seq = fr.seq
                    fresh = True
                elif fr is not None:
                    counts = np.asarray(fr.counts, float)
                counters = rig.skin.counters
                fd = bool(rig.arm.free_drive_active)
            except Exception as e:  # a stale or faulted rig shows as an error line, not a crash
                err = str(e)
        with self._lock:
            st = self._state
            if fresh and st.baseline is None and not self.recording:
                self._baseline_acc.append(counts)
                if len(self._baseline_acc) >= BASELINE_FRAMES:
                    st.baseline = np.mean(self._baseline_acc, axis=0)
                    self._baseline_acc = []
            if rig is not None and not self.recording and fresh:
                # Between recordings the sparkline still follows the skin, at the poll rate.
                self._history.append(aggregate_activity(counts, st.baseline))
                if st.baseline is not None:
                    self._heat.update(counts - st.baseline)
            out = LiveState(
                status=st.status, rig_kind=st.rig_kind, free_drive=fd,
                demo_playing=st.demo_playing and self.recording,
                recording=self.recording, session_name=st.session_name, pose=pose,
                counts=counts, baseline=st.baseline, elapsed_s=st.elapsed_s,
                samples=st.samples, history=list(self._history), error=err or st.error,
                heat_scale=self._heat.value,
            )
            if counters is not None:
                out.received, out.dropped, out.bad = counters.received, counters.dropped, \
                    counters.bad
        return out

    # --- shutdown ---------------------------------------------------------------------------------

    def shutdown(self, reason: str = "quit") -> dict:
        """Everything that must happen before the process goes: stop the recorder (its files are
        flushed and closed), end free drive, disconnect. Safe to call twice and from a signal
        handler. Returns what was done, for the session log."""
        t0 = time.perf_counter()
        fd_before = False
        rig = self.rig
        if rig is not None:
            try:
                fd_before = bool(rig.arm.free_drive_active)
            except Exception:  # a faulted arm: we still stop and disconnect below
                pass
        was_recording = self.recording
        summary = self.stop_recording(reason) if was_recording else None
        self.disconnect()
        fd_after = None
        if rig is not None:
            try:
                fd_after = bool(rig.arm.free_drive_active)
            except Exception:  # a disconnected arm may refuse the question: it is not driving
                fd_after = False
        return {
            "reason": reason,
            "was_recording": was_recording,
            "recording": summary,
            "free_drive_was_on": fd_before,
            "free_drive_ended": None if fd_after is None else not fd_after,
            "took_s": round(time.perf_counter() - t0, 3),
        }

