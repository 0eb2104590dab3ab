"""The real program in a real terminal: tmux runs ``teachtool``, the test types keys, reads the
screen with capture-pane, and checks what lands on disk — including after the terminal is killed
in the middle of a recording (SIGHUP), which must end free drive and keep every sample taken more
than a second before.

Skipped when tmux is not installed. Each test uses its own tmux server (-L) and sessions folder.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
import uuid
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.tmux,
    pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed "
                       "(apt-get install tmux)"),
]

REPO = Path(__file__).resolve().parents[2]


class Tmux:
    def __init__(self, tmp_path: Path, cmd: list[str], size=(100, 30)) -> None:
        self.sock = f"tt-{uuid.uuid4().hex[:8]}"
        self.name = "ui"
        env = {"TEACHTOOL_SESSIONS": str(tmp_path / "sessions"), "TERM": "xterm-256color",
               "PYTHONPATH": str(REPO)}
        envs = " ".join(f"{k}={v}" for k, v in env.items())
        line = f"cd {REPO} && exec env {envs} " + " ".join(cmd)
        self.tmux("new-session", "-d", "-s", self.name, "-x", str(size[0]), "-y", str(size[1]),
                  line)
        self.pid = int(self.tmux("display", "-p", "-t", self.name, "#{pane_pid}").strip())

    def tmux(self, *args) -> str:
        return subprocess.run(["tmux", "-L", self.sock, *args], check=True,
                              capture_output=True, text=True).stdout

    def screen(self) -> str:
        try:
            return self.tmux("capture-pane", "-p", "-t", self.name)
        except subprocess.CalledProcessError:
            return ""

    def keys(self, *keys: str) -> None:
        # One key per call, a little apart: a lone ESC followed at once by a key would read as
        # alt+key, exactly as over a slow link.
        for k in keys:
            self.tmux("send-keys", "-t", self.name, k)
            time.sleep(0.15)

    def wait(self, pattern: str, timeout_s: float = 60.0) -> re.Match:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = re.search(pattern, self.screen())
            if m:
                return m
            time.sleep(0.2)
        raise AssertionError(f"{pattern!r} not on screen after {timeout_s} s:\n{self.screen()}")

    def alive(self) -> bool:
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        # a zombie of an exited pane counts as gone
        try:
            return Path(f"/proc/{self.pid}/stat").read_text().split()[2] != "Z"
        except FileNotFoundError:
            return False

    def kill(self) -> None:
        subprocess.run(["tmux", "-L", self.sock, "kill-server"], capture_output=True)


def _meta(path: Path) -> dict:
    return tomllib.loads((path / "session.toml").read_text())


def test_record_scripted_demo_in_a_terminal(tmp_path):
    t = Tmux(tmp_path, [sys.executable, "-m", "teachtool", "ui", "--fast", "--log",
                        str(tmp_path / "ui.log")])
    try:
        t.wait(r"1 Sessions")
        t.keys("n")
        t.wait(r"New session")
        t.keys("Enter")
        t.wait(r"│ demo-")
        t.keys("p")  # connect the twin, record its scripted demonstration (stops by itself)
        t.wait(r"recorded \d+ samples", timeout_s=90)
        sessions = list((tmp_path / "sessions").iterdir())
        assert len(sessions) == 1
        meta = _meta(sessions[0])
        assert meta["status"] == "complete" and meta["samples"] > 100
        rows = (sessions[0] / "demo.csv").read_text().splitlines()
        assert len(rows) == meta["samples"] + 1  # header + one row per sample
        t.keys("q")
        end = time.monotonic() + 15
        while t.alive() and time.monotonic() < end:
            time.sleep(0.2)
        assert not t.alive(), "q did not quit"
    finally:
        t.kill()


def test_killing_the_terminal_while_recording_keeps_the_data(tmp_path):
    # No command at all: the UI opens (real-time twin, as an operator would run it).
    t = Tmux(tmp_path, [sys.executable, "-m", "teachtool"])
    try:
        t.wait(r"1 Sessions")
        t.keys("n")
        t.wait(r"New session")
        t.keys("Enter")
        t.wait(r"│ demo-")
        t.keys("r")  # connect, start free drive and record until stopped
        t.wait(r"REC", timeout_s=90)
        t.keys("l", "l")  # jog a little while recording
        m = t.wait(r"(\d+) samples\s+\d+ dropped")
        shown = 0
        end = time.monotonic() + 60
        while shown < 25 and time.monotonic() < end:
            m = re.search(r"(\d+) samples\s+\d+ dropped", t.screen())
            shown = int(m.group(1)) if m else shown
            time.sleep(0.2)
        assert shown >= 25
        t.tmux("kill-session", "-t", t.name)  # the terminal goes away: SIGHUP
        end = time.monotonic() + 20
        while t.alive() and time.monotonic() < end:
            time.sleep(0.2)
        assert not t.alive(), "the program outlived its terminal"
        sess = next((tmp_path / "sessions").iterdir())
        meta = _meta(sess)
        assert meta["ui_exit"]["reason"] == "sighup"
        assert meta["ui_exit"]["was_recording"] is True
        assert meta["ui_exit"]["free_drive_was_on"] is True
        assert meta["ui_exit"]["free_drive_ended"] is True
        assert meta["status"] == "stopped"
        rows = (sess / "demo.csv").read_text().splitlines()
        # Everything the screen had shown as sampled (>= 0.1 s before the kill) is on disk.
        assert len(rows) - 1 >= shown
        assert len(rows) - 1 == meta["samples"]
    finally:
        t.kill()
