"""The Author screen: the demonstration on a timeline (sensor activity, wrist speed) with its
keypoints; propose, add, remove, nudge and tag them; end the keyframed part at the cursor (b: B
of --until, the rest replays as recorded); preview the template adapted to another
object; save it to the session.

State lives in ``author_model.AuthorModel``; this module maps keys to it and draws it.
"""

from __future__ import annotations

import math

import numpy as np
from rich.text import Text
from textual.binding import Binding
from textual.widgets import DataTable, Static

from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.dialogs import AskDialog, ChoiceDialog, FormDialog
from teachtool.tui.widgets import Timeline


def class_options(model) -> list[tuple[str, str]]:
    """(name, "name — what it does") for every interaction class of the template."""
    return [(name, f"{name} — {desc}" if desc else name) for name, desc in model.class_names()]


class AuthorScreen(TeachtoolScreen):
    MODE = "author"
    HELP_INTRO = ("p proposes keypoints; move the cursor, then a/x/</>, t tags the keypoint "
                  "nearest the cursor; s saves to the session.")

    BINDINGS = [
        Binding("p", "propose", "Propose"),
        Binding("A", "propose_auto", "Auto-propose", show=False),
        Binding("left,h", "cursor(-1)", "Cursor ←", show=False),
        Binding("right,l", "cursor(1)", "Cursor →", show=False),
        Binding("shift+left,H", "cursor(-10)", "Cursor ← 10", show=False),
        Binding("shift+right,L", "cursor(10)", "Cursor → 10", show=False),
        Binding("home,g", "cursor_to(0)", "Cursor to start", show=False),
        Binding("end,G", "cursor_to(-1)", "Cursor to end", show=False),
        Binding("down,j,right_square_bracket", "jump(1)", "Next keypoint", show=False),
        Binding("up,k,left_square_bracket", "jump(-1)", "Previous keypoint", show=False),
        Binding("a,insert", "add", "Add"),
        Binding("x,delete", "remove", "Remove"),
        Binding("comma,less_than_sign", "nudge(-1)", "Nudge −1", show=False),
        Binding("full_stop,greater_than_sign", "nudge(1)", "Nudge +1", show=False),
        Binding("b", "until", "End keyframes here (B)", show=False),
        Binding("t", "tag", "Tag"),
        Binding("v", "preview", "Preview"),
        Binding("s,ctrl+s", "save", "Save"),
        Binding("X", "discard", "Discard changes", show=False),
    ]

    def __init__(self) -> None:
        super().__init__()
        self.model = None
        self._loaded_path = None
        self._preview: Text | None = None

    @property
    def dirty(self) -> bool:
        return bool(self.model is not None and self.model.dirty)

    def compose(self):
        yield from self.compose_tabs()
        yield Static("", id="author-info")
        yield Timeline(id="author-timeline")
        yield Static("", id="author-cursor")
        t = DataTable(id="author-table", cursor_type="row", zebra_stripes=True)
        t.can_focus = False  # the screen's keys drive it; a focused table would eat j/k/enter
        yield t
        yield Static("", id="author-selected")
        yield Static("", id="author-preview")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        t = self.query_one(DataTable)
        for c, w in (("#", 2), ("sample", 6), ("t s", 6), ("class", 14), ("err mm", 6),
                     ("reason", None)):
            t.add_column(c, key=c, width=w)
        self.query_one("#author-preview").display = False

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self._load_if_needed()
        self.redraw()

    def session_changed(self, session) -> None:
        if not self.dirty:
            self._loaded_path = None  # reload on next show

    def _load_if_needed(self) -> None:
        from teachtool.tui.author_model import AuthorModel

        sess = self.app.session
        if sess is None:
            self.model = None
            self._loaded_path = None
            return
        if self._loaded_path == sess.path and self.model is not None:
            return
        if self.dirty:
            return
        self.model = None
        self._loaded_path = sess.path
        self._preview = None
        if not sess.has_demo():
            return
        with self.guard(f"loading {sess.name}"):
            self.model = AuthorModel.from_session(sess)
            self.query_one(Timeline).set_data(self.model.activity, self.model.speed_m_s)

    # --- drawing ------------------------------------------------------------------------------

    def redraw(self) -> None:
        info = self.query_one("#author-info", Static)
        m = self.model
        sess = self.app.session
        tl = self.query_one(Timeline)
        table = self.query_one(DataTable)
        if m is None:
            table.clear()
            tl.set_data(np.zeros(0), np.zeros(0))
            if sess is None:
                info.update("No session: pick one on Sessions (1) or start one (n there).")
            else:
                info.update(f"{sess.name} has no demonstration yet: record it on Teach (2).")
            self.query_one("#author-cursor", Static).update("")
            self.query_one("#author-selected", Static).update("")
            return
        sel = m.selected()
        emm, edeg = m.errors()
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(f"{sess.name}", style="bold")
        t.append(f"  {m.n} samples  {len(m.keypoints)} keypoints")
        if m.until is not None:
            # B of --until: said only when set, so the whole-demonstration view is unchanged.
            t.append(f"  keyframed 0..{m.until}, then as recorded", style="cyan")
        if m.keypoints:
            t.append(f"  interp. error ≤ {emm:.1f} mm / {edeg:.1f}°")
            untagged = sum(1 for c in m.classes if not c)
            if untagged:
                t.append(f"  {untagged} untagged", style="yellow")
        if m.dirty:
            t.append("  ● unsaved", style="bold red")
        info.update(t)
        tl.set_marks([kp.index for kp in m.keypoints], m.cursor,
                     m.keypoints[sel].index if sel is not None else None)
        c = Text(no_wrap=True, overflow="ellipsis")
        i = m.cursor
        p = m.pose[i]
        c.append(f"cursor {i} {m.t_s[i]:.1f} s ", style="bold")
        c.append(f"xyz {p[0] * 1000:.1f} {p[1] * 1000:.1f} {p[2] * 1000:.1f} mm  "
                 f"v {m.speed_m_s[i] * 1000:.1f} mm/s  skin {m.activity[i]:.1f}")
        self.query_one("#author-cursor", Static).update(c)
        table.clear()
        errs = m.segment_errors_mm()
        for j, (kp, cls) in enumerate(zip(m.keypoints, m.classes)):
            mark = "▶" if j == sel else ""
            table.add_row(f"{mark}{j}", str(kp.index), f"{m.t_s[kp.index]:.1f}", cls or "-",
                          "" if math.isnan(errs[j]) else f"{errs[j]:.1f}", kp.reason)
        if sel is not None:
            table.move_cursor(row=sel)
        self.query_one("#author-selected", Static).update(selected_text(m, sel, errs))
        pv = self.query_one("#author-preview", Static)
        if self._preview is not None:
            pv.update(self._preview)

    # --- actions ------------------------------------------------------------------------------

    def _model(self):
        if self.model is None:
            self.notify("no demonstration to author: open a recorded session (1) or record "
                        "one (2)", severity="warning")
        return self.model

    def _edit(self, what: str, fn) -> None:
        m = self._model()
        if m is None:
            return
        with self.guard(what):
            msg = fn(m)
            if msg:
                self.notify(msg, timeout=3)
        self.redraw()

    def action_cursor(self, delta: int) -> None:
        if self.model is not None:
            self.model.move_cursor(delta)
            self.redraw()

    def action_cursor_to(self, where: int) -> None:
        if self.model is not None:
            self.model.cursor = 0 if where == 0 else self.model.n - 1
            self.redraw()

    def action_jump(self, direction: int) -> None:
        if self.model is not None:
            self.model.jump(direction)
            self.redraw()

    def action_propose(self) -> None:
        if self._model() is None:
            return

        def done(ans: dict | None) -> None:
            if ans is None:
                return
            from teachtool.ranges import K_SEGMENTS, RangeError

            text = ans["k"].strip().lower()
            k = None
            if text not in ("", "auto", "a"):
                try:
                    k = K_SEGMENTS.parse(text, "segments k")
                except RangeError as e:
                    self.notify(f"{e} (or blank for automatic)", severity="error")
                    return
            self._do_propose(k)

        self.app.push_screen(FormDialog(
            "Propose keypoints",
            [("k", "segments k (the paper used 7); blank = automatic", "7")]), done)

    def action_propose_auto(self) -> None:
        if self._model() is not None:
            self._do_propose(None)

    def _do_propose(self, k: int | None) -> None:
        def fn(m):
            prop = m.propose(k)
            return (f"proposed {len(prop.keypoints)} keypoints "
                    f"({'automatic' if k is None else f'k={k}'}), error ≤ "
                    f"{prop.max_error_mm:.1f} mm")
        self._edit("propose", fn)

    def action_add(self) -> None:
        self._edit("add", lambda m: f"keypoint {m.add()} added at sample {m.cursor}")

    def action_remove(self) -> None:
        self._edit("remove", lambda m: f"keypoint at sample {m.remove()} removed")

    def action_nudge(self, delta: int) -> None:
        self._edit("nudge", lambda m: None if m.nudge(delta) is not None else None)

    def action_until(self) -> None:
        def fn(m):
            b = m.set_until()
            return ("keyframes cover the whole demonstration" if b is None else
                    f"keyframes end at sample {b}; samples {b + 1}..{m.n - 1} replay as recorded")
        self._edit("end of the keyframed part", fn)

    def action_tag(self) -> None:
        m = self._model()
        if m is None:
            return
        if not m.keypoints:
            self.notify("no keypoints yet: press p to propose them", severity="warning")
            return
        pos = m.selected()
        with self.guard("interaction classes"):
            opts = class_options(m)

            def done(name: str | None) -> None:
                if name is None:
                    return
                self._edit("tag", lambda mm: f"keypoint {mm.tag(name)} tagged {name}")

            self.app.push_screen(ChoiceDialog(
                f"Interaction class of keypoint {pos} (sample {m.keypoints[pos].index})", opts,
                current=m.classes[pos]), done)

    def action_preview(self) -> None:
        m = self._model()
        if m is None:
            return
        pv = self.query_one("#author-preview", Static)
        if pv.display:
            pv.display = False
            self.query_one(DataTable).display = True
            self._preview = None
            return
        sess = self.app.session
        taught = sess.meta.get("object") or self.app.settings.object.spec

        def done(ans: dict | None) -> None:
            if ans is None:
                return
            from teachtool.ranges import OFFSET_MM
            from teachtool.types import ObjectSpec

            with self.guard("preview"):
                t_obj = ObjectSpec.parse(taught)
                target = ObjectSpec.parse(ans["object"] or taught)
                off = [OFFSET_MM.parse(v or "0", what) / 1000.0
                       for v, what in ((ans["dx"], "moved by x"), (ans["dy"], "moved by y"))]
                poses = m.adapted(t_obj, target, (off[0], off[1], 0.0))
                self._preview = preview_text(m, poses, t_obj.spec, target.spec, off)
                pv.update(self._preview)
                pv.display = True
                self.query_one(DataTable).display = False

        self.app.push_screen(FormDialog("Preview the template on another object", [
            ("object", f"target object (taught: {taught})", "sphere:70:34"),
            ("dx", "object moved by x, mm", "0"),
            ("dy", "object moved by y, mm", "0"),
        ], hint="v again hides the preview"), done)

    def save(self) -> bool:
        m = self._model()
        sess = self.app.session
        if m is None or sess is None:
            return False
        ok = False
        with self.guard("save"):
            m.save(sess)
            ok = True
            self.notify(f"template saved to {sess.template_path}")
        self.redraw()
        return ok

    def action_save(self) -> None:
        self.save()

    def action_discard(self) -> None:
        if not self.dirty:
            self.notify("nothing to discard")
            return

        def done(ans: str | None) -> None:
            if ans == "y":
                self.model.dirty = False
                self._loaded_path = None
                self._load_if_needed()
                self.redraw()
                self.notify("changes discarded: template as saved")

        self.app.push_screen(AskDialog("Discard unsaved template changes?",
                                       [("y", "discard"), ("n", "keep editing")]), done)


