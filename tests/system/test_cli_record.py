"""CLI: record (on a fake rig patched into the factory, and on the twin when it exists),
sessions, show, import-legacy, export-legacy; signals stop a recording cleanly."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from teachtool.cli import main
from teachtool.session import Session

from fakes import HDR, REAL_DATA, make_fake_rig
from fakes import legacy_row as _lrow

TESTS = Path(__file__).resolve().parents[1]  # where fakes.py is


@pytest.fixture
def fake_factory(monkeypatch):
    import teachtool.rig.factory as factory

    made = []

    def fake_make_rig(rig=None, arm=None, skin=None, options=None):
        r = make_fake_rig()
        made.append((r, options))
        return r

    monkeypatch.setattr(factory, "make_rig", fake_make_rig)
    return made


def _json(capsys):
    out = capsys.readouterr().out
    return json.loads(out)


def test_record_scripted_json(tmp_path, capsys, fake_factory):
    rc = main(["record", "--session", "s1", "--demo", "scripted", "--seed", "4", "--json",
               "--sessions-dir", str(tmp_path), "--object", "sphere:70"])
    assert rc == 0
    d = _json(capsys)
    assert d["session"] == "s1" and d["samples"] == 31 and d["rate_hz"] == 10.0
    assert d["channels"] == 32 and d["dropped_frames"] == 0 and d["missing_frames"] == 0
    assert d["phase_boundaries"] == {"reach": 0, "grasp": 10, "release": 25}
    rig, opts = fake_factory[0]
    assert opts.seed == 4 and opts.object.spec == "sphere:70:34" and rig.demo_seed == 4
    assert rig.demo_offset_m == (0.0, 0.0)
    assert "demo_outcome" not in d  # not a twin: nobody but a person judges the grasp
    assert main(["record", "--session", "s2", "--demo", "scripted", "--demo-offset-mm=-1,2.5",
                 "--json", "--sessions-dir", str(tmp_path)]) == 0
    capsys.readouterr()
    assert fake_factory[1][0].demo_offset_m == (-0.001, 0.0025)  # mm on the line, m to the rig
    assert not rig.arm.is_connected  # disconnected at the end
    s = Session.open(tmp_path / "s1")
    assert s.meta["object"] == "sphere:70:34" and s.meta["seed"] == 4
    assert len(s.load_demo()) == 31


def test_record_free_drive_duration_rate(tmp_path, capsys, fake_factory):
    rc = main(["record", "--session", "fd", "--duration", "2", "--rate-hz", "20", "--json",
               "--sessions-dir", str(tmp_path)])
    assert rc == 0
    d = _json(capsys)
    assert d["samples"] == 41 and d["rate_hz"] == 20.0 and "phase_boundaries" not in d
    assert Session.open(tmp_path / "fd").meta["source"] == "free drive"


def test_record_refuses_existing_session_and_bad_args(tmp_path, capsys, fake_factory):
    assert main(["record", "--session", "s1", "--duration", "1",
                 "--sessions-dir", str(tmp_path)]) == 0
    before = (tmp_path / "s1" / "demo.csv").read_bytes()
    capsys.readouterr()
    assert main(["record", "--session", "s1", "--duration", "1",
                 "--sessions-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "s1" / "demo.csv").read_bytes() == before
    assert main(["record", "--session", "bad name", "--sessions-dir", str(tmp_path)]) == 2
    assert main(["record", "--session", "x", "--rate-hz", "0",
                 "--sessions-dir", str(tmp_path)]) == 2
    assert main(["record", "--session", "x", "--object", "cube",
                 "--sessions-dir", str(tmp_path)]) == 2
    capsys.readouterr()
    assert main(["record", "--session", "x", "--sessions-dir", str(tmp_path)]) == 2
    assert "needs --duration" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_sessions_and_show(tmp_path, capsys, fake_factory):
    main(["record", "--session", "a", "--demo", "scripted", "--sessions-dir", str(tmp_path)])
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "session.toml").write_text("schema_version = 9\n")
    capsys.readouterr()
    assert main(["sessions", "--json", "--sessions-dir", str(tmp_path)]) == 0
    rows = {r["name"]: r for r in _json(capsys)["sessions"]}
    assert rows["a"]["samples"] == 31 and "error" in rows["broken"]
    assert main(["sessions", "--sessions-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "a " in out and "ERROR" in out
    assert main(["show", "a", "--json", "--sessions-dir", str(tmp_path)]) == 0
    d = _json(capsys)
    assert d["phase_boundaries"] == {"reach": 0, "grasp": 10, "release": 25}
    assert d["demo"]["samples"] == 31 and d["demo"]["rows_without_skin"] == 0
    assert main(["show", "a", "--sessions-dir", str(tmp_path)]) == 0
    assert "31 samples" in capsys.readouterr().out
    assert main(["show", "nope", "--sessions-dir", str(tmp_path)]) == 2
    assert main(["show", "broken", "--sessions-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "session.toml" in err and "newer" in err


def test_show_malformed_csv_is_one_line_error(tmp_path, capsys, fake_factory):
    main(["record", "--session", "a", "--duration", "1", "--sessions-dir", str(tmp_path)])
    p = tmp_path / "a" / "demo.csv"
    lines = p.read_text().splitlines()
    lines[4] = lines[4].replace(",", ",zz", 1)
    p.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["show", "a", "--sessions-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{p}:5: column 't': not a number" in err


def test_import_export_legacy_cli(tmp_path, capsys):
    data = tmp_path / "x_data.csv"
    data.write_bytes(("\r\n".join([HDR] + [_lrow(k, skin=k > 1) for k in range(8)]) + "\r\n")
                     .encode())
    sd = str(tmp_path / "s")
    assert main(["import-legacy", str(data), "--session", "L", "--json", "--sessions-dir", sd]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["samples"] == 8 and d["short_rows"] == 2 and d["short_lines"] == [2, 3]
    assert "without skin values" in cap.err
    assert main(["export-legacy", "L", "--out", str(tmp_path / "o"), "--sessions-dir", sd]) == 0
    assert (tmp_path / "o" / "L_data.csv").read_bytes() == data.read_bytes()
    assert main(["export-legacy", "L", "--out", str(tmp_path / "o"), "--sessions-dir", sd]) == 2
    assert main(["export-legacy", "L", "--out", str(tmp_path / "o"), "--force",
                 "--sessions-dir", sd]) == 0
    bad = tmp_path / "bad_data.csv"
    bad.write_text(HDR + "\n" + _lrow(0)[:-9] + "\n")
    capsys.readouterr()
    assert main(["import-legacy", str(bad), "--session", "B", "--sessions-dir", sd]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{bad}:2:" in err and "fields" in err
    assert not (tmp_path / "s" / "B").exists()
    # a trajectory from another recording (250 entries for 8 rows): one line, both lengths
    other = tmp_path / "o_traj.json"
    other.write_text(json.dumps([[[0.4, 0.1, 0.2, 0.0, 3.1, 0.0], 0.1, 0]] * 250))
    assert main(["import-legacy", str(data), "--traj", str(other), "--session", "T",
                 "--sessions-dir", sd]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"{other}: 250 trajectory entries for the 8 data rows of x_data.csv" in err
    assert not (tmp_path / "s" / "T").exists()


_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    import teachtool.rig.factory as factory
    from fakes import make_fake_rig
    factory.make_rig = lambda *a, **k: make_fake_rig(realtime=True)
    from teachtool.cli import main
    sys.exit(main(["record", "--session", "sig", "--rate-hz", "50", "--json",
                   "--sessions-dir", {root!r}]))
""")


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_signals_stop_recording_cleanly(tmp_path, signame):
    if not hasattr(signal, signame):
        pytest.skip(f"{signame} not available on this platform")
    code = _CHILD.format(tests=str(TESTS), root=str(tmp_path))
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        for line in p.stderr:
            if "samples=" in line:
                break
        p.send_signal(getattr(signal, signame))
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    d = json.loads(out)
    assert d["stopped_by"] == "stop" and d["samples"] >= 1
    s = Session.open(tmp_path / "sig")
    assert s.meta["status"] == "stopped" and s.meta["samples"] == d["samples"]
    assert len(s.load_demo()) == d["samples"]


