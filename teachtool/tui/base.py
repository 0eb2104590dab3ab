"""What every teachtool screen shares: the tab strip on top, the footer, the help key, and a
``guard`` that turns an operator-facing error into a notification instead of a traceback."""

from __future__ import annotations

import contextlib
import logging

from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import Footer

from teachtool.errors import UserError
from teachtool.tui.widgets import ScreenTabs

log = logging.getLogger("teachtool.tui")


def operator_error(e: BaseException) -> str | None:
    """The message to show for an error the operator can act on (a bad file, a rig fault),
    or None for a programming error that should be logged with its traceback."""
    from teachtool.rig.base import RigError

    if isinstance(e, (UserError, RigError, OSError, ValueError)):
        return str(e) or type(e).__name__
    return None


class TeachtoolScreen(Screen):
    """Base screen: ``MODE`` names it in the tab strip; ``HELP_INTRO`` is the line the help
    overlay shows above the keys."""

    MODE = ""
    TITLE_TEXT = ""
    HELP_INTRO = ""

    def compose_tabs(self):
        yield ScreenTabs(self.MODE, id="tabs")

    def compose_footer(self):
        yield Footer()

    def on_screen_resume(self) -> None:
        s = getattr(self.app, "session", None)
        for tabs in self.query(ScreenTabs):
            tabs.set_session(s.name if s is not None else None)

    @contextlib.contextmanager
    def guard(self, what: str):
        """Run a block; an error becomes a notification saying ``what`` failed and why."""
        try:
            yield
        except Exception as e:  # noqa: BLE001 - the operator sees it, the program goes on
            msg = operator_error(e)
            if msg is None:
                log.exception("%s failed", what)
                msg = f"{type(e).__name__}: {e}"
            self.notify(f"{what}: {msg}", severity="error", timeout=8)

    @property
    def screen_bindings(self) -> list[Binding]:
        return list(self.BINDINGS)

