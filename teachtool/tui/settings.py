"""Settings of the terminal UI: where sessions live, which rig to connect, how often to refresh.

Plain data (no Textual import) so the CLI can build it before paying for the UI's imports, and
tests can build it with fixed seeds and a fixed clock.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from teachtool.types import DEFAULT_OBJECT, ObjectSpec


def _utc_now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


@dataclass
class UiSettings:
    """What the UI needs to know at start.

    sessions_dir: folder of sessions (``teachtool.config.sessions_dir``).
    models_dir: folder of models (None: ``teachtool.config.models_dir()``).
    rig / arm / skin: rig spec strings as on the command line (``twin``, ``ur5:HOST``,
        ``serial:PORT``); the Teach screen connects them through ``rig_factory``.
    seed: seeds the twin (posture variation, skin noise) and its scripted demonstration.
    object: object on the plate (twin), also the default object of new sessions.
    temperature_c: ambient temperature the twin's skin sees, °C.
    realtime: pace the twin like a real rig (wall clock). The UI defaults to True; tests use
        False (fast mode: simulated time advances only as fast as the recorder samples).
    rig_config: the rig config TOML (``--rig-config``): a UR5's options and safety limits, the
        twin's limits; it reaches every rig the UI builds (Teach and Replay alike).
    operator: who resets and judges a real rig's trials (``--operator``: None/"person" or
        "emulator:HOST[:PORT]"); reaches every rig the UI builds.
    session: name or path of the session to open at start (None: the sample session, else the
        newest one).
    poll_hz: how often the live displays ask the rig for its newest reading (Hz, 10-30).
    now: the clock used for default session names and "today" (injectable for snapshots).
    hangup_exit: on SIGHUP/SIGTERM, exit the process after cleaning up (the real program);
        tests that drive the app in-process set False.
    cursor_blink: blink the text cursor in dialogs (snapshots turn it off).
    """

    sessions_dir: Path = Path("sessions")
    models_dir: Path | None = None
    rig: str = "twin"
    arm: str | None = None
    skin: str | None = None
    seed: int = 0
    object: ObjectSpec = DEFAULT_OBJECT
    temperature_c: float = 22.0
    realtime: bool = True
    rig_config: str | None = None
    operator: str | None = None
    session: str | None = None
    poll_hz: float = 15.0
    now: Callable[[], _dt.datetime] = field(default=_utc_now)
    hangup_exit: bool = True
    cursor_blink: bool = True

    @property
    def rig_label(self) -> str:
        """The rig as one string for display ("twin", "ur5:HOST+serial:PORT")."""
        arm = self.arm or self.rig
        skin = self.skin or self.rig
        return arm if arm == skin else f"{arm}+{skin}"

    def rig_options(self, object_spec: str | ObjectSpec | None = None):
        """The factory options of the UI's rig, with ``object_spec`` on the plate (default:
        the settings' object)."""
        from teachtool.rig.base import RigOptions

        obj = self.object if object_spec is None else ObjectSpec.parse(str(object_spec)) \
            if not isinstance(object_spec, ObjectSpec) else object_spec
        return RigOptions(seed=self.seed, object=obj, temperature_c=self.temperature_c,
                          realtime=self.realtime, rig_config=self.rig_config,
                          operator=self.operator)

    def batch_rig_options(self) -> dict:
        """The rig as a batch record keeps it (``teachtool.batches.RECORDED_OPTIONS``: the
        ``teachtool trials`` rig options, the rig config as an absolute path), so that
        ``teachtool trials SESSION --resume`` continues a Replay-screen batch on the same rig."""
        import os

        return {"rig": self.rig, "arm": self.arm, "skin": self.skin,
                "temperature_c": float(self.temperature_c), "realtime": bool(self.realtime),
                "rig_config": os.path.abspath(self.rig_config) if self.rig_config else None}

    def build_rig(self, object_spec: str | ObjectSpec | None = None):
        """The one rig factory of the UI: builds (not connects) the settings' rig."""
        from teachtool.rig.factory import make_rig

        return make_rig(self.rig, self.arm, self.skin, options=self.rig_options(object_spec))

    def safety_limits(self):
        """The limits the settings' arm will apply (from ``rig_config``, else the defaults)."""
        from teachtool.rig.factory import limits_for

        return limits_for(self.arm or self.rig, self.rig_options())
