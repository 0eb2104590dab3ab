"""Whether a stored trial's data is what its trial.toml says: one rule for training, evaluation
and the report, so a trial left out of one is left out of all, with the same reason.

Core module: plain Python (no numpy, torch, Textual or MuJoCo).
"""

from __future__ import annotations


def trial_problem(meta: dict, n_rows: int | None) -> str | None:
    """Why a trial's samples cannot be used as a finished trial, or None when they can.

    ``meta``: its trial.toml; ``n_rows``: the rows read back from its samples.csv. A trial is
    unusable when its status is not "done" (running, aborted), or when it is marked done but
    has fewer rows than trial.toml's ``samples`` count or than its plan (``planned_samples``):
    e.g. a samples.csv cut short after the trial finished. Its label would then describe a
    whole grasp while the samples stop part-way (a truncated failure looks like a success to
    the predictor)."""
    st = meta.get("status", "done")
    if st != "done":
        why = meta.get("abort_reason")
        return f"status {st!r}" + (f" ({why})" if why else "")
    if n_rows is None:
        return None
    for key, what in (("samples", "trial.toml's samples"), ("planned_samples", "its plan")):
        n = meta.get(key)
        if isinstance(n, int) and not isinstance(n, bool) and n_rows < n:
            return f"marked done but cut short: {n_rows} of {n} rows ({what})"
    return None
