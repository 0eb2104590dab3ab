"""``teachtool keypoints SESSION`` (propose or set keypoints, store them in the session's template
with suggested classes), ``teachtool classes`` (list the interaction classes) and ``teachtool tag
SESSION KEYPOINT CLASS`` (set one keypoint's class).

Uses only ``Session.open``, ``meta``, ``load_demo``, ``load_template`` and ``save_template`` of the
session module; the work is in ``teachtool.keypoints`` and ``teachtool.template``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from teachtool import config, ranges
from teachtool.commands.argtypes import number, numbers
from teachtool.commands.common import add_common, emit_json
from teachtool.errors import UserError
from teachtool.files import check_writable


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "keypoints", help="propose (or set) the keypoints of a session's demonstration",
        description="Propose keypoints from the demonstration's skin events (contact onsets, "
                    "releases, activity peaks), wrist motion (starts, stops, pauses, direction "
                    "changes) and interpolation error, suggest an interaction class for each, and "
                    "store them in the session's template (a keypoint that stays where it was "
                    "keeps a class you set with 'teachtool tag'). --k K: K segments = K+1 "
                    "keypoints including the first and last sample (the paper: --k 7), chosen "
                    "among the wrist's pauses first, then skin events, then other motion events. "
                    "--auto (default): the fewest keypoints found whose linear interpolation "
                    "stays within --tol-mm / --tol-deg of the demonstration at every sample, "
                    "keeping every skin event. A scripted twin session is scored against its "
                    "phase boundaries.")
    add_common(p)
    p.add_argument("session", metavar="SESSION", help="session name or folder")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--k", type=number(ranges.K_SEGMENTS), default=None, metavar="K",
                      help="number of segments (K+1 keypoints)")
    mode.add_argument("--auto", action="store_true",
                      help="fewest keypoints within the tolerance (default)")
    mode.add_argument("--set", default=None, metavar="I,J,...",
                      help="use these sample indices (must start at 0 and end at the last "
                           "sample, increasing)")
    p.add_argument("--tol-mm", type=number(ranges.TOL_MM), default=2.0, metavar="MM",
                   help="position tolerance of --auto, millimetres (default 2)")
    p.add_argument("--tol-deg", type=number(ranges.TOL_DEG), default=2.0, metavar="DEG",
                   help="rotation tolerance of --auto, degrees (default 2)")
    p.add_argument("--thumb-axis", default=None, metavar="X,Y,Z",
                   type=numbers(ranges.AXIS_COMPONENT, (3,), "X,Y,Z", "0,1,0"),
                   help="direction toward the thumb in the tool frame, used by the thumb/finger "
                        "contact classes (default: the existing template's, else the session's "
                        "'thumb_axis', else +y: 0,1,0; write --thumb-axis=-1,0,0 when the first "
                        "value is negative)")
    p.add_argument("--until", default=None, metavar="B",
                   help="keyframe only samples 0..B (a sample index, or seconds from the start "
                        "with an s suffix: 108 or 10.8s), with 0 and B the first and last "
                        "keypoints; the replay plays the samples after B as recorded, the "
                        "perturbation tapered over the next second (default: the whole "
                        "demonstration)")
    p.add_argument("--compare", default=None, metavar="I,J,...",
                   help="score the keypoints against these hand-picked sample indices: how many "
                        "interior picks a keypoint matches within 3 samples, one-to-one (the "
                        "forced first and last keypoints do not count); the template is written "
                        "as without it")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_keypoints)

    p = subparsers.add_parser(
        "classes", help="list the interaction classes and how each adapts a keypoint",
        description="List the built-in interaction classes (and those of --classes FILE): how a "
                    "keypoint of that class moves when the object is offset (dx, dy, dz), "
                    "larger or smaller (dr, change of radius or half-width) or lifted higher.")
    add_common(p)
    p.add_argument("--classes", default=None, metavar="FILE", help="TOML file of user classes")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_classes)

    p = subparsers.add_parser(
        "tag", help="set the interaction class of one keypoint",
        description="Set the class of a keypoint of the session's template. KEYPOINT is the "
                    "keypoint's position in the list, 0-based (as 'teachtool keypoints' prints "
                    "it), or @INDEX for the keypoint at demo sample INDEX. --classes FILE adds "
                    "user classes and is remembered by the template.")
    add_common(p)
    p.add_argument("session", metavar="SESSION", help="session name or folder")
    p.add_argument("keypoint", metavar="KEYPOINT", help="list position (0-based) or @SAMPLE")
    p.add_argument("cls", metavar="CLASS", help="class name ('teachtool classes' lists them)")
    p.add_argument("--classes", default=None, metavar="FILE", help="TOML file of user classes")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_tag)


# --------------------------------------------------------------------------- helpers


def _open(args):
    from teachtool.session import Session

    return Session.open(config.resolve_session(args.session, getattr(args, "sessions_dir", None)))


def _parse_set(text: str, option: str = "--set") -> list[int]:
    out = []
    for j, tok in enumerate(t.strip() for t in text.split(",")):
        if not tok:
            continue
        try:
            out.append(int(tok))
        except ValueError:
            raise UserError(f"{option}: item {j} ({tok!r}) is not a sample index; expected e.g. "
                            f"{option} 0,35,80,247") from None
    if not out:
        raise UserError(f"{option}: no sample indices given")
    return out


def parse_until(text: str, t_s) -> int:
    """``--until B``: a sample index (``108``) or seconds from the first sample (``10.8s``: the
    sample nearest that time). UserError unless it lands within 1..N-1."""
    import math

    import numpy as np

    t = np.asarray(t_s, dtype=float)
    n = len(t)
    raw = text.strip()
    if raw.lower().endswith("s"):
        try:
            sec = float(raw[:-1])
        except ValueError:
            sec = float("nan")
        if not math.isfinite(sec):
            raise UserError(f"--until {text!r}: expected a sample index (e.g. 108) or seconds "
                            "with an s suffix (e.g. 10.8s)")
        span = float(t[-1] - t[0])
        if not 0 < sec <= span + 0.5 * float(np.median(np.diff(t))):
            raise UserError(f"--until {text!r}: {sec:g} s is outside the demonstration "
                            f"(0..{span:.2f} s after its first sample)")
        b = int(np.argmin(np.abs((t - t[0]) - sec)))
    else:
        try:
            b = int(raw)
        except ValueError:
            raise UserError(f"--until {text!r}: expected a sample index (e.g. 108) or seconds "
                            "with an s suffix (e.g. 10.8s)") from None
    if not 1 <= b <= n - 1:
        raise UserError(f"--until {text!r}: sample {b} is outside 1..{n - 1} (the "
                        "demonstration's samples after the first)")
    return b


def _parse_compare(text: str, last: int) -> list[int]:
    """Hand-picked indices for --compare: whole numbers within 0..last, no repeats (the order
    does not matter)."""
    picks = _parse_set(text, "--compare")
    for j, i in enumerate(picks):
        if not 0 <= i <= last:
            raise UserError(f"--compare: item {j} ({i}) is outside the keypoint range 0..{last}")
    dup = sorted({i for i in picks if picks.count(i) > 1})
    if dup:
        raise UserError(f"--compare: sample {dup[0]} is listed twice")
    return sorted(picks)


def _thumb_axis(v: list[float]) -> list[float]:
    """--thumb-axis, already three finite numbers (argtypes.numbers); not all zero."""
    if not any(v):
        raise UserError(f"--thumb-axis {','.join(f'{x:g}' for x in v)}: expected a direction "
                        "X,Y,Z in the tool frame, not all zero (e.g. 0,1,0)")
    return v


def _previous_template(session, demo, warn):
    from teachtool.template import template_from_dict

    d = session.load_template()
    if not d:
        return None
    try:
        return template_from_dict(d, demo_pose=demo.pose, base_dir=session.path,
                                  source=str(session.path / "template.toml"))
    except UserError as e:
        warn(f"the existing template is not used (classes are suggested afresh): {e}")
        return None


def _warn(msg: str) -> None:
    print(f"teachtool: warning: {msg}", file=sys.stderr)


# --------------------------------------------------------------------------- keypoints


def run_keypoints(args: argparse.Namespace) -> int:
    session = _open(args)
    check_writable(session.path, "session folder")
    # From reading the old template (its classes are kept) to writing the new one: a 'tag' or
    # the UI saving meanwhile would otherwise be lost.
    with session.locked():
        return _keypoints_locked(args, session)


def _keypoints_locked(args: argparse.Namespace, session) -> int:
    from teachtool.keypoints import (
        Keypoint, ProposalSettings, compare_keypoints, max_error, propose_keypoints,
        score_keypoints, validate_indices,
    )
    from teachtool.class_suggestions import suggest_classes
    from teachtool.template import make_template, template_to_dict

    demo = session.load_demo()
    n = len(demo.t_s)
    if n < 2:
        raise UserError(f"session {session.name!r}: the demonstration has {n} sample(s); "
                        "keypoints need at least 2")
    settings = ProposalSettings(tol_mm=args.tol_mm, tol_deg=args.tol_deg)
    until = parse_until(args.until, demo.t_s) if args.until is not None else None
    if until == n - 1:
        until = None  # the whole demonstration
    last = n - 1 if until is None else until
    # Checked before anything is written: a bad --compare must not replace the template.
    picks = _parse_compare(args.compare, last) if args.compare is not None else None
    prev = _previous_template(session, demo, _warn)
    if args.set is not None:
        idx = validate_indices(_parse_set(args.set), n, last=until)
        prop = propose_keypoints(demo.t_s, demo.pose, demo.skin, settings=settings,
                                 until=until)
        by_index: dict[int, list[str]] = {}
        for ev in prop.events:
            by_index.setdefault(ev.index, []).append(ev.reason)
        old = {kp.index: kp.reason for kp in prev.keypoints} if prev else {}
        kps = []
        for i in idx:
            r = ("first sample" if i == 0 else "last sample" if i == n - 1 else
                 prop.keypoints[-1].reason if i == last else
                 old.get(i) or "; ".join(by_index.get(i, [])) or "set by operator")
            kps.append(Keypoint(i, r))
        mode = "set"
    else:
        prop = propose_keypoints(demo.t_s, demo.pose, demo.skin, k=args.k, settings=settings,
                                 until=until)
        kps = prop.keypoints
        mode = f"k={args.k}" if args.k is not None else \
            f"auto, within {args.tol_mm:g} mm / {args.tol_deg:g}°"
    indices = [kp.index for kp in kps]
    sugg = suggest_classes(demo.t_s, demo.pose, indices, prop.activity, prop.motion)
    axis = _thumb_axis(args.thumb_axis) if args.thumb_axis else (
        None if prev is not None else session.meta.get("thumb_axis"))
    tpl = make_template(kps, demo.pose, sugg, previous=prev, tol_mm=args.tol_mm,
                        tol_deg=args.tol_deg, thumb_axis=axis, until=until)
    session.save_template(template_to_dict(tpl))
    # Over the keyframed part only: after B the replay is the recording itself.
    err_mm, err_deg = max_error(demo.t_s[:last + 1], demo.pose[:last + 1], indices)
    bounds = session.meta.get("phase_boundaries") or {}
    score = None
    if bounds:
        score = score_keypoints(indices, [int(v) for v in bounds.values()])
    compared = compare_keypoints(indices, picks, last) if picks is not None else None
    rows = [{"index": kp.index, "t_s": float(demo.t_s[kp.index] - demo.t_s[0]),
             "reason": kp.reason, "class": kp.class_name, "suggested_class": kp.suggested_class,
             "suggestion_reason": kp.suggestion_reason} for kp in tpl.keypoints]
    if args.json:
        out = {"session": session.name, "mode": mode, "until": until,
               "keypoints": rows, "indices": indices,
               "max_error_mm": round(err_mm, 3), "max_error_deg": round(err_deg, 3),
               "thumb_axis": list(tpl.thumb_axis)}
        if score is not None:
            out["score"] = score
            out["score_of"] = len(indices)
            out["score_tol_samples"] = 3
            out["phase_boundaries"] = {k: int(v) for k, v in bounds.items()}
        if compared is not None:
            out["compare"] = {"picks": picks, **compared}
        emit_json(out)
        return 0
    print(f"session {session.name}: {len(indices)} keypoints ({mode}); interpolation error "
          f"max {err_mm:.1f} mm, {err_deg:.1f}°")
    if until is not None:
        print(f"keyframed samples 0..{until} ({demo.t_s[until] - demo.t_s[0]:.2f} s); samples "
              f"{until + 1}..{n - 1} replay as recorded")
    print(f"{'#':>3} {'sample':>6} {'t s':>7}  {'class':15} {'suggested':15} reason")
    for j, r in enumerate(rows):
        print(f"{j:3d} {r['index']:6d} {r['t_s']:7.2f}  {r['class']:15} "
              f"{r['suggested_class']:15} {r['reason']}")
    if score is not None:
        print(f"score: {score} of {len(indices)} within 3 samples of a phase boundary "
              f"({', '.join(f'{k} {v}' for k, v in bounds.items())})")
    if compared is not None:
        c = compared
        print(f"compare: {c['matched']} of {c['of']} interior picks matched within "
              f"{c['tol_samples']} samples (one-to-one)"
              + (f"; missed {','.join(map(str, c['missed']))}" if c["missed"] else "")
              + (f"; unmatched keypoints {','.join(map(str, c['extra']))}" if c["extra"] else ""))
    print(f"saved {session.path / 'template.toml'}; change a class with 'teachtool tag "
          f"{session.name} KEYPOINT CLASS'")
    return 0


# --------------------------------------------------------------------------- classes


def run_classes(args: argparse.Namespace) -> int:
    from teachtool.interaction_classes import load_classes

    classes = load_classes(args.classes)
    rows = []
    for c in classes.values():
        rows.append({"name": c.name, "description": c.description, "effect": c.effect(),
                     "source": c.source, "offset_gain": list(c.offset_gain),
                     "dr_thumb": c.dr_thumb, "dr_tool": list(c.dr_tool),
                     "dr_base": list(c.dr_base), "rot_tool_per_m": list(c.rot_tool_per_m),
                     "rot_thumb_per_m": c.rot_thumb_per_m, "lift_gain": c.lift_gain,
                     "surface_point": c.surface_point,
                     "surface_point_smaller": c.surface_point_smaller,
                     "flat_round_points": c.flat_round_points,
                     "cylinder_point": c.cylinder_point,
                     "cylinder_pinch_point": c.cylinder_pinch_point,
                     "cylinder_pinch_below_m": c.cylinder_pinch_below_m, "holds": c.holds})
    if args.json:
        emit_json({"classes": rows, "classes_file": args.classes})
        return 0
    print("dr = change of the object's radius (or half-width); the thumb direction is the "
          "template's thumb_axis (tool frame, default +y); surface points (s_a away from the "
          "thumb, s_z up; with three numbers (s_a, s_b across the hand, s_z)) in the object's "
          "half extents from its centre as it rests in the recess")
    for r in rows:
        src = "" if r["source"] == "built-in" else f"  [{r['source']}]"
        print(f"{r['name']:15} {r['effect']}{src}")
        if r["description"]:
            print(f"{'':15} ({r['description']})")
    return 0


# --------------------------------------------------------------------------- tag


def run_tag(args: argparse.Namespace) -> int:
    session = _open(args)
    check_writable(session.path, "session folder")
    with session.locked():  # from reading template.toml to writing it back
        return _tag_locked(args, session)


def _tag_locked(args, session) -> int:
    from teachtool.interaction_classes import load_classes
    from teachtool.template import template_from_dict, template_to_dict

    d = session.load_template()
    if not d:
        raise UserError(f"session {session.name!r} has no template yet: run 'teachtool keypoints "
                        f"{session.name}' first")
    demo = session.load_demo()
    classes = None
    cfile = None
    if args.classes:
        cfile = str(Path(args.classes).resolve())
        classes = load_classes(cfile)
    tpl = template_from_dict(d, demo_pose=demo.pose, base_dir=session.path, classes=classes,
                             source=str(session.path / "template.toml"))
    if cfile:
        tpl.classes_file = cfile
    kp_arg = args.keypoint.strip()
    if kp_arg.startswith("@"):
        try:
            sample = int(kp_arg[1:])
        except ValueError:
            raise UserError(f"KEYPOINT {kp_arg!r}: expected @SAMPLE with a sample index, e.g. "
                            "@120") from None
        pos = tpl.position_of_index(sample)
    else:
        try:
            pos = int(kp_arg)
        except ValueError:
            raise UserError(f"KEYPOINT {kp_arg!r}: expected a list position (0-based, e.g. 3) "
                            "or @SAMPLE (e.g. @120)") from None
    old = tpl.keypoints[pos].class_name if 0 <= pos < len(tpl.keypoints) else None
    tpl.tag(pos, args.cls)
    kp = tpl.keypoints[pos]
    session.save_template(template_to_dict(tpl))
    if args.json:
        emit_json({"session": session.name, "keypoint": pos, "index": kp.index,
                   "t_s": float(demo.t_s[kp.index] - demo.t_s[0]), "old_class": old,
                   "class": kp.class_name})
        return 0
    print(f"session {session.name}: keypoint {pos} (sample {kp.index}, "
          f"{demo.t_s[kp.index] - demo.t_s[0]:.2f} s): {old} -> {kp.class_name}")
    return 0
