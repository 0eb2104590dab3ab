"""The what-if overrides of benchmarks/tune_twin.py (--hand, --finger, --scene, --plan,
--ramp-in, --shift-until): values land in the right dataclass field with the field's type, and
bad input is a one-line usage error (exit 2) naming the option and field, before any trial runs.
Only the parsing is tested here (no MuJoCo)."""

import importlib.util
from pathlib import Path

import pytest

from teachtool.rig.twin.demo import DEFAULT_PLAN
from teachtool.rig.twin.scene import DEFAULT_HAND, DEFAULT_SCENE

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "tune_twin.py"


@pytest.fixture()
def tt():
    spec = importlib.util.spec_from_file_location("tune_twin_under_test", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # a fresh module: HAND/SCENE/PLAN start as None
    return mod


def test_overrides_set_fields_with_their_types(tt):
    tt._apply_overrides(["rest_jitter_rad=0.01"], ["index.friction=0.3,0.005,0.0002",
                                                   "thumb.friction=0.6,0.005,0.0002"],
                        ["impratio=10", "noslip_iterations=0", "recess_ring_radius_m=0.0075"],
                        ["times_s=0,6.6,7.8,9.3,11.8,15,17.5,20"])
    assert tt.HAND.rest_jitter_rad == 0.01
    assert tt.HAND.finger("index").friction == (0.3, 0.005, 0.0002)
    assert tt.HAND.finger("thumb").friction == (0.6, 0.005, 0.0002)  # None by default
    assert tt.HAND.finger("middle") == DEFAULT_HAND.finger("middle")
    assert tt.SCENE.impratio == 10.0 and tt.SCENE.noslip_iterations == 0
    assert isinstance(tt.SCENE.noslip_iterations, int)
    assert tt.SCENE.recess_ring_radius_m == 0.0075
    assert tt.PLAN.times_s[1] == 6.6 and tt.PLAN.dx_m == DEFAULT_PLAN.dx_m
    # The committed defaults are untouched.
    assert DEFAULT_SCENE.impratio == 3.0 and DEFAULT_HAND.finger("index").friction[0] == 0.22


def test_no_override_leaves_defaults(tt):
    tt._apply_overrides([], [], [], [])
    assert tt.HAND is None and tt.SCENE is None and tt.PLAN is None


@pytest.mark.parametrize("argv, words", [
    (["--hand", "foo=1"], ["--hand", "'foo=1'", "rest_jitter_rad"]),
    (["--hand", "rest_jitter_rad"], ["--hand", "KEY=VALUE"]),
    (["--scene", "impratio=lots"], ["--scene impratio", "'lots'"]),
    (["--plan", "dz_m=0.1,0.2"], ["--plan dz_m", "needs 8"]),
    (["--finger", "pinky.friction=1,1,1"], ["--finger", "thumb, index, middle"]),
    (["--finger", "index.friction=1,2"], ["--finger index friction", "needs 3"]),
    (["--finger", "index.nope=1"], ["--finger index", "'nope=1'"]),
    (["--ramp-in", "0"], ["--ramp-in", "at least 1"]),
    (["--shift-until", "later"], ["--shift-until", "'later'", "carry"]),
])
def test_bad_overrides_are_usage_errors(tt, capsys, argv, words):
    with pytest.raises(SystemExit) as e:
        tt.main(argv + ["--n", "1"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_hand_with_builds_a_variant_and_leaves_the_default(tt):
    """hand_with is what calibrate_adaptation.py and hand_squeeze.py take --hand/--finger with."""
    h = tt.hand_with(["rest_jitter_rad=0"], ["index.base_yaw_rad=-0.07",
                                              "thumb.base_m=0.044,0,-0.0296"])
    assert h.rest_jitter_rad == 0.0
    assert h.finger("index").base_yaw_rad == -0.07
    assert h.finger("thumb").base_m == (0.044, 0.0, -0.0296)
    assert h.finger("middle") == DEFAULT_HAND.finger("middle")
    assert DEFAULT_HAND.finger("thumb").base_m == (0.0396, 0.0, -0.0296)
    assert tt.hand_with([], []) is DEFAULT_HAND
    with pytest.raises(ValueError, match="--finger thumb base_m"):
        tt.hand_with([], ["thumb.base_m=0.044,0"])
