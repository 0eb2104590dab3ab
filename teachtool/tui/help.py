"""The help overlay (``?``): every key of the current screen and the keys that work everywhere,
built from the bindings themselves so it cannot drift from what the keys do."""

from __future__ import annotations

from rich.table import Table
from rich.text import Text
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

#: Friendlier names for keys as Textual spells them.
_KEY_NAMES = {
    "question_mark": "?", "left_square_bracket": "[", "right_square_bracket": "]",
    "less_than_sign": "<", "greater_than_sign": ">", "comma": ",", "full_stop": ".",
    "plus": "+", "minus": "-", "equals_sign": "=", "space": "space", "escape": "esc",
    "enter": "enter", "delete": "del", "pageup": "PgUp", "pagedown": "PgDn", "home": "Home",
    "end": "End", "left": "←", "right": "→", "up": "↑", "down": "↓", "tab": "tab",
    "slash": "/", "number_sign": "#", "underscore": "_",
}
#: Function keys as the help shows them (F1, not f1).
_KEY_NAMES.update({f"f{i}": f"F{i}" for i in range(1, 13)})


def key_label(key: str) -> str:
    """One key as the operator types it: ``shift+left`` -> ``shift+←``, ``H`` -> ``H``."""
    parts = key.split("+")
    return "+".join(_KEY_NAMES.get(p, p if len(p) > 1 else p) for p in parts)


def keys_label(keys: str) -> str:
    """A binding's key list (``left,h``) as ``← / h``."""
    return " / ".join(key_label(k.strip()) for k in keys.split(","))


def binding_rows(bindings) -> list[tuple[str, str]]:
    """(keys, description) for each binding with a description, in declaration order."""
    rows = []
    for b in bindings:
        if isinstance(b, tuple):
            b = Binding(*b)
        if not b.description:
            continue
        rows.append((keys_label(b.key), b.tooltip or b.description))
    return rows


def _columns(rows: list[tuple[str, str]], n: int = 2) -> Table:
    """``rows`` of (keys, description) laid out in ``n`` side-by-side key columns."""
    t = Table.grid(padding=(0, 1))
    per = max(1, -(-len(rows) // n))
    cols = [rows[i * per:(i + 1) * per] for i in range(n)]
    for c in cols:
        # Keys never shrink (they are what the operator needs); descriptions take the squeeze.
        t.add_column(style="bold cyan", no_wrap=True,
                     min_width=max((len(k) for k, _ in c), default=1))
        t.add_column(no_wrap=True, overflow="ellipsis")
    for r in range(per):
        cells = []
        for c in cols:
            k, d = c[r] if r < len(c) else ("", "")
            cells += [k, d + " "]
        t.add_row(*cells)
    return t


class HelpScreen(ModalScreen[None]):
    """Lists the keys; any of esc, q, ? or enter closes it."""

    BINDINGS = [
        Binding("escape,question_mark,q,enter", "dismiss_help", "Close help", show=False),
        Binding("down,j", "scroll(1)", show=False),
        Binding("up,k", "scroll(-1)", show=False),
    ]

    def __init__(self, title: str, screen_rows: list[tuple[str, str]],
                 global_rows: list[tuple[str, str]], intro: str = "") -> None:
        super().__init__()
        self._title = title
        self._screen_rows = screen_rows
        self._global_rows = global_rows
        self._intro = intro

    def compose(self):
        with VerticalScroll(id="help-box"):
            yield Static(self._render_help(), id="help-text")

    def _render_help(self):
        # Two key columns side by side so a whole screen's keys fit at 80x24 without scrolling.
        out = Table.grid(padding=(0, 0))
        out.add_column()
        out.add_row(Text(f"{self._title} — keys", style="bold"))
        if self._intro:
            out.add_row(Text(self._intro, style="italic"))
        out.add_row(_columns(self._screen_rows, 2))
        out.add_row(Text("Everywhere", style="bold"))
        out.add_row(_columns(self._global_rows, 3))
        out.add_row(Text("esc, q or ? closes this help; j/k scroll", style="dim"))
        return out

    def action_scroll(self, step: int) -> None:
        box = self.query_one("#help-box", VerticalScroll)
        box.scroll_relative(y=step, animate=False)

    def action_dismiss_help(self) -> None:
        self.dismiss(None)
