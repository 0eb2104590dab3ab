"""The emulator's local control channel: faults on demand, state, events and stats.

Protocol: TCP on the emulator's host (default 127.0.0.1:29990), one JSON object per line each
way. Request ``{"op": NAME, ...arguments}``; reply ``{"ok": RESULT}`` or ``{"error": TEXT}``.

Operations (``ControlOps.OPS``):

* ``state`` - pose, arm mode, robot/safety mode, program running, watchdog, faults on.
* ``events`` ``{since: SEQ, kinds: [..]}`` - the event log after sequence number ``since``.
* ``stats`` - counters (connections, commands run, kicks, overwritten commands, faults...).
* ``protective_stop`` / ``unlock_protective_stop`` - as the arm hitting something / the pendant.
* ``emergency_stop`` / ``release_emergency_stop`` ``{power_on: true}``.
* ``pendant_stop`` - the program stopped from the pendant.
* ``drop_link`` ``{down_s: 1.0}`` - close every RTDE, dashboard and script connection and refuse
  new ones for ``down_s`` seconds (a pulled cable, plugged back in).
* ``freeze_timestamp`` ``{on: bool}`` - data packages keep coming with a stale timestamp.
* ``drop_inputs`` ``{on: bool}`` - input packages are ignored (a frozen client: no kicks).
* ``hand_guide`` ``{pose: [6]}`` - move the tool by hand; only while teach/freedrive is on.
* ``set_pose`` ``{pose: [6]}`` - place the tool (setup only).
* ``reset`` ``{pose: [6]?}`` - stop the program, clear every fault, tool at home.
* ``ping`` - true.
"""

from __future__ import annotations

import json
import socket

from teachtool.rig.ur_emulator.controller import Controller


class ControlOps:
    OPS = ("state", "events", "stats", "protective_stop", "unlock_protective_stop",
           "emergency_stop", "release_emergency_stop", "pendant_stop", "drop_link",
           "freeze_timestamp", "drop_inputs", "hand_guide", "set_pose", "reset", "ping")

    def __init__(self, controller: Controller, extra: dict | None = None):
        self.c = controller
        self.extra = dict(extra or {})  # more operations (the twin's operator)

    def call(self, op: str, **kw):
        if op in self.extra:
            return self.extra[op](**kw)
        if op not in self.OPS:
            raise ValueError(f"unknown op {op!r}; known: {', '.join(self.OPS + tuple(self.extra))}")
        return getattr(self, "op_" + op)(**kw)

    def op_ping(self):
        return True

    def op_state(self):
        return self.c.state()

    def op_events(self, since: int = 0, kinds=None):
        return self.c.events_since(int(since), set(kinds) if kinds else None)

    def op_stats(self):
        return dict(self.c.stats)

    def op_protective_stop(self):
        self.c.protective_stop("injected through the control channel")
        return True

    def op_unlock_protective_stop(self):
        return self.c.unlock_protective_stop()

    def op_emergency_stop(self):
        self.c.emergency_stop()
        return True

    def op_release_emergency_stop(self, power_on: bool = True):
        self.c.release_emergency_stop(bool(power_on))
        return True

    def op_pendant_stop(self):
        self.c.pendant_stop()
        return True

    def op_drop_link(self, down_s: float = 1.0):
        return self.c.on_drop_link(down_s=float(down_s)) if self.c.on_drop_link else 0

    def op_freeze_timestamp(self, on: bool = True):
        with self.c.lock:
            self.c.frozen_ts = self.c.now() if on else None
        self.c.log("freeze_timestamp", on=bool(on))
        return True

    def op_drop_inputs(self, on: bool = True):
        with self.c.lock:
            self.c.drop_inputs = bool(on)
        self.c.log("drop_inputs", on=bool(on))
        return True

    def op_hand_guide(self, pose):
        self.c.hand_guide(pose)
        return True

    def op_set_pose(self, pose):
        with self.c.lock:
            self.c.arm.place(pose)
        return True

    def op_reset(self, pose=None):
        self.c.reset(pose)
        return self.c.last_seq


class ControlClient:
    """Client of the control channel (for tests and the ``--operator emulator:HOST`` half)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 29990, timeout_s: float = 10.0):
        self.host, self.port = host, port
        self._s = socket.create_connection((host, port), timeout=timeout_s)
        self._f = self._s.makefile("rwb", buffering=0)

    def call(self, op: str, **kw):
        self._f.write((json.dumps({"op": op, **kw}) + "\n").encode())
        line = self._f.readline()
        if not line:
            raise ConnectionError(f"ur-emulator control channel {self.host}:{self.port} closed")
        rep = json.loads(line)
        if "error" in rep:
            raise RuntimeError(f"ur-emulator: {rep['error']}")
        return rep["ok"]

    def close(self) -> None:
        try:
            self._s.close()
        except OSError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
