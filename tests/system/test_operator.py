"""The ``--operator`` half of the rig spec: who resets the scene and judges a real rig's trials.

The spec parsing and the ``Rig``'s delegation run against a fake control channel (a JSON-lines
server on a free port, so they never compete for the emulator's fixed ports). The end-to-end test
runs ``teachtool trials --arm ur5:127.0.0.1 --skin serial:PTY --operator emulator:127.0.0.1``
against one ``ur-emulator --twin`` process (module-scoped, torn down before the next module: this
file sorts before test_ur_emulator.py, whose session emulator takes the same fixed ports).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from teachtool.errors import SpecError
from teachtool.rig.base import RigError
from teachtool.rig.operator import (
    DEFAULT_CONTROL_PORT, EmulatorOperator, PersonOperator, make_operator, parse_operator_spec,
)

ROOT = Path(__file__).resolve().parents[2]
HOST = "127.0.0.1"


# ---------------------------------------------------------------------- spec parsing
@pytest.mark.parametrize("spec, want", [
    (None, ("person", None, None)),
    ("person", ("person", None, None)),
    (" Person ", ("person", None, None)),
    ("emulator:127.0.0.1", ("emulator", "127.0.0.1", DEFAULT_CONTROL_PORT)),
    ("emulator:lab-pc:4000", ("emulator", "lab-pc", 4000)),
])
def test_operator_specs_parse(spec, want):
    assert parse_operator_spec(spec) == want


@pytest.mark.parametrize("spec, words", [
    ("robot", "unknown operator"),
    ("emulator", "needs a host"),
    ("emulator:", "needs a host"),
    ("emulator:h:", "needs a host"),
    ("emulator:h:notaport", "not a port"),
    ("emulator:h:70000", "not a port"),
    ("emulator:h:1:2", "needs a host"),
    ("person:bob", "takes no argument"),
])
def test_bad_operator_specs_are_spec_errors(spec, words):
    with pytest.raises(SpecError, match=words):
        parse_operator_spec(spec)


def test_make_operator_kinds():
    assert isinstance(make_operator(None), PersonOperator)
    op = make_operator("emulator:h:1234")
    assert isinstance(op, EmulatorOperator) and (op.host, op.port) == ("h", 1234)


def test_the_twin_rig_takes_no_operator_and_a_bad_spec_exits_2(tmp_path, capsys):
    from teachtool.cli import main
    from teachtool.rig.factory import RigOptions, check_operator, make_rig

    with pytest.raises(SpecError, match="twin rig resets and judges"):
        make_rig("twin", options=RigOptions(operator="emulator:127.0.0.1"))
    check_operator("ur5:h", "twin", "emulator:127.0.0.1")  # a real arm: fine
    shutil.copytree(ROOT / "sessions" / "sample", tmp_path / "s")
    for operator, words in (("robot", "unknown operator"), ("emulator:h:x", "not a port")):
        rc = main(["--sessions-dir", str(tmp_path), "trials", "s", "--arm", "ur5:127.0.0.1",
                   "--skin", "serial:/dev/null", "--operator", operator, "--n", "1"])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and words in err[0], err
    rc = main(["--sessions-dir", str(tmp_path), "trials", "s", "--operator", "person",
               "--n", "1"])
    assert rc == 2 and "twin rig" in capsys.readouterr().err
    assert not (tmp_path / "s" / "trials").exists() or not any((tmp_path / "s" / "trials")
                                                                  .iterdir())


# ---------------------------------------------------------------------- a fake control channel
class FakeChannel:
    """A JSON-lines server like the emulator's control channel, on a free port: records every
    request and answers ping / prepare_trial / judge (a fixed verdict)."""

    def __init__(self, ops=("ping", "prepare_trial", "judge")):
        self.ops = ops
        self.requests: list[dict] = []
        self.sock = socket.create_server((HOST, 0))
        self.port = self.sock.getsockname()[1]
        self._stop = False
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while not self._stop:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._conn, args=(conn,), daemon=True).start()

    def _conn(self, conn):
        f = conn.makefile("rwb", buffering=0)
        for raw in f:
            req = json.loads(raw)
            self.requests.append(req)
            op = req["op"]
            if op not in self.ops:
                rep = {"error": f"ValueError: unknown op {op!r}; known: state"}
            elif op == "judge":
                rep = {"ok": {"label": "F2", "reason": "dropped at 9.10 s",
                              "details": {"t_drop_s": 9.1}}}
            else:
                rep = {"ok": True}
            f.write((json.dumps(rep) + "\n").encode())
        conn.close()

    def close(self):
        self._stop = True
        self.sock.close()


@pytest.fixture
def channel():
    ch = FakeChannel()
    yield ch
    ch.close()


def test_the_rig_delegates_reset_and_judge_to_the_emulator_operator(channel):
    from fakes import make_fake_rig

    rig = make_fake_rig(realtime=True)
    rig.operator = make_operator(f"emulator:{HOST}:{channel.port}", clock=rig.clock)
    rig.connect()
    try:
        assert [r["op"] for r in channel.requests] == ["ping"]
        rig.prepare_trial(7, start_pose=np.arange(6.0))
        assert channel.requests[-1] == {"op": "prepare_trial", "seed": 7,
                                        "pose": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]}
        t0 = rig.clock.now()
        time.sleep(0.05)
        assert rig.judge(trajectory_start_s=t0) == ("F2", "dropped at 9.10 s",
                                                     {"t_drop_s": 9.1})
        ago = channel.requests[-1]["ago_s"]
        assert 0.05 <= ago < 5.0  # how long ago the trajectory started, on the rig's clock
    finally:
        rig.disconnect()
    assert rig.operator._client is None


def test_a_person_operator_resets_nothing_and_judges_nothing():
    from fakes import make_fake_rig

    rig = make_fake_rig()
    rig.operator = PersonOperator()
    with rig:
        rig.prepare_trial(1)
        assert rig.judge(0.0) is None


def test_an_emulator_without_the_twin_is_a_clear_rig_error():
    ch = FakeChannel(ops=("ping",))
    try:
        op = EmulatorOperator(HOST, ch.port)
        op.connect()
        with pytest.raises(RigError, match=f"{HOST}:{ch.port} has no 'judge'.*--twin"):
            op.judge(None)
        op.disconnect()
    finally:
        ch.close()


def test_an_unreachable_control_channel_exits_3_naming_host_and_port(tmp_path, capsys):
    from teachtool.cli import main

    pytest.importorskip("rtde_control", reason="the ur-rtde wheel is not installed")
    s = socket.create_server((HOST, 0))
    port = s.getsockname()[1]
    s.close()  # a port nobody listens on
    shutil.copytree(ROOT / "sessions" / "sample", tmp_path / "s")
    rc = main(["--sessions-dir", str(tmp_path), "trials", "s", "--arm", "ur5:127.0.0.1",
               "--skin", "serial:/dev/null", "--operator", f"emulator:{HOST}:{port}",
               "--n", "1"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("teachtool:")]
    assert rc == 3, err
    assert len(err) == 1 and f"{HOST}:{port}" in err[0] and "control channel" in err[0], err


# ---------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def twin_emulator():
    pytest.importorskip("rtde_control", reason="the ur-rtde wheel is not installed (pip install "
                                               "ur-rtde): this test needs the real client")
    from teachtool.rig.ur_emulator import EmulatorProcess

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    deadline = time.monotonic() + 120.0
    while True:
        try:
            emu = EmulatorProcess("--twin", "--seed", "1", env=env, start_timeout_s=60.0)
            break
        except RuntimeError as e:
            # Another run's emulator (e.g. a second checkout's tests) may hold the fixed ports
            # for a while: wait for it rather than fail at once.
            if "Address already in use" not in str(e) or time.monotonic() > deadline:
                pytest.fail(f"{e} (ports 29999/30003/30004/29990 on {HOST} must be free)")
            time.sleep(2.0)
    try:
        yield emu
    finally:
        err = emu.close()
        assert "ur-emulator: {" in err, err[-2000:]


def test_trials_through_the_real_client_with_the_emulator_operator_are_judged(
        twin_emulator, tmp_path, capsys):
    from teachtool.cli import main
    from teachtool.session import Session

    banner = twin_emulator.banner
    assert "skin serial:" in banner, banner
    pty = banner.split("skin serial:")[1].split()[0].rstrip(";,")
    shutil.copytree(ROOT / "sessions" / "sample", tmp_path / "s")
    # Generous staleness and stall limits, as in the other emulator tests: the emulator's twin,
    # the client and the test share two CPU cores, and under other load the defaults (0.1 s,
    # 0.5 s) tripped a rig error in a run that was otherwise fine.
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[ur5]\nstale_timeout_s = 2.0\nstall_timeout_s = 2.0\n")
    rc = main(["--sessions-dir", str(tmp_path), "trials", "s", "--arm", f"ur5:{HOST}",
               "--skin", f"serial:{pty}", "--operator", f"emulator:{HOST}", "--n", "1",
               "--seed", "2", "--rig-config", str(cfg), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err[-3000:]
    out = json.loads(cap.out)
    assert out["trials"] == 1 and "unlabelled" not in out["counts"], out
    trial = Session.open(tmp_path / "s").load_trial(0)
    assert trial.meta["status"] != "aborted", trial.meta
    assert trial.meta["label_source"] == "auto"
    assert trial.meta["label"] in ("S1", "F1", "F2", "F3", "F4", "X"), trial.meta
    assert trial.meta["judge_reason"]
    assert isinstance(trial.meta.get("judge"), dict) and "max_height_m" in trial.meta["judge"]
    # the emulator reset the scene for the trial, with the trial's seed
    events = twin_emulator.call("events", since=0, kinds=["scene_reset"])
    assert len(events) == 1, events
