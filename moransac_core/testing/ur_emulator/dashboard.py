"""
The dashboard server (port 29999) of the emulator.

The dashboard of :class:`~moransac_core.testing.ur_emulator.server.UrEmulator`: the commands
ur_rtde and an operator's tools send, answered as PolyScope 3.x does.
"""

from __future__ import annotations

import logging

from moransac_core.testing.ur_emulator.client import Client
from moransac_core.testing.ur_emulator.host import EmulatorHost
from moransac_core.testing.ur_emulator.safety import (
    ROBOT_MODE_NAMES,
    SAFETY_MODE_NAMES,
    RuntimeState,
)

__all__ = ['LOCAL_MODE_REFUSAL', 'DashboardMixin']

log = logging.getLogger(__name__)

#: The dashboard commands an e-Series in Local mode refuses: those that run, stop or power the
#: arm or load a program (UR: "Remote Control" is a prerequisite for them).
_REMOTE_ONLY = ('play', 'stop', 'pause', 'power on', 'power off', 'brake release', 'shutdown',
                'unlock protective stop', 'restart safety')
#: The emulator's answer to them in Local mode (its own words: a driver should read anything
#: but the command's success answer as a refusal).
LOCAL_MODE_REFUSAL = 'Command is not allowed due to the robot being in local control'


class DashboardMixin(EmulatorHost):
    """Dashboard lines in, PolyScope answers out."""

    def _serve_dashboard(self, client: Client) -> None:
        self._reply(client, b'Connected: Universal Robots Dashboard Server\n')
        buffer = b''
        for data in self._chunks(client):
            buffer += data
            while b'\n' in buffer:
                line, buffer = buffer.split(b'\n', 1)
                command = line.decode(errors='replace').strip()
                self.dashboard_log.append(command)
                answer = self._dashboard_answer(command)
                self._reply(client, answer.encode() + b'\n')
                if command == 'quit':
                    return

    def set_remote_control(self, on: bool) -> None:
        """Switch between Remote Control (True) and Local mode, as the pendant's toggle does."""
        with self.lock:
            self._remote_control = bool(on)
        log.warning('UR emulator: %s', 'Remote Control' if on else 'Local mode')

    def _dashboard_answer(self, command: str) -> str:
        state = self.state
        with self.lock:
            lowered = command.lower()
            if not self._remote_control and (lowered in _REMOTE_ONLY
                                             or lowered.startswith('load ')):
                return LOCAL_MODE_REFUSAL
            if lowered == 'running':
                return f'Program running: {str(state.program_running).lower()}'
            if lowered == 'polyscopeversion':
                return self.config.polyscope_version
            if lowered == 'robotmode':
                return f'Robotmode: {ROBOT_MODE_NAMES.get(state.robot_mode, "RUNNING")}'
            if lowered in ('safetystatus', 'safetymode'):
                name = SAFETY_MODE_NAMES.get(state.safety_mode, 'NORMAL')
                return f'{command[:6].capitalize()}{command[6:].lower()}: {name}'
            if lowered == 'programstate':
                runtime = state.runtime_state
                if runtime == RuntimeState.PLAYING:
                    return 'PLAYING rtde_control'
                if runtime == RuntimeState.PAUSED:
                    return 'PAUSED rtde_control'
                return 'STOPPED <unnamed>'
            if lowered == 'play':
                resumed = state.paused and self._resume(self.now())
                return 'Starting program' if resumed else 'Failed to execute: Play'
            if lowered == 'is in remote control':
                return str(self._remote_control).lower()
            if lowered == 'get serial number':  # ur_rtde asks a PolyScope 5.6 and later
                return '20205500001'
            if lowered == 'stop':
                state.freeze(self.now())
                state.program_running = state.paused = False
                self._pending_done = False
                self._after_rest.clear()
                self._program_stopped()
                return 'Stopped'
            if lowered == 'pause':
                state.freeze(self.now())
                return 'Pausing program'
            if lowered == 'unlock protective stop':
                if state.protective_stopped:
                    self.set_protective_stop(False)
                return 'Protective stop releasing'
            if lowered == 'close safety popup':
                return 'closing safety popup'
            if lowered == 'power on':
                self.power_on()
                return 'Powering on'
            if lowered == 'brake release':
                self.brake_release()
                return 'Brake releasing'
            if lowered == 'quit':
                return 'Disconnected'
        return f"could not understand: '{command}'"
