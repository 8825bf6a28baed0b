"""
The script ports and the model of ur_rtde's control script in the emulator.

The emulator is :class:`~moransac_core.testing.ur_emulator.server.UrEmulator`: programs
received on 30002/30003, the register handshake (``output_int_register_0`` 1 ready, 2 done;
``input_int_register_0`` the command; pose, speed and acceleration in the input double
registers), ``movel`` and ``stopl``.
"""

from __future__ import annotations

import logging
import re

from moransac_core.testing.ur_emulator.client import Client
from moransac_core.testing.ur_emulator.host import EmulatorHost
from moransac_core.testing.ur_emulator.model import LinearMove
from moransac_core.testing.ur_emulator.safety import RobotMode

__all__ = ['CMD_MOVEL', 'CMD_NONE', 'CMD_STOPL', 'CMD_STOP_SCRIPT', 'DONE', 'READY', 'ScriptMixin']

log = logging.getLogger(__name__)

#: ur_rtde control script commands (``input_int_register_0``) the model runs.
CMD_NONE, CMD_MOVEL, CMD_STOPL, CMD_STOP_SCRIPT = 0, 3, 33, 255
#: Commands the script processes and at once signals ready (servo, speed, force modes,
#: tool contact and the other real-time queries; the list of ur_rtde 1.6.5's main loop).
_STREAMING_CMDS = frozenset({6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71})
#: ``output_int_register_0`` values of the handshake.
READY, DONE = 1, 2


class ScriptMixin(EmulatorHost):
    """URScript in; the control script model, one pass a tick."""

    def _serve_script(self, client: Client) -> None:
        buffer = ''
        for data in self._chunks(client):
            buffer += data.decode(errors='replace')
            while True:
                script, buffer = _split_script(buffer)
                if script is None:
                    break
                self._run_script(script)

    def _run_script(self, script: str) -> None:
        self.scripts.append(script)
        with self.lock:
            if not self._remote_control:
                log.warning('UR emulator: Local mode: a program sent over the network is not '
                            'run: %.60r', script)
                return
            state = self.state
            # A new program replaces the one running: its move stops.
            state.freeze(self.now())
            if 'rtde_cmd()' not in script:
                log.info('UR emulator: a script other than the control script ran: %.60r',
                         script)
                state.program_running = False
                return
            blocked = (state.protective_stopped or state.safety.emergency is not None
                       or state.robot_mode != RobotMode.RUNNING
                       or (state.safety.bits_override is not None and state.safety.holds_arm))
            if blocked:
                log.warning('UR emulator: the control script cannot start (safety mode %d, '
                            'robot mode %d)', state.safety_mode, state.robot_mode)
                state.program_running = False
                return
            offsets = re.findall(r'reg_offset_(int|float)\s*=\s*(\d+)', script)
            values = {kind: int(value) for kind, value in offsets}
            self._int_offset = values.get('int', 0)
            self._double_offset = values.get('float', 0)
            self._executing_cmd = False
            self._pending_done = False
            self._after_rest.clear()
            self._program_stopped()  # the old program's watchdog and contact watch end
            state.output_int[self._int_offset] = READY
            state.program_running = True
            state.paused = state.safety.safeguard  # starts paused behind an open safeguard
        log.info('UR emulator: control script running (register offset %d)', self._int_offset)

    def _script_step(self, t: float) -> None:
        """One pass of the control script's main loop (ur_rtde's ``rtde_control.script``)."""
        state = self.state
        if not state.program_running or state.paused:
            return
        ready = self._int_offset
        while state.move is None and self._after_rest:
            self._after_rest.pop(0)(t)  # the next step of a stop, then a move
        if self._pending_done and state.move is None and not self._after_rest:
            self._signal_done()  # the blocking movel (or stopl, or contact move) returned
        if self._internal_busy:
            return  # the main loop runs the script's internal contact command
        cmd = state.input_int[self._int_offset]
        if cmd in _STREAMING_CMDS:
            self._process(cmd, t)
            state.output_int[ready] = READY
        elif cmd == CMD_NONE:
            self._executing_cmd = False
            if not self._pending_done:
                state.output_int[ready] = READY
        elif not self._executing_cmd:
            self._executing_cmd = True
            self._process(cmd, t)

    def _process(self, cmd: int, t: float) -> None:
        state = self.state
        i, d = self._int_offset, self._double_offset
        if cmd == CMD_MOVEL:
            target = [state.input_double[d + k] for k in range(6)]
            speed, accel = state.input_double[d + 6], state.input_double[d + 7]
            asynchronous = state.input_int[i + 1] == 1
            state.freeze(t)
            self._after_rest.clear()
            self._contact_watch = None
            state.move = LinearMove(list(state.pose), target, speed, accel, t,
                                    scale=state.speed_slider)
            self._move_count += 1
            self.commands.append(('movel', (tuple(target), speed, accel, asynchronous), t))
            self._pending_done = True
            if asynchronous:
                self._signal_done()
        elif cmd == CMD_STOPL:
            decel, asynchronous = state.input_double[d], state.input_int[i + 1] == 1
            state.decelerate(t, decel)
            self._after_rest.clear()
            self._contact_watch = None
            self.commands.append(('stopl', (decel,), t))
            if asynchronous or state.move is None:
                self._signal_done()
            else:
                self._pending_done = True  # stopl returns once the arm is at rest
        elif cmd == CMD_STOP_SCRIPT:
            state.freeze(t)
            state.program_running = False
            self._program_stopped()
            self.commands.append(('stop_script', (), t))
        elif self._process_cell(cmd, t):
            pass
        else:
            self.commands.append((f'cmd {cmd}', (), t))
            if cmd not in _STREAMING_CMDS:
                self._signal_done()

    def _signal_done(self) -> None:
        self.state.output_int[self._int_offset] = DONE
        self._pending_done = False

    def _run_move_hooks(self, t: float) -> None:
        move = self.state.move
        if not isinstance(move, LinearMove) or not self._move_hooks:
            return
        fraction = move.fraction(t)
        due = [h for h in self._move_hooks if h[0] == self._move_count and fraction >= h[1]]
        self._move_hooks = [h for h in self._move_hooks if h not in due]
        for _, _, action in due:
            try:
                action()
            except Exception as error:
                log.warning('UR emulator: move hook failed: %s', error)


def _split_script(buffer: str) -> tuple[str | None, str]:
    """
    Take one whole program from ``buffer``.

    A ``def name():`` ... ``end`` block (with an optional ``run program`` line), or one line of
    script outside a definition.
    """
    stripped = buffer.lstrip()
    if not stripped:
        return None, ''
    if not (stripped.startswith('def ') or stripped.startswith('sec ')):
        if '\n' not in stripped:
            return None, buffer
        line, rest = stripped.split('\n', 1)
        return line, rest
    match = re.search(r'^end[ \t]*\r?\n(?:[ \t]*run program[ \t]*\r?\n)?', stripped, re.M)
    if match is None:
        return None, buffer
    return stripped[:match.end()], stripped[match.end():]
