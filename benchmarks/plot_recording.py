"""Plot a legacy recording (``<stem>_data.csv``) so keypoints can be picked by hand from it.

    python benchmarks/plot_recording.py DATA_CSV [--out FIG.png] [--text]

What is drawn is deliberately plain and independent of the keypoint proposer (so that hand picks
made from it are not the proposer's output in disguise): wrist height z (mm), wrist speed (mm/s,
central differences), angular speed (deg/s), and the skin's deviation from rest: per channel, the
raw counts minus the median of the first ten valid rows, summed over the 32 channels (counts) and
the largest single channel (counts). With matplotlib installed a figure is written; without it
(or with ``--text``) a per-sample table with bar charts goes to stdout, one row per sample, which
is what the committed picks were made from.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from teachtool.errors import UserError  # noqa: E402
from teachtool.keypoints.rotations import angle_between, quaternions  # noqa: E402
from teachtool.legacy import read_legacy_csv  # noqa: E402


def signals(path) -> dict[str, np.ndarray]:
    """The per-sample signals that are plotted (see the module docstring for units)."""
    rec = read_legacy_csv(path).recording
    t, p, s = rec.t_s, rec.pose, rec.skin
    n = len(t)
    vel = np.gradient(p[:, :3], t, axis=0)
    q = quaternions(p[:, 3:])
    ang = np.zeros(n)
    ang[1:-1] = angle_between(q[2:], q[:-2]) / (t[2:] - t[:-2])
    valid = np.all(np.isfinite(s), axis=1)
    rest = np.median(s[valid][:10], axis=0)
    dev = np.where(valid[:, None], s - rest[None, :], 0.0)
    return {
        "t_s": t, "z_mm": p[:, 2] * 1000.0, "speed_mm_s": np.linalg.norm(vel, axis=1) * 1000.0,
        "ang_deg_s": np.degrees(ang), "skin_sum": np.abs(dev).sum(axis=1),
        "skin_max": np.abs(dev).max(axis=1), "valid": valid,
    }


def _bar(v: float, top: float, width: int = 30) -> str:
    k = 0 if top <= 0 else int(round(width * min(v, top) / top))
    return "#" * k + "." * (width - k)


def text_plot(sig: dict[str, np.ndarray], out=sys.stdout) -> None:
    top_v = float(np.percentile(sig["speed_mm_s"], 99)) or 1.0
    top_s = float(sig["skin_sum"].max()) or 1.0
    out.write(f"{'i':>4} {'t_s':>6} {'z_mm':>7} {'v_mm/s':>7} {'w_deg/s':>7} {'skin_sum':>8} "
              f"{'skin_max':>8}  speed (0..{top_v:.0f} mm/s){'':9}skin sum (0..{top_s:.0f})\n")
    for i in range(len(sig["t_s"])):
        sk = "" if sig["valid"][i] else " (no skin)"
        out.write(f"{i:>4} {sig['t_s'][i]:6.2f} {sig['z_mm'][i]:7.1f} {sig['speed_mm_s'][i]:7.1f} "
                  f"{sig['ang_deg_s'][i]:7.1f} {sig['skin_sum'][i]:8.0f} "
                  f"{sig['skin_max'][i]:8.0f}  "
                  f"{_bar(sig['speed_mm_s'][i], top_v)} {_bar(sig['skin_sum'][i], top_s)}{sk}\n")


def figure(sig: dict[str, np.ndarray], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    i = np.arange(len(sig["t_s"]))
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(12, 9))
    ax[0].plot(i, sig["z_mm"]); ax[0].set_ylabel("z (mm)")
    ax[1].plot(i, sig["speed_mm_s"]); ax[1].set_ylabel("speed (mm/s)")
    ax[2].plot(i, sig["ang_deg_s"]); ax[2].set_ylabel("ang. speed (deg/s)")
    ax[3].plot(i, sig["skin_sum"], label="sum |dev|"); ax[3].plot(i, sig["skin_max"], label="max")
    ax[3].set_ylabel("skin dev (counts)"); ax[3].set_xlabel("sample"); ax[3].legend()
    for a in ax:
        a.grid(True, alpha=0.3)
        a.set_xticks(np.arange(0, len(i), 10), minor=False)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data_csv")
    ap.add_argument("--out", default=None, help="figure file (needs matplotlib)")
    ap.add_argument("--text", action="store_true", help="per-sample text table on stdout")
    a = ap.parse_args(argv)
    try:
        sig = signals(a.data_csv)
    except UserError as e:
        print(f"plot_recording: {e}", file=sys.stderr)
        return 1
    try:
        import matplotlib  # noqa: F401
        have_mpl = True
    except ImportError:
        have_mpl = False
    if a.out and have_mpl:
        figure(sig, Path(a.out), Path(a.data_csv).name)
        print(f"wrote {a.out}")
    elif a.out:
        print("plot_recording: matplotlib is not installed; writing the text table instead",
              file=sys.stderr)
    if a.text or not (a.out and have_mpl):
        text_plot(sig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