def test_twin_scripted_demo_is_deterministic(tmp_path, capsys):
    sd = str(tmp_path)
    assert main(["record", "--rig", "twin", "--demo", "scripted", "--session", "s1", "--seed",
                 "1", "--json", "--sessions-dir", sd]) == 0
    d = _json(capsys)
    assert d["samples"] >= 150 and d["rate_hz"] == 10.0 and d["channels"] == 32
    assert d["missing_frames"] == 0 and d["dropped_frames"] == 0
    # The twin judges its own demonstration: seed 1's grasp holds (the shipped template's).
    assert d["demo_outcome"]["label"] == "S1" and "dowel" in d["demo_outcome"]["reason"]
    assert main(["record", "--rig", "twin", "--demo", "scripted", "--session", "s2", "--seed",
                 "1", "--sessions-dir", sd]) == 0
    out, err = capsys.readouterr()
    assert "judge on the demonstration: S1 (lifted at" in out and "warning" not in err
    a = (tmp_path / "s1" / "demo.csv").read_bytes()
    assert a == (tmp_path / "s2" / "demo.csv").read_bytes()
    rec = Session.open(tmp_path / "s1").load_demo()
    assert rec.skin.shape[1] == 32 and not np.isnan(rec.skin).any()
    np.testing.assert_allclose(np.diff(rec.t_s), 0.1, atol=1e-6)
    assert main(["show", "s1", "--json", "--sessions-dir", sd]) == 0
    d = _json(capsys)
    pb = d["phase_boundaries"]
    assert pb and all(0 <= v < len(rec) for v in pb.values())
    assert d["meta"]["demo_outcome"]["label"] == "S1"
    assert main(["show", "s1", "--sessions-dir", sd]) == 0
    assert "demo outcome     S1 (lifted at" in capsys.readouterr().out


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")
def test_twin_realtime_kill_9_leaves_readable_session(tmp_path):
    cmd = [sys.executable, "-m", "teachtool", "record", "--rig", "twin", "--realtime",
           "--session", "k", "--sessions-dir", str(tmp_path)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    last = 0
    try:
        for line in p.stderr:
            if "samples=" in line:
                last = int(line.split("samples=")[1].split()[0])
                if last >= 20:
                    break
    finally:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(30)
    assert last >= 20
    s = Session.open(tmp_path / "k")
    rec = s.load_demo()
    # a progress line is printed after its row was appended and flushed, so every reported row
    # is on disk (the brief allows losing up to the last second; nothing is lost here)
    assert len(rec) >= last
    # killed before the final metadata: the file says recording, a reader sees aborted
    assert 'status = "recording"' in (s.path / "session.toml").read_text()
    assert s.meta["status"] == "aborted" and s.stale_marker
    assert list(rec.n) == list(range(len(rec)))


REAL = REAL_DATA


@pytest.mark.skipif(not REAL.is_dir(), reason=f"real recordings not present at {REAL}")
def test_real_recording_import_show_cli(tmp_path, capsys):
    sd = str(tmp_path)
    assert main(["import-legacy", str(REAL / "test_1629809747_data.csv"), "--traj",
                 str(REAL / "test_1629809747_traj.json"), "--session", "r", "--json",
                 "--sessions-dir", sd]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["short_rows"] == 7 and d["short_lines"] == list(range(2, 9))
    assert "7 row(s) without skin values (lines 2-8)" in cap.err
    assert main(["show", "r", "--json", "--sessions-dir", sd]) == 0
    sh = _json(capsys)
    assert sh["demo"]["samples"] == 76 and sh["demo"]["rows_without_skin"] == 7


def test_scripted_demo_offset_moves_every_keypoint_alike():
    """DemoPlan.shifted: the same jitter and tremor draws, every pose moved by the offset."""
    from teachtool.rig.twin.demo import DEFAULT_PLAN, scripted_demo

    a = scripted_demo(3)
    b = scripted_demo(3, plan=DEFAULT_PLAN.shifted(0.001, 0.0025))
    assert DEFAULT_PLAN.shifted(0.0, 0.0) is DEFAULT_PLAN
    np.testing.assert_allclose(b.poses[:, 0] - a.poses[:, 0], 0.001, atol=1e-12)
    np.testing.assert_allclose(b.poses[:, 1] - a.poses[:, 1], 0.0025, atol=1e-12)
    np.testing.assert_array_equal(b.poses[:, 2:], a.poses[:, 2:])
    assert b.phase_boundaries == a.phase_boundaries


def test_twin_record_demo_offset(tmp_path, capsys):
    """record --demo-offset-mm on the twin: the wrist is recorded where the offset operator put
    it (y 2.5 mm further, within the arm's tracking error), the session says so, and the option
    is refused without --demo scripted (nothing written)."""
    sd = str(tmp_path)
    labels = {}
    for name, extra in (("nom", []), ("off", ["--demo-offset-mm", "0,2.5"])):
        assert main(["record", "--rig", "twin", "--demo", "scripted", "--session", name,
                     "--seed", "4", "--json", "--sessions-dir", sd, *extra]) == 0
        out, err = capsys.readouterr()
        labels[name] = json.loads(out)["demo_outcome"]["label"]
        # a demonstration whose own grasp failed is kept, and the operator is told
        assert f"the demonstrated grasp did not succeed ({labels[name]})" in err
    # seed 4's operator traps the sphere under the index and it is ejected before the thumb
    # holds it (F1), from the nominal pose and taught 2.5 mm further along +y alike
    assert labels == {"nom": "F1", "off": "F1"}
    nom, off = (Session.open(tmp_path / n) for n in ("nom", "off"))
    assert off.meta["demo_outcome"]["label"] == "F1"
    dy = np.asarray(off.load_demo().pose)[:, 1] - np.asarray(nom.load_demo().pose)[:, 1]
    dx = np.asarray(off.load_demo().pose)[:, 0] - np.asarray(nom.load_demo().pose)[:, 0]
    assert abs(float(np.median(dy)) - 0.0025) < 2e-4 and abs(float(np.median(dx))) < 2e-4
    assert off.meta["demo_offset_mm"] == [0.0, 2.5] and "demo_offset_mm" not in nom.meta
    assert main(["record", "--session", "fd", "--duration", "1", "--demo-offset-mm", "0,2",
                 "--sessions-dir", sd]) == 2
    assert "needs --demo scripted" in capsys.readouterr().err
    assert not (tmp_path / "fd").exists()
    assert main(["record", "--rig", "twin", "--demo", "scripted", "--session", "far",
                 "--demo-offset-mm", "0,25", "--sessions-dir", sd]) == 2
    assert "--demo-offset-mm" in capsys.readouterr().err and not (tmp_path / "far").exists()
