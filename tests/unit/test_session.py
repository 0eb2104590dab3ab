"""Session format: writer/reader round trip, malformed CSV and TOML, sessions, trials, labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teachtool.errors import FileFormatError, UserError
from teachtool.files import read_toml, write_toml_atomic
from teachtool.session import (DEMO_COLUMNS, SCHEMA_VERSION, Recording, SampleWriter, Session,
                               list_sessions, read_samples_csv)
from teachtool.types import CHANNEL_MAP, Sample

HEADER = ",".join(DEMO_COLUMNS)


def _sample(k, skin=True):
    pose = np.array([-0.4 + 0.001 * k, -0.35, 0.28, 1.28, 1.02, -2.65])
    sk = (6500 + np.arange(32) + k).astype(float) if skin else None
    return Sample(k, round(0.1 * k, 6), pose, sk)


def _write(path, n=5, **kw):
    with SampleWriter(path, **kw) as w:
        for k in range(n):
            w.append(_sample(k))
    return path


def _row(k, skin=True):
    s = _sample(k, skin)
    f = [str(k), repr(s.t_s), *(repr(float(v)) for v in s.pose)]
    f += [str(int(v)) for v in s.skin] if skin else [""] * 32
    return ",".join(f)


def _csv(tmp_path, lines, end="\n", name="demo.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + end)
    return p


def test_demo_columns():
    assert DEMO_COLUMNS[:8] == ["n", "t", "x", "y", "z", "rx", "ry", "rz"]
    assert DEMO_COLUMNS[8:] == [f"s{i}" for i in range(32)] and len(DEMO_COLUMNS) == 40


def test_writer_reader_round_trip_exact(tmp_path):
    p = tmp_path / "d.csv"
    with SampleWriter(p) as w:
        for k in range(20):
            w.append(_sample(k, skin=(k != 3)))
        assert w.rows == 20
    r = read_samples_csv(p)
    assert len(r) == 20 and r.pose.shape == (20, 6) and r.skin.shape == (20, 32)
    for k, s in enumerate(r.samples()):
        ref = _sample(k)
        assert s.n == k and s.t_s == ref.t_s
        np.testing.assert_array_equal(s.pose, ref.pose)  # bit-exact floats
        if k == 3:
            assert np.isnan(s.skin).all()
        else:
            np.testing.assert_array_equal(s.skin, ref.skin)
    assert any("1 row(s) without a skin reading (lines 5)" in w for w in r.warnings)
    assert p.read_text().splitlines()[0] == HEADER


def test_writer_refuses_to_overwrite(tmp_path):
    p = _write(tmp_path / "d.csv")
    before = p.read_bytes()
    with pytest.raises(UserError, match="refusing to overwrite"):
        SampleWriter(p)
    assert p.read_bytes() == before


def test_writer_extra_columns_and_rejects_bad_input(tmp_path):
    p = tmp_path / "t.csv"
    with SampleWriter(p, extra_columns=["p_fail", "shift_x_m"]) as w:
        w.append(_sample(0), {"p_fail": 0.25})
        w.append(_sample(1), {"p_fail": math.nan, "shift_x_m": 0.001})
        with pytest.raises(ValueError, match="unknown extra"):
            w.append(_sample(2), {"nope": 1.0})
        with pytest.raises(ValueError, match="does not follow"):
            w.append(_sample(1))
        with pytest.raises(ValueError, match="t=0.1 s does not follow"):
            w.append(Sample(5, 0.1, _sample(5).pose, None))
        with pytest.raises(ValueError, match="ADC range"):
            w.append(Sample(5, 0.5, _sample(5).pose, np.full(32, 70000.0)))
        with pytest.raises(ValueError, match="out of range"):
            w.append(Sample(5, 0.5, np.full(6, 100.0), None))
    r = read_samples_csv(p, extra_columns=["p_fail", "shift_x_m"])
    np.testing.assert_array_equal(r.extra["p_fail"], [0.25, np.nan])
    assert math.isnan(r.extra["shift_x_m"][0]) and r.extra["shift_x_m"][1] == 0.001
    with pytest.raises(FileFormatError, match="extra columns"):
        read_samples_csv(p, extra_columns=[])
    with pytest.raises(ValueError):
        SampleWriter(tmp_path / "x.csv", extra_columns=["s3"])


def test_rows_readable_while_writer_open(tmp_path):
    # flushed on every append: a reader (or a crash) sees every row written so far
    p = tmp_path / "d.csv"
    w = SampleWriter(p)
    for k in range(3):
        w.append(_sample(k))
    assert len(read_samples_csv(p)) == 3
    w.close()


def test_empty_recording(tmp_path):
    p = _write(tmp_path / "d.csv", n=0)
    r = read_samples_csv(p)
    assert len(r) == 0 and r.skin.shape == (0, 32) and list(r.samples()) == []


def test_torn_last_line_is_dropped_with_warning(tmp_path):
    p = _write(tmp_path / "d.csv", n=4)
    with open(p, "a") as f:
        f.write(_row(4)[:57])  # half a row, no line end: the process died mid-write
    r = read_samples_csv(p)
    assert len(r) == 4
    assert any("torn" in w and ":6:" in w for w in r.warnings)


@pytest.mark.parametrize("lines,match,line,column", [
    (["n,t,x,y,z,rx,ry,rz"] + [], "header", 1, None),
    ([HEADER.replace("rx", "rX")], "header field 6 is 'rX'", 1, None),
    ([HEADER, _row(0), _row(1)[:-5]], "39 fields, expected 40", 3, None),
    ([HEADER, _row(0), _row(1) + ",7"], "41 fields", 3, None),
    ([HEADER, _row(0), _row(1).replace("-0.35", "abc", 1)], "not a number: 'abc'", 3, "y"),
    ([HEADER, _row(0).replace("6500", "70000", 1)], "ADC range", 2, "s0"),
    ([HEADER, _row(0).replace("6500", "-3", 1)], "ADC range", 2, "s0"),
    ([HEADER, _row(0), _row(0)], "n=0 does not increase", 3, "n"),
    ([HEADER, _row(0), "1" + _row(1)[1:].replace("0.1,", "0.0,", 1)], "does not increase", 3,
     "t"),
    ([HEADER, _row(0), "x" + _row(1)[1:]], "not an integer", 3, "n"),
    ([HEADER, _row(0), _row(1).replace(",6511,", ",,", 1)], "empty value in a skin", 3, "s10"),
    ([HEADER, _row(0), "", _row(1)], "empty line", 3, None),
    ([HEADER, _row(0).replace("-0.35", "nan", 1)], "finite", 2, "y"),
    ([HEADER, _row(0).replace("-0.35", "1e9", 1)], "out of range", 2, "y"),
])
def test_malformed_csv_names_file_line_column(tmp_path, lines, match, line, column):
    p = _csv(tmp_path, lines)
    with pytest.raises(FileFormatError, match=match) as ei:
        read_samples_csv(p)
    e = ei.value
    assert e.line == line and e.column == column and e.path == str(p)
    msg = str(e)
    assert "\n" not in msg and msg.startswith(f"{p}:{line}:")


def test_missing_and_empty_and_binary_csv(tmp_path):
    with pytest.raises(FileFormatError, match="not found"):
        read_samples_csv(tmp_path / "nope.csv")
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(FileFormatError, match="empty file"):
        read_samples_csv(tmp_path / "e.csv")
    (tmp_path / "b.csv").write_bytes(HEADER.encode() + b"\n\xff\xfe\n")
    with pytest.raises(FileFormatError, match="UTF-8") as ei:
        read_samples_csv(tmp_path / "b.csv")
    assert ei.value.line == 2


def test_crlf_csv_is_accepted(tmp_path):
    p = tmp_path / "d.csv"
    p.write_bytes(("\r\n".join([HEADER, _row(0), _row(1)]) + "\r\n").encode())
    assert len(read_samples_csv(p)) == 2


# ------------------------------------------------------------------------------------ TOML


def test_toml_atomic_write_and_read(tmp_path):
    p = tmp_path / "a.toml"
    write_toml_atomic(p, {"a": 1, "b": None, "c": {"d": np.float64(2.5)}, "e": (1, 2)})
    assert read_toml(p) == {"a": 1, "c": {"d": 2.5}, "e": [1, 2]}
    write_toml_atomic(p, {"a": 2})
    assert read_toml(p) == {"a": 2}
    assert [x.name for x in tmp_path.iterdir()] == ["a.toml"]  # no temp files left


def test_toml_syntax_error_names_line(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('a = 1\nb = "x"\nc = [1, 2\nd = 3\n')
    with pytest.raises(FileFormatError, match="TOML syntax error") as ei:
        read_toml(p)
    assert ei.value.line in (3, 4) and str(ei.value).startswith(f"{p}:{ei.value.line}:")
    assert "\n" not in str(ei.value)


def _make(tmp_path, name="s1", **meta):
    return Session.create(tmp_path, name, {"rig": "twin", "object": "sphere:60:34", **meta})


def _edit_meta(s, text_fn):
    p = s.path / "session.toml"
    p.write_text(text_fn(p.read_text()))
    return p


def test_session_create_open(tmp_path):
    s = _make(tmp_path, seed=7, notes="hello")
    o = Session.open(s.path)
    assert o.name == "s1" and o.meta["seed"] == 7 and o.meta["schema_version"] == SCHEMA_VERSION
    assert o.meta["channels"] == list(CHANNEL_MAP) and o.meta["rate_hz"] == 10.0
    assert "T" in o.meta["created"]


@pytest.mark.parametrize("bad", ["", "a b", "../x", "-x", "x" * 65, "a/b"])
def test_session_bad_names(tmp_path, bad):
    with pytest.raises(UserError, match="bad session name"):
        Session.create(tmp_path, bad, {})


def test_session_create_refuses_existing(tmp_path):
    s = _make(tmp_path)
    _write(s.demo_path, n=3)
    before = s.demo_path.read_bytes()
    with pytest.raises(UserError, match="already exists"):
        _make(tmp_path)
    assert s.demo_path.read_bytes() == before
    (tmp_path / "empty").mkdir()
    Session.create(tmp_path, "empty", {})  # an empty folder is fine


@pytest.mark.parametrize("edit,match,column", [
    (lambda t: t.replace("schema_version = 2", "schema_version = 3"), "newer", "schema_version"),
    (lambda t: t.replace("schema_version = 2\n", ""), "missing required field 'schema_version'",
     "schema_version"),
    (lambda t: t.replace("rate_hz = 10.0", 'rate_hz = "fast"'), "'rate_hz' must be",
     "rate_hz"),
    (lambda t: t.replace("seed = 0", "seed = 1.5"), "'seed' must be an integer", "seed"),
    (lambda t: t.replace('"palm.under_thumb",\n', ""), "'channels' must be a list of 32",
     "channels"),
    (lambda t: t + "\n[phase_boundaries]\nreach = -1\n", "phase_boundaries", "phase_boundaries"),
])
def test_session_toml_validation(tmp_path, edit, match, column):
    s = _make(tmp_path)
    p = _edit_meta(s, edit)
    with pytest.raises(FileFormatError, match=match) as ei:
        Session.open(s.path)
    assert ei.value.column == column and ei.value.path == str(p)
    assert "\n" not in str(ei.value)


def test_session_toml_wrong_type_names_its_line(tmp_path):
    s = _make(tmp_path)
    p = _edit_meta(s, lambda t: t.replace("seed = 0", "seed = 'x'"))
    lines = p.read_text().splitlines()
    want = next(i for i, l in enumerate(lines, 1) if l.startswith("seed"))
    with pytest.raises(FileFormatError) as ei:
        Session.open(s.path)
    assert ei.value.line == want


def test_open_non_session(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(FileFormatError, match="no session.toml"):
        Session.open(tmp_path / "x")
    with pytest.raises(UserError, match="no such session"):
        Session.open(tmp_path / "y")


def test_demo_and_template(tmp_path):
    s = _make(tmp_path)
    with pytest.raises(UserError, match="no demonstration"):
        s.load_demo()
    with s.demo_writer() as w:
        w.append(_sample(0))
    assert len(s.load_demo()) == 1
    assert s.load_template() is None
    s.save_template({"keypoints": [0, 5, 9], "classes": ["reach"]})
    assert s.template_path == s.path / "template.toml"
    assert Session.open(s.path).load_template()["keypoints"] == [0, 5, 9]


# ----------------------------------------------------------------------------------- trials


def _trial_meta(seed=1):
    return {"seed": seed, "perturbation": {"r_m": 0.003, "theta_rad": 1.0, "dx_m": 0.0016,
                                           "dy_m": 0.0025}, "object": "sphere:60:34",
            "mode": "baseline"}


def test_trials_write_finish_abort_and_indices(tmp_path):
    s = _make(tmp_path)
    with s.new_trial(_trial_meta(1), extra_columns=["p_fail"]) as tw:
        assert tw.index == 0
        assert s.load_trial_meta(0)["status"] == "running"
        for k in range(4):
            tw.append(_sample(k), {"p_fail": 0.1 * k})
        tw.finish({"label": "s1", "label_source": "auto", "judge_reason": "held"})
    tw2 = s.new_trial(_trial_meta(2))
    tw2.append(_sample(0))
    tw2.abort("operator stopped")
    with pytest.raises(RuntimeError):
        with s.new_trial(_trial_meta(3)) as tw3:
            raise RuntimeError("rig fault")
    assert s.trial_indices() == [0, 1, 2]
    t0 = s.load_trial(0)
    assert t0.meta["status"] == "done" and t0.label == "S1" and t0.meta["samples"] == 4
    assert t0.meta["perturbation"]["r_m"] == 0.003 and t0.meta["index"] == 0
    np.testing.assert_allclose(t0.recording.extra["p_fail"], [0, 0.1, 0.2, 0.3])
    t1 = s.load_trial(1)
    assert t1.status == "aborted" and t1.meta["abort_reason"] == "operator stopped"
    assert "rig fault" in s.load_trial(2).meta["abort_reason"]
    assert tw3.index == 2


def test_trials_skips_broken_with_warning(tmp_path):
    s = _make(tmp_path)
    for seed in range(3):
        with s.new_trial(_trial_meta(seed)) as tw:
            tw.append(_sample(0))
            tw.finish({})
    (s.path / "trials" / "1" / "trial.toml").write_text("status = [\n")
    with open(s.path / "trials" / "2" / "samples.csv", "a") as f:
        f.write("1,0.2,broken")  # torn: tolerated
    trials = s.trials()
    assert [t.index for t in trials] == [0, 2]
    assert any("trial 1 skipped" in w and "trial.toml:" in w for w in s.warnings)
    assert any("torn" in w for w in s.warnings)


def test_trial_meta_validation(tmp_path):
    s = _make(tmp_path)
    with s.new_trial(_trial_meta()) as tw:
        tw.finish({})
    p = s.path / "trials" / "0" / "trial.toml"
    p.write_text(p.read_text().replace('status = "done"', 'status = "weird"'))
    with pytest.raises(FileFormatError, match="'status'"):
        s.load_trial(0)
    with pytest.raises(UserError, match="no trial 5"):
        s.load_trial(5)


def test_set_trial_label_keeps_history_and_validates(tmp_path):
    s = _make(tmp_path)
    with s.new_trial(_trial_meta()) as tw:
        tw.finish({"label": "F1", "label_source": "auto"})
    s.set_trial_label(0, "s1")
    s.set_trial_label(0, "F2", source="operator")
    m = s.load_trial(0).meta
    assert m["label"] == "F2" and m["label_source"] == "operator"
    assert [h["label"] for h in m["label_history"]] == ["F1", "S1"]
    assert m["label_history"][0]["label_source"] == "auto"
    for bad in ("X1", "S", "success", "F1a", "F9", "S2", "F0"):
        with pytest.raises(UserError, match="unknown outcome code .*: use one of "
                                            "S1, F1, F2, F3, F4, X "):
            s.set_trial_label(0, bad)
    with pytest.raises(UserError):
        s.set_trial_label(0, "S1", source="robot")
    assert s.load_trial(0).meta["label"] == "F2"


def test_lab_defined_outcome_codes_come_from_the_session(tmp_path):
    """A lab's own codes are the session's [outcomes] table; ones that do not read S/F + number
    (or shadow a built-in) are not added."""
    from teachtool.session import check_outcome_code, outcome_codes

    s = _make(tmp_path)
    s.meta["outcomes"] = {"f5": "slipped out sideways", "Q1": "not a code", "F1": "renamed"}
    s.save_meta()
    s = Session.open(s.path)
    codes = outcome_codes(s.meta)
    assert list(codes) == ["S1", "F1", "F2", "F3", "F4", "X", "F5"]
    assert codes["F1"].startswith("rolling") and codes["F5"] == "slipped out sideways"
    assert check_outcome_code(" f5 ", s.meta) == "F5"
    with pytest.raises(UserError, match="use one of S1, F1, F2, F3, F4, X, F5 "):
        check_outcome_code("F6", s.meta)
    with s.new_trial(_trial_meta()) as tw:
        tw.finish({"label": "F1", "label_source": "auto"})
    s.set_trial_label(0, "F5")
    assert s.load_trial(0).meta["label"] == "F5"


def test_list_sessions_robust(tmp_path):
    a = _make(tmp_path, "a")
    with a.new_trial(_trial_meta()) as tw:
        tw.finish({"label": "S1", "label_source": "auto"})
    with a.new_trial(_trial_meta()) as tw:
        tw.finish({})
    b = _make(tmp_path, "b")
    (b.path / "session.toml").write_text("name = \n")
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "demo.csv").write_text(HEADER + "\n")
    (tmp_path / "not_a_session").mkdir()
    rows = {r["name"]: r for r in list_sessions(tmp_path)}
    assert set(rows) == {"a", "b", "c"}
    assert rows["a"]["trials"] == 2 and rows["a"]["labelled"] == 1 and "error" not in rows["a"]
    assert set(rows["a"]) >= {"name", "created", "rig", "object", "duration_s", "samples",
                              "trials", "labelled", "path"}
    assert "session.toml:1" in rows["b"]["error"]
    assert "missing" in rows["c"]["error"]
    assert list_sessions(tmp_path / "absent") == []


def test_recording_from_samples():
    r = Recording.from_samples([_sample(0), _sample(1, skin=False)])
    assert len(r) == 2 and r.missing_skin.tolist() == [False, True]


def test_fsync_at_most_once_per_second(tmp_path, monkeypatch):
    import teachtool.session.writer as sm

    clock = {"t": 0.0}

    def mono():
        clock["t"] += 0.1  # each append is 0.1 s later
        return clock["t"]

    calls = []
    real = sm.os.fsync
    monkeypatch.setattr(sm.time, "monotonic", mono)
    monkeypatch.setattr(sm.os, "fsync", lambda fd: (calls.append(fd), real(fd)))
    w = SampleWriter(tmp_path / "d.csv")
    n0 = len(calls)
    for k in range(100):  # 10 s of rows
        w.append(_sample(k))
    assert 8 <= len(calls) - n0 <= 11
    w.close()


def test_atomic_write_failure_keeps_old_version(tmp_path, monkeypatch):
    import teachtool.files as sm

    p = tmp_path / "a.toml"
    write_toml_atomic(p, {"v": 1})

    def boom(a, b):
        raise OSError("disk full")

    monkeypatch.setattr(sm.os, "replace", boom)
    with pytest.raises(OSError):
        write_toml_atomic(p, {"v": 2})
    assert read_toml(p) == {"v": 1}
    assert [x.name for x in tmp_path.iterdir()] == ["a.toml"]


def test_fast_and_line_by_line_readers_agree(tmp_path, monkeypatch):
    import teachtool.session.reader as sm

    p = tmp_path / "t.csv"
    with SampleWriter(p, extra_columns=["a", "b"]) as w:
        for k in range(50):
            w.append(_sample(k, skin=k % 7 != 3), {"a": 0.5 * k} if k % 3 else {"b": -1.0})
    fast = read_samples_csv(p)
    monkeypatch.setattr(sm, "_fast_parse", lambda *a: None)
    slow = read_samples_csv(p)
    for name in ("n", "t_s", "pose", "skin"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    for c in ("a", "b"):
        np.testing.assert_array_equal(fast.extra[c], slow.extra[c])
    assert fast.warnings == slow.warnings and fast.n.dtype == slow.n.dtype


def test_schema_1_labels_are_read_and_written_with_their_old_meaning(tmp_path):
    """Before schema 2 the twin's F3 meant "missed" and F4 "pushed out": such a session reads as
    F4 / F3 today, and a label written into it is stored in its own (old) meaning."""
    s = _make(tmp_path)
    with s.new_trial({"seed": 1}) as w:
        w.finish({"label": "F4", "label_source": "auto"})  # today's F4: a miss
    s.meta["schema_version"] = 1
    s.save_meta()
    old = Session.open(s.path)
    assert old.schema_version == 1
    raw = (s.trial_path(0) / "trial.toml").read_text()
    assert 'label = "F4"' in raw
    assert old.load_trial_meta(0)["label"] == "F3"  # the old file's F4 is today's F3
    old.set_trial_label(0, "F4", source="operator")  # today's F4 (a miss) ...
    raw = (s.trial_path(0) / "trial.toml").read_text()
    assert 'label = "F3"' in raw  # ... is the old schema's F3 (missed)
    assert old.load_trial_meta(0)["label"] == "F4"
    assert old.load_trial_meta(0)["label_history"][0]["label"] == "F3"
    with old.new_trial({"seed": 2}) as w:
        w.finish({"label": "F3", "label_source": "auto"})
    assert 'label = "F4"' in (s.trial_path(1) / "trial.toml").read_text()
    assert old.load_trial_meta(1)["label"] == "F3"
