"""``teachtool train`` and ``teachtool eval``: train the LSTM failure predictor on labelled trials
and measure it against data length (paper Fig 6A) and per outcome code.

torch is imported only inside the handlers (through ``teachtool.predict``), so ``teachtool --help``
and every other command stay fast and torch-free.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from teachtool import ranges
from teachtool.commands.argtypes import number
from teachtool.commands.common import add_common, emit_json
from teachtool.config import models_dir, resolve_model, resolve_session, sessions_dir
from teachtool.errors import UserError
from teachtool.files import check_writable


def register(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train the failure predictor (LSTM) on the labelled trials of sessions",
        description=(
            "Train the paper's predictor (LSTM 60 -> dropout 0.2 -> LSTM 15 -> regression; "
            "1 = failure, 0 = success) on every labelled, finished trial of the given sessions. "
            "Held-out trials are split off first (stratified by outcome code, seeded); the rest "
            "are augmented 80x per epoch by clipping at 5..15 s and adding noise that decays "
            "with time. Writes the weights (loaded weights-only, no pickled code) and a model "
            "card NAME.toml beside them with the normalisation, training data and held-out "
            "accuracy by data length."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("sessions", nargs="+", metavar="SESSION", help="session names or paths")
    p.add_argument("--out", metavar="PATH", default=None,
                   help="weights file to write (default: MODELS/<first session>.pt); the card "
                        "goes beside it as .toml")
    p.add_argument("--seed", type=number(ranges.SEED), default=0,
                   help="seed of the split, initial weights, dropout and augmentation")
    p.add_argument("--epochs", type=number(ranges.EPOCHS), default=None,
                   help="passes over the augmented set (default: TrainConfig.epochs, 4)")
    p.add_argument("--held-out", type=number(ranges.HELD_OUT), default=None, metavar="N",
                   help="held-out trials: a count (>= 1) or a fraction (< 1); default about 6%% "
                        "(the paper kept 40 of 650)")
    p.add_argument("--mode-head", action="store_true",
                   help="also train a small head that classifies the outcome code")
    p.add_argument("--running-extrema", action="store_true",
                   help="also feed the network each channel's largest and smallest value so far "
                        "in the trial (causal; 3 inputs per channel)")
    p.add_argument("--threads", type=number(ranges.THREADS), default=1,
                   help="torch CPU threads (0 = all cores; 1 is usually fastest on a shared "
                        "2-core machine)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    add_common(p)
    p.set_defaults(func=cmd_train)

    q = sub.add_parser(
        "eval",
        help="accuracy of a predictor against data length (5..15 s) and per outcome code",
        description=(
            "Run MODEL on every labelled, finished trial of SESSION and report the accuracy of "
            "its prediction (Z > 0.5 = failure) after 5, 6, ... 15 s of data, overall and per "
            "outcome code, with the mean Z per code (paper Fig 6A). Trials the model was "
            "trained on score higher than new ones: evaluate on a session it has not seen."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    q.add_argument("model", metavar="MODEL", help="model .pt path or name in the models folder")
    q.add_argument("session", metavar="SESSION", nargs="+",
                   help="session names or paths (several: their trials evaluated together, "
                        "with a line per session)")
    q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_common(q)
    q.set_defaults(func=cmd_eval)


def _load_trials(names: list[str], args) -> tuple[list, list[str], list[str], list[str]]:
    """The trials of ``names`` (each session once), their session names, the warnings (a
    session named twice, identical samples, unreadable files, a trial marked done but cut
    short) and what will be left out and why (``skipped``: "SESSION trial N: reason")."""
    from teachtool.session import Session
    from teachtool.trial_status import trial_problem

    import hashlib

    root = getattr(args, "sessions_dir", None)
    trials, sources, warnings, skipped = [], [], [], []
    seen_paths: dict = {}
    seen_samples: dict = {}
    for name in names:
        path = resolve_session(name, root)
        if not path.is_dir():
            raise UserError(f"session {name!r} not found (looked for {path}; sessions folder "
                            f"{sessions_dir(root)})")
        key = path.resolve()
        if key in seen_paths:
            # The same session twice would put every trial in the data twice, and copies of
            # training trials in the held-out set (an inflated accuracy on the model card).
            warnings.append(f"{name}: the same session as {seen_paths[key]!r}; used once")
            continue
        seen_paths[key] = name
        s = Session.open(path)
        for tr in s.trials():
            why = trial_problem(tr.meta, len(tr.recording))
            if why is None and not tr.meta.get("label"):
                why = "unlabelled"
            if why:
                skipped.append(f"{s.name} trial {tr.index}: {why}")
                if "cut short" in why:  # a done trial that is not: say so, not just count it
                    warnings.append(f"{s.name}: trial {tr.index} skipped: {why}")
            skin = getattr(tr.recording, "skin", None)
            digest = (hashlib.sha1(skin.tobytes()).hexdigest() if skin is not None and len(skin)
                      else None)
            if digest is not None and digest in seen_samples:
                warnings.append(f"{s.name}: trial {tr.index} has the same samples as "
                                f"{seen_samples[digest]} (a re-run batch with the same seed?)")
            elif digest is not None:
                seen_samples[digest] = f"{s.name} trial {tr.index}"
            trials.append(tr)
        warnings.extend(f"{s.name}: {w}" for w in s.warnings)
        skipped.extend(f"{s.name}: {w}" for w in s.warnings if "skipped" in str(w))
        sources.append(s.name)
    return trials, sources, warnings, skipped


def cmd_train(args) -> int:
    trials, sources, warnings, skipped = _load_trials(args.sessions, args)
    out = Path(args.out) if args.out else models_dir(getattr(args, "models_dir", None)) / \
        f"{sources[0]}.pt"
    if out.suffix != ".pt":
        raise UserError(f"--out {out}: the weights file must end in .pt")
    if out.exists() and not args.force:
        raise UserError(f"{out} exists; choose another --out or pass --force")
    # Training takes minutes to hours: a full or read-only disk is said now, not at the end.
    check_writable(out.parent, "models folder")
    for w in warnings:
        print(f"teachtool: warning: {w}", file=sys.stderr)

    from teachtool.predict.card import card_path, write_card
    from teachtool.predict.config import TrainConfig
    from teachtool.predict.io import save_model
    from teachtool.predict.train import train_model

    cfg = TrainConfig(threads=args.threads)
    if args.epochs is not None:
        cfg.epochs = args.epochs
    if args.held_out is not None:
        cfg.held_out = args.held_out
    cfg.model.mode_head = bool(args.mode_head)
    cfg.model.running_extrema = bool(args.running_extrema)

    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    console = Console(stderr=True)
    with Progress(TextColumn("training"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn(),
                  console=console, transient=False) as prog:
        task = prog.add_task("train", total=cfg.epochs, info="")

        def on_epoch(rep):
            info = f"loss {rep.train_loss:.4f}"
            if rep.held_out_loss is not None:
                info += f"  held-out loss {rep.held_out_loss:.4f} acc {rep.held_out_accuracy:.2f}"
            prog.update(task, completed=rep.epoch, info=info)

        pred, card = train_model(trials, cfg, seed=args.seed, progress_cb=on_epoch,
                                 sources=sources)
    existed = out.exists()
    # The card says where the trials came from: twin and real trials behave differently.
    card["training"]["sessions"] = _session_kinds(args.sessions, args, trials)
    save_model(pred, out)
    try:
        cpath = write_card(card, card_path(out))
    except OSError:
        if not existed:
            # New weights without their card (normalisation, training data) are half a model:
            # leave nothing rather than that. (With --force the old weights are gone already.)
            out.unlink(missing_ok=True)
        raise
    tr = card["training"]
    held = card.get("held_out")
    summary = {
        "model": str(out),
        "card": str(cpath),
        "sessions": sources,
        "session_kinds": {d["name"]: d["kind"] for d in card["training"]["sessions"]},
        "n_train": tr["n_train"],
        "n_held_out": tr["n_held_out"],
        "train_labels": tr["train_labels"],
        "held_out_labels": tr["held_out_labels"],
        "n_skipped": tr["n_skipped"],
        "epochs": tr["epochs"],
        "seed": tr["seed"],
        "train_time_s": tr["train_time_s"],
        "final_loss": tr["loss_curve"][-1],
        "held_out_lengths_s": held["lengths_s"] if held else [],
        "held_out_accuracy": held["accuracy"] if held else [],
        "skipped": skipped,
        "warnings": warnings,
    }
    if args.json:
        emit_json(summary)
    else:
        print(f"wrote {out} and {cpath}")
        print("sessions: " + ", ".join(f"{d['name']} ({d['kind']}, {d['trials']} trials)"
                                       for d in card["training"]["sessions"]))
        print(f"trained on {tr['n_train']} trials {tr['train_labels']} in "
              f"{tr['train_time_s']:.0f} s; held out {tr['n_held_out']} {tr['held_out_labels']}")
        if held:
            print(_length_table(held))
    return 0


def cmd_eval(args) -> int:
    mp = resolve_model(args.model, getattr(args, "models_dir", None))
    names = list(args.session)
    trials, sources, warnings, skipped_why = _load_trials(names, args)
    for w in warnings:
        print(f"teachtool: warning: {w}", file=sys.stderr)

    from teachtool.predict.dataset import as_sequences, check_rate
    from teachtool.predict.evaluate import evaluate
    from teachtool.predict.io import load_model

    pred = load_model(mp)
    seqs, skipped = as_sequences(trials, pred.config.n_skin_channels)
    if not seqs:
        raise UserError(f"session {'+'.join(sources)!r} has no labelled, finished trials to "
                        "evaluate")
    check_rate(seqs, pred.config.rate_hz)
    rep = evaluate(pred, seqs)
    plans = _plan_comparison(mp, names, args, trials)
    if plans["note"]:
        print(f"teachtool: note: {plans['note']}", file=sys.stderr)
    rep = {"model": str(mp), "session": "+".join(sources), "sessions": sources,
           "n_skipped": len(skipped), "skipped": skipped_why, "warnings": warnings,
           "plans": plans, **rep}
    if len(sources) > 1:
        # Each session alone too, so real and twin trials can be compared.
        per = {}
        for name in sources:
            sq, _ = as_sequences([t for t in trials if _session_of(t) == name],
                                 pred.config.n_skin_channels)
            if sq:
                per[name] = evaluate(pred, sq)
        rep["by_session"] = per
    if args.json:
        emit_json(rep)
    else:
        print(f"{mp} on {rep['session']}: {rep['n_trials']} trials "
              f"({len(skipped)} unlabelled or unfinished skipped)")
        print(_length_table(rep))
        for name, r in rep.get("by_session", {}).items():
            print(f"{name}: {r['n_trials']} trials")
            print(_length_table({k: v for k, v in r.items() if k != "by_label"}))
    return 0


def _plan_comparison(model_path, names, args, trials) -> dict:
    """The plans (``replay.plan_fingerprint``, 12 hex) the model was trained on, per its card,
    against those the evaluated trials replayed, and a ``note`` when some of the latter are not
    among the former. A model scored on another template's trials measures how it carries over,
    not how it does on what it was trained for: a sweep may do that on purpose, a user should
    know. No note when either side has no fingerprints (older cards, imported or synthetic
    trials)."""
    from teachtool.predict.card import read_card, trained_plans

    try:
        card = read_card(model_path)
    except (UserError, OSError, ValueError) as e:  # not TOML, unreadable, not UTF-8
        # A broken card does not stop the evaluation (the weights carry what it needs); the
        # note says why nothing is compared.
        return {"trained": [], "evaluated": {}, "not_trained": [],
                "note": f"cannot compare the plans: {e}"}
    trained = trained_plans(card)
    evaluated = {d["name"]: d["plans"] for d in _session_kinds(names, args, trials)}
    not_trained = sorted({p for ps in evaluated.values() for p in ps} - set(trained))
    note = None
    if trained and not_trained:
        where = "; ".join(f"the trials of {n} (plan {'/'.join(p for p in ps if p in not_trained)})"
                          for n, ps in evaluated.items() if set(ps) & set(not_trained))
        note = (f"{Path(model_path).name} was trained on trials of plan "
                f"{'/'.join(trained)}; {where} replay another template, demonstration or "
                "adaptation to another object (plan_sha1 in the batch records): the accuracy "
                "measures how the model carries over")
    return {"trained": trained, "evaluated": evaluated, "not_trained": not_trained,
            "note": note}


def session_kind(rig: str | None) -> str:
    """'twin' for sessions recorded on the MuJoCo twin, 'synthetic' for made-up data, 'real'
    for the rest (a UR5 with the skin, or the original lab's files imported)."""
    if rig == "twin":
        return "twin"
    if rig in ("synthetic", "emulator"):
        return str(rig)
    return "real"


def _session_kinds(names, args, trials) -> list[dict]:
    from teachtool.session import Session

    out, seen = [], set()
    for name in names:
        path = resolve_session(name, getattr(args, "sessions_dir", None))
        if path.resolve() in seen:
            continue
        seen.add(path.resolve())
        s = Session.open(path)
        rig = s.meta.get("rig")
        used = [t for t in trials if _session_of(t) == s.name]
        entry = {"name": s.name, "rig": str(rig), "kind": session_kind(rig),
                 "trials": len(used)}
        entry.update(_plans_of(s, used))
        out.append(entry)
    return out


def _plans_of(session, trials) -> dict:
    """What the card says of the plans the trials replayed: ``plans``, the first 12 hex digits
    of each batch's ``plan_sha1`` (``replay.plan_fingerprint``: the template and demonstration
    as replayed), and ``trials_without_plan``, those of no batch or of one recorded before the
    fingerprint (synthetic, imported or older trials). Two models whose plans differ were
    trained on different templates."""
    from teachtool.batches import records_of, trial_batch

    records = records_of(session, trials)
    plans, without = set(), 0
    for t in trials:
        rec = records.get(trial_batch(t.meta))
        sha = rec.get("plan_sha1") if rec else None
        if isinstance(sha, str):
            plans.add(sha[:12])
        else:
            without += 1
    return {"plans": sorted(plans), "trials_without_plan": without}


def _session_of(trial) -> str:
    """The session a loaded trial belongs to (its folder is SESSION/trials/N)."""
    return trial.path.parent.parent.name if getattr(trial, "path", None) else ""


def _fmt(v) -> str:
    return "  -  " if v is None or v != v else f"{v:5.2f}"


def _accuracy_se(rep: dict) -> float:
    """The largest binomial standard error of the table's accuracies over its trials (the one
    nearest 0.5): one bound for the row, since the error differs by data length."""
    vals = [v for v in rep["accuracy"] if v is not None]
    p = min(vals, key=lambda v: abs(v - 0.5)) if vals else 0.5
    return (p * (1.0 - p) / max(1, rep["n_trials"])) ** 0.5


def _length_table(rep: dict) -> str:
    lens = rep["lengths_s"]
    lines = ["data length s " + " ".join(f"{s:5.0f}" for s in lens),
             "accuracy      " + " ".join(_fmt(v) for v in rep["accuracy"])]
    if rep.get("majority_class"):
        lines.append(f"  (always guessing {rep['majority_class']} would score "
                     f"{rep['majority_accuracy']:.2f}; with {rep['n_trials']} trials each accuracy "
                     f"has a standard error of at most {_accuracy_se(rep):.2f})")
    for code, r in rep.get("by_label", {}).items():
        lines.append(f"  {code:<4} n={r['n']:<4} " + " ".join(_fmt(v) for v in r["accuracy"]))
    for code, r in rep.get("by_label", {}).items():
        lines.append(f"  mean Z {code:<5} " + " ".join(_fmt(v) for v in r["mean_z"]))
    if rep.get("mode_accuracy"):
        lines.append("mode accuracy " + " ".join(_fmt(v) for v in rep["mode_accuracy"]))
    return "\n".join(lines)
