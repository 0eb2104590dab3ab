"""Pilot's key presses and pauses wait, up to a second each, for the process to go idle
(``textual._wait.wait_for_idle``: less than 1 ms of CPU in 20 ms). While a recorder or a
replay batch runs in its thread the process is never that idle, so every press cost two whole
seconds there: most of these tests' time, and no evidence of anything (the UI itself answers at
once). The cap here is shorter; tests that need a state reached wait for it by condition
(``wait_for``), not by idleness. Snapshot tests keep Textual's own cap, since a screenshot's
moment is what they compare."""

from __future__ import annotations

import functools

import pytest

IDLE_CAP_S = 0.2


@pytest.fixture(autouse=True)
def _short_idle_wait(request, monkeypatch):
    if "snapshot" in request.module.__name__:
        yield
        return
    import textual._wait
    import textual.app
    import textual.pilot

    capped = functools.partial(textual._wait.wait_for_idle, max_sleep=IDLE_CAP_S)
    monkeypatch.setattr(textual.app, "wait_for_idle", capped)
    monkeypatch.setattr(textual.pilot, "wait_for_idle", capped)
    yield
