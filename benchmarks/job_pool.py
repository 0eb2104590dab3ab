"""Run a benchmark's jobs in order, in worker processes or in this one (shared by the twin
scripts that replay many trials: outcome_sensitivity.py, skin_ideal_probe.py,
quiet_skin_sessions.py)."""

from __future__ import annotations

import multiprocessing as mp
import sys
from collections.abc import Callable, Iterable, Iterator


def run_jobs(fn: Callable, jobs: Iterable, *, workers: int, init: Callable, initargs: tuple,
             every: int = 100, what: str = "") -> Iterator:
    """``fn(job)`` for every job, results in order. ``workers`` > 1: a spawn pool whose
    processes each run ``init(*initargs)`` first; else ``init`` and the jobs run here (as a
    test that loads the script under another module name needs: spawned workers could not
    import it). A progress line on stderr every ``every`` results."""
    jobs = list(jobs)

    def progress(i: int) -> None:
        if every and (i + 1) % every == 0:
            print(f"  {what}{i + 1}/{len(jobs)}", file=sys.stderr)

    if workers > 1:
        with mp.get_context("spawn").Pool(workers, initializer=init, initargs=initargs) as pool:
            for i, r in enumerate(pool.imap(fn, jobs, chunksize=4)):
                progress(i)
                yield r
        return
    init(*initargs)
    for i, job in enumerate(jobs):
        r = fn(job)
        progress(i)
        yield r
