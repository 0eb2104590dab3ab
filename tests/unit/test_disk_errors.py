"""A full, read-only or forbidden disk (issue 12, section 2): every command that writes ends with
one line naming the path and the errno's meaning, exit 2; old files stay as they were; no
``.tmp`` file and no ``running`` / ``recording`` marker is left (a marker the disk refused to
update reads as aborted because its writer is gone). The disk is a ``fakes.FakeDisk`` that
refuses writes the way the kernel does (ENOSPC, EROFS, EACCES), from the first byte or after a
budget of bytes; the probe before long work (``files.check_writable``) writes one page."""

from __future__ import annotations

import errno
import os
import subprocess
import sys

import pytest

from fakes import HDR, FakeDisk, legacy_row, make_fake_rig, make_session, sample_row, trial_meta
from teachtool.cli import main
from teachtool.errors import StorageError
from teachtool.files import (
    PROBE_BYTES,
    atomic_file,
    check_writable,
    read_toml,
    write_toml_atomic,
)
from teachtool.session import SampleWriter, Session, list_sessions

ERRNOS = [errno.ENOSPC, errno.EROFS, errno.EACCES]


def _session_with_trials(root, n=4):
    s = make_session(root)
    for i in range(n):
        with s.new_trial(trial_meta(i)) as w:
            for k in range(30):
                w.append(sample_row(k))
            w.finish({"label": "S1" if i % 2 else "F1", "label_source": "auto"})
    return s


def _files(root):
    out = {}
    for dirpath, _dirs, names in os.walk(root):
        for n in names:
            p = os.path.join(dirpath, n)
            with open(p, "rb") as f:
                out[os.path.relpath(p, root)] = f.read()
    return out


def _markers(root):
    """Files that say running/recording, and what the readers make of the sessions."""
    on_disk = [p for p, b in _files(root).items()
               if p.endswith(".toml") and (b'status = "running"' in b
                                           or b'status = "recording"' in b)]
    seen = []
    for summ in list_sessions(root):
        if summ.get("status") == "recording":
            seen.append(summ["name"])
        s = Session.open(summ["path"])
        seen += [f"{s.name}/{t.index}" for t in s.trials() if t.status == "running"]
    return on_disk, seen


def _one_error_line(err: str, root, code: int) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("teachtool: error: "), line
    assert str(root) in line and os.strerror(code) in line, line
    return line


# ----------------------------------------------------------------------------- building blocks


@pytest.mark.parametrize("code", ERRNOS)
def test_probe_names_the_folder_and_the_errno_and_leaves_nothing(tmp_path, monkeypatch, code):
    disk = FakeDisk(code).install(monkeypatch)
    with pytest.raises(StorageError) as ei:
        check_writable(tmp_path, "sessions folder")
    assert str(tmp_path) in str(ei.value) and os.strerror(code) in str(ei.value)
    assert errno.errorcode[code] in str(ei.value) and ei.value.errno == code
    assert disk.refused and list(tmp_path.iterdir()) == []


def test_probe_passes_with_a_page_free_and_removes_its_file(tmp_path, monkeypatch):
    FakeDisk(errno.ENOSPC, budget=PROBE_BYTES).install(monkeypatch)
    assert check_writable(tmp_path / "new") == tmp_path / "new"
    assert list((tmp_path / "new").iterdir()) == []


@pytest.mark.parametrize("code", ERRNOS)
def test_atomic_write_refused_keeps_the_old_file_and_no_tmp(tmp_path, monkeypatch, code):
    p = tmp_path / "a.toml"
    write_toml_atomic(p, {"v": 1})
    FakeDisk(code, budget=3).install(monkeypatch)
    with pytest.raises(StorageError, match="a.toml: cannot write: "):
        write_toml_atomic(p, {"v": 2, "text": "x" * 100})
    monkeypatch.undo()
    assert read_toml(p) == {"v": 1}
    assert [x.name for x in tmp_path.iterdir()] == ["a.toml"]


def test_atomic_file_error_in_the_body_removes_the_tmp(tmp_path):
    p = tmp_path / "b.bin"
    with pytest.raises(RuntimeError):
        with atomic_file(p, "wb") as f:
            f.write(b"half")
            raise RuntimeError("serialiser failed")
    assert list(tmp_path.iterdir()) == []


