"""``check-rig``'s read-only probe of a UR controller: ``probe(host)`` uses only the receive
interface (which uploads no program) and the dashboard server (read-only queries), and measures
the RTDE rate. Imports ``teachtool.rig.base`` and ``teachtool.rig.ur5.sdk`` only; must not import
``teachtool.rig.ur5.arm`` (the probe never builds a control interface), the package itself,
MuJoCo, pyserial, torch or Textual.
"""

from __future__ import annotations

import logging
import time

from teachtool.rig.base import RigFault
from teachtool.rig.ur5 import sdk
from teachtool.rig.ur5.sdk import RTDEInterfaces, _sdk_output_to_stderr, status_from_receive

log = logging.getLogger("teachtool.rig.ur5")  # one logger for the package, as before the split


def probe(host: str, seconds: float = 0.5, interfaces: RTDEInterfaces | None = None) -> dict:
    """Read what a controller reports without moving anything: only the receive interface (which
    uploads no program) and the dashboard server (read-only queries) are used.

    Returns controller version and model (when the dashboard answers), robot and safety mode,
    stops, and the measured RTDE rate over ``seconds``."""
    ifs = interfaces or sdk.INTERFACES_FACTORY()
    try:
        with _sdk_output_to_stderr():
            rcv = ifs.receive(host, -1.0)
    except Exception as e:
        raise RigFault(f"ur5:{host}: cannot reach the RTDE interface ({e}); check the cable, "
                       "the IP address and that the controller is on") from None
    try:
        t_end = time.monotonic() + seconds
        first = last = float(rcv.getTimestamp())
        n = 0
        while time.monotonic() < t_end:
            ts = float(rcv.getTimestamp())
            if ts > last:
                n += 1
                last = ts
            time.sleep(0.0005)
        rate = n / (last - first) if last > first else None
        out = {"host": host, **status_from_receive(rcv, rate)}
        if rate is None:
            out["problem"] = f"controller timestamp did not advance in {seconds} s"
    finally:
        try:
            rcv.disconnect()
        except Exception:
            pass
    out.update(_dashboard_info(host, ifs))
    if out.get("rate_hz"):
        out["controller_kind"] = ("e-Series (500 Hz)" if out["rate_hz"] > 300 else "CB3 (125 Hz)")
    return out


def _dashboard_info(host: str, ifs: RTDEInterfaces) -> dict:
    if ifs.dashboard is None:
        return {}
    info: dict = {}
    try:
        with _sdk_output_to_stderr():
            db = ifs.dashboard(host)
            db.connect()
        try:
            for key, call in (("controller_version", "polyscopeVersion"),
                              ("robot_model", "getRobotModel"),
                              ("serial_number", "getSerialNumber")):
                try:
                    info[key] = str(getattr(db, call)()).strip()
                except Exception as e:  # older controllers lack some queries
                    info[key] = None
                    log.debug("dashboard %s: %s", call, e)
        finally:
            db.disconnect()
    except Exception as e:
        info["dashboard_error"] = str(e)
    return info
