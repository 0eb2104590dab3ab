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


class HelpScreen(ModalScreen[None]):
    """Lists the keys; any of esc, q, ? or enter closes it."""

    BINDINGS = [
        Binding("escape,question_mark,q,enter", "dismiss_help", "Close help", show=False),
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
        t = Table.grid(padding=(0, 2))
        t.add_column(style="bold cyan", no_wrap=True)
        t.add_column()
        t.add_row(Text(f"{self._title} — keys", style="bold"), "")
        if self._intro:
            t.add_row("", Text(self._intro, style="italic"))
        for k, d in self._screen_rows:
            t.add_row(k, d)
        t.add_row("", "")
        t.add_row(Text("Everywhere", style="bold"), "")
        for k, d in self._global_rows:
            t.add_row(k, d)
        t.add_row("", "")
        t.add_row("", Text("esc, q or ? closes this help", style="dim"))
        return t

    def action_dismiss_help(self) -> None:
        self.dismiss(None)
