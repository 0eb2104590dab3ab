"""Batch records: the options a batch ran with, kept with the session
(``SESSION/batches/<id>.toml``) so an interrupted batch can be continued with the same draws
(``teachtool trials SESSION --resume``); and the check that a new batch's draws repeat existing
trials'. A batch started by ``teachtool trials`` and one started from the UI's Replay screen are
recorded the same way (``recorded``, ``remaining``, ``experiment.batch_specs``), so either can be
resumed from the command line.

Trial k of a batch with seed S always gets the same draw (``experiment.trial_specs``: its seed
and perturbation come from (S, k)), so running a batch again with the same seed recreates
identical trials. Each trial's trial.toml says which batch it belongs to (``batch``) and its
``number_in_batch``; the record says what the batch was asked to do, and ``plan_sha1`` what it
replayed (``replay.plan_fingerprint``), so that a resume after the template changed is refused
(``check_resumed_plan``) rather than making one batch of two experiments.

Core module: plain Python and the session files (no numpy, torch, Textual or MuJoCo).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from teachtool.errors import FileFormatError, UserError
from teachtool.files import read_toml, write_toml_atomic
from teachtool.session.validation import now_iso

#: The folder of batch records inside a session.
BATCHES_DIR = "batches"

#: The ``teachtool trials`` options that decide what a batch's trials are (their draws,
#: groups, plan, rig and model), recorded with the batch and reused by ``--resume``. Options
#: that only change how it runs (``--workers``, ``--json``, ``--operator``) are not.
RECORDED_OPTIONS = ("n", "seed", "perturb_mm", "predict", "recover", "alternate",
                    "alternate_blind", "blind", "blind_at", "recover_step_mm", "recover_steps",
                    "recover_ramp_out_s", "recover_latest_s", "warmup",
                    "decision_rule", "object", "rig", "arm", "skin", "temperature_c",
                    "realtime", "rig_config", "no_adapt", "first_number")
#: ``first_number`` is not a command-line option: the number of the batch's first trial (trial
#: k's draw comes from (seed, k)). ``teachtool trials`` starts at 0 (left out of its records);
#: the UI starts a batch after the session's existing trials, so that its draws are new ones.

#: The type each recorded option must have in a record (a hand-edited record is refused with
#: the field named, not used).
_TYPES = {"n": int, "seed": int, "perturb_mm": float, "predict": str, "recover": bool,
          "alternate": bool, "alternate_blind": bool, "blind": bool, "blind_at": float,
          "recover_step_mm": list,
          "recover_steps": int, "recover_ramp_out_s": float, "recover_latest_s": float,
          "warmup": int, "decision_rule": str,
          "object": str, "rig": str, "arm": str,
          "skin": str, "temperature_c": float, "realtime": bool, "rig_config": str,
          "no_adapt": bool, "first_number": int}

#: The batch modes (``experiment.MODES``) as the ``teachtool trials`` flags that select them.
_MODE_FLAGS = {"open-loop": {}, "predict": {}, "recover": {"recover": True},
               "alternate": {"alternate": True}, "alternate-blind": {"alternate_blind": True},
               "blind": {"blind": True}}


def _type_ok(value, kind) -> bool:
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is list:
        return isinstance(value, list) and all(_type_ok(v, float) for v in value)
    return isinstance(value, kind)


def _dir(session) -> Path:
    return Path(session.path) / BATCHES_DIR


def batch_ids(session) -> list[int]:
    d = _dir(session)
    if not d.is_dir():
        return []
    return sorted(int(p.stem) for p in d.glob("*.toml") if p.stem.isdigit())


def batch_path(session, batch_id: int) -> Path:
    return _dir(session) / f"{int(batch_id)}.toml"


def new_batch(session, options: dict, plan_sha1: str | None = None) -> int:
    """Record a new batch with ``options`` (None values left out) and ``plan_sha1``
    (``replay.plan_fingerprint`` of what its trials replay, kept beside the options: it is
    not a command-line option); returns its id (the next free number; claimed by an exclusive
    create, so two batches never share one)."""
    d = _dir(session)
    d.mkdir(exist_ok=True)
    ids = batch_ids(session)
    bid = (ids[-1] + 1) if ids else 0
    while True:
        p = batch_path(session, bid)
        try:
            fd = os.open(p, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            os.close(fd)
            break
        except FileExistsError:
            bid += 1
    rec = {"id": bid, "status": "running", "started": now_iso()}
    if plan_sha1:
        rec["plan_sha1"] = str(plan_sha1)
    rec["options"] = {k: v for k, v in options.items() if v is not None}
    write_toml_atomic(p, rec)
    return bid


def check_resumed_plan(session, batch_id: int, rec: dict, plan_sha1: str) -> str | None:
    """Before a batch is resumed: its trials must replay what the batch's first ones did.
    UserError when the record's ``plan_sha1`` differs from ``plan_sha1`` (the template or the
    demonstration changed since the batch started); a warning (returned) when the record
    predates the fingerprint and nothing can be checked; None when it matches."""
    old = rec.get("plan_sha1")
    p = batch_path(session, batch_id)
    if old is None:
        return (f"{p} has no plan fingerprint (recorded before teachtool kept one): whether "
                "the template and the demonstration are the ones its first trials replayed "
                "cannot be checked")
    if not isinstance(old, str):
        raise FileFormatError(p, f"plan_sha1 must be a string, got {old!r}", column="plan_sha1")
    if old != plan_sha1:
        raise UserError(
            f"--resume: batch {batch_id} was started with another template or demonstration "
            f"(plan {old[:12]}, now {plan_sha1[:12]}: {session.template_path.name} or the "
            f"recording changed since, e.g. keypoints moved or re-tagged), so the rest of it "
            "would be another experiment under the same batch; start a new batch (without "
            "--resume), or put the template back as it was")
    return None


def load_batch(session, batch_id: int) -> dict:
    """A batch record, or FileFormatError naming the file."""
    p = batch_path(session, batch_id)
    rec = read_toml(p)
    if not isinstance(rec.get("options"), dict):
        raise FileFormatError(p, "missing the [options] table of the batch")
    opts = rec["options"]
    for key in ("n", "seed"):
        if key not in opts:
            raise FileFormatError(p, f"options.{key} is missing", column=f"options.{key}")
    for key, value in opts.items():
        kind = _TYPES.get(key)
        if key == "first_number" and _type_ok(value, int) and value < 0:
            raise FileFormatError(p, f"options.first_number must be ≥ 0, got {value}",
                                  column="options.first_number")
        if kind is None:
            raise FileFormatError(p, f"unknown option {key!r} (known: "
                                     f"{', '.join(RECORDED_OPTIONS)})", column=f"options.{key}")
        if not _type_ok(value, kind):
            what = {int: "an integer", float: "a number", bool: "true or false",
                    str: "a string", list: "a list of numbers"}[kind]
            raise FileFormatError(p, f"options.{key} must be {what}, got {value!r}",
                                  column=f"options.{key}")
    return rec


def set_batch_status(session, batch_id: int, status: str) -> None:
    """Mark a batch "done" or "interrupted" (a batch whose process died stays "running";
    ``--resume`` goes by the trials on disk, not by this)."""
    rec = load_batch(session, batch_id)
    rec["status"] = status
    rec["updated"] = now_iso()
    write_toml_atomic(batch_path(session, batch_id), rec)


def mode_of(options: dict) -> str:
    """The batch mode (``experiment.MODES``) that recorded options (or the command line's, as
    a dict) select: no model is open loop; a model alone only predicts."""
    if not options.get("predict"):
        return "open-loop"
    if options.get("alternate_blind"):
        return "alternate-blind"
    if options.get("blind"):
        return "blind"
    if options.get("alternate"):
        return "alternate"
    if options.get("recover"):
        return "recover"
    return "predict"


def mode_options(mode: str, model_path: str | None) -> dict:
    """The recorded options that select ``mode`` with the model ``model_path`` (the inverse of
    ``mode_of``; open loop records no model)."""
    if mode not in _MODE_FLAGS:
        raise UserError(f"unknown mode {mode!r}: choose one of {', '.join(_MODE_FLAGS)}")
    out = {"predict": None, "recover": False, "alternate": False, "alternate_blind": False,
           "blind": False}
    if mode != "open-loop":
        out["predict"] = str(Path(model_path).resolve()) if model_path else None
        out.update(_MODE_FLAGS[mode])
    return out


def numbers(options: dict) -> range:
    """The numbers in the batch of its trials (``first_number`` .. + ``n``)."""
    first = int(options.get("first_number") or 0)
    return range(first, first + int(options["n"]))


@contextlib.contextmanager
def recorded(session, options: dict, batch_id: int | None = None,
             plan_sha1: str | None = None):
    """Record a batch for the ``with`` block, which runs its trials; yields the batch id (to be
    put in ``BatchConfig.batch``, so each trial.toml names it). ``batch_id`` None: a new record
    with ``options`` and ``plan_sha1`` (``new_batch``); else the batch being resumed (checked
    with ``check_resumed_plan`` before). On leaving, however the
    block ends, the record is marked "done" when every one of its trial numbers has a finished
    trial on disk, else "interrupted" (best effort: a process that dies leaves it "running",
    and ``--resume`` goes by the trials on disk either way)."""
    bid = new_batch(session, options, plan_sha1) if batch_id is None else int(batch_id)
    try:
        yield bid
    finally:
        try:
            rec = load_batch(session, bid)
            done = done_numbers(session, bid)
            complete = all(k in done for k in numbers(rec["options"]))
            set_batch_status(session, bid, "done" if complete else "interrupted")
        except (OSError, UserError):
            pass


def remaining(session, batch_id: int, specs) -> tuple[list, dict[int, int]]:
    """For a resumed batch: (the specs still to run, {number: trial index} of those done)."""
    done = done_numbers(session, batch_id)
    return [sp for sp in specs if sp.number not in done], done


def trial_batch(meta: dict) -> int | None:
    """The batch id a trial's ``trial.toml`` names (``batch``), or None (a trial of no batch:
    synthetic, imported, older, or run directly by a test)."""
    bid = meta.get("batch")
    return bid if isinstance(bid, int) and not isinstance(bid, bool) else None


def records_of(session, trials) -> dict[int, dict | None]:
    """The record of every batch that ``trials`` (loaded trials, ``.meta``) belong to, by id;
    None for a record that is missing or unreadable (a caller that reports on trials has
    nothing to say of its batch then, and goes on)."""
    out: dict[int, dict | None] = {}
    for t in trials:
        bid = trial_batch(t.meta)
        if bid is None or bid in out:
            continue
        try:
            out[bid] = load_batch(session, bid)
        except (OSError, UserError):
            out[bid] = None
    return out


def latest_batch(session) -> tuple[int, dict]:
    """The session's last batch (id, record), or UserError when it has none."""
    ids = batch_ids(session)
    if not ids:
        raise UserError(f"{session.path}: no batch recorded to resume (batches are recorded in "
                        f"{BATCHES_DIR}/ when 'teachtool trials' starts one); run 'teachtool "
                        f"trials {session.name} --n N' instead")
    return ids[-1], load_batch(session, ids[-1])


