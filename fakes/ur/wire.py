"""RTDE wire format as a UR controller speaks it (big-endian; UR's RTDE guide, protocol version 2).

Only the facts ``ur_rtde`` relies on are encoded here: the package header, the request types, the
variable name → type table (with the sizes the client decodes) and the packers built from a recipe.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

__all__ = ["HEADER", "RTDE_REQUEST_PROTOCOL_VERSION", "RTDE_GET_URCONTROL_VERSION", "RTDE_TEXT_MESSAGE",
           "RTDE_DATA_PACKAGE", "RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS", "RTDE_CONTROL_PACKAGE_SETUP_INPUTS",
           "RTDE_CONTROL_PACKAGE_START", "RTDE_CONTROL_PACKAGE_PAUSE", "TYPE_FORMAT", "output_type",
           "input_type", "Recipe", "pack", "text_message"]

HEADER = struct.Struct(">HB")
RTDE_REQUEST_PROTOCOL_VERSION = 86  # 'V'
RTDE_GET_URCONTROL_VERSION = 118  # 'v'
RTDE_TEXT_MESSAGE = 77  # 'M'
RTDE_DATA_PACKAGE = 85  # 'U'
RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS = 79  # 'O'
RTDE_CONTROL_PACKAGE_SETUP_INPUTS = 73  # 'I'
RTDE_CONTROL_PACKAGE_START = 83  # 'S'
RTDE_CONTROL_PACKAGE_PAUSE = 80  # 'P'

TYPE_FORMAT = {"BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
               "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I"}
TYPE_LENGTH = {"BOOL": 1, "UINT8": 1, "UINT32": 1, "UINT64": 1, "INT32": 1, "DOUBLE": 1,
               "VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}

_OUTPUTS: dict[str, str] = {
    "timestamp": "DOUBLE", "target_q": "VECTOR6D", "target_qd": "VECTOR6D", "target_qdd": "VECTOR6D",
    "target_current": "VECTOR6D", "target_moment": "VECTOR6D", "actual_q": "VECTOR6D", "actual_qd": "VECTOR6D",
    "actual_current": "VECTOR6D", "actual_current_window": "VECTOR6D", "joint_control_output": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D", "actual_TCP_speed": "VECTOR6D", "actual_TCP_force": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D", "target_TCP_speed": "VECTOR6D", "actual_digital_input_bits": "UINT64",
    "joint_temperatures": "VECTOR6D", "actual_execution_time": "DOUBLE", "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32", "safety_mode": "INT32", "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D", "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE",
    "actual_momentum": "DOUBLE", "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": "VECTOR6D", "actual_digital_output_bits": "UINT64",
    "runtime_state": "UINT32", "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32", "analog_io_types": "UINT32",
    "standard_analog_input0": "DOUBLE", "standard_analog_input1": "DOUBLE", "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE", "io_current": "DOUBLE", "euromap67_input_bits": "UINT32",
    "euromap67_output_bits": "UINT32", "euromap67_24V_voltage": "DOUBLE", "euromap67_24V_current": "DOUBLE",
    "tool_mode": "UINT32", "tool_analog_input_types": "UINT32", "tool_analog_input0": "DOUBLE",
    "tool_analog_input1": "DOUBLE", "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "tcp_force_scalar": "DOUBLE", "output_bit_registers0_to_31": "UINT32",
    "output_bit_registers32_to_63": "UINT32", "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32", "actual_current_as_torque": "VECTOR6D", "ft_raw_wrench": "VECTOR6D",
    "payload": "DOUBLE", "payload_cog": "VECTOR3D", "payload_inertia": "VECTOR6D",
    "script_control_line": "UINT32", "speed_slider_mask": "UINT32",
}
_INPUTS: dict[str, str] = {
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE", "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8", "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8", "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": "VECTOR6D",
}
_REG = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")


def _register_type(name: str, direction: str) -> str | None:
    m = _REG.match(name)
    if not m or m.group(1) != direction:
        return None
    index = int(m.group(3))
    if m.group(2) == "bit":
        return "BOOL" if 64 <= index <= 127 else None
    if index > 47:
        return None
    return "INT32" if m.group(2) == "int" else "DOUBLE"


def output_type(name: str) -> str | None:
    """The RTDE type of an output variable (input registers may be read back too), or None if unknown."""
    return _OUTPUTS.get(name) or _register_type(name, "output") or _register_type(name, "input")


def input_type(name: str) -> str | None:
    return _INPUTS.get(name) or _register_type(name, "input")


@dataclass(frozen=True)
class Recipe:
    """One setup recipe: its id, variable names and their types, and a precompiled struct."""

    id: int
    names: tuple[str, ...]
    types: tuple[str, ...]
    struct: struct.Struct

    @classmethod
    def build(cls, recipe_id: int, names: list[str], types: list[str]) -> "Recipe":
        fmt = ">B" + "".join(TYPE_FORMAT[t] for t in types)
        return cls(recipe_id, tuple(names), tuple(types), struct.Struct(fmt))

    def unpack(self, payload: bytes) -> dict[str, object]:
        """Values of an input data package (payload without the 3-byte header)."""
        flat = self.struct.unpack(payload)[1:]
        out: dict[str, object] = {}
        i = 0
        for name, typ in zip(self.names, self.types):
            n = TYPE_LENGTH[typ]
            out[name] = flat[i] if n == 1 else tuple(flat[i:i + n])
            i += n
        return out


def pack(ptype: int, payload: bytes = b"") -> bytes:
    return HEADER.pack(len(payload) + 3, ptype) + payload


def text_message(message: str, source: str = "fakes.ur", level: int = 3) -> bytes:
    m, s = message.encode()[:255], source.encode()[:255]
    return pack(RTDE_TEXT_MESSAGE, bytes([len(m)]) + m + bytes([len(s)]) + s + bytes([level]))
