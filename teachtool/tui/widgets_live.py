"""Widgets that draw the live replay and the results: the prediction trace against the decision
bands, line plots (loss curve, accuracy against data length), a bar histogram, and the polar map
of outcome against perturbation direction.

Widgets own rendering only: they are handed numbers and draw them; they never touch the rig, the
disk or torch. The drawing is done by plain functions returning Rich ``Text`` (``zplot_text``,
``line_plot_text``, ``histogram_text``, ``polar_map_text``) so tests can check them without an
app. Every function is deterministic: same numbers, same characters.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from rich.text import Text
from textual.widget import Widget

from teachtool.predict.decision import DecisionConfig

_DC = DecisionConfig()
#: The decision bands of equation 6 (``predict.decision``'s defaults): Z (the lab's rule) or Zf
#: (the printed rule) inside these, with Zf steady, means the class.
FAILURE_BAND = (_DC.failure_level - _DC.band, _DC.failure_level + _DC.band)
SUCCESS_BAND = (_DC.success_level - _DC.band, _DC.success_level + _DC.band)
#: The threshold rule's sides of its threshold, shaded the same way up to the class-band edges.
THRESHOLD_BANDS = ((_DC.threshold, FAILURE_BAND[1]), (SUCCESS_BAND[0], _DC.threshold))


def decision_bands(rule: str | None) -> tuple[tuple[float, float], tuple[float, float]]:
    """(failure band, success band) the plot shades for a decision rule: the threshold rule's
    two sides of 0.5 (the default rule, also for None), or the band rules' ±0.2 of a class."""
    if rule in ("lab", "paper"):
        return FAILURE_BAND, SUCCESS_BAND
    return THRESHOLD_BANDS

_BAND_BG = {"fail": "on rgb(70,20,20)", "ok": "on rgb(20,60,25)"}


def _row_of(v: float, lo: float, hi: float, height: int) -> int:
    """Row (0 = top) where value ``v`` is drawn on a plot spanning [lo, hi] over ``height``
    rows; values outside are pinned to the edge rows."""
    if not math.isfinite(v):
        return -1
    f = (hi - v) / (hi - lo) if hi > lo else 0.5
    return int(min(height - 1, max(0, round(f * (height - 1)))))


