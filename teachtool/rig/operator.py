"""The third half of a real rig: who resets the scene before a trial and judges its outcome.

Specs (``--operator``, ``RigOptions.operator``):

  ``person``                     the default on a real rig: a person in the lab. Nothing is reset
                                 by the program and nothing is judged: trials stay unlabelled
                                 until ``teachtool label`` (or the Label screen).
  ``emulator:HOST[:PORT]``       the ``ur-emulator --twin`` control channel (default port 29990):
                                 ``prepare_trial`` resets the twin's scene, ``judge`` returns the
                                 twin judge's label.

The twin rig (``--rig twin``) resets and judges itself and takes no operator. ``rig/ur5.py``
knows nothing of operators: the ``Rig`` delegates its ``prepare_trial``/``judge`` to one.
Must not import MuJoCo, ur_rtde, pyserial, torch or Textual.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from teachtool.errors import SpecError
from teachtool.rig.base import RigError

#: The emulator's control port (``teachtool.rig.ur_emulator.servers.CONTROL_PORT``; not imported
#: here so that a real rig never imports the emulator).
DEFAULT_CONTROL_PORT = 29990

OPERATOR_KINDS = ("person", "emulator")


class Operator(ABC):
    """Resets the scene before a trial and judges it after."""

    spec: str = "?"
    #: True when ``prepare_trial`` may move the arm (then the rig waits for a fresh reading).
    moves_arm: bool = False

    def connect(self) -> None:
        """Reach the operator (a no-op for a person). Raises RigError if it cannot."""

    def disconnect(self) -> None:
        """Idempotent."""

    @abstractmethod
    def prepare_trial(self, seed: int, start_pose: np.ndarray | None = None) -> None:
        """Reset the scene for a trial (``seed``: the trial's seed; ``start_pose``: the tool
        pose its trajectory starts at)."""

    @abstractmethod
    def judge(self, trajectory_start_s: float | None = None):
        """``(code, reason, details)`` of the trial just run, or None (not judged).
        ``trajectory_start_s``: rig-clock time of the first trajectory sample."""


class PersonOperator(Operator):
    """A person in the lab: nothing is reset by the program, nothing judged; label by hand."""

    spec = "person"

    def prepare_trial(self, seed: int, start_pose: np.ndarray | None = None) -> None:
        return None

    def judge(self, trajectory_start_s: float | None = None):
        return None


class EmulatorOperator(Operator):
    """The ``ur-emulator --twin`` control channel as the operator: ``prepare_trial`` resets the
    twin's scene (seed, wrist at the start pose) and ``judge`` returns the twin judge's verdict.

    ``clock``: the rig's clock, to tell the emulator how long ago the trajectory started (the two
    processes' clocks have different origins; both follow the wall clock). Its reset places
    the arm (``moves_arm``): the ``Rig`` then waits for a fresh pose reading. ``client_factory``
    (host, port, timeout_s) -> an object with ``call(op, **kw)`` and ``close()`` (default: the
    emulator's ``ControlClient``; tests pass a fake)."""

    moves_arm = True

    def __init__(self, host: str, port: int = DEFAULT_CONTROL_PORT, *, clock=None,
                 timeout_s: float = 10.0, client_factory=None):
        self.host, self.port = host, int(port)
        self.spec = f"emulator:{host}:{self.port}"
        self.clock = clock
        self.timeout_s = float(timeout_s)
        self._factory = client_factory
        self._client = None

    @property
    def where(self) -> str:
        return f"{self.host}:{self.port}"

    def connect(self) -> None:
        if self._client is not None:
            return
        factory = self._factory
        if factory is None:
            from teachtool.rig.ur_emulator.control import ControlClient  # stdlib only

            factory = ControlClient
        try:
            self._client = factory(self.host, self.port, self.timeout_s)
            self._client.call("ping")
        except (OSError, ConnectionError, ValueError) as e:
            self.disconnect()
            raise RigError(f"--operator emulator: cannot reach the ur-emulator control channel "
                           f"at {self.where} ({e}); is 'teachtool ur-emulator --twin' running "
                           "there?") from None

    def disconnect(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            try:
                client.close()
            except OSError:
                pass

    def _call(self, op: str, **kw):
        if self._client is None:
            self.connect()
        try:
            return self._client.call(op, **kw)
        except (OSError, ConnectionError, ValueError) as e:
            self.disconnect()
            raise RigError(f"--operator emulator: the control channel at {self.where} failed "
                           f"during {op} ({e})") from None
        except RuntimeError as e:
            if "unknown op" in str(e):
                raise RigError(f"--operator emulator: the ur-emulator at {self.where} has no "
                               f"{op!r} operation (start it with --twin)") from None
            raise RigError(f"--operator emulator: {op} at {self.where}: {e}") from None

    def prepare_trial(self, seed: int, start_pose: np.ndarray | None = None) -> None:
        pose = None if start_pose is None else [float(v) for v in np.asarray(start_pose)]
        self._call("prepare_trial", seed=int(seed), pose=pose)

    def judge(self, trajectory_start_s: float | None = None):
        kw = {}
        if trajectory_start_s is not None and self.clock is not None:
            kw["ago_s"] = max(float(self.clock.now()) - float(trajectory_start_s), 0.0)
        v = self._call("judge", **kw)
        if v is None:
            return None
        if not isinstance(v, dict) or "label" not in v:
            raise RigError(f"--operator emulator: unexpected judge reply from {self.where}: "
                           f"{v!r}")
        return str(v["label"]), str(v.get("reason", "")), dict(v.get("details") or {})


def parse_operator_spec(spec: str | None) -> tuple[str, str | None, int | None]:
    """``(kind, host, port)`` of an ``--operator`` spec; None means ``person``. Raises
    SpecError (exit 2) naming the spec."""
    if spec is None:
        return "person", None, None
    text = str(spec).strip()
    kind, _, arg = text.partition(":")
    kind = kind.strip().lower()
    if kind == "person":
        if arg:
            raise SpecError(f"--operator {spec!r}: 'person' takes no argument")
        return "person", None, None
    if kind == "emulator":
        host, sep, port_s = (part.strip() for part in arg.partition(":"))
        if not host or ":" in port_s or (sep and not port_s):
            raise SpecError(f"--operator {spec!r}: needs a host: emulator:HOST[:PORT] (e.g. "
                            "emulator:127.0.0.1)")
        port = DEFAULT_CONTROL_PORT
        if port_s:
            try:
                port = int(port_s)
            except ValueError:
                port = -1
            if not 0 < port < 65536:
                raise SpecError(f"--operator {spec!r}: port {port_s!r} is not a port number "
                                "(1..65535)")
        return "emulator", host, port
    raise SpecError(f"--operator {spec!r}: unknown operator; known: person, "
                    "emulator:HOST[:PORT]")


def make_operator(spec: str | None, clock=None) -> Operator:
    """The operator a spec names (not connected)."""
    kind, host, port = parse_operator_spec(spec)
    if kind == "emulator":
        return EmulatorOperator(host, port, clock=clock)
    return PersonOperator()
