"""RTDE wire format (protocol version 2) and the names ur_rtde's recipes use.

Big-endian packets ``>HB`` (size including the 3-byte header, type) followed by a payload. Field
types are those of the RTDE guide; ``Recipe`` pre-computes one ``struct`` format per recipe so a
500 Hz stream packs a data package with one call.
"""

from __future__ import annotations

import struct

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

HEADER = struct.Struct(">HB")

#: RTDE type -> (struct code, number of values).
FMT = {"BOOL": ("?", 1), "UINT8": ("B", 1), "UINT32": ("I", 1), "UINT64": ("Q", 1),
       "INT32": ("i", 1), "DOUBLE": ("d", 1), "VECTOR3D": ("3d", 3), "VECTOR6D": ("6d", 6),
       "VECTOR6INT32": ("6i", 6), "VECTOR6UINT32": ("6I", 6)}

OUTPUT_TYPES = {
    "timestamp": "DOUBLE", "target_q": "VECTOR6D", "target_qd": "VECTOR6D",
    "target_qdd": "VECTOR6D", "target_current": "VECTOR6D", "target_moment": "VECTOR6D",
    "actual_q": "VECTOR6D", "actual_qd": "VECTOR6D", "actual_current": "VECTOR6D",
    "joint_control_output": "VECTOR6D", "actual_TCP_pose": "VECTOR6D",
    "actual_TCP_speed": "VECTOR6D", "actual_TCP_force": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D", "target_TCP_speed": "VECTOR6D",
    "actual_digital_input_bits": "UINT64", "joint_temperatures": "VECTOR6D",
    "actual_execution_time": "DOUBLE", "robot_mode": "INT32", "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32", "safety_status": "INT32", "actual_tool_accelerometer": "VECTOR3D",
    "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE", "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": "VECTOR6D",
    "actual_digital_output_bits": "UINT64", "runtime_state": "UINT32",
    "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32", "standard_analog_input0": "DOUBLE",
    "standard_analog_input1": "DOUBLE", "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE", "io_current": "DOUBLE", "tool_mode": "UINT32",
    "ft_raw_wrench": "VECTOR6D", "payload": "DOUBLE", "payload_cog": "VECTOR3D",
    "payload_inertia": "VECTOR6D", "output_bit_registers0_to_31": "UINT32",
    "output_bit_registers32_to_63": "UINT32", "tool_analog_input_types": "UINT32",
    "tool_analog_input0": "DOUBLE", "tool_analog_input1": "DOUBLE",
    "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "tcp_force_scalar": "DOUBLE",
}
INPUT_TYPES = {
    "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "external_force_torque": "VECTOR6D", "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
}
for _i in range(48):
    OUTPUT_TYPES[f"output_int_register_{_i}"] = "INT32"
    OUTPUT_TYPES[f"output_double_register_{_i}"] = "DOUBLE"
    INPUT_TYPES[f"input_int_register_{_i}"] = "INT32"
    INPUT_TYPES[f"input_double_register_{_i}"] = "DOUBLE"
for _i in range(64, 128):
    OUTPUT_TYPES[f"output_bit_register_{_i}"] = "BOOL"
    INPUT_TYPES[f"input_bit_register_{_i}"] = "BOOL"

# robot_mode, safety_mode, runtime_state values (RTDE guide)
ROBOT_POWER_OFF, ROBOT_IDLE, ROBOT_RUNNING = 3, 5, 7
SAFETY_NORMAL, SAFETY_PROTECTIVE_STOP, SAFETY_ROBOT_EMERGENCY_STOP = 1, 3, 7
RUNTIME_STOPPED, RUNTIME_PLAYING = 1, 2
# safety_status_bits: 0 normal, 1 reduced, 2 protective stop, 3 recovery, 4 safeguard stop,
# 5 system e-stop, 6 robot e-stop, 7 emergency stopped, 8 violation, 9 fault, 10 stopped by safety.

#: ur_rtde's RTDE::RobotCommand::Type codes (checked against 1.6.5 for those teachtool uses).
CMD_NAMES = {
    0: "NO_CMD", 1: "MOVEJ", 2: "MOVEJ_IK", 3: "MOVEL", 4: "MOVEL_FK", 6: "FORCE_MODE",
    7: "FORCE_MODE_STOP", 8: "ZERO_FT_SENSOR", 9: "SPEEDJ", 10: "SPEEDL", 11: "SERVOJ",
    12: "SERVOC", 15: "SPEED_STOP", 16: "SERVO_STOP", 17: "SET_PAYLOAD", 18: "TEACH_MODE",
    19: "END_TEACH_MODE", 24: "SERVOL", 29: "SET_TCP", 31: "PROTECTIVE_STOP", 33: "STOPL",
    34: "STOPJ", 35: "SET_WATCHDOG", 52: "FREEDRIVE_MODE", 53: "END_FREEDRIVE_MODE",
    255: "STOP_SCRIPT",
}
#: Commands the script runs without signalling "done" (the client does not wait for them).
REALTIME_CMDS = {6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71}
#: Motion commands refused while teach/freedrive mode is on.
MOTION_CMDS = {1, 2, 3, 4, 9, 10, 11, 12, 24, 45}


class Recipe:
    """An output or input recipe: field names, their types and one packed struct."""

    def __init__(self, rid: int, names: list[str], table: dict):
        self.id = rid
        self.names = names
        self.types = [table.get(n, "NOT_FOUND") for n in names]
        self.valid = "NOT_FOUND" not in self.types
        self.sizes = [FMT[t][1] for t in self.types] if self.valid else []
        self.struct = struct.Struct(">B" + "".join(FMT[t][0] for t in self.types)) \
            if self.valid else None

    def pack(self, values: list) -> bytes:
        flat = [self.id]
        for v, n in zip(values, self.sizes):
            if n == 1:
                flat.append(v)
            else:
                flat.extend(v)
        return self.struct.pack(*flat)

    def unpack(self, payload: bytes) -> dict:
        flat = self.struct.unpack(payload[: self.struct.size])
        out, i = {}, 1
        for name, n in zip(self.names, self.sizes):
            out[name] = flat[i] if n == 1 else list(flat[i:i + n])
            i += n
        return out


def packet(kind: int, payload: bytes = b"") -> bytes:
    return HEADER.pack(len(payload) + 3, kind) + payload
