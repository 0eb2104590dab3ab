"""``teachtool ui`` options reach the UI's settings and every rig the UI builds: the rig config
file (a UR5's limits and options) and the temperature."""

from __future__ import annotations


def ui_settings(argv):
    from teachtool.cli import build_parser
    from teachtool.commands.ui import settings_from_args

    return settings_from_args(build_parser().parse_args(["ui", *argv]))


def test_ui_rig_config_reaches_the_arm(tmp_path):
    """``teachtool ui --rig-config FILE``: the limits in FILE are the ones the UR5 the UI builds
    applies, for the Teach screen's rig and the Replay screen's alike."""
    from teachtool.tui.app import default_rig_factory
    from teachtool.tui.screen_replay import default_replay_rig_factory

    p = tmp_path / "rig.toml"
    p.write_text("[ur5]\nstale_timeout_s = 0.2\n[ur5.safety]\nmax_perturbation_m = 0.004\n")
    st = ui_settings(["--arm", "ur5:192.0.2.10", "--skin", "serial:/dev/null",
                      "--rig-config", str(p)])
    assert st.rig_config == str(p)
    assert st.safety_limits().max_perturbation_m == 0.004
    for rig in (default_rig_factory(st)(), default_replay_rig_factory(st)("sphere:60:34")):
        assert rig.arm.limits.max_perturbation_m == 0.004  # built, never connected
        assert rig.arm.stale_timeout_s == 0.2


def test_ui_temperature_zero_is_kept():
    assert ui_settings(["--temperature-c", "0"]).temperature_c == 0.0
    assert ui_settings([]).temperature_c == 22.0
