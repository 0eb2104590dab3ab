"""Open-loop outcome shares that a band map predicts under the paper's perturbation.

A band map (``calibrate_adaptation.py --band``: posture variation off, one trial per cell, the
grasp keypoints moved by (dx, dy) mm) says which outcome each grasp offset gives. A perturbed
replay is, to first order, the same grasp moved by the draw's offset, so the shares of 150
perturbed trials can be estimated from the map alone: draw r ~ U(0, R), θ ~ U(−π, π) as
``teachtool trials`` does, add the taught offset, and read the nearest cell. Why: a map of
221 cells takes ~75 s on 2 cores and covers every taught offset at once, where
``template_variants.sh`` needs ~75 s per offset; the estimate says which twin variants and
taught poses are worth replaying through the CLI. It leaves out what the map does not hold
(the posture variation, the perturbation's taper at the hold), so the CLI decides.

    (cd /tmp && python /path/to/benchmarks/calibrate_adaptation.py --band --sizes 60 \\
        --dx-mm=-6,-5,-4,-3,-2,-1,0,1,2,3,4,5,6,7,8,9,10 \\
        --dy-mm=-6,-5,-4,-3,-2,-1,0,1,2,3,4,5,6 --dz-mm=0 > map.txt)
    python benchmarks/band_map_shares.py map.txt --offsets "0,0 0,2.5"
    python benchmarks/band_map_shares.py map.txt --search

``--search``: every taught offset on a 0.5 mm grid whose draws all land on the map, whose own
cell is S1 and at least three of its four 1 mm neighbours too (a grasp that a small posture
change does not flip), ranked by F1 share among those with S1 between 20 and 45 %: where issue
10's open-loop targets could be met on that twin, as far as the map can tell.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from collections import Counter
from pathlib import Path

CODES = ("S1", "F1", "F2", "F3", "F4", "X")


def load_map(path: Path, obj: str | None = None) -> dict[tuple[int, int], str]:
    """{(dx_mm, dy_mm): code} of the first object's rows (or ``obj``'s) of a ``--band`` table,
    for its dz = 0 rows (or the only dz). Raises ValueError naming the file and line."""
    cells: dict[tuple[int, int], str] = {}
    dxs: list[int] | None = None
    cols: dict[str, int] = {}
    first_obj = obj
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.startswith("| object"):
            head = [h.strip() for h in line.strip().strip("|").split("|")]
            cols = {h: i for i, h in enumerate(head)}
            try:
                dxs = [int(h.split()[1]) for h in head if h.startswith("dx ")]
            except (IndexError, ValueError):
                raise ValueError(f"{path}:{n}: a dx column that is not 'dx <mm>'") from None
            missing = [c for c in ("dy mm", "dz mm") if c not in cols]
            if missing or not dxs:
                raise ValueError(f"{path}:{n}: a band-map header needs 'dy mm', 'dz mm' and "
                                 f"'dx <mm>' columns (missing: {', '.join(missing) or 'dx'})")
            continue
        if dxs is None or not line.startswith("| ") or line.startswith("| ---"):
            continue
        f = [c.strip() for c in line.strip().strip("|").split("|")]
        if first_obj is None:
            first_obj = f[0]
        if f[0] != first_obj or float(f[cols["dz mm"]]) != 0.0:
            continue
        dy = int(float(f[cols["dy mm"]]))
        vals = f[len(f) - len(dxs):]
        for dx, code in zip(dxs, vals):
            if code not in CODES:
                raise ValueError(f"{path}:{n}: outcome {code!r} is not one of {', '.join(CODES)}")
            cells[(dx, dy)] = code
    if not cells:
        raise ValueError(f"{path}: no band-map rows (the output of calibrate_adaptation.py "
                         "--band) with dz 0")
    return cells


def shares(cells: dict[tuple[int, int], str], offset_mm: tuple[float, float],
           radius_mm: float = 5.0, n: int = 20000, seed: int = 0) -> dict[str, float]:
    """Percent of each code over n draws r ~ U(0, radius), θ ~ U(−π, π) about the offset,
    each read at the nearest map cell (clamped to the map's edge)."""
    rnd = random.Random(seed)
    xs = sorted({k[0] for k in cells})
    ys = sorted({k[1] for k in cells})
    count: Counter[str] = Counter()
    for _ in range(n):
        r, th = rnd.uniform(0.0, radius_mm), rnd.uniform(-math.pi, math.pi)
        x, y = offset_mm[0] + r * math.cos(th), offset_mm[1] + r * math.sin(th)
        cx = min(xs, key=lambda v: abs(v - x))
        cy = min(ys, key=lambda v: abs(v - y))
        count[cells[(cx, cy)]] += 1
    return {c: 100.0 * count[c] / n for c in CODES if count[c]}


def covers(cells: dict[tuple[int, int], str], offset_mm: tuple[float, float],
           radius_mm: float) -> bool:
    """Every draw about the offset lands inside the map (half a cell beyond its outer cells):
    elsewhere the clamped edge cells would stand in for cells nobody measured."""
    xs = [k[0] for k in cells]
    ys = [k[1] for k in cells]
    x, y = offset_mm
    return (min(xs) - 0.5 <= x - radius_mm and x + radius_mm <= max(xs) + 0.5
            and min(ys) - 0.5 <= y - radius_mm and y + radius_mm <= max(ys) + 0.5)


def _cell(v: float) -> int:
    return math.floor(v + 0.5)  # half-way offsets go up, not to the even cell


def robust(cells: dict[tuple[int, int], str], offset_mm: tuple[float, float]) -> bool:
    """The offset's own cell is S1 and so are at least three of its four 1 mm neighbours."""
    x, y = _cell(offset_mm[0]), _cell(offset_mm[1])
    near = [cells.get((x + a, y + b)) for a, b in ((1, 0), (-1, 0), (0, 1), (0, -1))]
    return cells.get((x, y)) == "S1" and near.count("S1") >= 3


def _fmt(s: dict[str, float]) -> str:
    return ", ".join(f"{c} {s.get(c, 0.0):.1f} %" for c in CODES[:5])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("map", type=Path, help="a saved calibrate_adaptation.py --band table")
    ap.add_argument("--offsets", default="0,0",
                    help='taught offsets DX,DY in mm, space-separated (default "0,0")')
    ap.add_argument("--radius-mm", type=float, default=5.0)
    ap.add_argument("--n", type=int, default=20000, help="draws per offset")
    ap.add_argument("--search", action="store_true",
                    help="rank the robust S1 offsets on a 0.5 mm grid by their F1 share")
    a = ap.parse_args(argv)
    try:
        cells = load_map(a.map)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{a.map}: {len(cells)} cells; r ~ U(0, {a.radius_mm:g} mm), {a.n} draws per offset")
    print()
    print("| taught offset dx,dy mm | own cell | estimated shares |")
    print("| --- | --- | --- |")
    if a.search:
        xs = [k[0] for k in cells]
        ys = [k[1] for k in cells]
        found = []
        for i in range(2 * min(xs), 2 * max(xs) + 1):
            for j in range(2 * min(ys), 2 * max(ys) + 1):
                off = (i / 2, j / 2)
                if covers(cells, off, a.radius_mm) and robust(cells, off):
                    s = shares(cells, off, a.radius_mm, n=max(1000, a.n // 5))
                    if 20.0 <= s.get("S1", 0.0) <= 45.0:
                        found.append((s.get("F1", 0.0), off, s))
        found.sort(key=lambda t: -t[0])
        for _, off, s in found[:10]:
            print(f"| {off[0]:g}, {off[1]:g} | S1 (robust) | {_fmt(s)} |")
        if not found:
            print("| (none) | | no robust S1 offset with S1 between 20 and 45 % whose draws "
                  "stay on the map |")
        return 0
    for text in a.offsets.split():
        try:
            off = tuple(float(v) for v in text.split(","))
            if len(off) != 2:
                raise ValueError
        except ValueError:
            print(f"error: --offsets: {text!r} is not DX,DY in mm", file=sys.stderr)
            return 2
        s = shares(cells, off, a.radius_mm, a.n)
        own = cells.get((_cell(off[0]), _cell(off[1])), "?")
        own += " (robust)" if robust(cells, off) else ""
        own += "" if covers(cells, off, a.radius_mm) else " (draws off the map: edge cells used)"
        print(f"| {off[0]:g}, {off[1]:g} | {own} | {_fmt(s)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
