"""The Teach screen: connect the rig, free drive (on the twin: jog keys or the scripted
demonstration), record the demonstration into the current session, and watch the skin live.

The live panels are refreshed from a timer at ``settings.poll_hz`` (10-30 Hz) reading the rig's
newest values; the recorder itself runs in its own thread at full rate.
"""

from __future__ import annotations

import math

import numpy as np
from rich.text import Text
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.widgets import Static

from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.widgets import ActivityPlot, SkinHeatmap

#: Jog step sizes the operator cycles through: (translation m, rotation rad).
STEPS: list[tuple[float, float]] = [
    (0.001, math.radians(1)),
    (0.002, math.radians(2)),
    (0.005, math.radians(5)),
    (0.010, math.radians(10)),
    (0.020, math.radians(15)),
]
DEFAULT_STEP = 2

#: (action argument, unit vector index, sign): the jog keys.
_JOG = {
    "x-": (0, -1), "x+": (0, 1), "y+": (1, 1), "y-": (1, -1), "z+": (2, 1), "z-": (2, -1),
    "rx+": (3, 1), "rx-": (3, -1), "ry+": (4, 1), "ry-": (4, -1), "rz+": (5, 1), "rz-": (5, -1),
}


def pose_text(pose: np.ndarray | None) -> Text:
    """The wrist pose: position in mm, rotation vector in degrees."""
    t = Text(no_wrap=True)
    if pose is None:
        t.append("pose  -", style="dim")
        return t
    p = np.asarray(pose, float)
    for name, v in zip(("x", "y", "z"), p[:3]):
        t.append(f"{name:>2} {v * 1000:8.1f} mm\n")
    for name, v in zip(("rx", "ry", "rz"), p[3:]):
        t.append(f"{name:>2} {math.degrees(v):8.1f} °\n")
    t.rstrip()
    return t


