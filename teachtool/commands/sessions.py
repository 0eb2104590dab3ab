"""``teachtool sessions`` (list the sessions) and ``teachtool show SESSION`` (one session's
metadata, demonstration summary and trials)."""

from __future__ import annotations

import argparse

import numpy as np

from teachtool import config
from teachtool.commands.common import add_common, emit_json
from teachtool.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser("sessions", help="list the recorded sessions",
                              description="List the sessions in the sessions folder; broken "
                                          "ones are listed with their error.")
    add_common(p)
    p.add_argument("--json", action="store_true", help="print {sessions: [...]} on stdout")
    p.set_defaults(func=run_sessions)

    p = subparsers.add_parser("show", help="show one session",
                              description="Show a session's metadata, demonstration and trials.")
    add_common(p)
    p.add_argument("session", metavar="SESSION", help="session name or folder")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run_show)


def run_sessions(args: argparse.Namespace) -> int:
    from teachtool.session import list_sessions

    root = config.sessions_dir(getattr(args, "sessions_dir", None))
    rows = list_sessions(root)
    if args.json:
        emit_json({"sessions_dir": str(root), "sessions": rows})
        return 0
    if not rows:
        print(f"no sessions in {root}")
        return 0
    print(f"{'name':24} {'created':25} {'rig':10} {'object':16} {'dur s':>7} {'samples':>7} "
          f"{'trials':>6} {'labelled':>8}")
    for r in rows:
        if "error" in r:
            print(f"{r['name']:24} ERROR: {r['error']}")
            continue
        print(f"{r['name']:24} {str(r['created']):25} {r['rig'][:10]:10} {r['object'][:16]:16} "
              f"{float(r['duration_s']):7.1f} {r['samples']:7d} {r['trials']:6d} "
              f"{r['labelled']:8d}" + ("  (incomplete recording)" if r.get("incomplete") else ""))
    return 0


def show_data(path) -> dict:
    """Everything ``show`` reports about a session, as plain data."""
    from teachtool.session import Session

    s = Session.open(path)
    out = {"session": s.name, "path": str(s.path), "meta": dict(s.meta)}
    if "phase_boundaries" in s.meta:
        out["phase_boundaries"] = dict(s.meta["phase_boundaries"])
    demo: dict = {"present": s.has_demo()}
    if s.has_demo():
        rec = s.load_demo()
        miss = rec.missing_skin
        demo.update({
            "samples": len(rec),
            "duration_s": float(rec.t_s[-1] - rec.t_s[0]) if len(rec) else 0.0,
            "rows_without_skin": int(miss.sum()),
            "warnings": list(rec.warnings),
        })
        if len(rec) and (~miss).any():
            sk = rec.skin[~miss]
            demo["skin_min_counts"] = float(sk.min())
            demo["skin_max_counts"] = float(sk.max())
        if len(rec):
            demo["pose_start"] = [float(v) for v in rec.pose[0]]
            demo["pose_end"] = [float(v) for v in rec.pose[-1]]
        if s.meta.get("status") in ("recording", "aborted"):
            # recorder did not finish: killed (a "recording" marker whose writer is gone reads
            # as aborted), or a full disk stopped it
            demo["incomplete"] = True
    out["demo"] = demo
    out["template"] = s.template_path.exists()
    if out["template"]:
        # "template yes" must not hide a template that replay would refuse (a hand-edited
        # keypoint beyond the demonstration, an unknown class): read it as replay does.
        from teachtool.template import template_from_dict

        try:
            template_from_dict(s.load_template() or {}, base_dir=s.path,
                               source=str(s.template_path),
                               n_samples=demo.get("samples") if demo["present"] else None)
        except UserError as e:
            out["template_problem"] = str(e)
    trials = []
    for i in s.trial_indices():
        try:
            m = s.load_trial_meta(i)
            trials.append({"index": i, "status": m.get("status"), "label": m.get("label"),
                           "label_source": m.get("label_source"), "seed": m.get("seed"),
                           "samples": m.get("samples")})
        except UserError as e:
            trials.append({"index": i, "error": str(e)})
    out["trials"] = trials
    # The session collects its readers' warnings too, so the demo's torn line is in both
    # lists: report each warning once, under the demo when it is the demo's.
    seen = set(demo.get("warnings", []))
    out["warnings"] = [w for w in dict.fromkeys(s.warnings) if w not in seen]
    return out


def run_show(args: argparse.Namespace) -> int:
    path = config.resolve_session(args.session, getattr(args, "sessions_dir", None))
    d = show_data(path)
    if args.json:
        emit_json(d)
        return 0
    m = d["meta"]
    print(f"session {d['session']}  ({d['path']})")
    for k in ("created", "rig", "object", "seed", "rate_hz", "source", "status", "abort_reason",
              "notes"):
        if m.get(k) not in (None, ""):
            print(f"  {k:16} {m[k]}")
    demo = d["demo"]
    if demo["present"]:
        print(f"  demo             {demo['samples']} samples, {demo['duration_s']:.1f} s, "
              f"{demo['rows_without_skin']} rows without skin"
              + ("  (INCOMPLETE: recording did not finish)" if demo.get("incomplete") else ""))
        print(f"  frames           dropped {m.get('dropped_frames', 0)}, missing "
              f"{m.get('missing_frames', 0)}")
        oc = m.get("demo_outcome")
        if isinstance(oc, dict) and oc.get("label"):
            print(f"  demo outcome     {oc['label']} ({oc.get('reason', '')}; the twin's judge)")
        if m.get("realtime") and "jitter_p99_ms" in m:
            print(f"  tick jitter      p50 {m.get('jitter_p50_ms', 0):.2f} ms, p99 "
                  f"{m['jitter_p99_ms']:.2f} ms, max {m.get('jitter_max_ms', 0):.2f} ms")
    else:
        print("  demo             none")
    if "phase_boundaries" in d:
        pb = ", ".join(f"{k}@{v}" for k, v in d["phase_boundaries"].items())
        print(f"  phases           {pb}")
    print(f"  template         {'yes' if d['template'] else 'no'}"
          + ("  (NOT USABLE: see the warning)" if d.get("template_problem") else ""))
    if d["trials"]:
        labels = [t.get("label") for t in d["trials"] if t.get("label")]
        codes, counts = np.unique(labels, return_counts=True) if labels else ([], [])
        summ = ", ".join(f"{c}={n}" for c, n in zip(codes, counts)) or "none labelled"
        print(f"  trials           {len(d['trials'])} ({summ})")
    problems = [f"template not usable: {d['template_problem']}"] \
        if d.get("template_problem") else []
    for w in demo.get("warnings", []) + d["warnings"] + problems:
        print(f"  warning: {w}")
    return 0
