"""The teachtool terminal UI: wiring only. Screens live in ``screen_*.py``, rendering in
``widgets.py``, styling in ``app.tcss``; the rig is owned by a ``RigController``.

``make_app(settings, rig_factory)`` builds the app for the CLI and for the tests alike.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from pathlib import Path
from typing import Callable

from textual.app import App
from textual.binding import Binding

from teachtool.tui.dialogs import AskDialog, FormDialog
from teachtool.tui.help import HelpScreen, binding_rows
from teachtool.tui.messages import RecordingStopped, RigConnected, RigFailed, SessionOpened
from teachtool.tui.rigctl import RigController
from teachtool.tui.replay_runner import stop_all_replays, stop_background_work
from teachtool.tui.screen_author import AuthorScreen
from teachtool.tui.screen_replay import ReplayScreen
from teachtool.tui.screen_sessions import SessionsScreen
from teachtool.tui.screen_teach import TeachScreen
from teachtool.tui.settings import UiSettings

log = logging.getLogger("teachtool.tui")

#: Name of the shipped sample session, opened at start when present.
SAMPLE_SESSION = "sample"


def default_rig_factory(settings: UiSettings) -> Callable[[], object]:
    """A factory building the rig named by the settings (imports MuJoCo only when called)."""

    def build():
        return settings.build_rig()

    return build


def pick_start_session(settings: UiSettings) -> Path | None:
    """The session to open at start: the one asked for, else the shipped sample, else the
    newest session with a demonstration (by its recorded creation time)."""
    from teachtool.config import resolve_session
    from teachtool.session import list_sessions

    root = settings.sessions_dir
    if settings.session:
        return resolve_session(settings.session, root)
    if (root / SAMPLE_SESSION / "session.toml").exists():
        return root / SAMPLE_SESSION
    good = [s for s in list_sessions(root) if not s.get("error") and s.get("samples")]
    if not good:
        return None
    twin = [s for s in good if str(s.get("rig", "")).startswith("twin")] or good
    return Path(max(twin, key=lambda s: str(s.get("created") or ""))["path"])


def _lazy_screen(module: str, name: str) -> Callable[[], object]:
    """A screen factory that imports its module when the screen is first shown (keeps the
    app's start fast)."""

    def make():
        import importlib

        return getattr(importlib.import_module(module), name)()

    make.__name__ = name
    return make


class TeachtoolApp(App):
    """The screens as modes with their own screen stacks: Sessions, Teach, Author, Replay,
    Label, Train and Results (keys 1-7 / F2-F9; the tab strip is ``widgets.SCREEN_TABS``)."""

    CSS_PATH = "app.tcss"
    TITLE = "teachtool"
    ENABLE_COMMAND_PALETTE = False
    #: Short: at 80x24 a notification covers part of the screen.
    NOTIFICATION_TIMEOUT = 4
    MODES = {
        "sessions": SessionsScreen, "teach": TeachScreen, "author": AuthorScreen,
        "replay": ReplayScreen,
        "label": _lazy_screen("teachtool.tui.screen_label", "LabelScreen"),
        "train": _lazy_screen("teachtool.tui.screen_train", "TrainScreen"),
        "results": _lazy_screen("teachtool.tui.screen_results", "ResultsScreen"),
    }

    BINDINGS = [
        Binding("1,f2", "goto('sessions')", "Sessions", show=False),
        Binding("2,f3", "goto('teach')", "Teach", show=False),
        Binding("3,f4", "goto('author')", "Author", show=False),
        Binding("4,f6", "goto('replay')", "Replay", show=False),
        Binding("5,f7", "goto('label')", "Label", show=False),
        Binding("6,f8", "goto('train')", "Train", show=False),
        Binding("7,f9", "goto('results')", "Results", show=False),
        Binding("question_mark,f1", "help", "Help"),
        Binding("q", "quit", "Quit"),
        Binding("ctrl+q", "quit", "Quit (asks first if unsaved)", show=False, priority=True),
        # The stop key works on every screen while a replay runs (and over the help overlay):
        # an app binding, so a screen that uses s or space for itself still gets it first and
        # a text field still types it.
        Binding("s,space", "stop_replay", "Stop a running replay (arm halts)", show=False),
    ]

    def __init__(self, settings: UiSettings, rig_factory: Callable[[], object] | None = None, *,
                 replay_rig_factory: Callable[[str], object] | None = None,
                 replay_hook_factory: Callable | None = None,
                 models_dir: Path | None = None):
        super().__init__()
        self.settings = settings
        #: The Replay screen's rig (``factory(object_spec)``; default: from the settings), the
        #: live hook of a trial group (``factory(cfg, group)``; default: the model file), and
        #: the models folder (default: the settings'). Tests inject fakes here.
        self.replay_rig_factory = replay_rig_factory
        self.replay_hook_factory = replay_hook_factory
        self.models_dir = models_dir
        self.rigctl = RigController(rig_factory or default_rig_factory(settings),
                                    seed=settings.seed)
        self.rigctl.on_recording_end = lambda summary: self.post_message(
            RecordingStopped(summary))
        self.session = None
        self.final_state: dict | None = None
        self._hung_up = False

    # --- start and stop ------------------------------------------------------------------------

    def on_mount(self) -> None:
        self._install_signal_handlers()
        start = None
        try:
            start = pick_start_session(self.settings)
        except Exception as e:  # a broken sessions folder must not stop the UI from opening
            self.notify(f"sessions: {e}", severity="error", timeout=8)
        self.switch_mode("sessions")
        if start is not None:
            self.open_session(start, quiet=True)
        else:
            self.notify("No recorded session yet: press n to start one, then record it on "
                        "the Teach screen (2).", timeout=6)

    def _install_signal_handlers(self) -> None:
        try:
            import asyncio

            loop = asyncio.get_running_loop()
            for sig in (signal.SIGHUP, signal.SIGTERM):
                loop.add_signal_handler(sig, self.hangup, sig.name)
        except (RuntimeError, NotImplementedError, ValueError):  # not the main thread / no Unix
            log.debug("signal handlers not installed")

    def hangup(self, why: str = "SIGHUP") -> None:
        """The terminal went away (or we were told to stop): stop recording, end free drive,
        close files, note it in the session, then exit. Runs on the event loop."""
        if self._hung_up:
            return
        self._hung_up = True
        self.shutdown_rig(why.lower())
        if self.settings.hangup_exit:
            # If the terminal is gone, restoring it may block or fail; the data is already safe.
            # Daemon: a normal exit does not wait for it.
            killer = threading.Timer(3.0, os._exit, args=(129,))
            killer.daemon = True
            killer.start()
            self.exit(return_code=129)

    def shutdown_rig(self, reason: str) -> dict:
        """Stop the recorder and disconnect; write what happened into the session's metadata
        (``ui_exit``) so a later look can tell a clean stop from a crash. The first call wins
        (a hangup, then the exit path, must not overwrite what the hangup found)."""
        if self.final_state is not None:
            return self.final_state
        stop_background_work(reason)  # part 2: replays stop the arm first, training cancels
        state = self.rigctl.shutdown(reason)
        self.final_state = state
        sess = self.session
        rec = state.get("recording") or {}
        if rec.get("session") and (sess is None or sess.name != rec["session"]):
            sess = None  # the recording went elsewhere; never note it in the wrong session
        had_rig = state.get("free_drive_ended") is not None
        if sess is not None and (state.get("was_recording") or had_rig):
            write_exit_state(sess.path, state)
        log.info("rig shut down: %s", state)
        return state

    def on_unmount(self) -> None:
        self.shutdown_rig("quit")

    async def action_quit(self) -> None:
        reasons = []
        if self.rigctl.recording:
            reasons.append("a recording is running (it will be stopped and kept)")
        author = self._author_screen()
        if author is not None and author.dirty:
            reasons.append("the template has unsaved changes")
        if not reasons:
            self.exit()
            return
        answers = [("y", "quit anyway"), ("n", "stay")]
        if author is not None and author.dirty:
            answers = [("s", "save and quit"), ("d", "discard and quit"), ("n", "stay")]

        def done(ans: str | None) -> None:
            if ans == "s" and author is not None:
                if not author.save():
                    return
            if ans in ("y", "s", "d"):
                self.exit()

        self.push_screen(AskDialog("Quit? " + "; ".join(reasons) + ".", answers), done)

    def _author_screen(self) -> AuthorScreen | None:
        for s in self._screen_stacks.get("author", []):
            if isinstance(s, AuthorScreen):
                return s
        return None

    async def run_action(self, action, default_namespace=None, namespaces=None) -> bool:
        """Every key goes through here: an error a key causes becomes a notification (and, if
        it is not one the operator can act on, a traceback in the log) instead of ending the
        program with the robot in front of the operator."""
        try:
            return await super().run_action(action, default_namespace, namespaces)
        except Exception as e:  # noqa: BLE001 - see docstring
            from teachtool.tui.base import operator_error

            msg = operator_error(e)
            if msg is None:
                log.exception("action %r failed", action)
                msg = f"internal error ({type(e).__name__}: {e}); details in the log"
            self.notify(msg, severity="error", timeout=8)
            return False

    # --- navigation -----------------------------------------------------------------------------

    def goto(self, mode: str) -> None:
        if self.current_mode != mode:
            self.switch_mode(mode)

    def action_goto(self, mode: str) -> None:
        self.goto(mode)

    def action_stop_replay(self) -> None:
        if stop_all_replays("operator", timeout=0):
            self.notify("stopping the replay: the arm halts now; finished trials are kept",
                        severity="warning")

    def action_help(self) -> None:
        scr = self.screen
        if isinstance(scr, HelpScreen):
            return
        title = type(scr).__name__.replace("Screen", "") or "teachtool"
        self.push_screen(HelpScreen(title, binding_rows(getattr(scr, "BINDINGS", [])),
                                    binding_rows(self.BINDINGS),
                                    getattr(scr, "HELP_INTRO", "")))

    # --- sessions -----------------------------------------------------------------------------

    def open_session(self, path: Path, quiet: bool = False) -> bool:
        """Make ``path`` the current session. Errors become a notification. Refused while
        recording into another session or with unsaved template changes."""
        from teachtool.session import Session

        if self.rigctl.recording:
            self.notify("recording: press r on the Teach screen to stop before switching "
                        "sessions", severity="warning")
            return False
        author = self._author_screen()
        if author is not None and author.dirty and self.session is not None \
                and Path(path).resolve() != self.session.path.resolve():
            self.notify("the template has unsaved changes: save (s) or discard (X) on the "
                        "Author screen first", severity="warning", timeout=8)
            return False
        try:
            sess = Session.open(path)
        except Exception as e:  # noqa: BLE001 - a bad session folder is the operator's to fix
            self.notify(f"cannot open {path}: {e}", severity="error", timeout=8)
            return False
        self.session = sess
        self.post_message(SessionOpened(sess))
        if not quiet:
            self.notify(f"session {sess.name} opened")
        return True

    def new_session_dialog(self, then: str | None = "teach", record: bool = False) -> None:
        st = self.settings
        # Short (the year is in the session's date) so the sessions table fits 80 columns.
        default_name = "demo-" + st.now().strftime("%m%d-%H%M")
        n = 2
        base = default_name
        while (st.sessions_dir / default_name).exists():
            default_name = f"{base}-{n}"
            n += 1

        def done(ans: dict | None) -> None:
            if not ans:
                return
            from teachtool.session import Session
            from teachtool.types import ObjectSpec

            try:
                obj = ObjectSpec.parse(ans["object"] or st.object.spec)
                sess = Session.create(st.sessions_dir, ans["name"] or default_name, {
                    "rig": st.rig_label, "object": obj.spec, "seed": st.seed,
                    "notes": ans.get("notes", ""), "source": "teachtool ui",
                    "created": st.now().isoformat(timespec="seconds"),
                })
            except Exception as e:  # noqa: BLE001
                self.notify(f"new session: {e}", severity="error", timeout=8)
                return
            self.session = sess
            self.post_message(SessionOpened(sess))
            self.notify(f"session {sess.name} created in {st.sessions_dir}")
            if then:
                self.goto(then)

        self.push_screen(FormDialog("New session", [
            ("name", "name (letters, digits, . _ -)", default_name),
            ("object", "object on the plate", st.object.spec),
            ("notes", "notes", ""),
        ]), done)

    def on_session_opened(self, msg: SessionOpened) -> None:
        for stack in self._screen_stacks.values():
            for scr in stack:
                handler = getattr(scr, "session_changed", None)
                if handler is not None:
                    handler(msg.session)
                if hasattr(scr, "on_screen_resume") and scr.is_current:
                    scr.on_screen_resume()

    # --- rig ---------------------------------------------------------------------------------

    def connect_rig(self, then: Callable[[], None] | None = None) -> None:
        """Connect in a thread worker (the twin imports MuJoCo and builds its scene)."""
        if self.rigctl.connected:
            if then:
                then()
            return
        self._after_connect = then
        self.notify(f"connecting {self.settings.rig_label}…", timeout=3)

        def work() -> None:
            try:
                kind = self.rigctl.connect()
            except Exception as e:  # noqa: BLE001 - reported to the operator
                self.post_message(RigFailed(str(e) or type(e).__name__))
                return
            self.post_message(RigConnected(kind))

        self.run_worker(work, thread=True, group="rig", exclusive=True, exit_on_error=False)

    def on_rig_connected(self, msg: RigConnected) -> None:
        self.notify(f"{msg.kind} connected")
        then, self._after_connect = getattr(self, "_after_connect", None), None
        if then:
            then()

    def on_rig_failed(self, msg: RigFailed) -> None:
        self._after_connect = None
        self.notify(f"rig: {msg.error}", severity="error", timeout=10)

    def start_recording(self, scripted: bool = False) -> None:
        """Record into the current session (asking for a new one if there is none, or if it
        already has its demonstration); connects first when needed."""
        sess = self.session
        if sess is None or sess.has_demo():
            if sess is not None:
                self.notify(f"{sess.name} already has its demonstration: starting a new session",
                            severity="warning")
            self.new_session_dialog(then="teach")
            return
        if not self.rigctl.connected:
            self.connect_rig(then=lambda: self.start_recording(scripted))
            return
        try:
            seed = self.rigctl.next_demo_seed() if scripted else None
            self.rigctl.start_recording(sess, scripted_seed=seed)
        except Exception as e:  # noqa: BLE001
            self.notify(f"record: {e}", severity="error", timeout=8)
            return
        self.notify(f"recording into {sess.name}" + (" (scripted demonstration)" if scripted
                                                     else ": r stops"))

    def stop_recording(self, reason: str = "operator") -> None:
        self.rigctl.stop_recording(reason)

    def on_recording_stopped(self, msg: RecordingStopped) -> None:
        s = msg.summary
        if s.get("error"):
            self.notify(f"recording stopped: {s['error']}", severity="error", timeout=10)
        else:
            self.notify(f"recorded {s.get('samples', 0)} samples ({s.get('duration_s', 0):.1f} s,"
                        f" {s.get('dropped_frames', 0)} dropped) into {s.get('session')}")
            oc = s.get("demo_outcome")
            if oc:
                ok = oc["label"] == "S1"
                self.notify(f"the twin's judge on the demonstration: {oc['label']} "
                            f"({oc['reason']})" + ("" if ok else "; a template taught from it "
                                                   "replays a failed grasp: record it again"),
                            severity="information" if ok else "warning", timeout=10)
        if self.session is not None and s.get("session") == self.session.name:
            self.open_session(self.session.path, quiet=True)


def write_exit_state(session_path: Path, state: dict) -> None:
    """Record in session.toml how the UI left the rig (``ui_exit``: reason, whether free drive
    was ended, whether a recording was stopped), re-reading the file first so the recorder's own
    fields are kept."""
    from teachtool.files import toml_safe
    from teachtool.session import Session
    from teachtool.session.lock import session_lock

    try:
        with session_lock(session_path):  # the re-read and the write, as one change
            sess = Session.open(session_path)
            sess.meta["ui_exit"] = toml_safe(state)
            sess.save_meta()
    except Exception as e:  # noqa: BLE001 - leaving anyway; the log has it
        log.warning("could not note the exit in %s: %s", session_path, e)


def make_app(settings: UiSettings, rig_factory: Callable[[], object] | None = None, *,
             replay_rig_factory: Callable[[str], object] | None = None,
             replay_hook_factory: Callable | None = None,
             models_dir: Path | None = None) -> TeachtoolApp:
    """Build the app. ``rig_factory()`` builds an unconnected Rig (default: from the settings'
    rig specs, twin in real time); the other factories are ``TeachtoolApp``'s."""
    return TeachtoolApp(settings, rig_factory, replay_rig_factory=replay_rig_factory,
                        replay_hook_factory=replay_hook_factory, models_dir=models_dir)
