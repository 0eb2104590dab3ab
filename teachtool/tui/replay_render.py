"""What the Replay screen draws from a ``ReplayLive`` state: the status line, the prediction
line, the running success rate per group, one line per finished trial (Rich text, no Textual)."""

from __future__ import annotations

import math

from rich.text import Text

from teachtool.ranges import BLIND_AT_DEFAULT_S

from teachtool.tui.replay_runner import ReplayLive, TrialLine, group_rates

MODE_TEXT = {
    "open-loop": "open loop (no predictor)",
    "predict": "predict only (baseline: never intervenes)",
    "recover": "predict and recover (intervention)",
    "alternate": "alternate baseline / intervention",
    "alternate-blind": "baseline / intervention / blind control (recovery at the blind time, "
                       f"{BLIND_AT_DEFAULT_S:g} s unless set, regardless)",
    "blind": "blind control only (recovery at the blind time regardless; pairs with a recover "
             "batch)",
}


def status_text(live: ReplayLive) -> Text:
    """The status line: state badge, trial counter, arm, sample, time, keypoint."""
    t = Text(no_wrap=True, overflow="ellipsis")
    badge = {
        "idle": (" ready ", "bold black on grey70"),
        "starting": (" starting… ", "bold black on yellow"),
        "running": (" ▶ RUNNING ", "bold black on green"),
        "stopping": (" ■ stopping… ", "bold white on red"),
        "done": (" done ", "bold black on cyan"),
        "stopped": (" ■ stopped ", "bold white on red"),
        "failed": (" failed ", "bold white on red"),
    }.get(live.status, (live.status, ""))
    t.append(badge[0], style=badge[1])
    if live.trial_k:
        t.append(f"  trial {live.trial_k}/{live.n_trials}", style="bold")
        t.append(f" {live.group}")
        if live.sample >= 0:
            t.append(f"  {live.sample + 1}/{live.n_samples} {live.t_s:.1f} s")
            kc = f" {live.keypoint_class}" if live.keypoint_class else ""
            t.append(f"  kp {live.keypoint + 1}/{live.n_keypoints}{kc}")
    return t


def prediction_text(live: ReplayLive) -> Text:
    """The trial's perturbation, Z, Zf, the decision (when and which), whether recovery
    fired."""
    t = Text(no_wrap=True, overflow="ellipsis")
    if not live.trial_k:
        return t
    t.append(f"r {live.r_mm:.1f} mm {live.theta_deg:+.0f}°  ", style="dim")
    z = live.z[-1] if live.z else math.nan
    zf = live.zf[-1] if live.zf else math.nan
    if math.isnan(z) and math.isnan(zf):
        t.append("no predictor (open loop)" if live.group == "open-loop" else "Z —", style="dim")
    else:
        t.append(f"Z {z:+.2f}  Zf {zf:+.2f}", style="bold")
        if live.warmup is not None and 0 <= live.sample < live.warmup:
            t.append(f"  warm-up to sample {live.warmup}", style="dim")
    if live.decision_sample is not None:
        fail = live.decision_value == 1
        t.append("  decided ")
        t.append("FAILURE" if fail else "SUCCESS", style="bold red" if fail else "bold green")
        t.append(f" at {live.decision_t_s:.1f} s")
    elif live.group != "open-loop":
        t.append("  undecided", style="dim")
    if live.recovery_sample is not None:
        t.append("  recovery FIRED", style="bold black on yellow")
    elif live.group == "intervention":
        t.append("  recovery armed", style="dim")
    return t


def rates_text(lines: list[TrialLine]) -> Text:
    """Running success rate per experiment group (labelled trials)."""
    t = Text(no_wrap=True, overflow="ellipsis")
    rates = group_rates(lines)
    if not rates:
        t.append("success rate per group: — (no finished trial yet)", style="dim")
        return t
    for group in ("open-loop", "baseline", "intervention"):
        if group not in rates:
            continue
        a = rates[group]
        t.append(f"{group} ", style="bold")
        if a["n"]:
            t.append(f"{a['s']}/{a['n']} = {100 * a['s'] / a['n']:.0f} %")
        else:
            t.append("—")
        if a["unlabelled"]:
            t.append(f" ({a['unlabelled']} to label)", style="yellow")
        t.append("   ")
    return t


def trial_line_text(ln: TrialLine) -> Text:
    t = Text(no_wrap=True, overflow="ellipsis")
    t.append(f"#{ln.index:<4}", style="bold")
    t.append(f"{ln.group:<13}r {ln.r_mm:3.1f} mm θ {ln.theta_deg:+4.0f}°  ")
    if ln.status != "done":
        t.append(f"aborted after {ln.samples} samples (kept)", style="yellow")
        return t
    if ln.decision >= 0:
        t.append("pred F" if ln.decision == 1 else "pred S",
                 style="red" if ln.decision == 1 else "green")
        t.append(f" {ln.decision_t_s:4.1f} s" if ln.decision_t_s is not None else "")
    elif ln.group != "open-loop":
        t.append("undecided", style="dim")
    if ln.recovered:
        t.append("  recovered", style="yellow")
    t.append("  → ")
    if ln.label:
        t.append(ln.label, style="bold green" if ln.label.upper().startswith("S") else "bold red")
    else:
        t.append("to label", style="yellow")
    return t


def trace_columns(extra: dict) -> tuple[list, list]:
    """(Z, Zf) of a trial read back, whichever name the file gives them."""
    def col(*names):
        for n in names:
            if n in extra:
                return [float(v) for v in extra[n]]
        return []

    return col("pred_z", "z_pred", "z"), col("pred_zf", "zf_pred", "zf")