def test_sample_writer_names_its_file_when_the_disk_fills(tmp_path, monkeypatch):
    FakeDisk(errno.ENOSPC, budget=2000).install(monkeypatch)
    w = SampleWriter(tmp_path / "d.csv")
    with pytest.raises(StorageError, match=r"d\.csv: cannot write: No space left on device"):
        for k in range(100):
            w.append(sample_row(k))
    w.close_quietly()
    monkeypatch.undo()
    rows = (tmp_path / "d.csv").read_text().splitlines()
    assert 1 < len(rows) < 100  # what reached the disk stays


def test_sample_writer_on_a_read_only_disk_leaves_no_file(tmp_path, monkeypatch):
    FakeDisk(errno.EROFS).install(monkeypatch)
    with pytest.raises(StorageError, match="Read-only file system"):
        SampleWriter(tmp_path / "d.csv")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("budget", [0, 900, 6000])
def test_a_trial_the_disk_refuses_is_never_left_running(tmp_path, monkeypatch, budget):
    s = make_session(tmp_path)
    FakeDisk(errno.ENOSPC, budget=budget).install(monkeypatch)
    with pytest.raises(StorageError):
        with s.new_trial(trial_meta(1)) as w:
            for k in range(500):
                w.append(sample_row(k))
            w.finish({"label": "S1"})
    monkeypatch.undo()
    on_disk, seen = _markers(tmp_path)
    assert seen == []  # readers: aborted, never running
    assert not [p for p in _files(tmp_path) if p.endswith(".tmp")]
    idx = s.trial_indices()
    if not idx:
        # refused before a row was written: no empty trial folder either
        assert not (s.trials_path / "0").exists()
        return
    meta = s.load_trial_meta(idx[0])
    assert meta["status"] == "aborted"
    if on_disk:  # the marker itself could not be rewritten: read as aborted, file unchanged
        assert meta["stale_marker"] and "is gone" in meta["abort_reason"]
    else:
        assert "No space left on device (ENOSPC)" in meta["abort_reason"]


def test_the_abort_marker_fits_in_the_space_kept_for_it(tmp_path, monkeypatch):
    s = make_session(tmp_path)
    # the samples file fills the disk; the writer's space reserve, released, takes the marker
    disk = FakeDisk(errno.ENOSPC, budget=10**9).install(monkeypatch)
    with pytest.raises(StorageError):
        with s.new_trial(trial_meta(1)) as w:
            for k in range(5):
                w.append(sample_row(k))
            disk.budget = 0
            w.append(sample_row(5))
    monkeypatch.undo()
    text = (s.trial_path(0) / "trial.toml").read_text()
    assert 'status = "aborted"' in text and "No space left on device (ENOSPC)" in text
    assert "writer" not in read_toml(s.trial_path(0) / "trial.toml")
    assert sorted(p.name for p in s.trial_path(0).iterdir()) == ["samples.csv", "trial.toml"]


class _NoReserve:
    """A disk too full even for the writer's space reserve."""

    def __init__(self, folder):
        pass

    def release(self):
        pass


def test_without_a_reserve_the_refused_marker_reads_as_aborted(tmp_path, monkeypatch):
    import teachtool.session.trials

    s = make_session(tmp_path)
    monkeypatch.setattr(teachtool.session.trials, "SpaceReserve", _NoReserve)
    disk = FakeDisk(errno.ENOSPC, budget=10**9).install(monkeypatch)
    with pytest.raises(StorageError):
        with s.new_trial(trial_meta(1)) as w:
            for k in range(5):
                w.append(sample_row(k))
            disk.budget = 0
            w.append(sample_row(5))
    monkeypatch.undo()
    assert 'status = "running"' in (s.trial_path(0) / "trial.toml").read_text()
    meta = s.load_trial_meta(0)
    assert meta["status"] == "aborted" and meta["stale_marker"]


def test_a_session_the_disk_refuses_leaves_no_folder(tmp_path, monkeypatch):
    FakeDisk(errno.ENOSPC, budget=200).install(monkeypatch)
    with pytest.raises(StorageError, match="session.toml"):
        Session.create(tmp_path, "new", {})
    assert not (tmp_path / "new").exists()


# ----------------------------------------------------------------------------- the recorder


