"""Size-and-shape sweep of template adaptation on the twin (issue 15): the shipped template
(``sessions/sample``, taught on the 60 mm sphere), adapted (T = R + Δ, the classes as tagged)
against the same template replayed as taught (``--no-adapt``), on spheres of 40-75 mm in 5 mm
steps, a box and a cylinder of similar size.

Every row runs through the CLI (``teachtool trials``) on a fresh copy of ``sessions/sample``
without its trials, with the same ``--n``, ``--seed`` and 5 mm perturbation for both columns, so
trial k of a row gets the same perturbation and posture variation adapted and unadapted.
Prints a Markdown table (outcome counts per mode) for BENCHMARKS.md. Trial k of a row gets the
same draw in both modes, so the rows pair up: the table counts the trials adaptation rescued
(S1 adapted, not as taught) and spoiled (the reverse), and the pooled spheres get an exact
one-sided McNemar test on those discordant pairs.

Usage (shared 2-core box: 20 trials per row and mode, ~0.5 s per trial per free core):
  nice -n 10 python benchmarks/sweep_adaptation.py --n 20 --seed 15
  python benchmarks/sweep_adaptation.py --n 30 --seed 16 --masses paper

``--masses``: ``34g`` (default) gives every sphere the twin's teaching sphere's 34 g, whatever
its size (the issue's first table); ``paper`` gives each sphere the mass of a hollow ball of the
paper's (Table 2: the 50 mm sphere 18 g, the 70 mm one 34 g): m = 18 g · (D / 50 mm)², a shell
of one thickness, which gives 35.3 g at 70 mm against the paper's 34 g. A 40 mm sphere of 34 g is
2.5 times as dense as the paper's balls, and the passive hand holds what its elastic preload can
carry (paper: "grasping force ... depends on elastic forces from index finger and thumb").
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

SPHERES = [f"sphere:{d}:34" for d in range(40, 80, 5)]


def paper_mass_g(diameter_mm: float) -> float:
    """Mass (g) of a hollow ball like the paper's: 18 g at 50 mm, scaling with the surface."""
    return round(18.0 * (diameter_mm / 50.0) ** 2, 1)


PAPER_SPHERES = [f"sphere:{d}:{paper_mass_g(d):g}" for d in range(40, 80, 5)]
#: Of similar size to the spheres: 50 mm wide (along the grasp) and as high, 34 g.
SHAPES = ["box:50x50x50:34", "cylinder:50x50:34"]
CODES = ("S1", "F1", "F2", "F3", "F4", "X")


def fresh_copy(dst_root: Path, name: str) -> Path:
    """A copy of the shipped session without its trials."""
    shutil.copytree(ROOT / "sessions" / "sample", dst_root / name,
                    ignore=shutil.ignore_patterns("trials"))
    return dst_root / name


def run_row(root: Path, name: str, obj: str, n: int, seed: int, adapt: bool,
            workers: int) -> dict:
    from teachtool.cli import main

    fresh_copy(root, name)
    argv = ["--sessions-dir", str(root), "trials", name, "--object", obj, "--n", str(n),
            "--seed", str(seed), "--perturb-mm", "5", "--workers", str(workers), "--json"]
    if not adapt:
        argv.append("--no-adapt")
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = main(argv)
    if rc != 0:
        raise SystemExit(f"{' '.join(argv)}: exit {rc}")
    return json.loads(out.getvalue())


def paired_counts(root: Path, adapted: str, taught: str) -> tuple[int, int]:
    """Trial k of both rows has the same draw (perturbation and posture), so the rows pair up
    (``teachtool.report_compare.paired_by_draw``, as ``report A --compare B``): (rescued, spoiled) =
    trials that succeeded adapted but not as taught, and the reverse."""
    from teachtool.report import rows_from_trials
    from teachtool.report_compare import paired_by_draw
    from teachtool.session import Session

    a, t = (rows_from_trials(Session.open(root / name).trials()) for name in (adapted, taught))
    pr = paired_by_draw(a, t)
    return (pr["a_only"], pr["b_only"]) if pr else (0, 0)


