"""Small modal dialogs: a form of text fields, a pick-one list, and a question with letter
answers. Each returns its answer through ``dismiss`` (None when cancelled with esc)."""

from __future__ import annotations

from textual.binding import Binding
from textual.containers import Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Input, Label, OptionList, Static
from textual.widgets.option_list import Option


class FormDialog(ModalScreen[dict | None]):
    """Text fields with defaults. enter (in any field) or ctrl+s accepts, tab moves to the next
    field, esc cancels. ``fields``: (key, label, default) triples.

    enter accepts from any field rather than moving on: over a slow link typed-ahead keys are
    delivered before focus moves, so "enter to go to the next field" would lose keystrokes."""

    BINDINGS = [
        Binding("escape", "cancel", "Cancel"),
        Binding("ctrl+s", "accept", "Accept"),
    ]

    def __init__(self, title: str, fields: list[tuple[str, str, str]], hint: str = "") -> None:
        super().__init__()
        self._title = title
        self._fields = fields
        self._hint = hint

    def compose(self):
        with Vertical(classes="dialog"):
            yield Label(self._title, classes="dialog-title")
            # The fields scroll between the title and the hint, which stay in view: a form
            # longer than the terminal (Replay settings on 80x24) keeps every field reachable,
            # and tab brings the focused one into view.
            with VerticalScroll(classes="dialog-fields", can_focus=False):
                for key, label, default in self._fields:
                    yield Label(label)
                    inp = Input(value=default, id=f"f-{key}", select_on_focus=False)
                    inp.cursor_blink = bool(getattr(self.app.settings, "cursor_blink", True))
                    yield inp
            yield Static(self._hint or "enter: accept   tab: next field   esc: cancel",
                         classes="dialog-hint")

    def on_mount(self) -> None:
        # The first field takes the keys at once, and the form starts at its top: focusing the
        # field scrolls its label out of view before the form has its height.
        inputs = self.query(Input)
        if inputs:
            inputs.first().focus()
        self.call_after_refresh(
            lambda: self.query_one(".dialog-fields", VerticalScroll).scroll_home(animate=False))

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.action_accept()

    def action_accept(self) -> None:
        self.dismiss({k: self.query_one(f"#f-{k}", Input).value.strip()
                      for k, _, _ in self._fields})

    def action_cancel(self) -> None:
        self.dismiss(None)


class ChoiceDialog(ModalScreen[str | None]):
    """Pick one of ``options`` ((id, label) pairs): ↑/↓ or j/k, enter picks, esc cancels; the
    digit keys 1-9 pick the n-th option directly."""

    BINDINGS = [
        Binding("escape,q", "cancel", "Cancel"),
        Binding("j", "down", "Down", show=False),
        Binding("k", "up", "Up", show=False),
    ] + [Binding(str(i), f"pick({i})", show=False) for i in range(1, 10)]

    def __init__(self, title: str, options: list[tuple[str, str]], current: str | None = None):
        super().__init__()
        self._title = title
        self._options = options
        self._current = current

    def compose(self):
        with Vertical(classes="dialog"):
            yield Label(self._title, classes="dialog-title")
            yield OptionList(*[Option(f"{i + 1}. {lab}", id=oid)
                               for i, (oid, lab) in enumerate(self._options)], id="choices")
            yield Static("enter: pick   1-9: pick by number   esc or q: cancel",
                         classes="dialog-hint")

    def on_mount(self) -> None:
        ol = self.query_one(OptionList)
        ids = [o for o, _ in self._options]
        ol.highlighted = ids.index(self._current) if self._current in ids else 0
        ol.focus()

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(event.option.id)

    def action_pick(self, i: int) -> None:
        if 1 <= i <= len(self._options):
            self.dismiss(self._options[i - 1][0])

    def action_down(self) -> None:
        self.query_one(OptionList).action_cursor_down()

    def action_up(self) -> None:
        self.query_one(OptionList).action_cursor_up()

    def action_cancel(self) -> None:
        self.dismiss(None)


class AskDialog(ModalScreen[str | None]):
    """A question answered with one letter: ``answers`` are (key, label) pairs, e.g.
    [("s", "save and quit"), ("d", "discard"), ("c", "cancel")]. esc answers None."""

    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, question: str, answers: list[tuple[str, str]]) -> None:
        super().__init__()
        self._question = question
        self._answers = answers

    def compose(self):
        with Vertical(classes="dialog"):
            yield Label(self._question, classes="dialog-title")
            yield Static("   ".join(f"[b]{k}[/b] {lab}" for k, lab in self._answers)
                         + "   [b]esc[/b] cancel", classes="dialog-hint")

    def on_key(self, event) -> None:
        for k, _ in self._answers:
            if event.character == k:
                event.stop()
                self.dismiss(k)
                return

    def action_cancel(self) -> None:
        self.dismiss(None)
