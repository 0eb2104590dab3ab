"""The core never imports Textual, torch or MuJoCo (or a rig SDK): checked in a fresh
interpreter per module, as Harlequin does."""

import subprocess
import sys

import pytest

CORE = [
    "teachtool.types", "teachtool.config", "teachtool.errors", "teachtool.session",
    "teachtool.record", "teachtool.keypoints", "teachtool.template", "teachtool.class_suggestions",
    "teachtool.synthetic_demo", "teachtool.replay",
    "teachtool.experiment", "teachtool.recovery", "teachtool.live", "teachtool.report",
    "teachtool.legacy", "teachtool.cli", "teachtool.rig.base", "teachtool.rig.factory",
    "teachtool.predict.decision",
]
FORBIDDEN = ["textual", "torch", "mujoco", "rtde_control", "rtde_receive", "serial"]


@pytest.mark.parametrize("module", CORE)
def test_core_module_imports_no_heavy_dependency(module):
    code = (
        "import importlib, sys\n"
        f"importlib.import_module({module!r})\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    if r.returncode != 0 and "ModuleNotFoundError" in r.stderr and module in r.stderr:
        pytest.fail(f"{module} does not exist: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"{module} imports {r.stdout.strip()}"