class TeachScreen(TeachtoolScreen):
    MODE = "teach"
    HELP_INTRO = ("c connects the twin. p records the twin's scripted demonstration (it stops "
                  "by itself); r records free drive (jog the twin's wrist with the keys below) "
                  "until r again.")

    BINDINGS = [
        Binding("c", "connect", "Connect"),
        Binding("f", "free_drive", "Free drive"),
        Binding("r,space", "record", "Record"),
        Binding("p", "play_demo", "Record demo"),
        Binding("z", "zero", "Zero skin", show=False),
        Binding("o", "reset_scene", "Reset the twin's scene", show=False),
        Binding("n", "new_session", "New session", show=False),
        Binding("left,h", "jog('x-')", "Jog x−", show=False),
        Binding("right,l", "jog('x+')", "Jog x+", show=False),
        Binding("up,k", "jog('y+')", "Jog y+", show=False),
        Binding("down,j", "jog('y-')", "Jog y−", show=False),
        Binding("pageup,u", "jog('z+')", "Jog z+ (up)", show=False),
        Binding("pagedown,d", "jog('z-')", "Jog z− (down)", show=False),
        Binding("shift+up,K", "jog('rx+')", "Rotate about x +", show=False),
        Binding("shift+down,J", "jog('rx-')", "Rotate about x −", show=False),
        Binding("shift+right,L", "jog('ry+')", "Rotate about y +", show=False),
        Binding("shift+left,H", "jog('ry-')", "Rotate about y −", show=False),
        Binding("U", "jog('rz+')", "Rotate about z +", show=False),
        Binding("D", "jog('rz-')", "Rotate about z −", show=False),
        Binding("right_square_bracket,plus,s", "step(1)", "Step size up", show=False),
        Binding("left_square_bracket,minus", "step(-1)", "Step size down", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self._step = DEFAULT_STEP
        self._timer = None
        self._last: dict = {}  # what each panel shows now, to skip unchanged repaints

    def compose(self):
        yield from self.compose_tabs()
        yield Static("", id="teach-status")
        with Horizontal(id="teach-live"):
            with Vertical(id="teach-skin-box"):
                yield SkinHeatmap(id="teach-heatmap")
            with Vertical(id="teach-pose-box"):
                yield Static("", id="teach-pose")
                yield Static("", id="teach-step")
        yield Static("skin activity: Σ |counts − rest| beyond 10 counts per channel",
                     id="teach-spark-label")
        yield ActivityPlot(id="teach-spark")
        yield Static("", id="teach-hint")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        hz = min(30.0, max(10.0, float(self.app.settings.poll_hz)))
        self._timer = self.set_interval(1.0 / hz, self.poll)
        self.poll()

    @property
    def ctl(self):
        return self.app.rigctl

    # --- live refresh (timer) -------------------------------------------------------------------

    def poll(self) -> None:
        live = self.ctl.live()
        # Redraw only what changed: the recorder shares the interpreter with the UI, and every
        # skipped repaint is time it keeps for sampling on schedule.
        self._update("status", self._status_text(live), "#teach-status")
        delta = live.delta
        key = None if delta is None else (np.round(delta).tobytes(), round(live.heat_scale))
        if self._changed("heat", key):
            self.query_one(SkinHeatmap).show(delta, live.heat_scale)
        self._update("pose", pose_text(live.pose), "#teach-pose")
        dm, dr = STEPS[self._step]
        self._update("step", Text(f"step {dm * 1000:g} mm / {math.degrees(dr):g}°",
                                  style="dim"), "#teach-step")
        if self._changed("hist", (len(live.history), live.history[-1:] or None)):
            self.query_one(ActivityPlot).show(live.history)
        self._update("hint", self._hint_text(live), "#teach-hint")

    def _changed(self, key: str, value) -> bool:
        if self._last.get(key, object()) == value:
            return False
        self._last[key] = value
        return True

    def _update(self, key: str, text: Text, selector: str) -> None:
        if self._changed(key, text.markup if hasattr(text, "markup") else str(text)):
            self.query_one(selector, Static).update(text)

    def _status_text(self, live) -> Text:
        t = Text(no_wrap=True, overflow="ellipsis")
        if live.status == "connected":
            t.append(f" {live.rig_kind or 'rig'} ", style="bold black on green")
        elif live.status == "connecting":
            t.append(" connecting… ", style="bold black on yellow")
        else:
            t.append(" not connected ", style="bold white on red")
        t.append("  free drive ")
        t.append("ON" if live.free_drive else "off", style="bold green" if live.free_drive
                 else "dim")
        if live.demo_playing:
            t.append("  demo ▶", style="bold cyan")
        t.append("  ")
        if live.recording:
            t.append(" ● REC ", style="bold white on red")
        else:
            t.append("○ idle", style="dim")
        t.append(f"  {live.elapsed_s:6.1f} s  {live.samples} samples  "
                 f"{live.dropped} dropped")
        if live.bad:
            t.append(f"  {live.bad} bad", style="yellow")
        return t

    def _hint_text(self, live) -> Text:
        sess = self.app.session
        if live.error:
            msg = Text(live.error, style="bold red")
        elif live.status != "connected":
            msg = Text("c: connect the rig" + (" (twin)" if "twin" in self.app.settings.rig
                                               else ""))
        elif sess is None:
            msg = Text("n: new session to record into (or 1: pick one on Sessions)")
        elif live.recording:
            msg = Text(f"recording into {sess.name}: r stops" + (
                " (the scripted demonstration stops by itself)" if live.demo_playing
                else "; jog with h/j/k/l, u/d (shift: rotate)"))
        elif sess.has_demo():
            msg = Text(f"{sess.name} has its demonstration: 3 authors it, n starts a new "
                       "session")
        else:
            msg = Text(f"p: record the scripted demo into {sess.name} (twin), or r: record free "
                       "drive")
        return msg

    # --- actions ----------------------------------------------------------------------------------

    def action_connect(self) -> None:
        if self.ctl.connected:
            if self.ctl.recording:
                self.notify("recording: press r to stop it before disconnecting",
                            severity="warning")
                return
            with self.guard("disconnect"):
                self.ctl.disconnect()
                self.notify("rig disconnected")
            return
        self.app.connect_rig()

    def action_free_drive(self) -> None:
        with self.guard("free drive"):
            on = self.ctl.toggle_free_drive()
            self.notify("free drive on: jog with h/j/k/l, u/d (shift: rotate)" if on
                        else "free drive off")

    def action_record(self) -> None:
        if self.ctl.recording:
            self.app.stop_recording("operator")
        else:
            self.app.start_recording()

    def action_play_demo(self) -> None:
        if self.ctl.recording:
            self.notify("already recording: press r to stop first", severity="warning")
            return
        self.app.start_recording(scripted=True)

    def action_reset_scene(self) -> None:
        # A free-drive demonstration on the twin starts wherever the last one left the object
        # (a scripted one resets it itself); the real rig's plate re-centres it by itself.
        with self.guard("reset scene"):
            self.ctl.reset_scene()
            self.notify("twin scene reset: object in its recess, wrist at home")

    def action_zero(self) -> None:
        self.ctl.zero()
        self.notify("resting level: taking the next frames")

    def action_new_session(self) -> None:
        self.app.new_session_dialog(then="teach")

    def action_jog(self, which: str) -> None:
        axis, sign = _JOG[which]
        dm, dr = STEPS[self._step]
        d = np.zeros(6)
        d[axis] = sign * (dm if axis < 3 else dr)
        with self.guard("jog"):
            self.ctl.jog(d)

    def action_step(self, direction: int) -> None:
        self._step = max(0, min(len(STEPS) - 1, self._step + int(direction)))
        self.poll()
