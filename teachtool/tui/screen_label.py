"""The Label screen: the session's trials in a table, one key per outcome code to set the
selected trial's label (recorded as the operator's), undo of the last label, and for the
selected trial its perturbation, prediction (trace against the bands) and, on the twin, the
judge's verdict it overrides.

Labels are written straight into the trial's ``trial.toml`` by ``Session.set_trial_label`` (the
previous label kept in ``label_history``); undo writes back the metadata as it was before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rich.text import Text
from textual.binding import Binding
from textual.widgets import DataTable, Static

from teachtool.report_decisions import recorded_rule
from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.widgets_live import ZPlot

#: Keys of the built-in outcome codes (every one of ``types.BUILTIN_OUTCOMES``, with the
#: meanings of session schema 2: F3 shift, F4 miss), mnemonic: s success, e ejected (trapped
#: under the index finger), d dropped, p pushed out of the recess, m missed, x none of the
#: rules (X).
BUILTIN_KEYS: dict[str, str] = {"S1": "s", "F1": "e", "F2": "d", "F3": "p", "F4": "m", "X": "x"}
#: Letters handed to lab-defined codes, in order (none of them used by the screen or the app).
SPARE_KEYS = "abcfiwyzotvl"
#: A few words per built-in code for the key legend.
SHORT = {"S1": "success", "F1": "trapped", "F2": "dropped", "F3": "pushed out", "F4": "missed",
         "X": "none"}

COLUMNS = ("#", "group", "r mm", "θ°", "pred", "at s", "recov", "label", "by", "judge")


@dataclass
class OutcomeKey:
    code: str
    key: str
    meaning: str


def outcome_keys(session) -> list[OutcomeKey]:
    """The codes the operator can set and their keys, in the order of
    ``outcome_codes(session.meta)`` (the list ``set_trial_label`` checks): the built-ins with
    their own keys, then the lab-defined ones from the session's ``outcomes`` table (code =
    meaning) with the spare letters in turn. A code with no key left (more lab codes than
    ``SPARE_KEYS``) is not listed; ``unkeyed_codes`` names it."""
    from teachtool.session import outcome_codes

    codes = outcome_codes(session.meta if session is not None else None)
    spare = iter(SPARE_KEYS)
    out = []
    for c, m in codes.items():
        k = BUILTIN_KEYS.get(c) or next(spare, None)
        if k is not None:
            out.append(OutcomeKey(c, k, m))
    return out


def unkeyed_codes(session, keys: list[OutcomeKey]) -> list[str]:
    """The session's outcome codes that ``keys`` gives no key (set them with 'teachtool
    label')."""
    from teachtool.session import outcome_codes

    have = {k.code for k in keys}
    return [c for c in outcome_codes(session.meta if session is not None else None)
            if c not in have]


def _short(meaning: str) -> str:
    """``"object trapped under the index finger and ejected"`` -> ``trapped``; for the legend."""
    words = meaning.replace(":", "").split()
    skip = {"object", "success", "other", "the", "a", "after"}
    for w in words:
        if w.lower() not in skip:
            return w
    return words[0] if words else ""


def trial_row(meta: dict) -> tuple:
    """One table row from a trial's metadata."""
    p = meta.get("perturbation") or {}
    d = meta.get("decision") or {}
    rec = meta.get("recovery") or {}
    dec = int(d.get("value", -1))
    pred = {1: "F", 0: "S"}.get(dec, "—" if meta.get("mode", "open-loop") != "open-loop" else "")
    at = d.get("t_s")
    status = meta.get("status", "")
    label = meta.get("label") or ("aborted" if status == "aborted" else "")
    source = meta.get("label_source") or ""
    judge = ""
    if source == "auto":
        judge = meta.get("label", "")
    else:
        for h in meta.get("label_history", []) or []:
            if h.get("label_source") == "auto":
                judge = h.get("label", "")
    return (str(meta.get("index", "")), str(meta.get("mode", "")),
            f"{1000 * float(p.get('r_m', 0.0)):.1f}",
            f"{math.degrees(float(p.get('theta_rad', 0.0))):+.0f}", pred,
            f"{float(at):.1f}" if at is not None else "", "yes" if rec.get("fired") else "",
            label, {"auto": "judge", "operator": "you"}.get(source, source), judge)


