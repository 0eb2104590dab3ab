"""Sessions of twin trials whose skin has no noise: can the predictor reach what
``skin_ideal_probe.py`` says a noise-free skin holds by 8 s, once the noise is gone?

For each ``SEED:N`` it makes a fresh copy of SESSION (its session.toml, template.toml and
demo.csv, no trials) named ``PREFIX<SEED>`` in --sessions-dir, records a batch there
(``teachtool.batches``, with the plan's fingerprint, as ``teachtool trials`` does) and runs
trials 0..N-1 of that batch seed (the draws of ``teachtool trials --n N --seed SEED``) through
the product's trial loop (``experiment.TrialRunner``, fast mode, the 1 s approach), every trial
written by ``experiment.write_trial`` as the trials command writes it. The one difference:
the twin's skin model is ``SkinModel`` with every random part off (white noise, wander, drift,
supply noise, per-trial offsets; ``skin_ideal_probe.NOISE_PARTS``), its gains, saturation,
creep and hysteresis kept; ``--skin calibrated`` keeps the shipped model (a control: the trials
then equal the trials command's, trial by trial). Outcomes are the physics' and do not depend
on the skin.

Then train and evaluate with the product's own commands, e.g.:

  python benchmarks/quiet_skin_sessions.py sessions/sample --sessions-dir D \\
      --batches 100:650,101:650,952:200
  teachtool --sessions-dir D train quiet100 quiet101 --out D/quiet.pt --seed 0
  teachtool --sessions-dir D eval D/quiet.pt quiet952

What a model of the noise-free skin scores is not what the real skin allows (its noise is the
real one's, calibrated); it says whether the predictor, given the signal clean, finds it.
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from job_pool import run_jobs  # noqa: E402  (benchmarks/job_pool.py)
from skin_ideal_probe import NOISE_PARTS  # noqa: E402  (benchmarks/skin_ideal_probe.py)

COPIED = ("session.toml", "template.toml", "demo.csv")
_RUNNER = None


def quiet_params():
    """``SkinParams`` with every random part of the skin off."""
    from teachtool.rig.twin.skin_model import SkinParams

    return dataclasses.replace(SkinParams(), **{n: 0.0 for names in NOISE_PARTS.values()
                                               for n in names})


def _init(cfg, skin: str) -> None:
    global _RUNNER
    from teachtool.experiment import TrialRunner, rig_options
    from teachtool.rig.twin.rig import make_twin_rig
    from teachtool.rig.twin.skin_model import SkinModel

    params = quiet_params() if skin == "quiet" else None
    _RUNNER = TrialRunner(cfg, rig_factory=lambda: make_twin_rig(
        rig_options(cfg), skin_model=SkinModel(0, params=params)))


def _run(spec):
    return spec, _RUNNER.run_spec(spec)


def parse_batches(text: str) -> list[tuple[int, int]]:
    out = []
    for item in text.split(","):
        seed, _, n = item.strip().partition(":")
        try:
            out.append((int(seed), int(n)))
        except ValueError:
            raise ValueError(f"--batches: expected SEED:N[,SEED:N...] (got {item.strip()!r})")
        if out[-1][0] < 0 or not 1 <= out[-1][1] <= 10000:
            raise ValueError(f"--batches {item.strip()}: the seed must be ≥ 0 and N in 1-10000")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("session", help="the session whose template is replayed (sessions/sample)")
    ap.add_argument("--sessions-dir", required=True, help="where the new sessions go")
    ap.add_argument("--batches", required=True, help="SEED:N[,SEED:N...], one session each")
    ap.add_argument("--skin", choices=("quiet", "calibrated"), default="quiet",
                    help="the skin model: every random part off (default) or as it ships")
    ap.add_argument("--prefix", default=None,
                    help="name of each new session before its seed (default: the --skin)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    try:
        batches_ = parse_batches(a.batches)
    except ValueError as e:
        ap.error(str(e))

    from teachtool import batches
    from teachtool.errors import UserError
    from teachtool.experiment import BatchConfig, trial_specs, write_trial
    from teachtool.replay import plan_fingerprint, plan_inputs_from_session
    from teachtool.session import Session

    src = Path(a.session)
    root = Path(a.sessions_dir)
    prefix = a.prefix or a.skin
    try:
        plan_inputs = plan_inputs_from_session(Session.open(src), None, on_twin=True)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for seed, _ in batches_:
        if (root / f"{prefix}{seed}").exists():  # never add to, or overwrite, a session
            print(f"error: {root / f'{prefix}{seed}'} exists; choose another --prefix or "
                  "--sessions-dir", file=sys.stderr)
            return 2
    sha = plan_fingerprint(plan_inputs)
    for seed, n in batches_:
        dst = root / f"{prefix}{seed}"
        dst.mkdir(parents=True)
        for f in COPIED:
            shutil.copy(src / f, dst / f)
        session = Session.open(dst)
        options = {"n": n, "seed": seed, "perturb_mm": 5.0}
        t0 = time.perf_counter()
        labels: Counter = Counter()
        with batches.recorded(session, options, plan_sha1=sha) as bid:
            cfg = BatchConfig(plan_inputs=plan_inputs, object_spec=plan_inputs["target_object"],
                              batch=bid)
            specs = trial_specs(n, seed, 0.005, "open-loop")
            for spec, data in run_jobs(_run, specs, workers=a.workers, init=_init,
                                       initargs=(cfg, a.skin), what=f"{dst.name}: "):
                write_trial(session, spec, cfg, data)
                labels[data.meta.get("label")] += 1
        print(f"{dst}: {n} trials, {a.skin} skin, {time.perf_counter() - t0:.0f} s; "
              + ", ".join(f"{k} {v}" for k, v in sorted(labels.items(), key=str)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
