"""Widgets that render data: the screen tabs, the skin heatmap, the timeline of a demonstration.

Widgets own rendering only: they are handed arrays and draw them; they never talk to the rig or
the disk. Pure rendering helpers (``heat_rows``, ``timeline_lines``) are plain functions so tests
can check them without an app.
"""

from __future__ import annotations

import numpy as np
from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget
from textual.widgets import Static

from teachtool.tui.heat_scale import HEAT_FULL_SCALE
from teachtool.types import CHANNEL_GROUPS

#: Screens in the switcher, in order: (key, mode name, title); the same as
#: ``app.TeachtoolApp.MODES`` and its bindings.
SCREEN_TABS: list[tuple[str, str, str]] = [
    ("1", "sessions", "Sessions"),
    ("2", "teach", "Teach"),
    ("3", "author", "Author"),
    ("4", "replay", "Replay"),
    ("5", "label", "Label"),
    ("6", "train", "Train"),
    ("7", "results", "Results"),
]

_BLOCKS = " ▁▂▃▄▅▆▇█"


def tabs_text(current: str, session: str, width: int) -> Text:
    """The tab strip for ``width`` columns: every screen with its key, the current one
    highlighted, then the session. When it does not fit, the other screens shrink to their
    first letters, then to their keys alone, so the session name is never cut off."""
    tail = "  ? help" if not session else f"  │ {session}"
    for style in ("full", "short", "keys"):
        t = Text(no_wrap=True, overflow="ellipsis")
        for key, mode, title in SCREEN_TABS:
            if mode == current:
                t.append(f" {key} {title} ", style="bold reverse")
            elif style == "full":
                t.append(f" {key} {title} ")
            elif style == "short":
                t.append(f" {key} {title[:3]} ")
            else:
                t.append(f" {key} ")
        if session:
            t.append("  │ ", style="dim")
            t.append(session, style="bold")
        else:
            t.append(tail, style="dim")
        if t.cell_len <= width:
            return t
    return t


class ScreenTabs(Widget):
    """One line naming every screen and its key, the current one highlighted, and the current
    session on the right."""

    DEFAULT_CSS = "ScreenTabs { height: 1; }"

    def __init__(self, current: str, **kw) -> None:
        super().__init__(**kw)
        self._current = current
        self._session = ""

    def set_session(self, name: str | None) -> None:
        self._session = name or ""
        self.refresh()

    def render(self):
        return tabs_text(self._current, self._session, max(self.size.width, 1))


def _heat_style(v: float, scale: float) -> str:
    """Background colour for a channel departing ``v`` counts from rest (red = more pressure,
    blue = less), on a scale where ``scale`` counts is full colour."""
    x = max(-1.0, min(1.0, v / scale)) if scale > 0 else 0.0
    if x >= 0:
        r, g, b = 40 + int(215 * x), 40 + int(40 * (1 - x)), 40
    else:
        r, g, b = 40, 40 + int(60 * -x), 40 + int(215 * -x)
    return f"on rgb({r},{g},{b})"


def heat_rows(delta: np.ndarray | None, scale: float) -> Text:
    """The grouped heatmap as Rich text: one row per group (thumb, index, middle, palm), the
    fingertip receptors, a gap, then the joint receptors; the group's largest departure from
    rest (ADC counts) on the right."""
    t = Text(no_wrap=True)
    t.append("        tips     joints\n", style="dim")
    for name, chans in CHANNEL_GROUPS.items():
        t.append(f"{name:<7} ")
        tips, joints = (chans[:4], chans[4:]) if len(chans) > 4 else (chans, ())
        for i, ch in enumerate(list(tips) + [None] + list(joints)):
            if ch is None:
                t.append(" ")
                continue
            v = 0.0 if delta is None else float(delta[ch])
            t.append("  ", style=_heat_style(v, scale))
        # Columns used: 2 per channel, 1 for the tips/joints gap (drawn even when a group has
        # no joints, so every group's number lines up).
        used = 2 * len(chans) + 1
        t.append(" " * (2 * 10 + 1 - used + 1))
        if delta is None:
            t.append("    -")
        else:
            g = np.asarray([delta[c] for c in chans], float)
            peak = float(g[np.argmax(np.abs(g))])
            t.append(f"{peak:+6.0f}", style="bold" if abs(peak) > 0.25 * scale else "dim")
        t.append("\n")
    t.rstrip()
    return t


def activity_plot(history, width: int, height: int = 3, min_scale: float = 200.0) -> Text:
    """The aggregate activity history as a block plot ``height`` rows high, newest on the right,
    scaled to its own maximum but never below ``min_scale`` counts (so sensor noise at rest
    stays flat)."""
    h = np.asarray(list(history)[-max(width, 1):], float)
    h = np.concatenate([np.zeros(max(width - len(h), 0)), h])
    top = max(float(h.max()) if h.size else 0.0, min_scale)
    rows = _plot_rows(h / top, height)
    t = Text("\n".join(rows), style="green", no_wrap=True)
    return t


