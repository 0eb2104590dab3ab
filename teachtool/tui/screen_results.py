"""The Results screen: the session's report (``teachtool.report.build_report``) as four pages —
outcome × prediction (the paper's Table 5), success rates with the χ² test, the decision-time
histogram, and outcome against perturbation direction as a polar map.

The report reads every trial from disk, so it is built in a thread worker; the page is drawn
from the finished dict. Pure page renderers (``page_*``) take the report dict and return Rich
renderables, so tests can check them without an app.
"""

from __future__ import annotations

from rich.console import Group
from rich.table import Table
from rich.text import Text
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.widgets import Static

from teachtool.report import TARGETED_MODE
from teachtool.tui.base import TeachtoolScreen
from teachtool.tui.messages import ReportBuilt
from teachtool.tui.widgets_live import histogram_text, polar_map_text

PAGES = [("o", "outcome", "outcome × prediction"), ("c", "rates", "success & χ²"),
         ("h", "times", "decision times"), ("m", "map", "direction map")]


def _titled(title: str, table: Table) -> Group:
    """A bold heading line above a table (a table title would wrap to the table's width)."""
    return Group(Text(title, style="bold"), table)


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.0f} %"


def _labels(obp: dict) -> list[str]:
    return sorted({lab for a in obp.values() for p in a.values() for lab in p},
                  key=lambda c: (not c.startswith("S"), c))


def page_outcome(rep: dict):
    """Real outcome × prediction per group (Table 5), and the prediction true-positive rates."""
    obp = rep.get("outcome_by_prediction") or {}
    if not obp:
        return Text("No finished trials yet: run some on Replay (4).", style="dim")
    labs = _labels(obp)
    t = Table(expand=False, pad_edge=False)
    t.add_column("group", style="bold")
    t.add_column("prediction")
    for lab in labs:
        t.add_column(lab, justify="right",
                     style="green" if lab.startswith("S") else ("red" if lab.startswith("F")
                                                                 else "yellow"))
    t.add_column("total", justify="right", style="bold")
    for group, preds in obp.items():
        first = True
        for pname in ("success predicted", "failure predicted", "undecided"):
            if pname not in preds:
                continue
            c = preds[pname]
            t.add_row(group if first else "", pname, *[str(c.get(lab, 0)) for lab in labs],
                      str(sum(c.values())))
            first = False
    parts = [_titled("Real outcome × prediction (paper, Table 5)", t)]
    pa = rep.get("prediction_accuracy") or {}
    if any(v.get("decided") for v in pa.values()):
        a = Table(pad_edge=False)
        for c in ("group", "success TPR", "failure TPR", "decided", "undecided"):
            a.add_column(c, justify="left" if c == "group" else "right")
        for group, v in pa.items():
            a.add_row(group, _pct(v.get("success_tpr")), _pct(v.get("failure_tpr")),
                      str(v.get("decided", 0)), str(v.get("undecided", 0)))
        parts += [Text(""), _titled("Prediction true-positive rates (decided trials)", a)]
    return Group(*parts)


def _bar(rate, width: int = 20) -> Text:
    t = Text()
    if rate is None:
        t.append("·" * width, style="dim")
        return t
    n = int(round(rate * width))
    t.append("█" * n, style="green")
    t.append("░" * (width - n), style="red")
    return t


