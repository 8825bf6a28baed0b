"""
The RTDE wire format: package headers, the variable type table, recipes and data packages.

A package is ``uint16 size`` (big-endian, header included) ``uint8 type`` and a payload. The
types are the letters of Universal Robots' RTDE guide (protocol version 2): ``'V'`` request
protocol version, ``'v'`` get controller version, ``'O'`` setup outputs (a ``double``
frequency, then comma-separated variable names), ``'I'`` setup inputs (comma-separated names),
``'S'`` start, ``'P'`` pause, ``'U'`` data package (``uint8`` recipe id, then the recipe's
values, big-endian), ``'M'`` text message. A setup is answered with the recipe id and the
comma-separated types, ``NOT_FOUND`` for an unknown name (and recipe id 0 when any is).

Everything here is pure: bytes in, values out.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence

__all__ = [
    'DATA_PACKAGE', 'GET_URCONTROL_VERSION', 'HEADER', 'INPUT_VARIABLES', 'MAX_PACKAGE',
    'OUTPUT_VARIABLES', 'PAUSE', 'REQUEST_PROTOCOL_VERSION', 'SETUP_INPUTS', 'SETUP_OUTPUTS',
    'START', 'TEXT_MESSAGE', 'TYPE_FORMATS', 'PackageReader', 'ProtocolError', 'Recipe',
    'pack_package', 'pack_text_message', 'pack_values', 'parse_names', 'unpack_values',
]

HEADER = struct.Struct('>HB')
MAX_PACKAGE = 0xFFFF

#: Package types (the ASCII letters of the RTDE guide).
REQUEST_PROTOCOL_VERSION = ord('V')
GET_URCONTROL_VERSION = ord('v')
TEXT_MESSAGE = ord('M')
DATA_PACKAGE = ord('U')
SETUP_OUTPUTS = ord('O')
SETUP_INPUTS = ord('I')
START = ord('S')
PAUSE = ord('P')

#: struct format of each RTDE type (big-endian is added when packing).
TYPE_FORMATS = {
    'BOOL': '?',
    'UINT8': 'B',
    'UINT32': 'I',
    'UINT64': 'Q',
    'INT32': 'i',
    'DOUBLE': 'd',
    'VECTOR3D': '3d',
    'VECTOR6D': '6d',
    'VECTOR6INT32': '6i',
    'VECTOR6UINT32': '6I',
}


def _registers(prefix: str) -> dict[str, str]:
    names = {f'{prefix}_bit_registers0_to_31': 'UINT32',
             f'{prefix}_bit_registers32_to_63': 'UINT32'}
    names.update({f'{prefix}_bit_register_{i}': 'BOOL' for i in range(64, 128)})
    names.update({f'{prefix}_int_register_{i}': 'INT32' for i in range(48)})
    names.update({f'{prefix}_double_register_{i}': 'DOUBLE' for i in range(48)})
    return names


_VECTOR6D_OUTPUTS = (
    'target_q', 'target_qd', 'target_qdd', 'target_current', 'target_moment', 'actual_q',
    'actual_qd', 'actual_current', 'actual_current_window', 'joint_control_output',
    'actual_TCP_pose', 'actual_TCP_speed', 'actual_TCP_force', 'target_TCP_pose',
    'target_TCP_speed', 'joint_temperatures', 'actual_joint_voltage', 'payload_inertia',
    'ft_raw_wrench', 'actual_current_as_torque', 'tcp_offset',
)
_DOUBLE_OUTPUTS = (
    'timestamp', 'actual_execution_time', 'speed_scaling', 'target_speed_fraction',
    'actual_momentum', 'actual_main_voltage', 'actual_robot_voltage', 'actual_robot_current',
    'standard_analog_input0', 'standard_analog_input1', 'standard_analog_output0',
    'standard_analog_output1', 'io_current', 'euromap67_24V_voltage', 'euromap67_24V_current',
    'tool_analog_input0', 'tool_analog_input1', 'tool_output_current', 'tool_temperature',
    'tcp_force_scalar', 'payload', 'joint_position_deviation_ratio',
    'collision_detection_ratio',
)

#: Every output variable the emulator knows, with its RTDE type.
OUTPUT_VARIABLES: dict[str, str] = {
    **{name: 'VECTOR6D' for name in _VECTOR6D_OUTPUTS},
    **{name: 'DOUBLE' for name in _DOUBLE_OUTPUTS},
    'actual_digital_input_bits': 'UINT64',
    'actual_digital_output_bits': 'UINT64',
    'robot_mode': 'INT32',
    'joint_mode': 'VECTOR6INT32',
    'safety_mode': 'INT32',
    'safety_status': 'INT32',
    'actual_tool_accelerometer': 'VECTOR3D',
    'elbow_position': 'VECTOR3D',
    'elbow_velocity': 'VECTOR3D',
    'payload_cog': 'VECTOR3D',
    'runtime_state': 'UINT32',
    'robot_status_bits': 'UINT32',
    'safety_status_bits': 'UINT32',
    'analog_io_types': 'UINT32',
    'euromap67_input_bits': 'UINT32',
    'euromap67_output_bits': 'UINT32',
    'tool_mode': 'UINT32',
    'tool_analog_input_types': 'UINT32',
    'tool_output_voltage': 'INT32',
    'tool_output_mode': 'UINT8',
    'tool_digital_output0_mode': 'UINT8',
    'tool_digital_output1_mode': 'UINT8',
    'script_control_line': 'UINT32',
    **_registers('output'),
    **_registers('input'),
}

#: Every input variable the emulator accepts, with its RTDE type.
INPUT_VARIABLES: dict[str, str] = {
    'speed_slider_mask': 'UINT32',
    'speed_slider_fraction': 'DOUBLE',
    'standard_digital_output_mask': 'UINT8',
    'standard_digital_output': 'UINT8',
    'configurable_digital_output_mask': 'UINT8',
    'configurable_digital_output': 'UINT8',
    'tool_digital_output_mask': 'UINT8',
    'tool_digital_output': 'UINT8',
    'standard_analog_output_mask': 'UINT8',
    'standard_analog_output_type': 'UINT8',
    'standard_analog_output_0': 'DOUBLE',
    'standard_analog_output_1': 'DOUBLE',
    'external_force_torque': 'VECTOR6D',
    **_registers('input'),
}


class ProtocolError(ValueError):
    """A package that cannot be parsed (bad header, short payload, unknown type)."""


def pack_package(kind: int, payload: bytes = b'') -> bytes:
    """Return one package: header (size, type) and payload."""
    size = HEADER.size + len(payload)
    if size > MAX_PACKAGE:
        raise ProtocolError(f'package of {size} bytes exceeds {MAX_PACKAGE}')
    return HEADER.pack(size, kind) + payload


def pack_text_message(text: str, source: str = 'emulator', level: int = 1) -> bytes:
    """Pack an ``'M'`` package (protocol 2: message length, message, source len, source, level)."""
    message, origin = text.encode()[:255], source.encode()[:255]
    payload = (bytes([len(message)]) + message + bytes([len(origin)]) + origin
               + bytes([level]))
    return pack_package(TEXT_MESSAGE, payload)


def _format(types: Sequence[str]) -> str:
    try:
        return '>' + ''.join(TYPE_FORMATS[t] for t in types)
    except KeyError as error:
        raise ProtocolError(f'unknown RTDE type {error.args[0]!r}') from error


def pack_values(types: Sequence[str], values: Sequence[object]) -> bytes:
    """Pack one value a type (vectors as sequences) in RTDE order, big-endian."""
    flat: list[object] = []
    for kind, value in zip(types, values, strict=True):
        if kind.startswith('VECTOR'):
            flat.extend(value)  # type: ignore[arg-type]
        else:
            flat.append(value)
    return struct.pack(_format(types), *flat)


def unpack_values(types: Sequence[str], payload: bytes) -> list[object]:
    """Return a recipe's values from its packed payload; ProtocolError when the size is wrong."""
    fmt = _format(types)
    if struct.calcsize(fmt) != len(payload):
        raise ProtocolError(f'data package of {len(payload)} bytes, the recipe needs '
                            f'{struct.calcsize(fmt)}')
    flat = list(struct.unpack(fmt, payload))
    values: list[object] = []
    for kind in types:
        width = int(TYPE_FORMATS[kind][0]) if TYPE_FORMATS[kind][0].isdigit() else 1
        values.append(flat[:width] if kind.startswith('VECTOR') else flat[0])
        del flat[:width]
    return values


