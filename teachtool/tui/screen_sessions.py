"""The Sessions screen: every session in the sessions folder, open one, start a new one, import a
legacy recording."""

from __future__ import annotations

from pathlib import Path

from textual.binding import Binding
from textual.widgets import DataTable, Static

from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.dialogs import FormDialog

#: Table columns. Kept narrow so the whole row fits at 80 columns; samples and the creation
#: time of day are on the detail line below the table.
COLUMNS = ("name", "date", "rig", "object", "dur s", "trials", "labelled", "tmpl")


def _created(text) -> str:
    """``2026-12-13T02:15:00+00:00`` -> ``2026-12-13 02:15`` (as recorded; no clock read)."""
    s = str(text or "")
    return s[:16].replace("T", " ") if len(s) >= 16 else s


def session_row(info: dict) -> tuple:
    """One table row from a ``list_sessions`` entry."""
    if info.get("error"):
        return (info.get("name", "?"), "", "", "", "", "", "", "broken")
    dur = info.get("duration_s") or 0.0
    return (
        info.get("name", ""), _created(info.get("created"))[:10], info.get("rig", ""),
        info.get("object", ""), f"{float(dur):.1f}", str(info.get("trials", 0)),
        str(info.get("labelled", 0)), "yes" if info.get("has_template") else "",
    )


class SessionsScreen(TeachtoolScreen):
    MODE = "sessions"
    HELP_INTRO = ("Pick a session to author, or start a new one and record a demonstration "
                  "on the Teach screen.")

    BINDINGS = [
        Binding("enter,o", "open", "Open"),
        Binding("n", "new", "New"),
        Binding("i", "import_legacy", "Import legacy"),
        Binding("t", "teach", "Teach it", show=False),
        Binding("a", "author", "Author it", show=False),
        Binding("r,f5", "refresh", "Refresh"),
        Binding("down,j", "cursor(1)", "Down", show=False),
        Binding("up,k", "cursor(-1)", "Up", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self._rows: list[dict] = []

    def compose(self):
        yield from self.compose_tabs()
        yield DataTable(id="sessions-table", cursor_type="row", zebra_stripes=True)
        yield Static("", id="sessions-detail")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        t = self.query_one(DataTable)
        for c in COLUMNS:
            t.add_column(c, key=c)
        self.action_refresh()

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self.action_refresh()

    # --- data ---------------------------------------------------------------------------------

    def action_refresh(self) -> None:
        from teachtool.session import list_sessions

        t = self.query_one(DataTable)
        keep = self._selected_name() or getattr(self.app.session, "name", None)
        with self.guard("listing sessions"):
            self._rows = list_sessions(self.app.settings.sessions_dir)
        t.clear()
        for info in self._rows:
            t.add_row(*session_row(info), key=info.get("path"))
        names = [r.get("name") for r in self._rows]
        if keep in names:
            t.move_cursor(row=names.index(keep))
        self._show_detail()

    def _selected(self) -> dict | None:
        t = self.query_one(DataTable)
        if not self._rows or t.cursor_row is None or t.cursor_row >= len(self._rows):
            return None
        return self._rows[t.cursor_row]

    def _selected_name(self) -> str | None:
        try:
            s = self._selected()
        except Exception:
            return None
        return s.get("name") if s else None

    def _show_detail(self) -> None:
        d = self.query_one("#sessions-detail", Static)
        s = self._selected()
        root = self.app.settings.sessions_dir
        if not self._rows:
            d.update(f"No sessions in {root}. Press n to start one, i to import a legacy "
                     "recording.")
            return
        if s is None:
            d.update("")
            return
        if s.get("error"):
            d.update(f"[red]{s['name']}: {s['error']}[/red]")
            return
        nxt = ("a: author its template" if s.get("samples") else
               "t: record its demonstration on the Teach screen")
        d.update(f"{s.get('path')}  {_created(s.get('created'))}  {s.get('samples', 0)} samples"
                 f"  {s.get('status', '')}\nenter: open   {nxt}")

    def on_data_table_row_highlighted(self, _event) -> None:
        self._show_detail()

    def on_data_table_row_selected(self, _event) -> None:
        self.action_open()

    def action_cursor(self, step: int) -> None:
        t = self.query_one(DataTable)
        if self._rows:
            t.move_cursor(row=max(0, min(len(self._rows) - 1, (t.cursor_row or 0) + step)))

    # --- actions ------------------------------------------------------------------------------

    def _open_selected(self) -> bool:
        s = self._selected()
        if s is None:
            self.notify("no session selected: press n to start one", severity="warning")
            return False
        if s.get("error"):
            self.notify(f"cannot open {s['name']}: {s['error']}", severity="error", timeout=8)
            return False
        return self.app.open_session(Path(s["path"]))

    def action_open(self) -> None:
        if self._open_selected():
            sess = self.app.session
            self.app.goto("author" if sess is not None and sess.has_demo() else "teach")

    def action_teach(self) -> None:
        if self._open_selected():
            self.app.goto("teach")

    def action_author(self) -> None:
        if self._open_selected():
            self.app.goto("author")

    def action_new(self) -> None:
        self.app.new_session_dialog(then="teach")

    def action_import_legacy(self) -> None:
        st = self.app.settings

        def done(ans: dict | None) -> None:
            if not ans:
                return
            from teachtool.legacy import import_legacy

            data = Path(ans["data"]).expanduser()
            traj = ans.get("traj") or None
            if traj is None:
                guess = data.with_name(data.name.replace("_data.csv", "_traj.json"))
                traj = guess if guess != data and guess.exists() else None
            name = ans["name"] or data.stem.replace("_data", "")
            with self.guard("import"):
                res = import_legacy(st.sessions_dir, name, data, traj,
                                    object_spec=ans.get("object") or None)
                msg = f"imported {res.samples} samples into {res.session.name}"
                if res.warnings or res.short_lines:
                    msg += f" ({len(res.short_lines)} short lines, {len(res.warnings)} warnings)"
                self.notify(msg)
                self.app.open_session(res.session.path)
                self.action_refresh()

        self.app.push_screen(FormDialog(
            "Import a legacy recording (kg398/sensing_hand)",
            [("data", "data CSV (…_data.csv)", ""),
             ("traj", "trajectory JSON (blank: next to the CSV if there)", ""),
             ("name", "session name (blank: from the file name)", ""),
             ("object", "object spec (blank: sphere:60:34)", "")]), done)