def page_rates(rep: dict):
    """Success rate per group with bars, the χ² test, and recovery by decision time."""
    sr = rep.get("success_rates") or {}
    groups = sr.get("groups") or {}
    if not groups:
        return Text("No labelled trials yet: label them on Label (5).", style="dim")
    t = Table(pad_edge=False)
    for c in ("group", "successes", "labelled", "rate", ""):
        t.add_column(c, justify="left" if c in ("group", "") else "right")
    for group, a in groups.items():
        t.add_row(group, str(a["successes"]), str(a["n"]), _pct(a["success_rate"]),
                  _bar(a["success_rate"]))
    parts = [_titled("Success rate by group", t), Text("")]
    lines = Text()
    if "chi2" in sr:
        imp = sr.get("relative_improvement")
        lines.append("intervention vs baseline: relative improvement ")
        lines.append("—" if imp is None else f"{100 * imp:+.0f} %", style="bold")
        lines.append("\n")
        if sr.get("chi2") is not None:
            lines.append(f"χ² = {sr['chi2']:.2f}   p (one-sided, intervention better) = "
                         f"{sr['p_one_sided']:.3g}   p (two-sided) = {sr['p_two_sided']:.3g}\n",
                         style="bold")
        else:
            lines.append("χ²: not defined (a column of the 2×2 table is empty)\n", style="dim")
        if "modes_chi2" in sr:
            m = sr["modes_chi2"]
            lines.append(f"outcome modes {'/'.join(m['labels'])}: χ² = {m['chi2']:.2f} "
                         f"(dof {m['dof']}), p = {m['p']:.3g}\n")
        if sr.get("per_mode"):
            lines.append("each mode, baseline → intervention: " + ", ".join(
                f"{lab} {m['baseline']}→{m['intervention']} (p {m['p_two_sided']:.2g})"
                for lab, m in sr["per_mode"].items()) + "\n")
        g = sr.get("others_grouped")
        if g:
            # The paper's check that the recovery left the other modes alone.
            lines.append(f"the failures other than {TARGETED_MODE} grouped, as the paper tests "
                         f"them: "
                         f"{'+'.join(g['labels'])} {g['baseline']}→{g['intervention']} "
                         f"(p {g['p_two_sided']:.2g})\n")
    else:
        lines.append("χ² needs both a baseline and an intervention group (mode alternate).\n",
                     style="dim")
    parts.append(lines)
    rec = rep.get("recovery_by_decision_time") or []
    if rec:
        r = Table(pad_edge=False)
        for c in ("decided by", "decided", "succeeded", "rate"):
            r.add_column(c, justify="right")
        step = max(1, len(rec) // 6)
        shown = rec[::step] + ([rec[-1]] if (len(rec) - 1) % step else [])
        for x in shown:
            r.add_row(f"{x['by_t_s']:.1f} s", str(x["decided"]), str(x["succeeded"]),
                      _pct(x["rate"]))
        parts.append(_titled("Recovery by how early failure was decided (intervention)", r))
    fw = rep.get("failure_decisions_by_window")
    if fw:
        split = fw["split_s"]
        w = Table(pad_edge=False)
        w.add_column("failure decided")
        groups = list(fw["groups"])
        for g in groups:
            w.add_column(f"{g} succeeded", justify="right")
        w.add_column("p (interv. > base.)", justify="right")
        for name, head in (("by", f"by {split:.1f} s"), ("after", f"after {split:.1f} s")):
            cells = []
            for g in groups:
                c = fw["groups"][g][name]
                cells.append(f"{c['succeeded']}/{c['decided']}" if c["decided"] else "—")
            p = fw["p_one_sided"].get(name)
            w.add_row(head, *cells, "—" if p is None else f"{p:.2g}")
        # The paper: no recovery from a failure decided after 8.1 s; the baseline column is
        # what those trials do with no shift.
        parts.append(Text(""))
        parts.append(_titled(f"Failure decided by {split:.1f} s and after (paper: none "
                             "recovered after)", w))
    return Group(*parts)


def page_times(rep: dict, width: int = 76):
    """Histogram of decision times, stacked by group / prediction / outcome (Figure 7C)."""
    dt = rep.get("decision_times") or {}
    if not dt.get("counts"):
        return Text("No decisions yet: run trials with a model (mode predict, recover or "
                    "alternate).", style="dim")
    head = Text("Decision times (paper, Figure 7C): trials per bin, by group/prediction/outcome\n",
                style="bold")
    return Group(head, histogram_text(dt["bins_s"], dt["counts"], height=8, width=width))


def page_map(rep: dict, radius: int = 7, width: int = 76):
    """Success rate by perturbation direction and size: the disc and the sector table; with
    recoveries in the session and ``width`` (characters) for it, a column of the unshifted
    trials' success per sector."""
    pol = rep.get("outcome_by_perturbation") or {}
    secs = pol.get("sectors") or []
    if not any(s.get("n") for s in secs):
        return Text("No labelled trials yet.", style="dim")
    edges = [r["from_mm"] for r in pol["rings"]] + [pol["rings"][-1]["to_mm"]]
    # With recoveries in the session, the disc mixes every group; the direction a grasp fails
    # in shows in the trials where nothing acted (report.outcome_by_perturbation_unshifted).
    quiet = (rep.get("outcome_by_perturbation_unshifted") or {}).get("sectors") or []
    mixed = any(q.get("n") for q in quiet)
    quiet = quiet if mixed and width >= 96 else []  # beside the disc: 80 columns have no room
    head = Text("Outcome against perturbation direction θ and size r (seen from above)"
                + ((", every group together; unshifted: the baseline and open-loop trials, "
                    "where no recovery acted" if quiet else
                    ", every group together (`teachtool report` maps the unshifted trials too)")
                   if mixed else "") + "\n", style="bold")
    disc = polar_map_text(pol["grid_n_successes"], edges, radius_chars=radius)
    t = Table(pad_edge=False, box=None)
    t.add_column("θ sector", justify="right")
    t.add_column("n", justify="right")
    t.add_column("success", justify="right")
    if quiet:
        t.add_column("unshifted (n)", justify="right")
    for k, s in enumerate(secs):
        row = [f"{s['from_deg']:+.0f}…{s['to_deg']:+.0f}°", str(s["n"]), _pct(s["success_rate"])]
        if quiet:
            row.append(f"{_pct(quiet[k]['success_rate'])} ({quiet[k]['n']})")
        t.add_row(*row)
    rings = Table(pad_edge=False, box=None)
    rings.add_column("r ring", justify="right")
    rings.add_column("n", justify="right")
    rings.add_column("success", justify="right")
    for r in pol["rings"]:
        rings.add_row(f"{r['from_mm']:.1f}-{r['to_mm']:.1f} mm", str(r["n"]),
                      _pct(r["success_rate"]))
    side = Table.grid(padding=(0, 3))
    side.add_row(disc, Group(t, Text(""), rings))
    return Group(head, side)


class ResultsScreen(TeachtoolScreen):
    MODE = "results"
    HELP_INTRO = ("The session's report: o outcome × prediction, c success rates and χ², "
                  "h decision times, m direction map; n/p cycle the pages, r rebuilds.")

    DEFAULT_CSS = """
    ResultsScreen #results-pages { height: 1; padding: 0 1; }
    ResultsScreen #results-scroll { height: 1fr; padding: 0 1; }
    """

    BINDINGS = [Binding(k, f"page('{pid}')", title) for k, pid, title in PAGES] + [
        Binding("n,right,tab", "cycle(1)", "Next page", show=False),
        Binding("p,left,shift+tab", "cycle(-1)", "Previous page", show=False),
        Binding("r,f5", "refresh", "Rebuild"),
        Binding("down,j", "scroll(1)", "Scroll down", show=False),
        Binding("up,k", "scroll(-1)", "Scroll up", show=False),
    ]

    def __init__(self, session=None) -> None:
        super().__init__()
        self._session = session
        self.page = "outcome"
        self.report: dict | None = None
        self._error: str | None = None
        self._built_for = None
        #: The report warnings last shown (a toast each), so a refresh does not repeat them.
        self._warned: tuple = ()

    @property
    def session(self):
        return self._session or getattr(self.app, "session", None)

    def session_changed(self, session) -> None:
        self._built_for = None
        self._warned = ()  # another session's report says its own warnings

    def compose(self):
        yield from self.compose_tabs()
        yield Static("", id="results-pages")
        with VerticalScroll(id="results-scroll"):
            yield Static("", id="results-body")
        yield from self.compose_footer()

    def on_mount(self) -> None:
        self.action_refresh()

    def on_screen_resume(self) -> None:
        super().on_screen_resume()
        self.action_refresh()

    def action_refresh(self) -> None:
        sess = self.session
        self._draw()
        if sess is None:
            return
        self._built_for = sess.path
        path = sess.path

        def work() -> None:
            from teachtool.report import build_report
            from teachtool.session import Session

            try:
                rep = build_report(Session.open(path))
                self.app.call_from_thread(self.post_message, ReportBuilt(rep))
            except Exception as e:  # noqa: BLE001 - shown on the page
                self.app.call_from_thread(self.post_message,
                                          ReportBuilt(None, str(e) or type(e).__name__))

        self.run_worker(work, thread=True, group="report", exclusive=True, exit_on_error=False)

    def on_report_built(self, msg: ReportBuilt) -> None:
        self.report, self._error = msg.report, msg.error
        warnings = tuple((msg.report or {}).get("warnings") or ())
        if warnings != self._warned:
            self._warned = warnings
            for w in warnings:  # e.g. a batch gated by a model trained on another plan
                self.notify(w, severity="warning", timeout=15)
        self._draw()

    def _draw(self) -> None:
        strip = Text(no_wrap=True, overflow="ellipsis")
        for k, pid, title in PAGES:
            strip.append(f" {k} {title} ", style="bold reverse" if pid == self.page else "")
            strip.append(" ")
        rep = self.report
        if rep is not None:
            strip.append(f"  {rep['trials']} trials, {rep['labelled']} labelled", style="dim")
        self.query_one("#results-pages", Static).update(strip)
        body = self.query_one("#results-body", Static)
        if self.session is None:
            body.update(Text("No session: open one on Sessions (1).", style="dim"))
        elif self._error:
            body.update(Text(f"report: {self._error}", style="red"))
        elif rep is None:
            body.update(Text("building the report…", style="dim"))
        else:
            w = max(40, (self.size.width or 80) - 4)
            radius = max(5, min(12, ((self.size.height or 24) - 9) // 2))
            body.update({"outcome": page_outcome, "rates": page_rates,
                         "times": lambda r: page_times(r, w),
                         "map": lambda r: page_map(r, radius, w)}[self.page](rep))

    def action_page(self, pid: str) -> None:
        self.page = pid
        self._draw()
        self.query_one(VerticalScroll).scroll_home(animate=False)

    def action_cycle(self, step: int) -> None:
        ids = [p for _k, p, _t in PAGES]
        self.action_page(ids[(ids.index(self.page) + int(step)) % len(ids)])

    def action_scroll(self, step: int) -> None:
        vs = self.query_one(VerticalScroll)
        vs.scroll_relative(y=3 * int(step), animate=False)