def cell(res: dict) -> str:
    c = res["counts"]
    n = res["trials"]
    s = c.get("S1", 0)
    rest = ", ".join(f"{k} {c[k]}" for k in CODES[1:] if c.get(k))
    return f"**{100 * s / n:.0f} %** ({s}/{n}{'; ' + rest if rest else ''})"


def main(argv=None) -> int:
    from machine import machine

    from teachtool.report_compare import mcnemar_one_sided

    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20, help="trials per row and mode")
    ap.add_argument("--seed", type=int, default=15, help="batch seed (every row, both modes)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--objects", default=None, help="comma-separated specs (default: all)")
    ap.add_argument("--masses", choices=("34g", "paper"), default="34g",
                    help="sphere masses when --objects is not given: 34 g each, or the paper's "
                         "hollow balls (18 g at 50 mm, scaling with D²)")
    ap.add_argument("--keep", default=None, metavar="DIR",
                    help="keep the sessions in DIR (for 'teachtool report A --compare B')")
    a = ap.parse_args(argv)
    spheres = PAPER_SPHERES if a.masses == "paper" else SPHERES
    objs = a.objects.split(",") if a.objects else spheres + SHAPES
    tmp = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="sweep_adaptation_"))
    tmp.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    pairs = {}
    for k, obj in enumerate(objs):
        ad = run_row(tmp, f"r{k}_adapted", obj, a.n, a.seed, True, a.workers)
        un = run_row(tmp, f"r{k}_taught", obj, a.n, a.seed, False, a.workers)
        rows.append((obj, ad, un))
        pairs[obj] = paired_counts(tmp, f"r{k}_adapted", f"r{k}_taught")
        print(f"{obj}: adapted {ad['counts']}, as taught {un['counts']}", file=sys.stderr,
              flush=True)
    wall = time.perf_counter() - t0
    print(f"{time.strftime('%Y-%m-%d')}, {machine()}; {a.n} trials per row and mode, seed "
          f"{a.seed}, perturbation r <= 5 mm, {2 * a.n * len(objs)} trials in {wall:.0f} s wall")
    print()
    print("| object | adapted | as taught (--no-adapt) | rescued / spoiled by adapting |")
    print("| --- | --- | --- | --- |")
    for obj, ad, un in rows:
        print(f"| {obj} | {cell(ad)} | {cell(un)} | {pairs[obj][0]} / {pairs[obj][1]} |")
    sph = [(ad, un) for obj, ad, un in rows if obj.startswith("sphere")]
    if sph:
        sa = sum(ad["counts"].get("S1", 0) for ad, _ in sph)
        su = sum(un["counts"].get("S1", 0) for _, un in sph)
        n = sum(ad["trials"] for ad, _ in sph)
        ratio = f"{sa / su:.2f}×" if su else "∞"
        resc = sum(pairs[obj][0] for obj, _, _ in rows if obj.startswith("sphere"))
        spoil = sum(pairs[obj][1] for obj, _, _ in rows if obj.startswith("sphere"))
        p = mcnemar_one_sided(resc, spoil)
        print(f"| spheres, all | **{100 * sa / n:.1f} %** ({sa}/{n}) | "
              f"**{100 * su / n:.1f} %** ({su}/{n}) | {resc} / {spoil} |")
        print()
        paired = (f"paired by draw, adapting rescued {resc} trials and spoiled {spoil} (exact "
                  f"McNemar, one-sided p = {p:.2g})" if p is not None
                  else "no trial differs between the rows")
        print(f"Spheres: adapted {100 * sa / n:.1f} % against {100 * su / n:.1f} % as taught "
              f"({ratio}); {paired}; sizes at 0 % adapted: "
              + (", ".join(obj for obj, ad, _ in rows if obj.startswith("sphere")
                           and not ad["counts"].get("S1")) or "none"))
    if not a.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
