"""``teachtool trials``, ``teachtool label`` and ``teachtool report``: perturbed replays of a
session's template (open loop, with live prediction, with recovery, or alternating), operator
labels, and the experiment report."""

from __future__ import annotations

import argparse
import sys
import threading

from teachtool.commands.common import add_common, add_rig_options, emit_json
from teachtool.errors import UserError


def register(sub) -> None:
    p = sub.add_parser(
        "trials",
        help="run perturbed replays of a session's template and save each with its outcome",
        description=(
            "Replay the session's template N times with a random planar perturbation "
            "(r ~ U(0, R), θ ~ U(−π, π), as in the paper), saving every trial under "
            "SESSION/trials/<n>/ with its samples, perturbation and outcome (on the twin, "
            "judged from the physics). With --predict MODEL the LSTM runs live on every sample "
            "and its decision is stored; --recover lets a failure decision trigger the recovery "
            "shift; --alternate alternates baseline (predict only) and intervention trials, as "
            "the paper's 250-trial experiment did; --alternate-blind adds a third, blind "
            "control group (trial k %% 3 == 2) that gets the same recovery at --blind-at "
            "seconds whatever the prediction, to measure what the prediction adds. "
            "Ctrl-C keeps every finished trial."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("session", metavar="SESSION", help="session name or path (needs a template)")
    p.add_argument("--n", type=int, default=10, help="number of trials")
    p.add_argument("--seed", type=int, default=0,
                   help="batch seed: trial k of a batch always gets the same perturbation and "
                        "twin variation")
    p.add_argument("--perturb-mm", type=float, default=5.0,
                   help="perturbation radius R in mm (0 = no perturbation; at most the rig's "
                        "max_perturbation_m limit, 10 mm by default)")
    p.add_argument("--workers", type=int, default=2,
                   help="worker processes (twin, fast mode only)")
    p.add_argument("--predict", metavar="MODEL", default=None,
                   help="model (.pt path or name in the models folder) to run live")
    p.add_argument("--recover", action="store_true",
                   help="apply the recovery shift when failure is decided (needs --predict)")
    p.add_argument("--alternate", action="store_true",
                   help="alternate baseline and intervention trials (needs --predict)")
    p.add_argument("--alternate-blind", action="store_true",
                   help="baseline, intervention and blind control trials in turn (needs "
                        "--predict)")
    p.add_argument("--blind-at", type=float, default=7.0, metavar="S",
                   help="trajectory time (s) at which the blind control group's recovery starts")
    p.add_argument("--recover-step-mm", default=argparse.SUPPRESS, metavar="DX,DY[,DZ]",
                   help="recovery shift per ramp step in mm, base frame (default 2,0: +8 mm "
                        "in x over 4 steps, the shift the twin's recovery oracle found to "
                        "rescue most index traps; BENCHMARKS.md, 'Twin outcomes')")
    p.add_argument("--recover-steps", type=int, default=argparse.SUPPRESS,
                   help="ramp-in steps, samples (default 4)")
    p.add_argument("--warmup", type=int, default=None, metavar="SAMPLES",
                   help="samples before any decision (default: the filter's default)")
    p.add_argument("--no-adapt", action="store_true",
                   help="replay the taught keypoints unchanged, whatever --object (the control "
                        "that shows what adaptation T = R + Δ adds); each trial records "
                        "adapted = false")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    add_rig_options(p)
    add_common(p)
    p.set_defaults(func=cmd_trials)

    q = sub.add_parser("label", help="set an operator label on a trial",
                       description="Set the outcome of a trial by hand (real rigs: judged by eye "
                                   "or from video). CODE is S1 (success) or F1..F4 (failure "
                                   "modes), or a lab-defined code starting with S or F. The "
                                   "previous label is kept in the trial's history.")
    q.add_argument("session", metavar="SESSION")
    q.add_argument("trial", metavar="TRIAL", type=int, help="trial index (folder trials/<n>)")
    q.add_argument("code", metavar="CODE")
    q.add_argument("--json", action="store_true")
    add_common(q)
    q.set_defaults(func=cmd_label)

    r = sub.add_parser("report", help="the experiment report (Table 5, χ², decision times)",
                       description="Report a session's trials the way the paper does: real "
                                   "outcome × prediction split by baseline/intervention, success "
                                   "rates with a χ² test, decision times by prediction and "
                                   "outcome, recovery rate by decision time, and outcome against "
                                   "perturbation direction and size.")
    r.add_argument("session", metavar="SESSION")
    r.add_argument("--compare", metavar="OTHER", default=None,
                   help="a second session: the two side by side (outcomes, success rates, χ² "
                        "of OTHER against SESSION), e.g. adapted against --no-adapt")
    r.add_argument("--json", action="store_true")
    r.add_argument("--plot", metavar="DIR", default=None, help="also write PNG figures to DIR")
    add_common(r)
    r.set_defaults(func=cmd_report)


def _open(args):
    from teachtool.config import resolve_session
    from teachtool.session import Session

    return Session.open(resolve_session(args.session, getattr(args, "sessions_dir", None)))


def recovery_from_args(args):
    from teachtool.recovery import RecoveryConfig

    cfg = RecoveryConfig()
    if getattr(args, "recover_step_mm", None):
        try:
            vals = [float(v) / 1000.0 for v in args.recover_step_mm.split(",")]
        except ValueError:
            raise UserError(f"--recover-step-mm {args.recover_step_mm!r}: expected DX,DY[,DZ] "
                            "in mm, e.g. -5,1") from None
        if len(vals) not in (2, 3):
            raise UserError("--recover-step-mm takes 2 or 3 numbers (mm)")
        cfg.step_m = tuple(vals + [0.0] * (3 - len(vals)))
    if getattr(args, "recover_steps", None) is not None:
        cfg.steps = args.recover_steps
    cfg.validate()
    return cfg


def cmd_trials(args) -> int:
    from teachtool.config import resolve_model
    from teachtool.experiment import BatchConfig, run_batch, trial_specs
    from teachtool.replay import plan_inputs_from_session
    from teachtool.types import ObjectSpec

    if args.n < 1:
        raise UserError("--n must be at least 1")
    if not args.perturb_mm >= 0:
        raise UserError("--perturb-mm must be 0 or more")
    if (args.recover or args.alternate or args.alternate_blind) and not args.predict:
        raise UserError("--recover, --alternate and --alternate-blind need --predict MODEL")
    if args.alternate and args.alternate_blind:
        raise UserError("choose one of --alternate and --alternate-blind")
    if not (0.0 <= args.blind_at <= 60.0):
        raise UserError(f"--blind-at must be between 0 and 60 s, got {args.blind_at}")
    from teachtool.rig.factory import check_operator

    check_operator(args.arm or args.rig, args.skin or args.rig, args.operator)
    session = _open(args)
    target = ObjectSpec.parse(args.object) if args.object else None
    plan_inputs = plan_inputs_from_session(session, target,
                                           adapt_to_target=not getattr(args, "no_adapt", False))
    model_path = None
    if args.predict:
        mp = resolve_model(args.predict, getattr(args, "models_dir", None))
        if not mp.exists():
            raise UserError(f"model {args.predict!r} not found (looked for {mp})")
        from teachtool.predict.io import load_model  # lazy: torch

        load_model(mp, expect_channels=32)  # refuse a bad model before any motion
        model_path = str(mp)
    mode = "open-loop"
    if args.predict:
        mode = ("alternate-blind" if args.alternate_blind else "alternate" if args.alternate
                else "recover" if args.recover else "predict")
    cfg = BatchConfig(plan_inputs=plan_inputs, rig=args.rig, arm=args.arm, skin=args.skin,
                      object_spec=plan_inputs["target_object"],
                      temperature_c=args.temperature_c, realtime=args.realtime,
                      model_path=model_path, recovery=recovery_from_args(args),
                      warmup_samples=args.warmup, rig_config=args.rig_config,
                      blind_at_s=args.blind_at, operator=args.operator)
    # The rig's limits (a bad config file fails here), before any trial starts: the radius
    # bounds every perturbation, the recovery shift every intervention.
    from teachtool.experiment import rig_options
    from teachtool.rig.factory import limits_for

    from teachtool.rig.base import SafetyLimitError

    limits = limits_for(args.arm or args.rig, rig_options(cfg))
    try:
        limits.check_perturbation(args.perturb_mm / 1000.0)
    except SafetyLimitError as e:
        raise UserError(f"--perturb-mm {args.perturb_mm:g}: {e}") from None
    if mode in ("recover", "alternate"):
        try:
            limits.check_recovery_shift(cfg.recovery.full_shift_m)
        except SafetyLimitError as e:
            raise UserError(f"recovery shift: {e}") from None
    specs = trial_specs(args.n, args.seed, args.perturb_mm / 1000.0, mode)
    stop = threading.Event()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, \
        TimeRemainingColumn
    from rich.console import Console

    console = Console(file=sys.stderr)
    with Progress(TextColumn("trials"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[last]}"), TimeRemainingColumn(),
                  console=console, transient=args.json) as prog:
        task = prog.add_task("trials", total=len(specs), last="")

        def progress(done, total, info):
            prog.update(task, completed=done, last=f"last: trial {info['trial']} "
                                                    f"{info['label'] or '?'}")

        summary = run_batch(session, cfg, specs, workers=max(1, args.workers),
                            progress=progress, stop_event=stop)
    out = summary.to_json()
    out["mode"] = mode
    out["seed"] = args.seed
    out["perturb_mm"] = args.perturb_mm
    out["object"] = cfg.object_spec
    out["adapted"] = plan_inputs["adapted"]
    if args.json:
        emit_json(out)
    else:
        print(f"{summary.n_done} trials in {session.path}/trials "
              f"({out['seconds_per_trial'] or 0:.2f} s/trial)"
              + (" — interrupted, finished trials kept" if summary.interrupted else ""))
        print(f"  object {cfg.object_spec}, template "
              + ("adapted to it (T = R + Δ)" if plan_inputs["adapted"]
                 else f"replayed as taught on {plan_inputs['taught_object']} (--no-adapt)"))
        for code, c in out["counts"].items():
            print(f"  {code:<11}{c:>5}  {100 * c / max(summary.n_done, 1):5.1f} %")
        if out["success_rate"] is not None:
            print(f"  success rate {100 * out['success_rate']:.1f} %")
        for group, a in out["by_group"].items():
            if len(out["by_group"]) > 1:
                print(f"  {group}: {a['n']} trials, success {100 * (a['success_rate'] or 0):.1f} %")
    return 130 if summary.interrupted else 0


def cmd_label(args) -> int:
    session = _open(args)
    if args.trial not in session.trial_indices():
        raise UserError(f"{session.path}: no trial {args.trial} "
                        f"(trials: {_ranges(session.trial_indices())})")
    session.set_trial_label(args.trial, args.code.upper(), source="operator")
    if args.json:
        emit_json({"session": session.name, "trial": args.trial, "label": args.code.upper(),
                   "label_source": "operator"})
    else:
        print(f"trial {args.trial}: {args.code.upper()} (operator)")
    return 0


def _ranges(idx) -> str:
    if not idx:
        return "none"
    return f"{min(idx)}..{max(idx)}"


def cmd_report(args) -> int:
    from teachtool.report import build_report, render_text, write_plots

    session = _open(args)
    if args.compare is not None:
        return _report_two(args, session)
    rep = build_report(session)
    if rep["trials"] == 0:
        raise UserError(f"{session.path}: no finished trials to report (run 'teachtool trials "
                        f"{session.name} --n 20' first)")
    if args.plot:
        rep["plots"] = write_plots(rep, args.plot)
    if args.json:
        emit_json(rep)
    else:
        print(render_text(rep))
        for p in rep.get("plots", []):
            print(f"wrote {p}")
    return 0


def _report_two(args, session) -> int:
    """``report A --compare B``: two sessions side by side."""
    from teachtool.config import resolve_session
    from teachtool.report import build_comparison, render_comparison
    from teachtool.session import Session

    if args.plot:
        raise UserError("--plot works on one session; run 'teachtool report SESSION --plot DIR' "
                        "for each")
    other = Session.open(resolve_session(args.compare, getattr(args, "sessions_dir", None)))
    cmp = build_comparison(session, other)
    for name, g in cmp["groups"].items():
        if g["n"] == 0:
            raise UserError(f"{name}: no finished, labelled trials to compare")
    if args.json:
        emit_json(cmp)
    else:
        print(render_comparison(cmp))
    return 0
