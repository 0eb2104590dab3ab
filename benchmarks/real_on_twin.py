"""The two shared real recordings replayed on the twin, end to end through the CLI.

    python benchmarks/real_on_twin.py [--data DIR] [--n 5] [--out DIR]

For each recording: ``import-legacy`` -> ``register-twin`` (the assumed frame registration; the
default contact sample, and for test_1629809747 also ``--at 39``, the bottom of its press) ->
``keypoints MODE --until B`` for every mode (``--k 7``, ``--auto``, ``--set`` with the committed
hand picks of ``benchmarks/keypoint_picks/``) -> ``trials --n N --seed 0``. Also the refusal that
made B move for test_1650898122: B = 126 (the end of its first lift) leaves the recorded second
lift's 1.58 rad/s wrist turn (into sample 141) in the as-recorded part, over the 1.5 rad/s limit.
Prints the commands, exit codes and outcome counts as Markdown for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from machine import machine  # noqa: E402

#: stem -> (B for --until, the extra --at runs)
RECORDINGS = {
    # B = 142: just after the second lift's fast turn (sample 141), so the part replayed as
    # recorded (143..247) passes the twin's limits; 126 is refused (shown below).
    "test_1650898122": (142, ()),
    # B = 52: the top of its lift (hand pick), the stop and the rest after it replay as recorded.
    "test_1629809747": (52, (39,)),
}


def tt(root: Path, *argv: str) -> tuple[int, str, str]:
    env = dict(os.environ, PYTHONPATH=str(HERE.parent))
    p = subprocess.run([sys.executable, "-m", "teachtool", "--sessions-dir", str(root), *argv],
                       capture_output=True, text=True, env=env)
    return p.returncode, p.stdout, p.stderr


def picks(stem: str, b: int) -> str:
    with open(HERE / "keypoint_picks" / f"{stem}.toml", "rb") as f:
        idx = [p["index"] for p in tomllib.load(f)["pick"] if 0 < p["index"] < b]
    return ",".join(str(i) for i in [0, *idx, b])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(HERE.parent.parent / "shared" / "data"
                                          / "sensing_hand"))
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--out", default=None, help="sessions folder (default: a temporary one)")
    a = ap.parse_args()
    root = Path(a.out or tempfile.mkdtemp(prefix="real_on_twin_"))
    print(f"{datetime.date.today().isoformat()}, {machine()}; sessions in {root}\n")
    print("| recording | registered at | keypoints | trials | outcomes |")
    print("| --- | --- | --- | --- | --- |")
    data = Path(a.data)
    for stem, (b, extra_at) in RECORDINGS.items():
        for at in (None, *extra_at):
            name = stem if at is None else f"{stem}_at{at}"
            rc, out, err = tt(root, "import-legacy", str(data / f"{stem}_data.csv"), "--traj",
                              str(data / f"{stem}_traj.json"), "--session", name)
            assert rc == 0, err
            rc, out, err = tt(root, "register-twin", name, "--json",
                              *(() if at is None else ("--at", str(at))))
            assert rc == 0, err
            reg = json.loads(out)
            where = (f"{reg['at_sample']} ({'--at' if at is not None else 'peak skin'}; yaw "
                     f"{reg['yaw_deg']:.1f}°, tool {reg['tool_rotation_deg']:.1f}°)")
            modes = [("--k", "7"), ("--auto",), ("--set", picks(stem, b))]
            if at is not None:
                modes = modes[:1]
            for mode in modes:
                rc, out, err = tt(root, "keypoints", name, *mode, "--until", str(b), "--json")
                assert rc == 0, err
                n_kp = len(json.loads(out)["keypoints"])
                rc, out, err = tt(root, "trials", name, "--n", str(a.n), "--seed", "0",
                                  "--json")
                if rc == 0:
                    res = json.loads(out)
                    outcome = ", ".join(f"{k} {v}" for k, v in sorted(res["counts"].items()))
                    trials = f"{res['trials']} run"
                else:
                    outcome = err.strip().splitlines()[-1]
                    trials = f"exit {rc}"
                print(f"| {name} | {where} | `{' '.join(mode)} --until {b}` ({n_kp}) | "
                      f"{trials} | {outcome} |")
    # The first lift's end as B: refused before any motion (the recorded tail is too fast).
    stem = "test_1650898122"
    rc, out, err = tt(root, "keypoints", stem, "--k", "7", "--until", "126")
    assert rc == 0, err
    rc, out, err = tt(root, "trials", stem, "--n", str(a.n), "--seed", "0")
    print(f"| {stem} | as above | `--k 7 --until 126` | exit {rc} | "
          f"{err.strip().splitlines()[-1]} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
