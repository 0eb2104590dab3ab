"""What a session's files may hold: session.toml fields, trial.toml fields, names and outcome
labels, each refused with a message naming the file and field."""

from __future__ import annotations

import datetime as _dt
import math
import re
from pathlib import Path

from teachtool.errors import FileFormatError, UserError
from teachtool.files import toml_line
from teachtool.session.recording import SCHEMA_VERSION
from teachtool.types import N_CHANNELS


_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
_LABEL_RE = re.compile(r"^([SF][0-9]{1,3}|X)$")
_TRIAL_STATUSES = ("running", "done", "aborted")


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _object_spec_ok(text: str) -> bool:
    """A parseable spec, or "" (a session made without one, e.g. synthetic data)."""
    from teachtool.types import ObjectSpec

    if text == "":
        return True

    try:
        ObjectSpec.parse(text)
    except (UserError, ValueError):
        return False
    return True


#: session.toml fields: name -> (required, type check, description of the type)
_SESSION_FIELDS: dict[str, tuple[bool, object, str]] = {
    "schema_version": (True, lambda v: isinstance(v, int) and not isinstance(v, bool),
                       "an integer"),
    "name": (True, lambda v: isinstance(v, str), "a string"),
    "created": (True, lambda v: isinstance(v, (str, _dt.datetime)), "an ISO-8601 date-time"),
    "rate_hz": (True, lambda v: _is_num(v) and v > 0, "a positive number (Hz)"),
    "channels": (True, lambda v: isinstance(v, list) and len(v) == N_CHANNELS
                 and all(isinstance(c, str) for c in v), f"a list of {N_CHANNELS} strings"),
    "rig": (False, lambda v: isinstance(v, str), "a string"),
    # parsed here, at the edge: a hand-edited spec would otherwise fail later, in a replay,
    # with a message that names neither this file nor the field
    "object": (False, lambda v: isinstance(v, str) and _object_spec_ok(v),
               "an object spec like sphere:60:34 (sphere:DIAMETER_MM[:MASS_G], "
               "box:WxDxH_MM[:MASS_G] or cylinder:DIAMETERxH_MM[:MASS_G])"),
    "seed": (False, lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "notes": (False, lambda v: isinstance(v, str), "a string"),
    "source": (False, lambda v: isinstance(v, str), "a string"),
    "samples": (False, lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
                "a non-negative integer"),
    "duration_s": (False, lambda v: _is_num(v) and v >= 0, "a non-negative number (s)"),
    "dropped_frames": (False, lambda v: isinstance(v, int) and not isinstance(v, bool)
                       and v >= 0, "a non-negative integer"),
    "missing_frames": (False, lambda v: isinstance(v, int) and not isinstance(v, bool)
                       and v >= 0, "a non-negative integer"),
    "phase_boundaries": (False, lambda v: isinstance(v, dict) and all(
        isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v.values()),
        "a table of phase name = sample index"),
    "status": (False, lambda v: isinstance(v, str), "a string"),
}


def validate_session_meta(path, meta: dict) -> None:
    """Check session.toml contents; FileFormatError naming the field."""
    path = Path(path)
    sv = meta.get("schema_version")
    if isinstance(sv, int) and not isinstance(sv, bool) and sv > SCHEMA_VERSION:
        raise FileFormatError(path, f"schema_version {sv} is newer than this teachtool "
                              f"understands ({SCHEMA_VERSION}); upgrade teachtool",
                              line=toml_line(path, "schema_version"), column="schema_version")
    for key, (required, ok, what) in _SESSION_FIELDS.items():
        if key not in meta:
            if required:
                raise FileFormatError(path, f"missing required field {key!r}", column=key)
            continue
        if not ok(meta[key]):
            raise FileFormatError(path, f"field {key!r} must be {what}, got {meta[key]!r}",
                                  line=toml_line(path, key), column=key)
    if sv < 1:
        raise FileFormatError(path, f"schema_version {sv} is not valid (must be >= 1)",
                              line=toml_line(path, "schema_version"), column="schema_version")


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def validate_name(name: str, what: str = "session") -> str:
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise UserError(f"bad {what} name {name!r}: use 1-64 letters, digits, '.', '_' or '-', "
                        "starting with a letter or digit")
    return name


def validate_label(code: str) -> str:
    """An outcome code: S<digits> for success, F<digits> for a failure, X for a trial no mode
    covers (case-insensitive)."""
    c = str(code).strip().upper()
    if not _LABEL_RE.match(c):
        raise UserError(f"bad outcome label {code!r}: expected S1 (success), F1..F4 (failure "
                        "modes), i.e. S or F followed by a number, or X (none of these)")
    return c


def outcome_codes(session_meta: dict | None) -> dict[str, str]:
    """The outcome codes a trial of this session may be labelled with, code -> meaning: the
    built-ins (``types.BUILTIN_OUTCOMES``: S1, F1..F4, X), then the lab's own codes from the
    session's ``[outcomes]`` table (``F5 = "slipped out sideways"``; a code must still read
    S/F + number or X). The one list the ``label`` command and the Label screen both use."""
    from teachtool.types import BUILTIN_OUTCOMES

    out = {c: o.meaning for c, o in BUILTIN_OUTCOMES.items()}
    table = (session_meta or {}).get("outcomes")
    if isinstance(table, dict):
        for c, meaning in sorted(table.items(), key=lambda kv: str(kv[0]).upper()):
            c = str(c).strip().upper()
            if _LABEL_RE.match(c) and c not in out:
                out[c] = str(meaning)
    return out


def check_outcome_code(code: str, session_meta: dict | None) -> str:
    """``code`` (case-insensitive) as stored, if it is one of ``outcome_codes(session_meta)``;
    otherwise UserError naming the allowed codes. Reading a trial.toml stays as lenient as
    ``validate_label`` (old and imported trials may hold other codes); setting a label is not."""
    c = str(code).strip().upper()
    codes = outcome_codes(session_meta)
    if c not in codes:
        raise UserError(f"unknown outcome code {code!r}: use one of {', '.join(codes)} "
                        "(a lab's own codes go in session.toml's [outcomes] table)")
    return c


def convert_labels(meta: dict, from_schema: int, to_schema: int) -> dict:
    """A copy of trial metadata with its label and label history read as ``to_schema`` labels
    (``types.label_for_schema``: F3 and F4 swap across schema 2); ``meta`` itself is
    unchanged."""
    from teachtool.types import label_for_schema

    if from_schema == to_schema:
        return meta
    out = dict(meta)
    if isinstance(out.get("label"), str):
        out["label"] = label_for_schema(out["label"], from_schema, to_schema)
    if isinstance(out.get("label_history"), list):
        out["label_history"] = [
            {**h, "label": label_for_schema(h["label"], from_schema, to_schema)}
            if isinstance(h, dict) and isinstance(h.get("label"), str) else h
            for h in out["label_history"]]
    return out


def validate_trial_meta(path: Path, meta: dict, index: int) -> None:
    def bad(key, what):
        raise FileFormatError(path, f"field {key!r} must be {what}, got {meta.get(key)!r}",
                              line=toml_line(path, key), column=key)

    if "index" in meta and (not isinstance(meta["index"], int) or meta["index"] != index):
        bad("index", f"the folder's number {index}")
    st = meta.get("status")
    if st is None:
        raise FileFormatError(path, "missing required field 'status'", column="status")
    if st not in _TRIAL_STATUSES:
        bad("status", "one of " + ", ".join(_TRIAL_STATUSES))
    if "seed" in meta and (not isinstance(meta["seed"], int) or isinstance(meta["seed"], bool)):
        bad("seed", "an integer")
    if "label" in meta and (not isinstance(meta["label"], str)
                            or not _LABEL_RE.match(meta["label"])):
        bad("label", "an outcome code like S1 or F2")
    if "label_source" in meta and meta["label_source"] not in ("auto", "operator"):
        bad("label_source", "'auto' or 'operator'")
    pert = meta.get("perturbation")
    if pert is not None:
        # finite too: a NaN radius lands in some ring of the report's table, silently
        if not isinstance(pert, dict) or not all(_is_num(v) and math.isfinite(v)
                                                 for v in pert.values()) \
                or pert.get("r_m", 0.0) < 0:
            bad("perturbation", "a table of finite numbers {r_m, theta_rad, dx_m, dy_m} with "
                                "r_m >= 0")