def _trial_metas(session) -> list[tuple[int, dict]]:
    out = []
    for i in session.trial_indices():
        try:
            out.append((i, session.load_trial_meta(i)))
        except UserError as e:  # an unreadable trial.toml: said elsewhere, not a draw
            session.warnings.append(f"trial {i}: {e}")
    return out


def done_numbers(session, batch_id: int) -> dict[int, int]:
    """{number in batch: trial index} of the batch's trials that finished ("done"). An aborted
    or still-"running" trial of the batch is not done: ``--resume`` runs its spec again (the
    old folder stays, as it was)."""
    out = {}
    for i, meta in _trial_metas(session):
        if meta.get("batch") == batch_id and meta.get("status") == "done":
            k = meta.get("number_in_batch")
            if isinstance(k, int):
                out.setdefault(k, i)
    return out


def repeated_draws(session, specs, exclude_batch: int | None = None) -> list[tuple[int, int]]:
    """(number in the new batch, existing trial index) for every spec whose draw (trial seed:
    the same seed gives the same perturbation and twin variation) an existing trial already
    had; trials of ``exclude_batch`` (the batch being resumed) do not count."""
    seen: dict[int, int] = {}
    for i, meta in _trial_metas(session):
        if exclude_batch is not None and meta.get("batch") == exclude_batch:
            continue
        s = meta.get("seed")
        if isinstance(s, int):
            seen.setdefault(s, i)
    return [(sp.number, seen[sp.seed]) for sp in specs if sp.seed in seen]


def ranges(values) -> str:
    """``[0, 1, 2, 5]`` as ``0-2, 5``."""
    vals = sorted(set(int(v) for v in values))
    parts, i = [], 0
    while i < len(vals):
        j = i
        while j + 1 < len(vals) and vals[j + 1] == vals[j] + 1:
            j += 1
        parts.append(str(vals[i]) if i == j else f"{vals[i]}-{vals[j]}")
        i = j + 1
    return ", ".join(parts)