class Recipe:
    """
    One output or input recipe: its id, variable names and their types.

    Parameters
    ----------
    recipe_id : 1-255 (0 marks a refused recipe).
    names : the variables, in package order.
    table : name to type (:data:`OUTPUT_VARIABLES` or :data:`INPUT_VARIABLES`).

    """

    def __init__(self, recipe_id: int, names: Sequence[str], table: dict[str, str]) -> None:
        self.names = [name.strip() for name in names if name.strip()]
        self.types = [table.get(name, 'NOT_FOUND') for name in self.names]
        self.valid = bool(self.names) and 'NOT_FOUND' not in self.types
        self.recipe_id = recipe_id if self.valid else 0

    def setup_reply(self) -> bytes:
        """Return the payload answering the setup: recipe id, comma-separated types."""
        return bytes([self.recipe_id]) + ','.join(self.types).encode()


def parse_names(payload: bytes) -> list[str]:
    """Comma-separated variable names (a trailing comma and whitespace allowed)."""
    try:
        text = payload.decode('ascii')
    except UnicodeDecodeError as error:
        raise ProtocolError('variable names are not ASCII') from error
    return [name.strip() for name in text.split(',') if name.strip()]


class PackageReader:
    """Accumulates bytes from a stream and yields whole packages as ``(type, payload)``."""

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> Iterator[tuple[int, bytes]]:
        """
        Add ``data`` and yield every complete package.

        Raises ProtocolError on a header whose size is below the header's own (the stream
        cannot be resynchronised after that).
        """
        self._buffer.extend(data)
        while len(self._buffer) >= HEADER.size:
            size, kind = HEADER.unpack_from(self._buffer)
            if size < HEADER.size:
                raise ProtocolError(f'package size {size} is below the header size')
            if len(self._buffer) < size:
                return
            payload = bytes(self._buffer[HEADER.size:size])
            del self._buffer[:size]
            yield kind, payload
