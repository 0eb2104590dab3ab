"""Score the keypoint proposer against the committed hand picks of the shared real recordings.

    python benchmarks/bench_keypoint_picks.py [--data DIR] [--picks DIR] [--json]

For each ``benchmarks/keypoint_picks/<stem>.toml`` (picked by hand from the plots of
``benchmarks/plot_recording.py`` before the proposer was tuned) the recording
``DIR/<stem>_data.csv`` (default ``../shared/data/sensing_hand``) is read with the legacy importer
and proposed in each mode over the picks' range (``until``): ``--k K`` (K from the picks file),
``--auto`` (2 mm / 2°), and ``--k K`` over the whole demonstration for comparison where
``until`` is not the last sample. Each is scored with ``compare_keypoints`` (interior only,
one-to-one, within 3 samples): the same function as ``teachtool keypoints --compare``. Prints a
Markdown table for BENCHMARKS.md (date and machine included). Target: >= 5 of 6 on each.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from machine import machine  # noqa: E402
from teachtool.keypoints import compare_keypoints, propose_keypoints  # noqa: E402
from teachtool.legacy import read_legacy_csv  # noqa: E402


def score_file(picks_path: Path, data_dir: Path) -> list[dict]:
    spec = tomllib.loads(picks_path.read_text())
    rec = read_legacy_csv(data_dir / spec["recording"]).recording
    n = len(rec.t_s)
    until = int(spec.get("until", n - 1))
    k = int(spec["k"])
    picks = [int(p["index"]) for p in spec["pick"]]
    runs = [(f"--k {k}" + (f" --until {until}" if until < n - 1 else ""), k, until),
            ("--auto" + (f" --until {until}" if until < n - 1 else ""), None, until)]
    if until < n - 1:
        runs.append((f"--k {k} (whole demo)", k, n - 1))
    rows = []
    for label, kk, b in runs:
        prop = propose_keypoints(rec.t_s, rec.pose, rec.skin, k=kk,
                                 until=None if b == n - 1 else b)
        c = compare_keypoints(prop.indices, picks, last=until)
        rows.append({"recording": picks_path.stem, "mode": label, "indices": prop.indices,
                     "picks": picks, **c})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(HERE.parent.parent / "shared" / "data" / "sensing_hand"))
    ap.add_argument("--picks", default=str(HERE / "keypoint_picks"))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    data = Path(a.data)
    files = sorted(Path(a.picks).glob("*.toml"))
    if not files:
        print(f"bench_keypoint_picks: no picks files in {a.picks}", file=sys.stderr)
        return 1
    missing = [f for f in files if not (data / tomllib.loads(f.read_text())["recording"]).exists()]
    if missing:
        print(f"bench_keypoint_picks: recordings not found in {data} (the shared data folder); "
              f"nothing scored", file=sys.stderr)
        return 1
    rows = [r for f in files for r in score_file(f, data)]
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{datetime.date.today().isoformat()}, {machine()}\n")
    print("| recording | mode | matched (interior, ±3) | missed picks | unmatched keypoints "
          "| keypoints |")
    print("| --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['recording']} | `{r['mode']}` | {r['matched']} of {r['of']} | "
              f"{','.join(map(str, r['missed'])) or '-'} | "
              f"{','.join(map(str, r['extra'])) or '-'} | "
              f"{','.join(map(str, r['indices']))} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