class ActivityPlot(Static):
    """Renders ``activity_plot`` at the widget's width."""

    def __init__(self, **kw) -> None:
        super().__init__("", **kw)
        self._history: list[float] = []

    def show(self, history) -> None:
        self._history = list(history)
        self.refresh()

    def render(self):
        return activity_plot(self._history, max(self.size.width, 1), max(self.size.height, 1))




class SkinHeatmap(Static):
    """The 32 channels grouped by finger, coloured by departure from their resting level.
    ``show`` takes the full-colour scale (counts) with each frame: the controller's
    ``heat_scale.HeatScale``, which follows the data sample by sample."""

    def __init__(self, full_scale: float = HEAT_FULL_SCALE, **kw) -> None:
        super().__init__("", **kw)
        self.full_scale = float(full_scale)

    def on_mount(self) -> None:
        self.update(heat_rows(None, self.full_scale))

    def show(self, delta: np.ndarray | None, full_scale: float | None = None) -> None:
        if full_scale is not None and full_scale > 0:
            self.full_scale = float(full_scale)
        self.update(heat_rows(delta, self.full_scale))


def _plot_rows(values: np.ndarray, height: int) -> list[str]:
    """Column heights as block characters, top row first; ``values`` in [0, 1]."""
    rows = []
    levels = np.clip(values, 0.0, 1.0) * height * 8
    for r in range(height - 1, -1, -1):
        fill = np.clip(levels - r * 8, 0, 8).astype(int)
        rows.append("".join(_BLOCKS[f] for f in fill))
    return rows


def bin_max(values: np.ndarray, width: int) -> np.ndarray:
    """Reduce ``values`` to ``width`` columns, each the maximum of its bin (so a short spike is
    never hidden)."""
    n = len(values)
    if n == 0 or width <= 0:
        return np.zeros(max(width, 0))
    edges = np.linspace(0, n, width + 1)
    out = np.zeros(width)
    for c in range(width):
        a = int(edges[c])
        b = max(int(edges[c + 1]), a + 1)
        out[c] = float(np.nanmax(values[a:min(b, n)])) if a < n else 0.0
    return out


def timeline_lines(activity: np.ndarray, speed: np.ndarray, keypoints: list[int],
                   cursor: int, width: int, act_h: int = 3, speed_h: int = 2,
                   selected: int | None = None) -> Text:
    """The demonstration on a timeline: sensor activity and wrist speed, one column per bin of
    samples, keypoints marked ▲ (the selected one highlighted) and the cursor as a reversed
    column. ``width`` includes the 6-column label."""
    label_w = 6
    w = max(width - label_w, 10)
    n = len(activity)
    t = Text(no_wrap=True)
    if n == 0:
        t.append("(no demonstration)", style="dim")
        return t

    def col_of(i: int) -> int:
        return min(w - 1, int(i * w / n))

    a = bin_max(np.nan_to_num(activity), w)
    s = bin_max(np.nan_to_num(speed), w)
    a = a / a.max() if a.max() > 0 else a
    s = s / s.max() if s.max() > 0 else s
    cur = col_of(cursor)
    kp_cols = {col_of(k): k for k in keypoints}
    sel_col = col_of(selected) if selected is not None else None

    def add_row(label: str, row: str, style: str) -> None:
        t.append(f"{label:<{label_w}}", style="dim")
        for c, ch in enumerate(row):
            st = style
            if c in kp_cols:
                st = "yellow"
            if c == cur:
                st += " reverse"
            t.append(ch, style=st)
        t.append("\n")

    for i, row in enumerate(_plot_rows(a, act_h)):
        add_row("skin" if i == 0 else "", row, "green")
    for i, row in enumerate(_plot_rows(s, speed_h)):
        add_row("speed" if i == 0 else "", row, "cyan")
    marks = [" "] * w
    for c in kp_cols:
        marks[c] = "▲"
    t.append(f"{'keys':<{label_w}}", style="dim")
    for c, ch in enumerate(marks):
        st = "bold yellow" if ch != " " else ""
        if c == sel_col:
            st = "bold black on yellow"
        if c == cur:
            st += " reverse"
        t.append(ch if ch != " " or c != cur else "│", style=st)
    return t


class Timeline(Widget):
    """Renders ``timeline_lines`` at the widget's width. Set the data with ``set_data`` and the
    cursor/keypoints with ``set_marks``."""

    DEFAULT_CSS = "Timeline { height: 6; }"

    cursor = reactive(0)

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._activity = np.zeros(0)
        self._speed = np.zeros(0)
        self._keypoints: list[int] = []
        self._selected: int | None = None

    def set_data(self, activity: np.ndarray, speed: np.ndarray) -> None:
        self._activity = np.asarray(activity, float)
        self._speed = np.asarray(speed, float)
        self.refresh()

    def set_marks(self, keypoints: list[int], cursor: int, selected: int | None) -> None:
        self._keypoints = list(keypoints)
        self._selected = selected
        self.cursor = int(cursor)
        self.refresh()

    def render(self):
        return timeline_lines(self._activity, self._speed, self._keypoints, self.cursor,
                              self.size.width, selected=self._selected)
