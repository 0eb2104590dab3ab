"""benchmarks/bench_train_summary.py: times the Train screen's preview on the sessions given,
relabels only a temporary copy (the sessions given are not written to), refuses a folder that
is not a session."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_train_summary  # noqa: E402

from teachtool.session import Session  # noqa: E402


def _tree(p: Path) -> dict:
    return {str(f.relative_to(p)): f.read_bytes() for f in sorted(p.rglob("*")) if f.is_file()}


def test_times_the_preview_and_writes_nothing_given(tmp_path, capsys):
    paths = []
    for name, labels in (("a", ["S1", "F1", None]), ("b", ["F1", "F3"])):
        s = Session.create(tmp_path, name)
        for k, lab in enumerate(labels):
            s.new_trial({"seed": k}).finish({} if lab is None else {"label": lab})
        paths.append(s.path)
    before = {p: _tree(p) for p in paths}
    assert bench_train_summary.main([str(p) for p in paths] + ["--repeat", "2"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("4 labelled trials in 2 sessions: first read ")
    assert "(best of 2), after one relabel " in out
    assert {p: _tree(p) for p in paths} == before


def test_a_folder_that_is_not_a_session_is_refused(tmp_path, capsys):
    assert bench_train_summary.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a session folder" in err and str(tmp_path) in err
