"""
What the emulator's mixins (the rtde_server, dashboard, script, cell and faults modules) use
of the
:class:`~moransac_core.testing.ur_emulator.server.UrEmulator` they are part of: declared once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

from moransac_core.testing.ur_emulator.model import ControllerState

if TYPE_CHECKING:
    from moransac_core.testing.ur_emulator.server import EmulatorConfig

__all__ = ['EmulatorHost']


class EmulatorHost:
    """The emulator's state a mixin reads and changes, always under ``lock``."""

    config: EmulatorConfig
    state: ControllerState
    lock: threading.RLock
    commands: list[tuple[str, tuple, float]]
    now: Callable[[], float]
    _pending_done: bool
    _after_rest: list[Callable[[float], None]]
