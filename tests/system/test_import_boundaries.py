"""The import boundaries, checked once for the whole package, in a fresh interpreter per module:
the core never imports Textual, torch or MuJoCo (or a rig SDK); nor do the torch-free parts of
the predictor, the twin's skin model, or building the CLI's parser (``teachtool --help``).

The interpreters are started together (one per module, all at once) and each test reads its
own result, so the check costs about one interpreter start per CPU rather than one per module."""

import os
import subprocess
import sys

import pytest

CORE = [
    "teachtool.types", "teachtool.config", "teachtool.errors", "teachtool.session",
    "teachtool.record", "teachtool.keypoints", "teachtool.template",
    "teachtool.interaction_classes", "teachtool.class_suggestions", "teachtool.synthetic_demo",
    "teachtool.object_geometry",
    "teachtool.replay",
    "teachtool.experiment", "teachtool.recovery", "teachtool.live", "teachtool.report",
    "teachtool.legacy", "teachtool.cli", "teachtool.rig.base", "teachtool.rig.factory",
    "teachtool.predict.decision", "teachtool.predict.dataset", "teachtool.predict.config",
    "teachtool.predict.card", "teachtool.predict.catalog", "teachtool.files",
    "teachtool.rig.safety", "teachtool.rig.twin.skin_model", "teachtool.rig.operator",
    "teachtool.twin_registration",
]
FORBIDDEN = ["textual", "torch", "mujoco", "rtde_control", "rtde_receive", "serial"]
#: What each check runs: import the module (or build the CLI's parser), print what it pulled in.
CHECKS = {m: f"import importlib; importlib.import_module({m!r})" for m in CORE}
CHECKS["the CLI's parser"] = "from teachtool.cli import build_parser; build_parser()"


@pytest.fixture(scope="module")
def results():
    """{check: (returncode, stdout, stderr)}, the interpreters run at most two per CPU at a
    time."""
    out = {}
    names = list(CHECKS)
    width = max(2, 2 * (os.cpu_count() or 1))
    for i in range(0, len(names), width):
        procs = {}
        for name in names[i:i + width]:
            code = (f"import sys\n{CHECKS[name]}\n"
                    f"print(','.join(m for m in {FORBIDDEN!r} if m in sys.modules))\n")
            procs[name] = subprocess.Popen([sys.executable, "-c", code], text=True,
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for name, p in procs.items():
            so, se = p.communicate(timeout=120)
            out[name] = (p.returncode, so, se)
    return out


@pytest.mark.parametrize("check", list(CHECKS))
def test_imports_no_heavy_dependency(results, check):
    rc, so, se = results[check]
    if rc != 0 and "ModuleNotFoundError" in se and check in se:
        pytest.fail(f"{check} does not exist: {se.strip().splitlines()[-1]}")
    assert rc == 0, se
    assert so.strip() == "", f"{check} imports {so.strip()}"