def judge_of(meta: dict) -> tuple[str | None, str | None]:
    """The twin judge's label and reason for a trial (None on a real rig)."""
    if meta.get("label_source") == "auto":
        return meta.get("label"), meta.get("judge_reason")
    for h in reversed(meta.get("label_history", []) or []):
        if h.get("label_source") == "auto":
            return h.get("label"), meta.get("judge_reason")
    return None, meta.get("judge_reason")


class LabelScreen(TeachtoolScreen):
    MODE = "label"
    HELP_INTRO = ("Pick a trial (j/k), press its outcome key; u undoes the last label. On the "
                  "twin the judge's label is shown and yours overrides it.")

    DEFAULT_CSS = """
    LabelScreen #label-info { height: 1; padding: 0 1; }
    LabelScreen #label-table { height: 1fr; min-height: 4; }
    LabelScreen #label-detail { height: 3; padding: 0 1; }
    LabelScreen #label-plot { height: 6; padding: 0 1; }
    LabelScreen #label-keys { height: auto; max-height: 2; padding: 0 1; }
    """

    BASE_BINDINGS = [
        Binding("down,j", "cursor(1)", "Next trial", show=False),
        Binding("up,k", "cursor(-1)", "Previous trial", show=False),
        Binding("n", "next_unlabelled", "Next unlabelled"),
        Binding("u,backspace", "undo", "Undo label"),
        Binding("r,f5", "refresh", "Reload", show=False),
    ]
    BINDINGS = BASE_BINDINGS + [
        Binding(k, f"label('{c}')", f"Label {c}", show=False) for c, k in BUILTIN_KEYS.items()
    ]

    def __init__(self, settings=None, session=None) -> None:
        super().__init__()
        self._settings = settings
        self._session = session
        self._metas: list[dict] = []
        self._undo: list[tuple[int, dict]] = []
        self._keys: list[OutcomeKey] = []
        self._plot_cache: dict[int, tuple] = {}
        self._loaded_path = None

    @property
    def session(self):
        return self._session or getattr(self.app, "session", None)

    def session_changed(self, session) -> None:
        self._loaded_path = None
        self._undo.clear()

    # --- layout ------------------------------------------------------------------------------

    def compose(self):
        yield from self.compose_tabs()
        yield Static("", id="label-info")
        yield DataTable(id="label-table", cursor_type="row", zebra_stripes=True)
        yield Static("", id="label-detail")
        yield ZPlot(id="label-plot")
        yield Static("", id="label-keys")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        t = self.query_one(DataTable)
        for c in COLUMNS:
            t.add_column(c, key=c)
        self.action_refresh()

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self.action_refresh()

    # --- keys for lab-defined codes ------------------------------------------------------------

    def _install_code_keys(self) -> None:
        self._keys = outcome_keys(self.session)
        for ok in self._keys:
            if ok.code not in BUILTIN_KEYS:
                self._bindings.bind(ok.key, f"label('{ok.code}')", f"Label {ok.code}",
                                    show=False)

    @property
    def screen_bindings(self) -> list[Binding]:
        return list(self.BINDINGS) + [Binding(k.key, f"label('{k.code}')", f"Label {k.code}")
                                      for k in self._keys if k.code not in BUILTIN_KEYS]

    # --- data ---------------------------------------------------------------------------------

    def action_refresh(self) -> None:
        from teachtool.session import Session

        sess = self.session
        t = self.query_one(DataTable)
        keep = t.cursor_row if self._metas else None
        self._metas = []
        self._plot_cache.clear()
        if sess is not None:
            with self.guard("reading trials"):
                fresh = Session.open(sess.path)  # labels may have changed on disk
                for i in fresh.trial_indices():
                    try:
                        self._metas.append(fresh.load_trial_meta(i))
                    except Exception as e:  # noqa: BLE001 - one broken trial is listed as such
                        self._metas.append({"index": i, "status": "broken", "error": str(e)})
        if self._loaded_path != (sess.path if sess is not None else None):
            self._loaded_path = sess.path if sess is not None else None
            self._undo.clear()
            keep = None
        self._install_code_keys()
        t.clear()
        for m in self._metas:
            t.add_row(*trial_row(m), key=str(m.get("index")))
        if self._metas:
            if keep is None:
                unl = [k for k, m in enumerate(self._metas)
                       if not m.get("label") and m.get("status") == "done"]
                keep = unl[0] if unl else 0
            t.move_cursor(row=min(keep, len(self._metas) - 1))
        self._show_info()
        self._show_detail()
        self._show_keys()

    def _show_info(self) -> None:
        sess = self.session
        info = self.query_one("#label-info", Static)
        if sess is None:
            info.update("No session: open one on Sessions (1).")
            return
        done = [m for m in self._metas if m.get("status") == "done"]
        lab = [m for m in done if m.get("label")]
        by_you = sum(1 for m in lab if m.get("label_source") == "operator")
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(sess.name, style="bold")
        t.append(f"  {len(self._metas)} trials, {len(lab)}/{len(done)} labelled "
                 f"({len(lab) - by_you} by the judge, {by_you} by you)")
        if len(done) > len(lab):
            t.append(f"  {len(done) - len(lab)} to label", style="yellow")
        if not self._metas:
            t.append("  — run trials on Replay (4)", style="dim")
        info.update(t)

    def _selected(self) -> dict | None:
        t = self.query_one(DataTable)
        if not self._metas or t.cursor_row is None or t.cursor_row >= len(self._metas):
            return None
        return self._metas[t.cursor_row]

    def _trace(self, index: int) -> tuple:
        if index not in self._plot_cache:
            z = zf = []
            try:
                tr = self.session.load_trial(index)
                from teachtool.tui.replay_render import trace_columns

                z, zf = trace_columns(tr.recording.extra or {})
            except Exception:  # noqa: BLE001 - no trace is shown as none
                pass
            self._plot_cache[index] = (z, zf)
        return self._plot_cache[index]

    def _show_detail(self) -> None:
        d = self.query_one("#label-detail", Static)
        plot = self.query_one(ZPlot)
        m = self._selected()
        if m is None:
            d.update("")
            plot.show([], [])
            return
        if m.get("status") == "broken":
            d.update(Text(f"trial {m['index']}: {m.get('error')}", style="red"))
            plot.show([], [])
            return
        p = m.get("perturbation") or {}
        dec = m.get("decision") or {}
        rec = m.get("recovery") or {}
        t = Text(no_wrap=True, overflow="ellipsis")
        t.append(f"trial {m.get('index')}", style="bold")
        t.append(f"  {m.get('mode', '')}  {m.get('status', '')}  perturbation r "
                 f"{1000 * float(p.get('r_m', 0)):.2f} mm θ "
                 f"{math.degrees(float(p.get('theta_rad', 0))):+.0f}° (dx "
                 f"{1000 * float(p.get('dx_m', 0)):+.2f}, dy {1000 * float(p.get('dy_m', 0)):+.2f}"
                 " mm)\n")
        v = int(dec.get("value", -1))
        if v >= 0:
            t.append("prediction ")
            t.append("FAILURE" if v == 1 else "SUCCESS", style="bold red" if v == 1
                     else "bold green")
            t.append(f" decided at {float(dec.get('t_s', 0)):.1f} s (sample "
                     f"{dec.get('sample', '?')})")
        else:
            t.append("prediction: " + ("none (open loop)" if m.get("mode") == "open-loop"
                                       else "undecided"), style="dim")
        if rec.get("fired"):
            t.append(f"  recovery fired at {float(rec.get('t_s', 0)):.1f} s", style="yellow")
        elif rec.get("why_not"):
            t.append(f"  no recovery: {rec['why_not']}", style="dim")
        t.append("\n")
        jl, jr = judge_of(m)
        if jl:
            t.append(f"judge (twin): {jl}" + (f" — {jr}" if jr else ""))
        else:
            t.append("judge: none (real rig: your label is the outcome)", style="dim")
        lab = m.get("label")
        t.append("   label ")
        if lab:
            t.append(lab, style="bold")
            t.append(f" ({'you' if m.get('label_source') == 'operator' else 'judge'})")
        else:
            t.append("—", style="yellow")
        d.update(t)
        z, zf = self._trace(int(m.get("index", 0)))
        dv = v if v >= 0 else None
        rs = int(rec["at_sample"]) + 1 if rec.get("fired") and "at_sample" in rec else None
        # open-loop trials (no rule) shade the default rule's sides
        plot.show(z, zf, decision_sample=dec.get("sample") if dv is not None else None,
                  decision_value=dv, recovery_sample=rs, rule=recorded_rule(m))

    def _show_keys(self) -> None:
        t = Text(overflow="ellipsis")
        for ok in self._keys:
            t.append(f" {ok.key} ", style="bold black on cyan")
            t.append(f" {ok.code} {SHORT.get(ok.code) or _short(ok.meaning)}  ")
        t.append(" u ", style="bold black on grey70")
        t.append(" undo  ")
        t.append(" n ", style="bold black on grey70")
        t.append(" next unlabelled")
        rest = unkeyed_codes(self.session, self._keys)
        if rest:
            t.append(f"  no key: {', '.join(rest)} ('teachtool label')", style="dim")
        self.query_one("#label-keys", Static).update(t)

    def on_data_table_row_highlighted(self, _event) -> None:
        self._show_detail()

    # --- actions ------------------------------------------------------------------------------

    def action_cursor(self, step: int) -> None:
        t = self.query_one(DataTable)
        if self._metas:
            t.move_cursor(row=max(0, min(len(self._metas) - 1, (t.cursor_row or 0) + step)))

    def action_next_unlabelled(self) -> None:
        t = self.query_one(DataTable)
        if not self._metas:
            return
        start = (t.cursor_row or 0) + 1
        n = len(self._metas)
        for k in range(n):
            j = (start + k) % n
            m = self._metas[j]
            if m.get("status") == "done" and not m.get("label"):
                t.move_cursor(row=j)
                return
        self.notify("every finished trial has a label", timeout=3)

    def action_label(self, code: str) -> None:
        sess = self.session
        m = self._selected()
        if sess is None or m is None:
            self.notify("no trial selected", severity="warning")
            return
        if m.get("status") not in ("done", "aborted"):
            self.notify(f"trial {m.get('index')} is {m.get('status')}: nothing to label",
                        severity="warning")
            return
        idx = int(m["index"])
        with self.guard(f"labelling trial {idx}"):
            before = sess.load_trial_meta(idx)
            sess.set_trial_label(idx, code, source="operator")
            self._undo.append((idx, before))
            self._reload_row(idx)
            self.notify(f"trial {idx}: {code}" + (f" (judge said {before.get('label')})"
                                                  if before.get("label_source") == "auto"
                                                  and before.get("label") != code else ""),
                        timeout=3)
            self.action_next_unlabelled_quiet()

    def action_next_unlabelled_quiet(self) -> None:
        """After labelling, move on to the next trial without a label (if any)."""
        t = self.query_one(DataTable)
        n = len(self._metas)
        start = (t.cursor_row or 0) + 1
        for k in range(n):
            j = (start + k) % n
            if self._metas[j].get("status") == "done" and not self._metas[j].get("label"):
                t.move_cursor(row=j)
                return

    def action_undo(self) -> None:
        sess = self.session
        if sess is None or not self._undo:
            self.notify("nothing to undo", timeout=2)
            return
        idx, before = self._undo.pop()
        with self.guard(f"undoing the label of trial {idx}"):
            sess.restore_trial_meta(idx, before)
            self._reload_row(idx)
            rows = [k for k, m in enumerate(self._metas) if int(m.get("index", -1)) == idx]
            if rows:
                self.query_one(DataTable).move_cursor(row=rows[0])
            self.notify(f"trial {idx}: label back to {before.get('label') or 'none'}",
                        timeout=3)

    def _reload_row(self, idx: int) -> None:
        sess = self.session
        meta = sess.load_trial_meta(idx)
        t = self.query_one(DataTable)
        for k, m in enumerate(self._metas):
            if int(m.get("index", -1)) == idx:
                self._metas[k] = meta
                for col, val in zip(COLUMNS, trial_row(meta)):
                    t.update_cell(str(idx), col, val)
        self._show_info()
        self._show_detail()
