"""--rig-config: a TOML file of real-arm options and safety limits reaches the UR5 backend, and a
bad file is refused with a message naming it before anything connects."""

from teachtool.cli import main
from teachtool.rig.factory import load_rig_config


def test_rig_config_loads_limits(tmp_path):
    p = tmp_path / "rig.toml"
    p.write_text("[ur5]\nstale_timeout_s = 0.2\n[ur5.safety]\nmax_speed_m_s = 0.25\n")
    extra = load_rig_config(p)
    assert extra["ur5"]["stale_timeout_s"] == 0.2
    assert extra["ur5"]["limits"].max_speed_m_s == 0.25
    assert load_rig_config(None) == {}


def test_bad_rig_config_is_refused_naming_the_file(tmp_path, capsys):
    p = tmp_path / "rig.toml"
    p.write_text("[ur5]\nbogus = 1\n")
    rc = main(["--sessions-dir", str(tmp_path / "s"), "record", "--arm", "ur5:127.0.0.1",
               "--rig-config", str(p), "--session", "x", "--duration", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and str(p) in err and "bogus" in err


def test_twin_limits_come_from_the_rig_config_too(tmp_path):
    from teachtool.rig.base import RigOptions
    from teachtool.rig.factory import limits_for
    from teachtool.rig.safety import DEFAULT_LIMITS

    p = tmp_path / "rig.toml"
    p.write_text("[twin.safety]\nmax_perturbation_m = 0.003\n")
    assert limits_for("twin", RigOptions(rig_config=str(p))).max_perturbation_m == 0.003
    # without a file the twin applies the same defaults as a UR5, its workspace cut to the box
    # its scene covers (a plan outside it is refused before motion, not mid-trial)
    from dataclasses import replace

    from teachtool.rig.safety import TWIN_WORKSPACE_M

    assert limits_for("ur5:x", RigOptions()) == DEFAULT_LIMITS
    assert limits_for("twin", RigOptions()) == replace(
        DEFAULT_LIMITS, workspace_min_m=(-0.40, -0.40, 0.05), workspace_max_m=(0.40, 0.40, 0.45))
    assert TWIN_WORKSPACE_M[2] == (0.0, 0.45)


def test_trials_refuse_a_radius_beyond_the_limit_before_any_trial(tmp_path, capsys):
    from fakes import make_session

    root = tmp_path / "sessions"
    make_session(root, "s")
    rc = main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--perturb-mm", "15"])
    assert rc == 2 and "max_perturbation_m" in capsys.readouterr().err
    p = tmp_path / "rig.toml"
    p.write_text("[twin.safety]\nmax_perturbation_m = 0.003\n")
    rc = main(["--sessions-dir", str(root), "trials", "s", "--n", "1", "--perturb-mm", "5",
               "--rig-config", str(p)])
    assert rc == 2 and "3.00 mm" in capsys.readouterr().err
    assert not (root / "s" / "trials").exists() or not any((root / "s" / "trials").iterdir())


def test_a_typo_in_the_twin_table_is_refused(tmp_path):
    import pytest

    from teachtool.errors import FileFormatError

    p = tmp_path / "rig.toml"
    p.write_text("[twin.safty]\nmax_perturbation_m = 0.003\n")
    with pytest.raises(FileFormatError, match=r"\[twin\]: unknown option\(s\) safty"):
        load_rig_config(p)
