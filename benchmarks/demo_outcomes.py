"""The twin's verdict on the scripted operator's own demonstration, over operator seeds and
taught offsets, through ``teachtool record`` (which judges a twin demonstration and stores it as
``demo_outcome``).

Why: a template is taught from one demonstration, and the operator keeps it only if its grasp
held. On the twin the operator's tremor and the hand's posture variation (both drawn from
``--seed``) decide the demonstration's own outcome, so where the template's replays succeed
(``template_variants.sh``) and where a demonstration succeeds are different questions.

    python benchmarks/demo_outcomes.py --seeds 1-10 --offsets-mm "0,0 0,2.5"
    python benchmarks/demo_outcomes.py --seeds 1 --offsets-mm "0,0 0,1 0,1.5 0,2 0,3 1,0 2,0 -1,0"

Prints a markdown table (rows: offsets; columns: seeds) and the S1 count per offset. ~3 s per
recording on one core; ``--workers`` runs that many at once.

``--template-trials N`` goes on as ``make_shipped.sh`` does with every demonstration that held:
keypoints (``--k 7``), keypoint 4 tagged ``lift`` and 5 ``carry``, then N perturbed replays of
that template (``teachtool trials``, batch seed ``--trial-seed``), and prints their outcomes:
the operator's search for a trajectory that fails often enough (paper: "An exploration of
grasping trajectories is performed ...") among demonstrations a lab would keep.

    python benchmarks/demo_outcomes.py --seeds 1-10 --offsets-mm "0,0" --template-trials 150
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def parse_seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def parse_offsets(text: str) -> list[tuple[float, float]]:
    offs = []
    for item in text.split():
        dx, dy = (float(v) for v in item.split(","))
        offs.append((dx, dy))
    return offs


def session_name(seed: int, off: tuple[float, float]) -> str:
    return f"s{seed}_{off[0]:g}_{off[1]:g}".replace(".", "p").replace("-", "m")


def _cli(root: Path, *args: str) -> str:
    """``teachtool --sessions-dir ROOT ARGS...`` in a child process: its stdout."""
    cmd = [sys.executable, "-m", "teachtool", "--sessions-dir", str(root), *args]
    # from the temporary folder: python -m puts the current directory first on the path
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=root)
    if r.returncode != 0:
        raise SystemExit(f"teachtool {' '.join(args)} failed: {r.stderr.strip()}")
    return r.stdout


def record_outcome(root: Path, seed: int, off: tuple[float, float]) -> str:
    args = ["record", "--rig", "twin", "--demo", "scripted", "--session",
            session_name(seed, off), "--seed", str(seed), "--json"]
    if off != (0.0, 0.0):
        args.append(f"--demo-offset-mm={off[0]:g},{off[1]:g}")
    return json.loads(_cli(root, *args)).get("demo_outcome", {}).get("label", "?")


def template_outcomes(root: Path, name: str, n: int, seed: int, workers: int,
                      n_unperturbed: int = 0, seed_unperturbed: int = 3500) -> list[dict]:
    """Keypoints, the shipped tags and n perturbed replays of session ``name``: outcome counts;
    then, with ``n_unperturbed``, that many unperturbed replays of the same template on a copy
    of the session made before any trial (a fresh session's draws, as on a fresh copy)."""
    _cli(root, "keypoints", name, "--k", "7", "--json")
    _cli(root, "tag", name, "4", "lift")
    _cli(root, "tag", name, "5", "carry")
    if n_unperturbed > 0:
        shutil.copytree(root / name, root / f"{name}_u")
    out = _cli(root, "trials", name, "--n", str(n), "--seed", str(seed), "--workers",
               str(workers), "--json")
    counts = [json.loads(out)["counts"]]
    if n_unperturbed > 0:
        out = _cli(root, "trials", f"{name}_u", "--n", str(n_unperturbed), "--seed",
                   str(seed_unperturbed), "--perturb-mm", "0", "--workers", str(workers),
                   "--json")
        counts.append(json.loads(out)["counts"])
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-10", help="operator seeds, e.g. 1-10 or 1,3,6")
    ap.add_argument("--offsets-mm", default="0,0 0,2.5",
                    help='taught offsets DX,DY in mm, space-separated (default "0,0 0,2.5")')
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--template-trials", type=int, default=0, metavar="N",
                    help="replay the template of every demonstration that held N times")
    ap.add_argument("--trial-seed", type=int, default=3000, help="batch seed of those replays")
    ap.add_argument("--unperturbed-trials", type=int, default=0, metavar="M",
                    help="also replay each such template M times unperturbed (--perturb-mm 0)")
    ap.add_argument("--unperturbed-seed", type=int, default=3500,
                    help="batch seed of the unperturbed replays")
    a = ap.parse_args(argv)
    seeds, offs = parse_seeds(a.seeds), parse_offsets(a.offsets_mm)
    replays = {}
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(s, o) for o in offs for s in seeds]
        with ThreadPoolExecutor(max(1, a.workers)) as ex:
            labels = list(ex.map(lambda j: record_outcome(Path(tmp), *j), jobs))
        if a.template_trials > 0:
            for (sd, o), lab in zip(jobs, labels):
                if lab == "S1":
                    replays[(sd, o)] = template_outcomes(Path(tmp), session_name(sd, o),
                                                         a.template_trials, a.trial_seed,
                                                         a.workers, a.unperturbed_trials,
                                                         a.unperturbed_seed)
    got = dict(zip(jobs, labels))
    print("| taught offset dx,dy mm | " + " | ".join(f"seed {s}" for s in seeds) + " | S1 |")
    print("| --- |" + " --- |" * (len(seeds) + 1))
    for o in offs:
        row = [got[(s, o)] for s in seeds]
        print(f"| {o[0]:g}, {o[1]:g} | " + " | ".join(row)
              + f" | {row.count('S1')} of {len(row)} |")
    if replays:
        print()
        print(f"Templates of the demonstrations that held, {a.template_trials} perturbed replays "
              f"each (r <= 5 mm, batch seed {a.trial_seed}):")
        print()
        if a.unperturbed_trials > 0:
            print(f"and {a.unperturbed_trials} unperturbed replays each (batch seed "
                  f"{a.unperturbed_seed}):")
            print()
        head = "| operator seed | taught offset dx,dy mm | S1 | F1 | F2 | F3 | F4 | X |"
        if a.unperturbed_trials > 0:
            head += " unperturbed S1 | F1 | F2 | F3 | F4 | X |"
        print(head)
        print("| --- " * head.count(" | ") + "| --- |")
        for (sd, o), counts in replays.items():
            cells = []
            for c in counts:
                n = sum(c.values()) or 1
                cells += [f"{100 * c.get(k, 0) / n:.1f} %"
                          for k in ("S1", "F1", "F2", "F3", "F4", "X")]
            print(f"| {sd} | {o[0]:g}, {o[1]:g} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
