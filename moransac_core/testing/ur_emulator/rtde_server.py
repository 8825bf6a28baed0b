"""
The RTDE server of :class:`~moransac_core.testing.ur_emulator.server.UrEmulator`.

Protocol version 2, each client with its own output recipe and input recipes; the data
packages it streams and the inputs it applies (outputs, the speed slider, the registers).
"""

from __future__ import annotations

import logging
import struct

from moransac_core.testing.ur_emulator import protocol as rtde
from moransac_core.testing.ur_emulator.client import Client
from moransac_core.testing.ur_emulator.host import EmulatorHost
from moransac_core.testing.ur_emulator.model import CONFIGURABLE_BIT_OFFSET, TOOL_BIT_OFFSET

__all__ = ['RtdeServerMixin']

log = logging.getLogger(__name__)


class RtdeServerMixin(EmulatorHost):
    """RTDE packages in, data packages out."""

    def _serve_rtde(self, client: Client) -> None:
        reader = rtde.PackageReader()
        for data in self._chunks(client):
            if self._silent:
                continue
            try:
                for kind, payload in reader.feed(data):
                    self.rtde_log.append((client.peer[1], chr(kind) if 32 <= kind < 127
                                          else f'\\x{kind:02x}', len(payload)))
                    if client.stall == 'silent' or (
                            client.stall == 'version' and kind != rtde.REQUEST_PROTOCOL_VERSION):
                        continue  # stalled after the probe: accepted, never answered
                    self._rtde_package(client, kind, payload)
            except rtde.ProtocolError as error:
                log.warning('UR emulator: RTDE client %s sent a bad package (%s); closing it',
                            client.peer, error)
                self._reply(client, rtde.pack_text_message(f'bad package: {error}'))
                return

    def _rtde_package(self, client: Client, kind: int, payload: bytes) -> None:
        reply: bytes | None = None
        if kind == rtde.REQUEST_PROTOCOL_VERSION:
            version = struct.unpack('>H', payload[:2])[0] if len(payload) >= 2 else 0
            client.protocol_version = version if version in (1, 2) else 0
            reply = bytes([int(version in (1, 2))])
        elif kind == rtde.GET_URCONTROL_VERSION:
            reply = struct.pack('>4I', *self.config.controller_version)
        elif kind == rtde.SETUP_OUTPUTS:
            if len(payload) < 8:
                raise rtde.ProtocolError('output setup without a frequency')
            frequency = struct.unpack('>d', payload[:8])[0]
            recipe = rtde.Recipe(1, rtde.parse_names(payload[8:]), rtde.OUTPUT_VARIABLES)
            if recipe.valid:
                client.output = recipe
                hz = min(frequency if frequency > 0 else 125.0, self.config.max_stream_hz)
                client.output_period_s = 1.0 / hz
            else:
                log.warning('UR emulator: output recipe refused: %s', ', '.join(
                    n for n, t in zip(recipe.names, recipe.types, strict=True)
                    if t == 'NOT_FOUND'))
            reply = recipe.setup_reply()
        elif kind == rtde.SETUP_INPUTS:
            recipe = rtde.Recipe(len(client.inputs) + 1, rtde.parse_names(payload),
                                 rtde.INPUT_VARIABLES)
            if self._registers_in_use:  # a fieldbus adapter owns the input registers
                taken = [i for i, n in enumerate(recipe.names) if '_register' in n]
                for i in taken:
                    recipe.types[i] = 'IN_USE'
                if taken:
                    recipe.valid, recipe.recipe_id = False, 0
            if recipe.valid:
                client.inputs[recipe.recipe_id] = recipe
            reply = recipe.setup_reply()
        elif kind == rtde.START:
            client.started = True
            client.next_send = 0.0
            reply = b'\x01'
        elif kind == rtde.PAUSE:
            client.started = False
            reply = b'\x01'
        elif kind == rtde.DATA_PACKAGE:
            self._input_package(client, payload)
        elif kind == rtde.TEXT_MESSAGE:
            pass
        else:
            log.warning('UR emulator: unknown RTDE package type %d from %s', kind, client.peer)
            return
        if reply is not None:
            self._reply(client, rtde.pack_package(kind, reply))

    def _input_package(self, client: Client, payload: bytes) -> None:
        if not payload:
            raise rtde.ProtocolError('data package without a recipe id')
        recipe = client.inputs.get(payload[0])
        if recipe is None:
            log.warning('UR emulator: data package for unknown input recipe %d', payload[0])
            return
        values = rtde.unpack_values(recipe.types, payload[1:])
        with self.lock:
            if self._inputs_frozen:
                return  # freeze_inputs: received, never applied
            fields = dict(zip(recipe.names, values, strict=True))
            self._kick(fields)
            self._apply_inputs(fields)

    def _apply_inputs(self, fields: dict[str, object]) -> None:
        state = self.state
        suction_before = state.output_bit(self.config.vacuum.suction_output_bit)
        held = state.vacuum_since is not None
        for prefix, offset in (('standard', 0), ('configurable', CONFIGURABLE_BIT_OFFSET),
                               ('tool', TOOL_BIT_OFFSET)):
            mask = fields.get(f'{prefix}_digital_output_mask')
            if mask:
                state.set_output_bits(offset, int(mask),  # type: ignore[call-overload]
                                      int(fields.get(f'{prefix}_digital_output', 0)))  # type: ignore[call-overload]
        if int(fields.get('speed_slider_mask', 0)) & 1:  # type: ignore[call-overload]
            state.speed_slider = float(fields['speed_slider_fraction'])  # type: ignore[arg-type]
        analog_mask = int(fields.get('standard_analog_output_mask', 0))  # type: ignore[call-overload]
        for i in (0, 1):
            if analog_mask >> i & 1:
                state.analog_outputs[i] = float(fields[f'standard_analog_output_{i}'])  # type: ignore[arg-type]
        for name, value in fields.items():
            if name.startswith('input_int_register_'):
                state.input_int[int(name.rsplit('_', 1)[1])] = int(value)  # type: ignore[call-overload]
            elif name.startswith('input_double_register_'):
                state.input_double[int(name.rsplit('_', 1)[1])] = float(value)  # type: ignore[arg-type]
            elif name.startswith('input_bit_register_'):
                state.input_bits[int(name.rsplit('_', 1)[1])] = bool(value)
            elif name.startswith('input_bit_registers'):
                base = 0 if name.endswith('0_to_31') else 32
                for i in range(32):
                    state.input_bits[base + i] = bool(int(value) >> i & 1)  # type: ignore[call-overload]
        if suction_before and not state.output_bit(self.config.vacuum.suction_output_bit):
            self.releases.append((list(state.pose), held, self.now()))

    def _output_value(self, name: str, kind: str) -> object:
        state = self.state
        cell = self._cell_output(name)
        if cell is not None:
            return cell
        if name.startswith('output_int_register_'):
            return state.output_int[int(name.rsplit('_', 1)[1])]
        if name.startswith('output_double_register_'):
            return state.output_double[int(name.rsplit('_', 1)[1])]
        if name.startswith('input_int_register_'):
            return state.input_int[int(name.rsplit('_', 1)[1])]
        if name.startswith('input_double_register_'):
            return state.input_double[int(name.rsplit('_', 1)[1])]
        if name.endswith('_bit_registers0_to_31') or name.endswith('_bit_registers32_to_63'):
            bits = state.output_bits if name.startswith('output') else state.input_bits
            base = 0 if name.endswith('0_to_31') else 32
            return sum(int(bits[base + i]) << i for i in range(32))
        if '_bit_register_' in name:
            bits = state.output_bits if name.startswith('output') else state.input_bits
            return bits[int(name.rsplit('_', 1)[1])]
        values = {
            'timestamp': self.now(),
            'actual_TCP_pose': state.pose,
            'target_TCP_pose': state.move.target if state.move is not None else state.pose,
            'actual_q': state.q,
            'target_q': state.q,
            'actual_digital_input_bits': state.digital_input_bits,
            'actual_digital_output_bits': state.digital_output_bits,
            'robot_mode': state.robot_mode,
            'safety_mode': state.safety_mode,
            'safety_status': state.safety_mode,
            'runtime_state': state.runtime_state,
            'robot_status_bits': state.robot_status_bits,
            'safety_status_bits': state.safety_status_bits,
            'standard_analog_input0': state.analog_inputs[0],
            'standard_analog_input1': state.analog_inputs[1],
            'standard_analog_output0': state.analog_outputs[0],
            'standard_analog_output1': state.analog_outputs[1],
            'speed_scaling': 1.0,
            'target_speed_fraction': state.speed_slider,
            'joint_mode': [253] * 6,
            'actual_main_voltage': 48.0,
            'actual_robot_voltage': 48.0,
        }
        if name in values:
            return values[name]
        if kind.startswith('VECTOR'):
            width = int(rtde.TYPE_FORMATS[kind][0])
            return [0.0 if kind.endswith('D') else 0] * width
        return False if kind == 'BOOL' else 0.0 if kind == 'DOUBLE' else 0

    def _data_package(self, recipe: rtde.Recipe) -> bytes:
        values = [self._output_value(n, t) for n, t in zip(recipe.names, recipe.types,
                                                           strict=True)]
        return rtde.pack_package(rtde.DATA_PACKAGE,
                                 bytes([recipe.recipe_id]) + rtde.pack_values(recipe.types,
                                                                              values))
