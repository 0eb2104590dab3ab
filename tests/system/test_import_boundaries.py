"""The import boundaries, checked once for the whole package, in a fresh interpreter per module:
the core never imports Textual, torch or MuJoCo (or a rig SDK); nor do the torch-free parts of
the predictor, the twin's skin model, or building the CLI's parser (``teachtool --help``)."""

import subprocess
import sys

import pytest

CORE = [
    "teachtool.types", "teachtool.config", "teachtool.errors", "teachtool.session",
    "teachtool.record", "teachtool.keypoints", "teachtool.template", "teachtool.class_suggestions",
    "teachtool.synthetic_demo", "teachtool.replay",
    "teachtool.experiment", "teachtool.recovery", "teachtool.live", "teachtool.report",
    "teachtool.legacy", "teachtool.cli", "teachtool.rig.base", "teachtool.rig.factory",
    "teachtool.predict.decision", "teachtool.predict.dataset", "teachtool.predict.config",
    "teachtool.predict.card", "teachtool.predict.catalog", "teachtool.files",
    "teachtool.rig.safety", "teachtool.rig.twin.skin_model",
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


def test_building_the_cli_parser_imports_no_heavy_dependency():
    code = ("import sys; from teachtool.cli import build_parser; build_parser(); "
            f"print(','.join(m for m in {FORBIDDEN!r} if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"the CLI's parser imports {r.stdout.strip()}"