def selected_text(m, sel: int | None, errs: list[float]) -> Text:
    """Two lines about the keypoint nearest the cursor: its class, the suggested class and why,
    and the interpolation error of the segment that ends at it."""
    t = Text(overflow="ellipsis")
    if sel is None:
        t.append("no keypoints: p proposes them (k segments or automatic)", style="dim")
        return t
    kp = m.keypoints[sel]
    sug, why = m.suggestions[sel] if sel < len(m.suggestions) else ("", "")
    t.append(f"keypoint {sel} @ {kp.index}: ", style="bold")
    t.append(f"{m.classes[sel]}", style="bold yellow")
    if not math.isnan(errs[sel]):
        t.append(f"  segment error {errs[sel]:.1f} mm")
    if sug:
        t.append(f"\nsuggested {sug}" + (f": {why}" if why else ""), style="dim")
    return t


def preview_text(m, poses: np.ndarray, taught: str, target: str, off_m) -> Text:
    """The adapted keypoints T beside the taught ones R: position of each (mm, base frame), and
    Δ = T − R per keypoint (mm, and the rotation between them in degrees)."""
    from scipy.spatial.transform import Rotation

    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(f"{taught} → {target}, moved ({off_m[0] * 1000:g}, {off_m[1] * 1000:g}) mm; "
             "R taught, T = R + Δ (mm)\n", style="bold")
    t.append(f"{'#':<2}{'class':<10}{'R x':>7}{'y':>6}{'z':>6} {'T x':>7}{'y':>6}{'z':>6} "
             f"{'Δx':>6}{'Δy':>6}{'Δz':>6}{'Δ°':>5}\n", style="dim")
    for j, (kp, cls) in enumerate(zip(m.keypoints, m.classes)):
        r = m.pose[kp.index]
        a = poses[j]
        d = (a[:3] - r[:3]) * 1000.0
        # The angle of the rotation from the taught to the adapted orientation (not the
        # difference of rotation vectors, which is no angle away from zero).
        ang = math.degrees((Rotation.from_rotvec(r[3:]).inv()
                            * Rotation.from_rotvec(a[3:])).magnitude())
        moved = bool(np.any(np.abs(d) >= 0.05) or ang >= 0.05)
        # x is the widest (about -120 mm on the twin); y and z get one column less so a row
        # fits an 80-column terminal.
        t.append(f"{j} {(cls or '-')[:10]:<10}"
                 + "".join(f"{v[0] * 1000:7.1f}{v[1] * 1000:6.1f}{v[2] * 1000:6.1f} "
                           for v in (r, a)))
        t.append("".join(f"{v:6.1f}" for v in d) + f"{ang:5.1f}\n",
                 style="bold" if moved else "dim")
    t.rstrip()
    return t
