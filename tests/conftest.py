"""The one conftest of the suite: puts ``tests/`` on the import path (for ``fakes``, the one
module of fakes and builders) and marks every test with its layer, from its folder:

- ``core`` (``tests/unit``): the core modules in process, no MuJoCo, no Textual pilot, no
  subprocess of the program; seconds in all. ``python -m pytest -m core`` runs this lane alone.
- ``tui`` (``tests/tui``): the terminal UI driven headless (Textual's pilot, snapshots) or in tmux.
- ``system`` (``tests/system``): the program as a whole: the CLI, the MuJoCo twin, the UR5
  stand-in, the skin on a pseudo-terminal, the predictor trained with torch, import boundaries.

And it shortens Textual's idle wait in the pilot tests (``_short_idle_wait``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))

LAYERS = {"unit": "core", "tui": "tui", "system": "system"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        try:
            folder = Path(str(item.fspath)).resolve().relative_to(TESTS).parts[0]
        except ValueError:
            continue
        marker = LAYERS.get(folder)
        if marker:
            item.add_marker(getattr(pytest.mark, marker))


#: Pilot's key presses and pauses wait, up to a second each, for the process to go idle
#: (``textual._wait.wait_for_idle``: less than 1 ms of CPU in 20 ms). While a recorder or a
#: replay batch runs in its thread the process is never that idle, so every key press (two such
#: waits) ran into the cap there: most of those tests' time (``pytest --durations``), proving
#: nothing (the UI answers at once).
#: Tests that need a state reached wait for it by condition (their ``wait_for``), not by
#: idleness. Snapshot tests keep Textual's own cap: a screenshot's moment is what they compare.
IDLE_CAP_S = 0.2


@pytest.fixture(autouse=True)
def _short_idle_wait(request, monkeypatch):
    module = request.module.__name__
    if "tui" not in Path(str(request.fspath)).resolve().relative_to(TESTS).parts[:1] \
            or "snapshot" in module:
        yield
        return
    import functools

    import textual._wait
    import textual.app
    import textual.pilot

    capped = functools.partial(textual._wait.wait_for_idle, max_sleep=IDLE_CAP_S)
    monkeypatch.setattr(textual.app, "wait_for_idle", capped)
    monkeypatch.setattr(textual.pilot, "wait_for_idle", capped)
    yield
