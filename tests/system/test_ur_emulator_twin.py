"""``ur-emulator --twin`` wiring, in process (no sockets, so it never competes with the session
emulator of test_ur_emulator.py for the fixed ports): the emulated control program drives the
twin's wrist, and teach mode hands it to the scripted operator."""

from __future__ import annotations

import time

import numpy as np

from teachtool.rig.ur_emulator import Controller
from teachtool.rig.ur_emulator.twin import LiveSkinSource, TwinWristArm, make_twin, twin_ops

PROGRAM = "def rtde_control():\n  # float register offset\n0\n  rtde_set_watchdog()\nend"


def command(ctl, code, doubles=()):
    ctl.write_inputs(4, {"input_int_register_0": code,
                         **{f"input_double_register_{i}": v for i, v in enumerate(doubles)}})
    ctl.tick()
    ctl.write_inputs(4, {"input_int_register_0": 0})
    ctl.tick()


def test_teach_mode_hands_the_twin_wrist_to_the_scripted_operator_and_servoL_moves_it():
    rig = make_twin(seed=3)
    try:
        arm = TwinWristArm(rig, demo="scripted", seed=3)
        ctl = Controller(arm=arm, pose=arm.pose)
        ctl.upload(30003, PROGRAM)
        assert ctl.state()["program_running"]
        start = np.array(arm.pose)
        command(ctl, 18)  # teachMode
        assert arm.mode == "teach" and arm.demos_started == 1
        end = time.monotonic() + 20
        while time.monotonic() < end and np.abs(np.array(arm.pose) - start).max() < 0.005:
            ctl.tick()
            time.sleep(0.01)
        assert np.abs(np.array(arm.pose) - start).max() >= 0.005  # the operator moves it
        command(ctl, 19)  # endTeachMode
        assert arm.mode == "idle" and not rig.arm.free_drive_active
        here = np.array(arm.pose)
        target = here + [0.0, 0.0, 0.01, 0.0, 0.0, 0.0]
        command(ctl, 24, [*target, 0.0, 0.0, 0.5, 0.1, 300.0])  # servoL, 0.5 s
        end = time.monotonic() + 20
        while time.monotonic() < end and abs(arm.pose[2] - target[2]) > 0.002:
            ctl.tick()
            time.sleep(0.01)
        assert abs(arm.pose[2] - target[2]) <= 0.002
        assert twin_ops(rig, arm, ctl)["prepare_trial"](seed=4)
        frame = LiveSkinSource(rig).next()
        assert frame is not None and frame.shape == (32,)
    finally:
        rig.disconnect()