def _columns(n: int, width: int) -> np.ndarray:
    """The column of each of ``n`` samples when ``width`` columns show them (one per sample while
    they fit, else binned)."""
    if n <= 0:
        return np.zeros(0, dtype=int)
    if n <= width:
        return np.arange(n)
    return np.minimum((np.arange(n) * width) // n, width - 1)


def zplot_text(z: Sequence[float], zf: Sequence[float], width: int, height: int,
               n_expected: int | None = None, decision_sample: int | None = None,
               decision_value: int | None = None, recovery_sample: int | None = None,
               warmup_samples: int | None = None, y_range: tuple[float, float] = (-0.4, 1.4),
               rule: str | None = None) -> Text:
    """The prediction of one trial: raw Z as ``·``, filtered Zf as ``●``, over the failure band
    (red background) and the success band (green background) of decision rule ``rule``
    (``decision_bands``: Z above / below 0.5 for the threshold rule, the default; 0.8-1.2 and
    −0.2-0.2 for the lab's and the printed rule), the rows of the class levels labelled ``F 1``
    and ``S 0``; the decision
    sample as a yellow ``│`` column, the recovery start as ``R`` on the bottom row and the end of
    the warm-up as ``┊``. ``width`` includes the 5-column axis label. ``n_expected``: samples the
    trial will have (so the plot does not rescale as it grows)."""
    label_w = 5
    w = max(width - label_w, 8)
    h = max(height, 4)
    lo, hi = y_range
    z = np.asarray(z, float)
    zf = np.asarray(zf, float)
    n = max(len(z), len(zf), int(n_expected or 0), 1)
    cols = _columns(n, w)
    used_w = int(cols[-1]) + 1 if len(cols) else w
    grid = [[" "] * used_w for _ in range(h)]
    style = [[""] * used_w for _ in range(h)]
    fail_band, ok_band = decision_bands(rule)
    for r in range(h):
        v_top = hi - (hi - lo) * r / (h - 1)
        band = ""
        if fail_band[0] - 1e-9 <= v_top <= fail_band[1] + 1e-9:
            band = _BAND_BG["fail"]
        elif ok_band[0] - 1e-9 <= v_top <= ok_band[1] + 1e-9:
            band = _BAND_BG["ok"]
        for c in range(used_w):
            style[r][c] = band
    if warmup_samples is not None and 0 < warmup_samples < n:
        c = int(cols[warmup_samples])
        for r in range(h):
            if grid[r][c] == " ":
                grid[r][c] = "┊"
                style[r][c] += " dim"
    if decision_sample is not None and 0 <= decision_sample < n:
        c = int(cols[decision_sample])
        colour = "red" if decision_value == 1 else "green"
        for r in range(h):
            grid[r][c] = "│"
            style[r][c] += f" bold {colour}"
    for i, v in enumerate(z):
        r = _row_of(v, lo, hi, h)
        if r >= 0:
            c = int(cols[i])
            grid[r][c] = "·"
            style[r][c] += " bright_white"
    for i, v in enumerate(zf):
        r = _row_of(v, lo, hi, h)
        if r >= 0:
            c = int(cols[i])
            grid[r][c] = "●"
            style[r][c] += " bold cyan"
    if recovery_sample is not None and 0 <= recovery_sample < n:
        c = int(cols[recovery_sample])
        grid[h - 1][c] = "R"
        style[h - 1][c] += " bold black on yellow"
    # Axis: the class levels (failure 1, success 0); band rows are shaded.
    marks = {_row_of(1.0, lo, hi, h): "F 1", _row_of(0.0, lo, hi, h): "S 0"}
    t = Text(no_wrap=True)
    for r in range(h):
        t.append(f"{marks.get(r, ''):>4} ", style="dim")
        _append_runs(t, grid[r], style[r])
        if r < h - 1:
            t.append("\n")
    return t


def _append_runs(t: Text, chars: list[str], styles: list[str]) -> None:
    """Append a row of cells, one span per run of equal style (a 120-column plot is a few
    dozen spans instead of a thousand: it is redrawn at the poll rate)."""
    start = 0
    n = len(chars)
    for c in range(1, n + 1):
        if c == n or styles[c] != styles[start]:
            t.append("".join(chars[start:c]), style=styles[start].strip())
            start = c


class ZPlot(Widget):
    """Renders ``zplot_text`` at the widget's size; ``show(...)`` hands it the trace."""

    DEFAULT_CSS = "ZPlot { height: 8; }"

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._args: dict = {"z": [], "zf": []}

    def show(self, z, zf, **kw) -> None:
        args = {"z": list(z), "zf": list(zf), **kw}
        if args != self._args:
            self._args = args
            self.refresh()

    def render(self):
        return zplot_text(width=self.size.width, height=self.size.height, **self._args)


# --------------------------------------------------------------------------- line plots

_SERIES_STYLES = ("bold cyan", "bold magenta", "bold yellow", "bold green")
_SERIES_MARKS = ("●", "◆", "▲", "■")


def line_plot_text(series: dict[str, Sequence[float]], width: int, height: int,
                   x_labels: tuple[str, str] | None = None,
                   y_range: tuple[float, float] | None = None, y_fmt: str = "{:.3g}",
                   n_expected: int | None = None) -> Text:
    """Several series of points on one character grid: each point one mark, series told apart
    by mark and colour, legend on the last line. ``y_range`` None: fitted to the finite values.
    ``n_expected``: x extent (points) so a growing curve does not rescale. ``x_labels``: what
    the first and last column mean."""
    label_w = 7
    w = max(width - label_w, 8)
    h = max(height - 2, 3)
    vals = [float(v) for s in series.values() for v in s if v is not None and math.isfinite(v)]
    if y_range is None:
        if vals:
            lo, hi = min(vals), max(vals)
            if hi - lo < 1e-12:
                lo, hi = lo - 0.5 * abs(lo or 1), hi + 0.5 * abs(hi or 1)
        else:
            lo, hi = 0.0, 1.0
    else:
        lo, hi = y_range
    n = max([len(s) for s in series.values()] + [int(n_expected or 0), 1])
    if n <= w:
        # Spread the points over the width (a 3-epoch curve should not huddle on the left).
        xcols = (np.round(np.arange(n) * (w - 1) / max(n - 1, 1))).astype(int) if n > 1 \
            else np.zeros(1, dtype=int)
    else:
        xcols = _columns(n, w)
    grid = [[" "] * w for _ in range(h)]
    style = [[""] * w for _ in range(h)]
    for k, (_name, s) in enumerate(series.items()):
        mark, st = _SERIES_MARKS[k % 4], _SERIES_STYLES[k % 4]
        prev = None
        for i, v in enumerate(s):
            if v is None or not math.isfinite(float(v)):
                prev = None
                continue
            r, c = _row_of(float(v), lo, hi, h), int(xcols[i])
            if prev is not None:  # a thin connector between consecutive points
                pr, pc = prev
                for cc in range(pc + 1, c):
                    rr = int(round(pr + (r - pr) * (cc - pc) / (c - pc)))
                    if grid[rr][cc] == " ":
                        grid[rr][cc] = "·"
                        style[rr][cc] = st.replace("bold ", "")
            grid[r][c] = mark
            style[r][c] = st
            prev = (r, c)
    t = Text(no_wrap=True)
    for r in range(h):
        lab = ""
        if r == 0:
            lab = y_fmt.format(hi)
        elif r == h - 1:
            lab = y_fmt.format(lo)
        t.append(f"{lab:>6} ", style="dim")
        _append_runs(t, grid[r], style[r])
        t.append("\n")
    left, right = x_labels or ("", "")
    t.append(" " * label_w + left + " " * max(1, w - len(left) - len(right)) + right + "\n",
             style="dim")
    t.append(" " * label_w)
    for k, name in enumerate(series):
        t.append(f"{_SERIES_MARKS[k % 4]} {name}   ", style=_SERIES_STYLES[k % 4])
    return t


class LinePlot(Widget):
    """Renders ``line_plot_text`` at the widget's size."""

    DEFAULT_CSS = "LinePlot { height: 8; }"

    def __init__(self, **kw) -> None:
        super().__init__(**kw)
        self._args: dict = {"series": {}}

    def show(self, series: dict, **kw) -> None:
        args = {"series": {k: list(v) for k, v in series.items()}, **kw}
        if args != self._args:
            self._args = args
            self.refresh()

    def render(self):
        if not self._args["series"]:
            return Text("(nothing yet)", style="dim")
        return line_plot_text(width=self.size.width, height=self.size.height, **self._args)


# --------------------------------------------------------------------------- histogram

_BLOCKS = " ▁▂▃▄▅▆▇█"


def histogram_text(edges: Sequence[float], groups: dict[str, Sequence[int]], height: int,
                   width: int) -> Text:
    """Stacked vertical bars, one column group per bin: ``groups`` name -> counts per bin (the
    report's decision-time histogram). Bars are drawn with eighth blocks; the x axis gives the
    bin edges (s); one legend line per group."""
    t = Text(no_wrap=True)
    nb = len(edges) - 1
    if nb <= 0 or not groups:
        t.append("(no decisions yet)", style="dim")
        return t
    h = max(height, 3)
    totals = np.zeros(nb)
    for c in groups.values():
        totals += np.asarray(c, float)[:nb]
    peak = max(float(totals.max()), 1.0)
    bw = max(1, min(4, (width - 6) // nb))
    colours = ("red", "green", "yellow", "cyan", "magenta", "blue", "white", "bright_red")
    keys = list(groups)
    for r in range(h - 1, -1, -1):
        t.append(f"{(peak * (r + 1) / h):>4.0f} " if r in (h - 1, 0) else "     ", style="dim")
        for b in range(nb):
            # Heights in eighths of a row, stacked from the bottom in legend order.
            cum = np.cumsum([float(np.asarray(groups[k], float)[b]) for k in keys]) / peak * h * 8
            fill = float(cum[-1]) if len(cum) else 0.0
            lo8 = r * 8
            if fill <= lo8 + 0.5:
                ch, st = " ", ""
            else:
                probe = lo8 + 4 if fill >= lo8 + 8 else lo8
                k = int(np.searchsorted(cum, probe, side="right"))
                ch = "█" if fill >= lo8 + 8 else _BLOCKS[max(1, min(8, int(round(fill - lo8))))]
                st = colours[min(k, len(keys) - 1) % len(colours)]
            t.append(ch * bw, style=st)
        t.append("\n")
    axis = "".join(f"{edges[b]:<{bw}.0f}"[:bw] if b % max(1, 4 // bw) == 0 else " " * bw
                   for b in range(nb))
    t.append("     " + axis + f" s (bin {edges[1] - edges[0]:g} s)\n", style="dim")
    for k, key in enumerate(keys):
        t.append("     ██ ", style=colours[k % len(colours)])
        t.append(f"{key}  (n={int(np.sum(groups[key]))})\n")
    t.rstrip()
    return t


# --------------------------------------------------------------------------- polar map


def _rate_style(n: int, s: int) -> str:
    """Cell colour for s successes of n trials: red (0 %) through yellow to green (100 %)."""
    if n == 0:
        return "on rgb(40,40,40)"
    x = s / n
    r = int(200 * (1 - x) + 30 * x)
    g = int(40 * (1 - x) + 170 * x)
    return f"on rgb({r},{g},40)"


def polar_map_text(grid_n_successes: Sequence[Sequence[Sequence[int]]],
                   ring_edges_mm: Sequence[float], radius_chars: int = 8) -> Text:
    """Outcome against perturbation direction as a disc: each character cell is the (ring,
    sector) it falls in, coloured by that cell's success rate (grey: no trials). θ = 0 points
    right (+x), θ = 90° up (+y), as in the base frame seen from above. Two columns per cell row
    keep the disc round in a terminal. ``grid_n_successes[ring][sector] = [n, successes]``
    (``report.outcome_by_perturbation``)."""
    n_rings = len(grid_n_successes)
    n_sect = len(grid_n_successes[0]) if n_rings else 0
    t = Text(no_wrap=True)
    if not n_rings or not n_sect:
        t.append("(no trials)", style="dim")
        return t
    R = max(3, int(radius_chars))
    r_max = float(ring_edges_mm[-1])
    edges = np.asarray(ring_edges_mm, float)
    for yy in range(R, -R - 1, -1):
        for xx in range(-R, R + 1):
            rr = math.hypot(xx, yy) / R * r_max
            if rr > r_max + 1e-9:
                t.append("  ")
                continue
            th = math.atan2(yy, xx)
            k = int((th + math.pi) / (2 * math.pi) * n_sect) % n_sect
            j = min(int(np.searchsorted(edges, rr, side="right") - 1), n_rings - 1)
            n, s = grid_n_successes[j][k]
            ch = "╋" if xx == 0 and yy == 0 else ("┃" if xx == 0 else ("━━" if yy == 0 else ""))
            cell = ("━╋" if ch == "╋" else (" ┃" if ch == "┃" else ch)) or "  "
            t.append(cell[:2].rjust(2), style=_rate_style(n, s) + " dim")
        if yy == R:
            t.append("  +y (θ 90°)", style="dim")
        elif yy == 0:
            t.append(" +x (θ 0°)", style="dim")
        elif yy == -R:
            t.append(f"  outer ring {r_max:.1f} mm", style="dim")
        t.append("\n")
    t.append("  ")
    for lab, n, s in (("0 %", 1, 0), ("50 %", 2, 1), ("100 %", 1, 1), ("no trials", 0, 0)):
        t.append("  ", style=_rate_style(n, s))
        t.append(f" {lab}  ")
    return t
