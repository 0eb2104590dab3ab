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
