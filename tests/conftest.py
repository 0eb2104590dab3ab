"""The one conftest of the suite: puts ``tests/`` on the import path (for ``fakes``, the one
module of fakes and builders) and marks every test with its layer, from its folder:

- ``core`` (``tests/unit``): the core modules in process, no MuJoCo, no Textual pilot, no
  subprocess of the program; seconds in all. ``python -m pytest -m core`` runs this lane alone.
- ``tui`` (``tests/tui``): the terminal UI driven headless (Textual's pilot, snapshots) or in tmux.
- ``system`` (``tests/system``): the program as a whole: the CLI, the MuJoCo twin, the UR5
  stand-in, the skin on a pseudo-terminal, the predictor trained with torch, import boundaries.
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
