"""A UR controller emulator that the real ur_rtde client library talks to.

``teachtool ur-emulator`` serves, on one host address (default 127.0.0.1):

* **29999** the dashboard server (the text queries ur_rtde and ``check-rig`` make);
* **30004** RTDE protocol 2 (the receive, control and IO interfaces' recipes and data packages;
  input recipes are numbered 1..N in setup order, as ur_rtde assumes);
* **30003** the script port: ur_rtde's uploaded ``rtde_control`` program is recognised by its
  header and *emulated* (``controller.ControlScript``); any other URScript is refused with a
  logged message, never executed;
* **29990** a local control channel (``control.py``): faults on demand, state, events, stats.

The arm is a speed-limited kinematic tool point (``arm.py``), or with ``--twin`` the MuJoCo twin's
wrist. It must run in its own process: ur_rtde's constructors hold the GIL while they wait for
the controller, so a server thread in the client's process would freeze (``EmulatorProcess``
starts one for tests).

Modules: ``rtde`` (wire format), ``arm``, ``controller`` (state, program, faults, events),
``servers`` (sockets), ``control`` (the control channel and its client).
"""

from __future__ import annotations

import selectors
import subprocess
import sys

from teachtool.rig.ur_emulator.control import ControlClient, ControlOps
from teachtool.rig.ur_emulator.controller import HOME_POSE, Controller
from teachtool.rig.ur_emulator.servers import (CONTROL_PORT, DASHBOARD_PORT, RTDE_PORT,
                                               SCRIPT_PORT, Servers)


class EmulatorProcess:
    """``teachtool ur-emulator`` in a child process, with a control-channel client.

    with EmulatorProcess() as emu:
        emu.call("protective_stop")
    """

    def __init__(self, *args: str, host: str = "127.0.0.1", control_port: int = CONTROL_PORT,
                 start_timeout_s: float = 30.0, env: dict | None = None):
        self.host, self.control_port = host, control_port
        cmd = [sys.executable, "-m", "teachtool", "ur-emulator", "--host", host,
               "--control-port", str(control_port), "--exit-on-stdin-eof", *args]
        # stdin is a pipe only we hold: if this process dies, the emulator sees EOF and stops.
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=env)
        self.banner = self._readline(start_timeout_s)
        if not self.banner:
            err = self._stop_and_collect()
            raise RuntimeError(f"ur-emulator did not start: {err.strip()[-2000:]}")
        self.client = ControlClient(host, control_port)

    def _readline(self, timeout_s: float) -> str:
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        try:
            if not sel.select(timeout_s):
                return ""
            return self.proc.stdout.readline().strip()
        finally:
            sel.close()

    def call(self, op: str, **kw):
        return self.client.call(op, **kw)

    def _stop_and_collect(self) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        try:
            return self.proc.stderr.read() or ""
        except (OSError, ValueError):
            return ""

    def close(self) -> str:
        """Stop the emulator (SIGTERM, then SIGKILL); returns its stderr."""
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        return self._stop_and_collect()

    def __enter__(self) -> "EmulatorProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["Controller", "ControlOps", "ControlClient", "Servers", "EmulatorProcess",
           "HOME_POSE", "DASHBOARD_PORT", "RTDE_PORT", "SCRIPT_PORT", "CONTROL_PORT"]
