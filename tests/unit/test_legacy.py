"""Legacy (kg398/sensing_hand) import/export: synthetic files in tmp_path, and the real
recordings in ../shared/data/sensing_hand when present."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teachtool.errors import FileFormatError, UserError
from teachtool.legacy import (export_legacy, import_legacy, read_legacy_csv,
                              read_legacy_traj)
from teachtool.session import Session

from fakes import HDR, REAL_DATA
from fakes import legacy_row as _lrow

REAL = REAL_DATA
def _legacy(tmp_path, rows, name="x_data.csv", end="\r\n"):
    p = tmp_path / name
    p.write_bytes((end.join(rows) + end).encode())
    return p


def _traj(tmp_path, n, name="x_traj.json"):
    entries = [[[-0.46, -0.35, 0.28, 1.28, 1.02, -2.65], 0, 0]]
    entries += [[[-0.46, -0.35, 0.28 + k * 1e-3, 1.28, 1.02, -2.65], 0.1, k % 2] for k in range(n)]
    p = tmp_path / name
    p.write_text(json.dumps(entries))
    return p


def test_synthetic_short_rows_imported_and_reported(tmp_path):
    rows = [HDR] + [_lrow(k, skin=k >= 3) for k in range(10)]
    p = _legacy(tmp_path, rows)
    d = read_legacy_csv(p)
    assert len(d.recording) == 10 and d.short_lines == [2, 3, 4]
    assert np.isnan(d.recording.skin[:3]).all() and not np.isnan(d.recording.skin[3:]).any()
    assert any("3 row(s) without skin values (lines 2-4)" in w for w in d.recording.warnings)
    r = import_legacy(tmp_path / "sessions", "imp", p, _traj(tmp_path, 10))
    assert r.samples == 10 and r.short_lines == [2, 3, 4] and r.traj_entries == 11
    s = Session.open(tmp_path / "sessions" / "imp")
    assert s.meta["rig"] == "legacy" and s.meta["rate_hz"] == 10.0
    assert s.meta["missing_frames"] == 3 and s.meta["legacy_short_lines"] == [2, 3, 4]
    demo = s.load_demo()
    np.testing.assert_array_equal(demo.skin[3:], d.recording.skin[3:])
    np.testing.assert_array_equal(demo.t_s, d.recording.t_s)


def test_synthetic_round_trip_byte_identical(tmp_path):
    rows = [HDR] + [_lrow(k, skin=k != 0) for k in range(12)]
    p = _legacy(tmp_path, rows)
    tj = _traj(tmp_path, 12)
    r = import_legacy(tmp_path / "s", "rt", p, tj)
    d, j = export_legacy(r.session, tmp_path / "out", "x")
    assert d.read_bytes() == p.read_bytes()
    assert j.read_bytes() == tj.read_bytes()
    with pytest.raises(UserError, match="refusing to overwrite"):
        export_legacy(r.session, tmp_path / "out", "x")


def test_export_without_traj_synthesises_one(tmp_path):
    p = _legacy(tmp_path, [HDR] + [_lrow(k) for k in range(5)])
    r = import_legacy(tmp_path / "s", "nt", p)
    d, j = export_legacy(r.session, tmp_path / "out")
    assert d.name == "nt_data.csv" and j.name == "nt_traj.json"
    traj = read_legacy_traj(j)
    assert len(traj) == 6 and traj[0][1] == 0
    assert traj[1][1] == pytest.approx(0.1) and traj[2][1] == pytest.approx(0.1, abs=1e-5)
    back = read_legacy_csv(d)
    np.testing.assert_array_equal(back.recording.pose, r.session.load_demo().pose)
    lines = d.read_text().splitlines()
    assert lines[0] == HDR and lines[1].split(",")[14].endswith(".0")
    assert lines[1].split(",")[8:14] == ["0"] * 6


@pytest.mark.parametrize("rows,match,line,column", [
    (["n,t,x"], "legacy header", 1, None),
    ([HDR, _lrow(0), _lrow(1)[:-8]], "45 fields, expected 14", 3, None),
    ([HDR, _lrow(0), _lrow(1) + ",1.0"], "47 fields", 3, None),
    ([HDR, _lrow(0).replace("-0.358411", "oops")], "not a number: 'oops'", 2, "y"),
    ([HDR, _lrow(0).replace("6510.0", "x", 1)], "not a number", 2, "skin[10]"),
    ([HDR, _lrow(0).replace("6500.0", "99999.0", 1)], "ADC range", 2, "skin[0]"),
    ([HDR, _lrow(1), _lrow(0)], "does not increase", 3, "n"),
    ([HDR, _lrow(0), ""], "empty line", 3, None),
])
def test_malformed_legacy_csv(tmp_path, rows, match, line, column):
    p = _legacy(tmp_path, rows)
    with pytest.raises(FileFormatError, match=match) as ei:
        read_legacy_csv(p)
    assert ei.value.line == line and ei.value.column == column
    assert str(ei.value).startswith(f"{p}:{line}:") and "\n" not in str(ei.value)
    # and nothing is left behind by a failed import
    with pytest.raises(FileFormatError):
        import_legacy(tmp_path / "s", "bad", p)
    assert not (tmp_path / "s" / "bad").exists()


def test_legacy_torn_last_line_dropped(tmp_path):
    p = tmp_path / "t_data.csv"
    p.write_bytes(("\r\n".join([HDR, _lrow(0), _lrow(1)]) + "\r\n" + _lrow(2)[:70]).encode())
    d = read_legacy_csv(p)
    assert len(d.recording) == 2 and any("torn" in w for w in d.recording.warnings)


def test_legacy_nonzero_ft_is_reported(tmp_path):
    p = _legacy(tmp_path, [HDR, _lrow(0).replace(",0,0,0,0,0,0,", ",1.5,0,0,0,0,0,")])
    assert read_legacy_csv(p).ft_nonzero == 1


@pytest.mark.parametrize("text,match", [
    ("[[[1,2,3,4,5,6], 0, 0], [[1,2,3], 0.1, 0]]", "entry 1"),
    ("[[[1,2,3,4,5,6], -1, 0]]", "entry 0"),
    ("[[[1,2,3,4,5,6], 0, 7]]", "entry 0"),
    ('{"a": 1}', "JSON list"),
    ("[[[1,2,3,4,5,6], 0, 0],\n oops]", "JSON syntax error"),
])
def test_malformed_traj(tmp_path, text, match):
    p = tmp_path / "x_traj.json"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=match):
        read_legacy_traj(p)


def test_missing_legacy_file(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        read_legacy_csv(tmp_path / "none.csv")


needs_real = pytest.mark.skipif(not REAL.is_dir(),
                                reason=f"real recordings not present at {REAL}")


@needs_real
@pytest.mark.parametrize("stem,rows,short", [
    ("test_1629809747", 76, [2, 3, 4, 5, 6, 7, 8]),
    ("test_1650898122", 248, []),
])
def test_real_recordings_import_and_round_trip(tmp_path, stem, rows, short):
    data, traj = REAL / f"{stem}_data.csv", REAL / f"{stem}_traj.json"
    r = import_legacy(tmp_path / "s", stem, data, traj)
    assert r.samples == rows and r.short_lines == short
    rec = r.session.load_demo()
    assert rec.skin.shape == (rows, 32) and int(rec.missing_skin.sum()) == len(short)
    ok = rec.skin[~rec.missing_skin]
    assert 5000 < ok.min() and ok.max() < 9000
    d, j = export_legacy(r.session, tmp_path / "out", stem)
    assert d.read_bytes() == data.read_bytes()
    assert j.read_bytes() == traj.read_bytes()


def test_legacy_complete_last_line_without_line_end_is_kept(tmp_path):
    p = tmp_path / "t_data.csv"
    p.write_bytes(("\r\n".join([HDR, _lrow(0), _lrow(1)])).encode())
    d = read_legacy_csv(p)
    assert len(d.recording) == 2 and not d.recording.warnings


@pytest.mark.parametrize("extra", [0, 1, 2])
def test_traj_with_zero_to_two_more_entries_than_rows_is_accepted(tmp_path, extra):
    """Real files have one or two more trajectory entries than data rows (78 for 76, 250 for
    248); our export writes N + 1."""
    p = _legacy(tmp_path, [HDR] + [_lrow(k) for k in range(10)])
    r = import_legacy(tmp_path / "s", "ok", p, _traj(tmp_path, 10 + extra - 1))
    assert r.samples == 10 and r.traj_entries == 10 + extra


@pytest.mark.parametrize("entries", [9, 13, 250])
def test_traj_from_another_recording_is_refused_with_both_lengths(tmp_path, entries):
    p = _legacy(tmp_path, [HDR] + [_lrow(k) for k in range(10)])
    tj = _traj(tmp_path, entries - 1)
    with pytest.raises(FileFormatError, match=rf"x_traj.json: {entries} trajectory entries for "
                       r"the 10 data rows of x_data.csv: expected 10 to 12"):
        import_legacy(tmp_path / "s", "bad", p, tj)
    assert not (tmp_path / "s" / "bad").exists()  # validated before the session is created