def test_recording_cut_by_a_full_disk_is_aborted_with_its_rows(tmp_path, monkeypatch):
    from teachtool.record import record_demo

    rig = make_fake_rig()
    rig.connect()
    s = Session.create(tmp_path, "r", {})
    disk = FakeDisk(errno.ENOSPC, budget=10**9).install(monkeypatch)

    def fill_after_10(sample, st):
        if st.samples == 10:
            disk.budget = 0  # the next row is refused; the final metadata takes the reserve

    with pytest.raises(StorageError, match="demo.csv: cannot write: No space left"):
        record_demo(rig, s, duration_s=10.0, on_sample=fill_after_10)
    assert not rig.arm.free_drive_active
    s2 = Session.open(s.path)
    assert s2.meta["status"] == "aborted" and not s2.stale_marker
    assert "No space left on device (ENOSPC)" in s2.meta["abort_reason"]
    assert len(s2.load_demo()) == s2.meta["samples"] == 10
    assert _markers(tmp_path) == ([], [])
    assert not list(s.path.glob(".teachtool-reserve*"))


def test_recording_whose_final_metadata_is_refused_reads_as_aborted(tmp_path, monkeypatch):
    import teachtool.record
    from teachtool.record import record_demo

    monkeypatch.setattr(teachtool.record, "SpaceReserve", _NoReserve)
    rig = make_fake_rig()
    rig.connect()
    s = Session.create(tmp_path, "r", {})
    disk = FakeDisk(errno.ENOSPC, budget=10**9).install(monkeypatch)

    def fill_after_10(sample, st):
        if st.samples == 10:
            disk.budget = 0

    with pytest.raises(StorageError):
        record_demo(rig, s, duration_s=10.0, on_sample=fill_after_10)
    monkeypatch.undo()
    assert 'status = "recording"' in (s.path / "session.toml").read_text()
    s2 = Session.open(s.path)
    assert s2.meta["status"] == "aborted" and s2.stale_marker
    assert list_sessions(tmp_path)[0]["incomplete"]
    assert len(s2.load_demo()) == 10
    assert not [p for p in _files(tmp_path) if p.endswith(".tmp")]


def test_a_live_writer_is_running_and_a_killed_one_is_aborted(tmp_path):
    s = make_session(tmp_path)
    code = (f"import sys; sys.path.insert(0, {str(os.path.dirname(__file__) + '/..')!r})\n"
            "from teachtool.session import Session\n"
            "from fakes import sample_row, trial_meta\n"
            f"s = Session.open({str(s.path)!r})\n"
            "w = s.new_trial(trial_meta(1))\n"
            "w.append(sample_row(0))\n"
            "print('written', flush=True)\n"
            "sys.stdin.read()\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")]))
    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert p.stdout.readline().strip() == "written"
        assert s.load_trial_meta(0)["status"] == "running"
        from teachtool.errors import UserError
        with pytest.raises(UserError, match="still being run"):
            s.set_trial_label(0, "S1")
    finally:
        p.kill()
        p.wait(30)
    meta = s.load_trial_meta(0)
    assert meta["status"] == "aborted" and meta["stale_marker"]
    assert f"pid {p.pid}" in meta["abort_reason"]
    s.set_trial_label(0, "F1")  # a dead writer's trial can be labelled (and is aborted now)
    assert read_toml(s.trial_path(0) / "trial.toml")["status"] == "aborted"


def _dead_pid() -> int:
    """The PID of a process that has just ended (reaped: no such process now)."""
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait(30)
    return p.pid


def test_a_new_reserve_removes_the_ones_killed_writers_left(tmp_path):
    """A killed writer's .teachtool-reserve.PID stays behind; the next reserve made in that
    folder removes it, but never a live process's reserve, one whose lock is held (a writer on
    another machine sharing the folder), or a file whose name ends in no PID."""
    import fcntl

    from teachtool.files import RESERVE_BYTES, SpaceReserve

    dead, dead2 = _dead_pid(), _dead_pid()
    live = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                            stdin=subprocess.PIPE)
    try:
        stale = tmp_path / f".teachtool-reserve.{dead}"
        other_host = tmp_path / f".teachtool-reserve.{dead2}"
        alive = tmp_path / f".teachtool-reserve.{live.pid}"
        odd = tmp_path / ".teachtool-reserve.notapid"
        for f in (stale, other_host, alive, odd):
            f.write_bytes(b"\0" * RESERVE_BYTES)
        with open(other_host, "rb") as held:
            fcntl.flock(held, fcntl.LOCK_EX)
            r = SpaceReserve(tmp_path)
            assert not stale.exists()
            assert other_host.exists() and alive.exists() and odd.exists()
        mine = tmp_path / f".teachtool-reserve.{os.getpid()}"
        assert r.path == mine and mine.stat().st_size == RESERVE_BYTES
        # a live reserve holds its lock (what a writer on another machine goes by)
        with open(mine, "rb") as f, pytest.raises(BlockingIOError):
            fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
        r.release()
        assert not mine.exists()
        # the lock on the other machine's reserve is gone and its PID is dead here: removed
        SpaceReserve(tmp_path).release()
        assert not other_host.exists() and alive.exists() and odd.exists()
    finally:
        live.kill()
        live.wait(30)


