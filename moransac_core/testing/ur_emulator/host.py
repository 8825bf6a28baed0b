"""
What the emulator's mixins use of the emulator they are part of: declared once.

The mixins are the rtde_server, dashboard, script, cell and faults modules; the emulator is
:class:`~moransac_core.testing.ur_emulator.server.UrEmulator`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

from moransac_core.testing.ur_emulator.model import ControllerState

if TYPE_CHECKING:
    from moransac_core.testing.ur_emulator.client import Client
    from moransac_core.testing.ur_emulator.server import EmulatorConfig

__all__ = ['EmulatorHost']


class EmulatorHost:
    """The emulator's state a mixin reads and changes, always under ``lock``."""

    config: EmulatorConfig
    state: ControllerState
    lock: threading.RLock
    commands: list[tuple[str, tuple[Any, ...], float]]
    now: Callable[[], float]
    _pending_done: bool
    _after_rest: list[Callable[[float], None]]
    # Set by the emulator (server.py):
    scripts: list[str]
    dashboard_log: list[str]
    rtde_log: list[tuple[int, str, int]]
    releases: list[tuple[list[float], bool, float]]
    _clients: list[Client]
    _silent: bool
    _move_hooks: list[tuple[int, float, Callable[[], None]]]
    _registers_in_use: bool
    _move_count: int
    _remote_control: bool
    # Set by the mixins (faults.py, cell.py):
    _inputs_frozen: bool
    _internal_busy: bool
    _contact_watch: list[float] | None

    if TYPE_CHECKING:
        # Methods one part of the emulator defines and another calls (no runtime effect).

        def _chunks(self, client: Client) -> Iterable[bytes]: ...

        def _reply(self, client: Client, data: bytes) -> None: ...

        def _program_stopped(self) -> None: ...

        def _process_cell(self, cmd: int, t: float) -> bool: ...

        def _kick(self, names: object) -> None: ...

        def _cell_output(self, name: str) -> object: ...

        def _resume(self, t: float) -> bool: ...

        def set_protective_stop(self, on: bool = True) -> None: ...

        def power_on(self) -> bool: ...

        def brake_release(self) -> bool: ...
