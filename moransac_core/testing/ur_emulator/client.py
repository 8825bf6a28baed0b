"""One accepted connection of the emulator's servers: its socket, a send lock, its recipes."""

from __future__ import annotations

import contextlib
import socket
import threading
from typing import Any

from moransac_core.testing.ur_emulator import protocol as rtde

__all__ = ['Client']


class Client:
    """One accepted connection: its socket, a send lock, and for RTDE its recipes."""

    def __init__(self, kind: str, conn: socket.socket, peer: tuple[Any, ...]) -> None:
        self.kind, self.conn, self.peer = kind, conn, peer
        self.send_lock = threading.Lock()
        self.closed = False
        self.output: rtde.Recipe | None = None
        self.output_period_s = 1.0 / 125.0
        self.next_send = 0.0
        self.inputs: dict[int, rtde.Recipe] = {}
        self.started = False
        self.protocol_version = 0
        #: A stalled connection: None, ``'version'`` (only 'V' answered) or ``'silent'``.
        self.stall: str | None = None

    def send(self, data: bytes) -> bool:
        """Send all of ``data``; False (and closed) when the peer is gone."""
        if self.closed:
            return False
        try:
            with self.send_lock:
                self.conn.sendall(data)
            return True
        except OSError:
            self.close()
            return False

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        with contextlib.suppress(OSError):
            self.conn.shutdown(socket.SHUT_RDWR)
        self.conn.close()
