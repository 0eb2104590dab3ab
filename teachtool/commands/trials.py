"""``teachtool trials``, ``teachtool label`` and ``teachtool report``: perturbed replays of a
session's template (open loop, with live prediction, with recovery, or alternating), operator
labels, and the experiment report."""

from __future__ import annotations

import argparse
import sys
import threading

from teachtool import ranges
from teachtool.commands.argtypes import number, numbers
from teachtool.commands.common import add_common, add_rig_options, emit_json, object_option
from teachtool.errors import UserError
from teachtool.files import check_writable
from teachtool.predict.decision import DEFAULT_RULE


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
            "control group (trial k % 3 == 2) that gets the same recovery at --blind-at "
            "seconds whatever the prediction, to measure what the prediction adds; --blind "
            "makes every trial of the batch a blind control (run it with the --seed of a "
            "--recover batch to compare the two draw by draw). Ctrl-C keeps every finished "
            "trial."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("session", metavar="SESSION", help="session name or path (needs a template)")
    p.add_argument("--n", type=number(ranges.N_TRIALS), default=10, help="number of trials")
    p.add_argument("--seed", type=number(ranges.SEED), default=0,
                   help="batch seed: trial k of a batch always gets the same perturbation and "
                        "twin variation")
    p.add_argument("--perturb-mm", type=number(ranges.PERTURB_MM), default=5.0,
                   help="perturbation radius R in mm (0 = no perturbation; at most the rig's "
                        "max_perturbation_m limit, 10 mm by default)")
    p.add_argument("--workers", type=number(ranges.WORKERS), default=2,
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
    p.add_argument("--blind", action="store_true",
                   help="every trial a blind control: the recovery at --blind-at whatever the "
                        "prediction (needs --predict). A --recover batch and a --blind batch "
                        "with one --seed replay every draw both ways, and 'report GATED "
                        "--compare BLIND' pairs them by draw")
    p.add_argument("--blind-at", type=number(ranges.BLIND_AT_S),
                   default=ranges.BLIND_AT_DEFAULT_S, metavar="S",
                   help="trajectory time (s) at which the blind control group's recovery starts")
    p.add_argument("--recover-step-mm", default=argparse.SUPPRESS, metavar="DX,DY[,DZ]",
                   type=numbers(ranges.RECOVER_STEP_MM, (2, 3), "DX,DY[,DZ]", "2,0"),
                   help="recovery shift per ramp step in mm, base frame (default 10,0: "
                        "+10 mm in x in one step; BENCHMARKS.md, 'The recovery shift in one "
                        "step, adopted'; 2.5,0 with --recover-steps 4 is the ramp of before)")
    p.add_argument("--recover-steps", type=number(ranges.RECOVER_STEPS), default=argparse.SUPPRESS,
                   help="ramp-in steps, samples (default 1: the whole shift at the sample after "
                        "the decision)")
    p.add_argument("--recover-ramp-out-s", type=number(ranges.RECOVER_RAMP_OUT_S),
                   default=argparse.SUPPRESS, metavar="S",
                   help="seconds over which the recovery shift returns to zero, ending where "
                        "the push into the dowel begins (default 0.4)")
    p.add_argument("--recover-latest-s", type=number(ranges.RECOVER_LATEST_S),
                   default=argparse.SUPPRESS, metavar="S",
                   help="a failure decided after this trajectory time (s) triggers no "
                        "recovery: too late to help (default 9.0; the gated trials record "
                        "why not)")
    p.add_argument("--warmup", type=number(ranges.WARMUP_SAMPLES), default=None, metavar="SAMPLES",
                   help="samples before any decision (default: the filter's default)")
    p.add_argument("--decision-rule", type=_decision_rule, default=DEFAULT_RULE,
                   metavar="{lab,paper,threshold}",
                   help="how the prediction becomes a decision: 'threshold' (the default), "
                        "one decision at the end of the warm-up, failure when Z > 0.5; 'lab', "
                        "the original lab code's rule (Z within 0.2 of a class while its "
                        "filtered derivative is within 0.2 of 0; taps sum to 1), which waits "
                        "until the network is 0.8 sure; 'paper', equation 5 as printed (the "
                        "filtered Z within 0.2 of a class; its taps sum to 0.869, so a failure "
                        "needs Z >= 0.92). Why the default: BENCHMARKS.md, 'The 5200-trial "
                        "model and the threshold rule'")
    p.add_argument("--no-adapt", action="store_true",
                   help="replay the taught keypoints unchanged, whatever --object (the control "
                        "that shows what adaptation T = R + Δ adds); each trial records "
                        "adapted = false")
    p.add_argument("--resume", action="store_true",
                   help="continue the session's last batch where it stopped: the options it "
                        "was started with (recorded in SESSION/batches/), skipping the trials "
                        "already done; trial k gets the same draw as in an uninterrupted run. "
                        "Options given with --resume must match the recorded ones")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    add_rig_options(p)
    add_common(p)
    p.set_defaults(func=cmd_trials)
    from teachtool.batches import RECORDED_OPTIONS

    # What each recorded option is when not given, to tell a --resume clash from a default;
    # and its argparse type, so a resumed batch's recorded numbers pass the same range checks
    # as typed ones (teachtool.ranges).
    p.set_defaults(trials_defaults={k: (None if p.get_default(k) == argparse.SUPPRESS
                                        else p.get_default(k)) for k in RECORDED_OPTIONS},
                   trials_types={a.dest: a.type for a in p._actions
                                 if a.dest in RECORDED_OPTIONS and callable(a.type)})

    q = sub.add_parser("label", help="set an operator label on a trial",
                       description="Set the outcome of a trial by hand (real rigs: judged by eye "
                                   "or from video). CODE is S1 (success), F1..F4 (failure "
                                   "modes), X (none of these), or a lab's own code listed in "
                                   "the session.toml [outcomes] table (F5 = \"meaning\"); any "
                                   "other code is refused. The previous label is kept in the "
                                   "trial's history.")
    q.add_argument("session", metavar="SESSION")
    q.add_argument("trial", metavar="TRIAL", type=number(ranges.TRIAL_INDEX),
                   help="trial index (folder trials/<n>)")
    q.add_argument("code", metavar="CODE")
    q.add_argument("--json", action="store_true")
    add_common(q)
    q.set_defaults(func=cmd_label)

    r = sub.add_parser("report", help="the experiment report (Table 5, χ², decision times)",
                       description="Report a session's trials the way the paper does: real "
                                   "outcome × prediction split by baseline/intervention, success "
                                   "rates with a χ² test, decision times by prediction and "
                                   "outcome, recovery rate by decision time, and outcome against "
                                   "perturbation direction and size (every group together and, "
                                   "where a recovery acted on some trials, the unshifted "
                                   "baseline and open-loop trials alone).")
    r.add_argument("session", metavar="SESSION", nargs="+",
                   help="one or more sessions, reported together (e.g. real and twin trials)")
    r.add_argument("--compare", metavar="OTHER", default=None,
                   help="a second session: SESSION and OTHER side by side (outcomes, success "
                        "rates, SESSION against OTHER: the relative change, the ratio "
                        "SESSION/OTHER and the χ²), e.g. adapted against --no-adapt; batches "
                        "run with the same --seed share draws, and their trials are also "
                        "paired by draw (exact McNemar test) and, where SESSION's trials "
                        "ran a predictor, split by SESSION's first decision (e.g. a --recover "
                        "batch against a --blind one: where the gate wins and loses)")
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

    # Parsed and range-checked by argparse (argtypes.numbers): 2 or 3 finite mm values.
    return RecoveryConfig.from_user(getattr(args, "recover_step_mm", None),
                                    getattr(args, "recover_steps", None),
                                    getattr(args, "recover_ramp_out_s", None),
                                    getattr(args, "recover_latest_s", None))


def _decision_rule(text: str) -> str:
    from teachtool.predict.decision import RULES  # numpy only

    if text not in RULES:
        raise argparse.ArgumentTypeError(f"expected one of {', '.join(RULES)} (got {text!r})")
    return text


def _resolved_options(args) -> dict:
    """The recorded options of a batch (``batches.RECORDED_OPTIONS``) as ``args`` has them,
    with the model and the rig config as absolute paths (a resume may run from elsewhere)."""
    import os

    from teachtool.batches import RECORDED_OPTIONS
    from teachtool.config import resolve_model

    out = {k: getattr(args, k, None) for k in RECORDED_OPTIONS}
    if out["predict"]:
        out["predict"] = str(resolve_model(out["predict"], getattr(args, "models_dir", None))
                             .resolve())
    if out["rig_config"]:
        out["rig_config"] = os.path.abspath(out["rig_config"])
    return out


def _resume_options(args, session) -> tuple[int, dict]:
    """For ``--resume``: the session's last batch (id, record) with its recorded options put
    into ``args``. An option given on the command line that differs from the recorded one is a
    usage mistake (the batch would no longer be the one that was started)."""
    from teachtool.batches import latest_batch

    from teachtool.batches import batch_path
    from teachtool.errors import FileFormatError

    bid, rec = latest_batch(session)
    recorded = rec["options"]
    if recorded.get("predict") and "decision_rule" not in recorded:
        # Recorded before the lab's rule became the default: those batches decided by the
        # printed equation 5, and a resume must go on deciding the same way.
        recorded = {**recorded, "decision_rule": "paper"}
    for key, typ in getattr(args, "trials_types", {}).items():
        if key in recorded:
            v = recorded[key]
            text = (",".join(repr(x) for x in v) if isinstance(v, list)
                    else v if isinstance(v, str) else repr(v))
            try:
                typ(text)
            except argparse.ArgumentTypeError as e:
                raise FileFormatError(batch_path(session, bid), f"options.{key}: {e}",
                                      column=f"options.{key}") from None
    defaults = getattr(args, "trials_defaults", {})
    given = _resolved_options(args)
    for key, default in defaults.items():
        val = getattr(args, key, None)
        if val is not None and val != default and given[key] != recorded.get(key, default):
            flag = "--" + key.replace("_", "-")
            raise UserError(f"--resume continues batch {bid} as it was started "
                            f"({flag} {recorded.get(key, default)!r}); {flag} {val!r} differs "
                            "(leave it out, or start a new batch without --resume)")
    for key, default in defaults.items():
        setattr(args, key, recorded.get(key, default))
    return bid, rec


def cmd_trials(args) -> int:
    from teachtool.config import resolve_model
    from teachtool.experiment import BatchConfig, batch_specs, run_batch
    from teachtool.replay import plan_fingerprint, plan_inputs_from_session

    resume = None
    if getattr(args, "resume", False):
        resume = _resume_options(args, _open(args))
    # --n, --perturb-mm, --blind-at, ... were range-checked by argparse (teachtool.ranges);
    # a resumed batch's recorded values are checked again in _resume_options.
    if (args.recover or args.alternate or args.alternate_blind or args.blind) \
            and not args.predict:
        raise UserError("--recover, --alternate, --alternate-blind and --blind need --predict "
                        "MODEL")
    if args.alternate and args.alternate_blind:
        raise UserError("choose one of --alternate and --alternate-blind")
    if args.blind and (args.recover or args.alternate or args.alternate_blind):
        raise UserError("--blind is a batch of blind controls only: leave out --recover, "
                        "--alternate and --alternate-blind (run them as another batch)")
    from teachtool.rig.factory import check_rig_specs

    check_rig_specs(args.rig, args.arm, args.skin, args.operator)
    session = _open(args)
    check_writable(session.path, "session folder")  # before any trial moves the arm
    target = object_option(args.object)
    # The twin's arm replays a registered real recording in the twin's world (register-twin).
    on_twin = (args.arm or args.rig or "twin").partition(":")[0].strip().lower() == "twin"
    plan_inputs = plan_inputs_from_session(session, target, on_twin=on_twin,
                                           adapt_to_target=not getattr(args, "no_adapt", False))
    plan_sha1 = plan_fingerprint(plan_inputs)
    model_path = None
    if args.predict:
        mp = resolve_model(args.predict, getattr(args, "models_dir", None))
        if not mp.exists():
            raise UserError(f"model {args.predict!r} not found (looked for {mp})")
        from teachtool.predict.io import load_model  # lazy: torch

        load_model(mp, expect_channels=32)  # refuse a bad model before any motion
        model_path = str(mp)
    from teachtool import batches

    options = _resolved_options(args)  # what the batch record keeps (and --resume gave back)
    mode = batches.mode_of(options)
    cfg = BatchConfig(plan_inputs=plan_inputs, rig=args.rig, arm=args.arm, skin=args.skin,
                      object_spec=plan_inputs["target_object"],
                      temperature_c=args.temperature_c, realtime=args.realtime,
                      model_path=model_path, recovery=recovery_from_args(args),
                      warmup_samples=args.warmup, decision_rule=args.decision_rule,
                      rig_config=args.rig_config,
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
    specs = batch_specs(options)
    # Every trial's whole plan against the limits, before the rig is even built: a refused
    # trial is a problem of the input (demonstration, template, options, limits), one line,
    # exit 2, nothing moved. The trial loop checks again before each trial moves.
    from teachtool.experiment import check_trial
    from teachtool.replay import make_plan

    for spec in specs:
        try:
            check_trial(limits, cfg, spec, make_plan(cfg.plan_inputs, spec.perturbation))
        except SafetyLimitError as e:
            hint = ""
            if on_twin and plan_inputs.get("registration") is None \
                    and session.meta.get("rig") == "legacy":
                hint = (f" (a real recording in its robot's base frame: 'teachtool "
                        f"register-twin {session.name}' maps it into the twin's world)")
            raise UserError(f"{e}{hint}") from None
    warnings: list[str] = []
    n_already = 0
    if resume is not None:
        # Before any motion: the rest of the batch must replay what its first trials did.
        w = batches.check_resumed_plan(session, resume[0], resume[1], plan_sha1)
        if w:
            warnings.append(w)
        n_all = len(specs)
        specs, done = batches.remaining(session, resume[0], specs)
        n_already = n_all - len(specs)
        if not specs:
            msg = (f"batch {resume[0]} is complete: its {args.n} trials are done "
                   f"(trials {batches.ranges(done.values())}); nothing to resume")
            if args.json:
                emit_json({"session": session.name, "batch": resume[0], "resumed": True,
                           "trials": 0, "already_done": n_already, "warnings": []})
            else:
                print(msg)
            return 0
    rep = batches.repeated_draws(session, specs,
                                 exclude_batch=resume[0] if resume is not None else None)
    if rep:
        warnings.append(
            f"trials {batches.ranges(k for k, _ in rep)} of this batch repeat the draws "
            f"(perturbation and twin variation) of existing trials "
            f"{batches.ranges(i for _, i in rep)} (--seed {args.seed} again?); use another "
            "--seed for new draws, or --resume to continue an interrupted batch")
    if on_twin and plan_inputs.get("registration") is None \
            and session.meta.get("rig") == "legacy":
        warnings.append(f"session {session.name!r} is an imported recording with no twin "
                        "registration: its poses are replayed in the twin's world as recorded "
                        f"(a real robot's base frame?); see 'teachtool register-twin "
                        f"{session.name}'")
    if model_path is not None:
        from teachtool.predict.card import untrained_plan_warning

        w = untrained_plan_warning(model_path, plan_sha1)
        if w:
            warnings.append(w)
    for w in warnings:
        print(f"teachtool: warning: {w}", file=sys.stderr)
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

        # The same record as a batch started from the UI's Replay screen (batches.recorded).
        with batches.recorded(session, options, resume[0] if resume is not None else None,
                              plan_sha1=plan_sha1) as batch_id:
            cfg.batch = batch_id
            summary = run_batch(session, cfg, specs, workers=max(1, args.workers),
                                progress=progress, stop_event=stop)
    out = summary.to_json()
    out["batch"] = batch_id
    out["resumed"] = resume is not None
    out["already_done"] = n_already
    out["warnings"] = warnings
    out["mode"] = mode
    out["seed"] = args.seed
    out["perturb_mm"] = args.perturb_mm
    out["object"] = cfg.object_spec
    out["adapted"] = plan_inputs["adapted"]
    out["plan_sha1"] = plan_sha1  # what the batch replayed, as its record keeps it
    if args.json:
        emit_json(out)
    else:
        if resume is not None:
            print(f"resumed batch {batch_id}: {n_already} of its {args.n} trials were done")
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
    from teachtool.session import check_outcome_code

    session = _open(args)
    code = check_outcome_code(args.code, session.meta)  # the session's codes, as the Label screen
    check_writable(session.path, "session folder")
    if args.trial not in session.trial_indices():
        raise UserError(f"{session.path}: no trial {args.trial} "
                        f"(trials: {_ranges(session.trial_indices())})")
    session.set_trial_label(args.trial, code, source="operator")
    if args.json:
        emit_json({"session": session.name, "trial": args.trial, "label": code,
                   "label_source": "operator"})
    else:
        print(f"trial {args.trial}: {code} (operator)")
    return 0


def _ranges(idx) -> str:
    if not idx:
        return "none"
    return f"{min(idx)}..{max(idx)}"


def cmd_report(args) -> int:
    from teachtool.report import build_report, render_text, write_plots

    from teachtool.config import resolve_session
    from teachtool.session import Session

    sessions, seen = [], set()
    for name in args.session:
        path = resolve_session(name, getattr(args, "sessions_dir", None))
        if path.resolve() in seen:
            raise UserError(f"session {name!r} is listed twice")
        seen.add(path.resolve())
        sessions.append(Session.open(path))
    if args.compare is not None:
        if len(sessions) > 1:
            raise UserError("--compare puts one SESSION beside OTHER: give one SESSION")
        return _report_two(args, sessions[0])
    rep = build_report(sessions if len(sessions) > 1 else sessions[0])
    if rep["trials"] == 0:
        s0 = sessions[0]
        raise UserError(f"{s0.path}: no finished trials to report (run 'teachtool trials "
                        f"{s0.name} --n 20' first)")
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
    """``report A --compare B``: two sessions side by side, A against B."""
    from teachtool.config import resolve_session
    from teachtool.report_compare import build_comparison, render_comparison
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
