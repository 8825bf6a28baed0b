"""
A loopback UR controller for tests and for trying the ur_rtde backend without an arm.

:class:`UrEmulator` listens on 127.0.0.1 on the controller's ports and speaks enough of RTDE
(protocol version 2), the dashboard server and the script port for the real ur_rtde
``RTDEReceiveInterface``, ``RTDEIOInterface`` and ``RTDEControlInterface`` (``moveL``,
``stopL``, ``setTcp``, ``setPayload``, ``setWatchdog``, ``moveUntilContact``, ...) to work
against it; it injects the faults a real cell shows (a dropped link, a silent controller, a
stall after the port probe, frozen inputs, a protective, safeguard or emergency stop, vacuum
never reached or lost). See docs/UR_EMULATOR.md.

* :mod:`~moransac_core.testing.ur_emulator.protocol`: packages, the variable type table, recipes.
* :mod:`~moransac_core.testing.ur_emulator.model`: the controller state, linear moves, the vacuum
  sensor.
* :mod:`~moransac_core.testing.ur_emulator.motion`: stops that brake along the path, ``speedl``,
  pose algebra.
* :mod:`~moransac_core.testing.ur_emulator.safety`: safety bits and modes, robot modes, runtime
  states.
* :mod:`~moransac_core.testing.ur_emulator.faults`: the fault layer: a dropped or silent link,
  protective, safeguard and emergency stops, safety bits, a stall after the probe, frozen
  inputs, vacuum faults, registers in use, the speed slider.
* :mod:`~moransac_core.testing.ur_emulator.cell`: TCP offset, payload, watchdog, contact, force.
* :mod:`~moransac_core.testing.ur_emulator.rtde_server`, :mod:`~.dashboard`, :mod:`~.script`:
  one server a protocol (RTDE, the dashboard, URScript and the control script model), over
  :mod:`~moransac_core.testing.ur_emulator.client` connections.
* :mod:`~moransac_core.testing.ur_emulator.server`: :class:`UrEmulator` (ports, threads, the
  tick loop, what tests read), :class:`EmulatorConfig`.

Run one by hand with ``python -m moransac_core.testing.ur_emulator``. Nothing here imports
ur_rtde, and nothing runs at import.
"""

from moransac_core.testing.ur_emulator.model import ControllerState, LinearMove, VacuumModel
from moransac_core.testing.ur_emulator.server import EmulatorConfig, EmulatorPortError, UrEmulator

__all__ = [
    'ControllerState',
    'EmulatorConfig',
    'EmulatorPortError',
    'LinearMove',
    'UrEmulator',
    'VacuumModel',
]