# ----------------------------------------------------------------------------- the CLI


@pytest.fixture
def lab(tmp_path):
    root = tmp_path / "sessions"
    _session_with_trials(root)
    legacy = tmp_path / "x_data.csv"
    legacy.write_text(HDR + "\n" + "\n".join(legacy_row(k) for k in range(60)) + "\n")
    return root, legacy


def _commands(root, legacy):
    return {
        "tag": ["tag", "s1", "1", "approach"],
        "label": ["label", "s1", "0", "S1"],
        "keypoints": ["keypoints", "s1", "--k", "3"],
        "keypoints-set": ["keypoints", "s1", "--set", "0,40,119"],
        "import-legacy": ["import-legacy", str(legacy), "--session", "imp"],
        "report-plot": ["report", "s1", "--plot", str(root / "plots")],
        "register-twin": ["register-twin", "s1"],
    }


CLI = ["tag", "label", "keypoints", "keypoints-set", "import-legacy", "report-plot",
       "register-twin"]
#: Bytes the disk takes after the probe's page before it is full: none (the first write of the
#: command fails), and for commands that write several files or many rows, a part of them (the
#: disk fills mid-way).
MIDWAY = {"import-legacy": 3000, "report-plot": 30000}
CASES = ([(cmd, code, 0) for cmd in CLI for code in ERRNOS]
         + [(cmd, errno.ENOSPC, PROBE_BYTES) for cmd in CLI]
         + [(cmd, errno.ENOSPC, PROBE_BYTES + b) for cmd, b in MIDWAY.items()])


@pytest.mark.parametrize("cmd,code,budget", CASES)
def test_cli_on_a_refusing_disk_one_line_exit_2_clean_state(lab, monkeypatch, capsys, cmd,
                                                             code, budget):
    root, legacy = lab
    before = _files(root)
    argv = ["--sessions-dir", str(root)] + _commands(root, legacy)[cmd]
    disk = FakeDisk(code, budget=budget).install(monkeypatch)
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert disk.refused, "the command never met the refusing disk"
    assert rc == 2, err
    _one_error_line(err, root, code)
    after = _files(root)
    # old files intact; nothing new but the session lock file and, where the disk filled
    # after a figure, that whole figure
    assert {p: b for p, b in after.items() if p in before} == before
    new = set(after) - set(before) - {"s1/.lock"}
    assert all(p.startswith("plots/") and p.endswith(".png") for p in new), new
    assert all(after[p].startswith(b"\x89PNG") and after[p].endswith(b"IEND\xaeB`\x82")
               for p in new)
    assert not (root / "imp").exists()
    assert _markers(root) == ([], [])


def test_cli_a_stray_oserror_is_one_line_too(tmp_path, monkeypatch, capsys):
    import teachtool.commands.sessions as cs

    def boom(args):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "x"))

    monkeypatch.setattr(cs, "run_sessions", boom)
    rc = main(["--sessions-dir", str(tmp_path), "sessions"])
    assert rc == 2
    line = _one_error_line(capsys.readouterr().err, tmp_path, errno.EACCES)
    assert "(EACCES)" in line


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root writes into read-only folders: chmod proves nothing")
def test_cli_on_a_real_read_only_folder(lab, capsys):
    root, _legacy = lab
    before = _files(root)
    folders = [d for d, _, _ in os.walk(root)]
    for d in folders:
        os.chmod(d, 0o555)
    try:
        rc = main(["--sessions-dir", str(root), "tag", "s1", "1", "approach"])
        err = capsys.readouterr().err
    finally:
        for d in folders:
            os.chmod(d, 0o755)
    assert rc == 2
    _one_error_line(err, root, errno.EACCES)
    assert _files(root) == before
