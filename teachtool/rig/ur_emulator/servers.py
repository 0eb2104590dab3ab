"""The emulator's sockets: dashboard (29999), RTDE (30004), the script port (30003) and the
local control channel (JSON lines, default 29990). One thread per connection plus one per RTDE
stream and the controller's cycle thread; every loop ends when ``Servers.close()`` runs.
"""

from __future__ import annotations

import json
import struct
import socket
import threading
import time

from teachtool.rig.ur_emulator import rtde
from teachtool.rig.ur_emulator.controller import Controller

DASHBOARD_PORT, RTDE_PORT, SCRIPT_PORT, CONTROL_PORT = 29999, 30004, 30003, 29990


class Servers:
    """Serve ``controller`` on ``host``. ``start()`` binds every port (raises OSError if one is
    taken) and starts the cycle thread; ``close()`` closes every socket and joins the threads."""

    def __init__(self, controller: Controller, host: str = "127.0.0.1",
                 dashboard_port: int = DASHBOARD_PORT, rtde_port: int = RTDE_PORT,
                 script_port: int = SCRIPT_PORT, control_port: int | None = CONTROL_PORT,
                 control_ops=None):
        self.c = controller
        self.host = host
        self.ports = {"dashboard": dashboard_port, "rtde": rtde_port, "script": script_port}
        if control_port:
            self.ports["control"] = control_port
        self.control_ops = control_ops  # ControlOps: the control channel's operations
        self._stop = threading.Event()
        self._down_until = 0.0
        self._listeners: list[socket.socket] = []
        self._clients: dict[socket.socket, str] = {}
        self._clients_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        controller.on_drop_link = self.drop_link

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "Servers":
        handlers = {"dashboard": self._dashboard, "rtde": self._rtde, "script": self._script,
                    "control": self._control}
        try:
            for name, port in self.ports.items():
                ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                ls.bind((self.host, port))
                ls.listen(16)
                ls.settimeout(0.2)
                self._listeners.append(ls)
                self._spawn(self._accept_loop, ls, name, handlers[name])
        except OSError:
            self.close()
            raise
        self._spawn(self._cycle_loop)
        return self

    def close(self) -> None:
        self._stop.set()
        for s in self._listeners:
            _close(s)
        self.drop_link(log=False)
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._threads.clear()

    def wait(self, timeout: float | None = None) -> bool:
        return self._stop.wait(timeout)

    def _spawn(self, fn, *args) -> None:
        t = threading.Thread(target=fn, args=args, daemon=True,
                             name=f"ur-emulator-{getattr(fn, '__name__', 'worker')}")
        t.start()
        self._threads.append(t)
        self._threads = [x for x in self._threads if x.is_alive() or x is t]

    def drop_link(self, log: bool = True, ports=("rtde", "dashboard", "script"),
                  down_s: float = 0.0) -> int:
        """Close every client connection (the control channel's own stays up); for ``down_s``
        seconds after, connections are refused too (the cable stays out)."""
        if down_s > 0:
            self._down_until = time.monotonic() + float(down_s)
        with self._clients_lock:
            victims = [s for s, name in self._clients.items() if name in ports]
        for s in victims:
            _close(s)
        if log:
            self.c.log("link_dropped", connections=len(victims), down_s=down_s)
        return len(victims)

    def _accept_loop(self, ls: socket.socket, name: str, handler) -> None:
        while not self._stop.is_set():
            try:
                s, addr = ls.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            if name != "control" and time.monotonic() < self._down_until:
                _close(s)  # the link is down: nothing gets through
                continue
            try:
                s.settimeout(None)
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                _close(s)
                continue
            with self._clients_lock:
                self._clients[s] = name
            if name != "control":
                self.c.stats[f"connections.{name}"] += 1
                self.c.log("connect", port=self.ports[name], server=name)
            self._spawn(self._serve, s, name, handler)

    def _serve(self, s: socket.socket, name: str, handler) -> None:
        try:
            handler(s)
        except (OSError, ConnectionError, ValueError, UnicodeDecodeError):
            pass
        finally:
            with self._clients_lock:
                self._clients.pop(s, None)
            _close(s)
            if name != "control":
                self.c.log("disconnect", server=name)

    def _cycle_loop(self) -> None:
        dt = self.c.dt
        nxt = time.monotonic()
        while not self._stop.is_set():
            self.c.tick()
            nxt += dt
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.5:  # far behind (suspended): don't try to catch up
                nxt = time.monotonic()

    # ------------------------------------------------------------------ dashboard
    def _dashboard(self, s: socket.socket) -> None:
        f = s.makefile("rwb", buffering=0)
        f.write(b"Connected: Universal Robots Dashboard Server\n")
        while not self._stop.is_set():
            raw = f.readline()
            if not raw:
                return
            line = raw.decode(errors="replace").strip()
            reply = self.dashboard_reply(line)
            self.c.log("dashboard", cmd=line, reply=reply)
            f.write((reply + "\n").encode())
            if line == "quit":
                return

    def dashboard_reply(self, line: str) -> str:
        c = self.c
        v = ".".join(map(str, c.version))
        with c.lock:
            running = c.runtime_state == rtde.RUNTIME_PLAYING
            modes = {3: "POWER_OFF", 5: "IDLE", 7: "RUNNING"}
            safety = {1: "NORMAL", 3: "PROTECTIVE_STOP", 7: "ROBOT_EMERGENCY_STOP"}
            if line == "PolyscopeVersion":
                return f"URSoftware {v} (emulated by teachtool)"
            if line == "version":
                return v
            if line == "get serial number":
                return "20185500001"
            if line == "get robot model":
                return "UR5"
            if line == "robotmode":
                return "Robotmode: " + modes.get(c.robot_mode, str(c.robot_mode))
            if line in ("safetymode", "safetystatus"):
                return line.capitalize() + ": " + safety.get(c.safety_mode, str(c.safety_mode))
            if line == "programState":
                return ("PLAYING" if running else "STOPPED") + " rtde_control"
            if line == "running":
                return f"Program running: {'true' if running else 'false'}"
            if line == "is in remote control":
                return "true"
            if line == "stop":
                c.end_script("dashboard stop")
                return "Stopped"
            if line == "unlock protective stop":
                if c.unlock_protective_stop():
                    return "Protective stop releasing"
                return "Cannot unlock protective stop until 5s after occurrence. Always " \
                       "inspect cause of protective stop before unlocking"
            if line == "power on":
                if not c.estop:
                    c.robot_mode = max(c.robot_mode, rtde.ROBOT_IDLE)
                return "Powering on"
            if line == "brake release":
                if not c.estop and c.robot_mode >= rtde.ROBOT_IDLE:
                    c.robot_mode = rtde.ROBOT_RUNNING
                return "Brake releasing"
            if line == "power off":
                c.end_script("power off")
                c.robot_mode = rtde.ROBOT_POWER_OFF
                return "Powering off"
            if line in ("close safety popup", "close popup"):
                return "closing safety popup" if "safety" in line else "closing popup"
            if line == "quit":
                return "Disconnected"
        return f"could not understand: '{line}'"

    # ------------------------------------------------------------------ script port
    def _script(self, s: socket.socket) -> None:
        """Collect URScript text; each complete top-level program (``def name():`` .. an
        unindented ``end``) is handed to the controller, which emulates or refuses it."""
        buf = ""
        port = self.ports["script"]
        while not self._stop.is_set():
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk.decode(errors="replace")
            while True:
                prog, buf = _split_program(buf)
                if prog is None:
                    break
                self.c.upload(port, prog)
        if buf.strip():
            self.c.log("script_refused", port=port, chars=len(buf),
                       why="text that is not a complete program (def ...: ... end)")

    # ------------------------------------------------------------------ RTDE
    def _rtde(self, s: socket.socket) -> None:
        c = self.c
        outputs: dict[int, rtde.Recipe] = {}
        inputs: dict[int, rtde.Recipe] = {}
        wlock = threading.Lock()
        streaming = threading.Event()
        freq = [c.freq]

        def send(kind: int, payload: bytes = b"") -> None:
            with wlock:
                s.sendall(rtde.packet(kind, payload))

        def streamer() -> None:
            period = 1.0 / min(freq[0], c.freq) if freq[0] > 0 else c.dt
            nxt = time.monotonic()
            while streaming.is_set() and not self._stop.is_set():
                with c.lock:
                    pkts = [r.pack(c.output_values(r)) for r in outputs.values()]
                try:
                    for p in pkts:
                        send(rtde.DATA_PACKAGE, p)
                except OSError:
                    return
                nxt += period
                d = nxt - time.monotonic()
                if d > 0:
                    time.sleep(d)
                elif d < -0.5:
                    nxt = time.monotonic()

        buf = b""
        try:
            while not self._stop.is_set():
                while len(buf) < 3:
                    chunk = s.recv(65536)
                    if not chunk:
                        return
                    buf += chunk
                size, kind = rtde.HEADER.unpack(buf[:3])
                if size < 3:
                    raise ValueError(f"bad RTDE packet size {size}")
                while len(buf) < size:
                    chunk = s.recv(65536)
                    if not chunk:
                        return
                    buf += chunk
                payload, buf = buf[3:size], buf[size:]
                if kind == rtde.DATA_PACKAGE:
                    r = inputs.get(payload[0]) if payload else None
                    if r is None or not r.valid or len(payload) < r.struct.size:
                        c.stats["inputs_bad"] += 1
                        continue
                    c.write_inputs(r.id, r.unpack(payload))
                elif kind == rtde.REQUEST_PROTOCOL_VERSION:
                    (ver,) = struct.unpack(">H", payload[:2])
                    c.log("rtde_protocol", version=ver)
                    send(kind, bytes([1 if ver in (1, 2) else 0]))
                elif kind == rtde.GET_URCONTROL_VERSION:
                    send(kind, struct.pack(">IIII", *c.version))
                elif kind == rtde.SETUP_OUTPUTS:
                    (f,) = struct.unpack(">d", payload[:8])
                    names = [n for n in payload[8:].decode().split(",") if n]
                    r = rtde.Recipe(len(outputs) + 1, names, rtde.OUTPUT_TYPES)
                    if r.valid:
                        outputs[r.id] = r
                        freq[0] = f
                    c.log("rtde_output_recipe", recipe=r.id, frequency=f, fields=len(names),
                          valid=r.valid)
                    send(kind, bytes([r.id if r.valid else 0]) + ",".join(r.types).encode())
                elif kind == rtde.SETUP_INPUTS:
                    names = [n for n in payload.decode().split(",") if n]
                    # ur_rtde assumes input recipe ids 1..N in setup order.
                    r = rtde.Recipe(len(inputs) + 1, names, rtde.INPUT_TYPES)
                    inputs[r.id] = r
                    c.stats["input_recipes"] += 1
                    send(kind, bytes([r.id if r.valid else 0]) + ",".join(r.types).encode())
                elif kind == rtde.START:
                    c.log("rtde_start", outputs=len(outputs), inputs=len(inputs))
                    send(kind, b"\x01")  # must precede the first data package
                    if outputs and not streaming.is_set():
                        streaming.set()
                        self._spawn(streamer)
                elif kind == rtde.PAUSE:
                    streaming.clear()
                    c.log("rtde_pause")
                    send(kind, b"\x01")
                else:
                    c.log("rtde_unknown_packet", kind=kind, size=size)
        finally:
            streaming.clear()

    # ------------------------------------------------------------------ control channel
    def _control(self, s: socket.socket) -> None:
        f = s.makefile("rwb", buffering=0)
        while not self._stop.is_set():
            raw = f.readline()
            if not raw:
                return
            try:
                req = json.loads(raw)
                op = req.pop("op")
                out = self.control_ops.call(op, **req)
                reply = {"ok": out}
            except Exception as e:  # noqa: BLE001 - the caller gets the reason
                reply = {"error": f"{type(e).__name__}: {e}"}
            f.write((json.dumps(reply, default=str) + "\n").encode())


def _split_program(buf: str):
    """(program, rest) for the first complete ``def ...:`` .. ``end`` in ``buf``, else
    (None, buf). Text before a ``def`` that is not a program is dropped with the program."""
    start = buf.find("def ")
    if start < 0:
        return None, buf
    i = buf.find("\nend", start)
    while i >= 0:
        j = i + 4
        if j >= len(buf):
            return None, buf
        if buf[j] in "\r\n":
            return buf[start:j], buf[j + 1:]
        i = buf.find("\nend", j)
    return None, buf


def _close(s: socket.socket) -> None:
    try:
        s.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    try:
        s.close()
    except OSError:
        pass
