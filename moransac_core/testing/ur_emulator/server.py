"""
:class:`UrEmulator`: a loopback UR controller that the real ur_rtde connects to.

It listens on the controller's ports (ur_rtde's are fixed: RTDE 30004, dashboard 29999,
script 30003, and 30001/30002 answered the same way) and runs the tick loop that advances the
arm and streams each RTDE client its data. The rest is one module a part:

* :mod:`~moransac_core.testing.ur_emulator.rtde_server`: RTDE protocol version 2, any number
  of clients, each with its own output recipe and input recipes;
* :mod:`~moransac_core.testing.ur_emulator.dashboard`: the dashboard server;
* :mod:`~moransac_core.testing.ur_emulator.script`: the script ports and the model of
  ur_rtde's control script, with ``movel`` and ``stopl`` moving the TCP linearly in the
  emulator's clock;
* :mod:`~moransac_core.testing.ur_emulator.cell`: the TCP offset, payload, watchdog and
  contact commands;
* :mod:`~moransac_core.testing.ur_emulator.faults`: the fault layer (a dropped or silent
  link, protective, safeguard and emergency stops, a stall after the port probe, frozen
  inputs, vacuum faults, registers in use, the speed slider).

Every socket is served by a daemon thread; nothing runs until :meth:`UrEmulator.start` (or
``with UrEmulator() as emulator:``), and :meth:`UrEmulator.stop` closes everything.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

from moransac_core.testing.ur_emulator.cell import CellMixin
from moransac_core.testing.ur_emulator.client import Client
from moransac_core.testing.ur_emulator.dashboard import DashboardMixin
from moransac_core.testing.ur_emulator.faults import FaultsMixin
from moransac_core.testing.ur_emulator.model import (
    ControllerState,
    VacuumModel,
)
from moransac_core.testing.ur_emulator.rtde_server import RtdeServerMixin
from moransac_core.testing.ur_emulator.script import ScriptMixin

__all__ = ['EmulatorConfig', 'EmulatorPortError', 'UrEmulator']

log = logging.getLogger(__name__)



class EmulatorPortError(OSError):
    """A port the emulator needs is taken (another emulator, or a real service)."""


@dataclass
class EmulatorConfig:
    """
    Where the emulator listens and how its controller behaves.

    Attributes
    ----------
    host : the address to bind (loopback).
    rtde_port, dashboard_port : ur_rtde connects to 30004 and 29999, always.
    script_ports : ports that accept URScript (ur_rtde uploads its control script to 30003).
    controller_version : ``(major, minor, bugfix, build)`` of ``'v'``; a major of 3 (CB3,
        a UR5) makes ur_rtde's control interface run at 125 Hz, 5 (e-Series) at 500 Hz.
    polyscope_version : the dashboard's ``PolyscopeVersion`` answer.
    tick_hz : how often the model advances and the control script loop runs.
    max_stream_hz : cap on each client's data package rate (its recipe frequency is honoured
        below this).
    time_scale : emulator seconds per wall second (moves run this many times faster).
    start_pose : (6,) the TCP pose at start (with ``tcp_offset``).
    vacuum : the suction cup's vacuum sensor.
    tcp_offset : (6,) flange to TCP at start (``setTcp`` changes it); zeros: the flange.
        The default is the cell config/robot.yaml ships (``RobotConfig.tcp_offset``), so
        that the robot layer's check at connect passes.
    payload_kg, payload_cog_m : the payload at start (``setPayload`` changes it); by
        default ``RobotConfig``'s.
    safety_stop_decel_m_s2 : how hard the arm brakes along its path in a safeguard stop, an
        emergency stop and the watchdog's stop (a real arm's rate follows from the safety
        configuration's stopping time; 3 m/s^2 is what ur_rtde's script brakes contact with).
    safeguard_reset : ``'automatic'`` (no reset input: the program resumes when the
        safeguard closes) or ``'manual'`` (it waits for ``safeguard_reset()`` / ``play``).
    contact_surface_z_m : base height of the surface contact and force are modelled
        against; None: ``vacuum.contact_z_m`` (the object's top).
    contact_stiffness_n_m : the surface's spring: ``actual_TCP_force`` z is this times the
        TCP's depth below it.
    protective_stop_force_n : when set, a contact force above it protective-stops the arm.
    watchdog_clock : ``'wall'`` (the default: ``setWatchdog(f)`` starves ``1 / f`` wall
        seconds after the last kick, the clock the client kicks by, whatever the time scale)
        or ``'emulator'`` (emulator seconds, so at ``time_scale`` k a client must kick k
        times as often).
    remote_control : an e-Series in Remote Control (True, the default) or in Local mode
        (False; ``set_remote_control`` switches it, as the pendant's toggle does): in Local
        mode the dashboard refuses the commands that run, stop or power the arm and the
        script ports run no program sent over the network, while a program already running
        (one the pendant started, as with the ExternalControl URCap) runs on. A CB3 has no
        such mode: leave it True there.

    """

    host: str = '127.0.0.1'
    rtde_port: int = 30004
    dashboard_port: int = 29999
    script_ports: tuple[int, ...] = (30002, 30003)
    controller_version: tuple[int, int, int, int] = (3, 15, 7, 106331)
    polyscope_version: str = 'URSoftware 3.15.7.106331 (Jun 22 2021)'
    tick_hz: float = 250.0
    max_stream_hz: float = 125.0
    time_scale: float = 1.0
    start_pose: tuple[float, ...] = (0.4, 0.0, 0.35, 3.141592653589793, 0.0, 0.0)
    vacuum: VacuumModel = field(default_factory=VacuumModel)
    tcp_offset: tuple[float, ...] = (0.0, 0.0, 0.15, 0.0, 0.0, 0.0)
    payload_kg: float = 0.5
    payload_cog_m: tuple[float, ...] = (0.0, 0.0, 0.05)
    safety_stop_decel_m_s2: float = 3.0
    safeguard_reset: str = 'automatic'
    contact_surface_z_m: float | None = None
    contact_stiffness_n_m: float = 2000.0
    protective_stop_force_n: float | None = None
    watchdog_clock: str = 'wall'
    remote_control: bool = True


class UrEmulator(RtdeServerMixin, DashboardMixin, ScriptMixin, CellMixin, FaultsMixin):
    """
    A UR controller on loopback for ur_rtde.

    RTDE, dashboard and script servers, a control script model, a kinematic arm, a vacuum
    sensor and fault injection.

    Parameters
    ----------
    config : ports, versions, timing, start pose and vacuum model.

    Examples
    --------
    >>> with UrEmulator() as emulator:           # doctest: +SKIP
    ...     receive = rtde_receive.RTDEReceiveInterface('127.0.0.1')
    ...     receive.getActualTCPPose()

    """

    def __init__(self, config: EmulatorConfig | None = None) -> None:
        self.config = config if config is not None else EmulatorConfig()
        self.state = self._fresh_state()
        #: Held while reading or changing :attr:`state`.
        self.lock = threading.RLock()
        #: Every command the control script model ran: ``(name, args, emulator time)``.
        self.commands: list[tuple[str, tuple[Any, ...], float]] = []
        #: Scripts received on the script ports, in order.
        self.scripts: list[str] = []
        #: Dashboard commands received, in order.
        self.dashboard_log: list[str] = []
        #: RTDE packages received: ``(peer port, type letter, payload size)``.
        self.rtde_log: list[tuple[int, str, int]] = []
        #: Where suction was switched off: ``(pose, held, emulator time)``.
        self.releases: list[tuple[list[float], bool, float]] = []
        self._listeners: list[socket.socket] = []
        self._clients: list[Client] = []
        self._threads: list[threading.Thread] = []
        self._running = threading.Event()
        self._silent = False
        self._refuse_until = 0.0
        self._executing_cmd = False
        self._pending_done = False
        self._int_offset = 0
        self._double_offset = 0
        self._move_hooks: list[tuple[int, float, Callable[[], None]]] = []
        self._registers_in_use = False
        self._move_count = 0
        self._remote_control = self.config.remote_control
        self._t_wall0 = time.monotonic()
        self._t_offset = 0.0
        #: Steps of the script that wait for the arm to be at rest (a stop, then a move).
        self._after_rest: list[Callable[[float], None]] = []
        self._init_faults()
        self._init_cell()

    def _fresh_state(self) -> ControllerState:
        cfg = self.config
        return ControllerState(pose=list(cfg.start_pose), tcp_offset=list(cfg.tcp_offset),
                               payload_kg=float(cfg.payload_kg),
                               payload_cog=list(cfg.payload_cog_m))

    # -- life cycle ----------------------------------------------------------------------

    def __enter__(self) -> UrEmulator:
        self.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.stop()

    def start(self) -> None:
        """Bind every port (EmulatorPortError when one is taken) and start serving."""
        cfg = self.config
        ports = [('rtde', cfg.rtde_port), ('dashboard', cfg.dashboard_port),
                 *(('script', port) for port in cfg.script_ports)]
        try:
            for kind, port in ports:
                self._listeners.append(self._bind(kind, port))
        except EmulatorPortError:
            self._close_listeners()
            raise
        self._running.set()
        for (kind, port), listener in zip(ports, self._listeners, strict=True):
            self._spawn(f'emulator accept {port}', self._accept_loop, listener, kind)
        self._spawn('emulator tick', self._tick_loop)
        log.info('UR emulator listening on %s (RTDE %d, dashboard %d, script %s)', cfg.host,
                 cfg.rtde_port, cfg.dashboard_port, ', '.join(map(str, cfg.script_ports)))

    def _bind(self, kind: str, port: int) -> socket.socket:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.config.host, port))
        except OSError as error:
            listener.close()
            raise EmulatorPortError(error.errno, f'UR emulator: cannot bind the {kind} port '
                                    f'{self.config.host}:{port} ({error.strerror}); is '
                                    'another emulator or controller running?') from error
        listener.listen(8)
        listener.settimeout(0.1)
        return listener

    def _spawn(self, name: str, target: Callable[..., None], *args: object) -> None:
        thread = threading.Thread(target=target, args=args, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _close_listeners(self) -> None:
        for listener in self._listeners:
            listener.close()
        self._listeners.clear()

    def stop(self) -> None:
        """Close every connection and listener and join the threads (bounded)."""
        self._running.clear()
        for client in list(self._clients):
            client.close()
        self._close_listeners()
        for thread in self._threads:
            thread.join(2.0)
        self._threads.clear()

    # -- time ----------------------------------------------------------------------------

    def now(self) -> float:
        """Emulator time: wall seconds since start times ``time_scale``."""
        return (time.monotonic() - self._t_wall0) * self.config.time_scale + self._t_offset

    # -- what tests read -----------------------------------------------------------------

    @property
    def tcp_pose(self) -> list[float]:
        """The TCP pose now."""
        with self.lock:
            return list(self.state.pose)

    @property
    def moving(self) -> bool:
        """True while a move runs."""
        with self.lock:
            return self.state.move is not None

    def output_bit(self, bit: int) -> bool:
        """Return a bit of ``actual_digital_output_bits`` (0-7 standard, 16-17 tool)."""
        with self.lock:
            return self.state.output_bit(bit)

    @property
    def suction_on(self) -> bool:
        """The ejector's output (:attr:`VacuumModel.suction_output_bit`) is on."""
        return self.output_bit(self.config.vacuum.suction_output_bit)

    @property
    def vacuum(self) -> bool:
        """The vacuum sensor reports a seal."""
        with self.lock:
            return self.state.vacuum_since is not None

    @property
    def program_running(self) -> bool:
        """The control script runs (also while it is paused)."""
        with self.lock:
            return self.state.program_running

    @property
    def runtime_state(self) -> int:
        """``runtime_state``: 1 stopped, 2 playing, 4 paused."""
        with self.lock:
            return self.state.runtime_state

    @property
    def safety_status_bits(self) -> int:
        """``safety_status_bits`` now."""
        with self.lock:
            return self.state.safety_status_bits

    @property
    def safety_mode(self) -> int:
        """``safety_mode`` now."""
        with self.lock:
            return self.state.safety_mode

    @property
    def robot_mode(self) -> int:
        """``robot_mode`` now (7 running, 5 idle, 3 power off)."""
        with self.lock:
            return self.state.robot_mode

    def connections(self, kind: str | None = None) -> int:
        """Open connections (of ``kind``: ``'rtde'``, ``'dashboard'``, ``'script'``)."""
        return sum(1 for c in self._clients if not c.closed and kind in (None, c.kind))

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Poll ``predicate`` every 5 ms until it holds or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.005)
        return predicate()

    # -- faults --------------------------------------------------------------------------

    def set_pose(self, pose: list[float]) -> None:
        """Put the TCP at ``pose`` (no move), e.g. back at the observe pose between tests."""
        with self.lock:
            self.state.move = None
            self.state.pose = [float(v) for v in pose]

    def reset(self) -> None:
        """
        Clear every fault, close every connection, stop the control script, reset the cell.

        Switch every output off and put the TCP at the start pose: a fresh controller for the next
        test.
        """
        self.drop_connection()
        self.resume()
        with self.lock:
            self._registers_in_use = False
            self._remote_control = self.config.remote_control
            self._move_hooks.clear()
            self.config.vacuum.never, self.config.vacuum.lost_after_s = False, None
            self.state = self._fresh_state()
            self._executing_cmd = self._pending_done = False
            self._after_rest.clear()
            self._reset_faults()
            self._init_cell()
            self.commands.clear()
            self.scripts.clear()
            self.dashboard_log.clear()
            self.rtde_log.clear()
            self.releases.clear()

    # -- serving -------------------------------------------------------------------------

    def _accept_loop(self, listener: socket.socket, kind: str) -> None:
        while self._running.is_set():
            try:
                conn, peer = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if time.monotonic() < self._refuse_until:
                conn.close()
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn.settimeout(0.1)
            client = Client(kind, conn, peer)
            if kind == 'rtde':
                client.stall = self._stalls_new_connection()
            self._clients = [c for c in self._clients if not c.closed] + [client]
            serve = {'rtde': self._serve_rtde, 'dashboard': self._serve_dashboard,
                     'script': self._serve_script}[kind]
            self._spawn(f'emulator {kind} {peer[1]}', self._serve, client, serve)

    def _serve(self, client: Client, serve: Callable[[Client], None]) -> None:
        try:
            serve(client)
        except Exception as error:  # a broken client must not take the emulator down
            log.warning('UR emulator: %s client %s: %s', client.kind, client.peer, error)
        finally:
            client.close()

    def _chunks(self, client: Client) -> Iterable[bytes]:
        """Bytes from the client until it closes, the emulator stops, or the link drops."""
        while self._running.is_set() and not client.closed:
            try:
                data = client.conn.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                return
            yield data

    def _reply(self, client: Client, data: bytes) -> None:
        if not self._silent:
            client.send(data)

    # control script model and streaming

    def _tick_loop(self) -> None:
        period = 1.0 / self.config.tick_hz
        next_tick = time.monotonic()
        while self._running.is_set():
            late = self._take_late_tick()
            if late:
                time.sleep(late)
            now_wall = time.monotonic()
            with self.lock:
                t = self.now()
                self._watchdog_step(t)  # at its own cycle, which a late tick may have passed
                self._script_step(t)
                self.state.advance(t, self.config.vacuum)
                self._cell_step(t)
                self._safety_step(t)
                self._run_move_hooks(t)
                packages = []
                if not self._silent:
                    for client in self._clients:
                        if (client.kind == 'rtde' and client.started and not client.closed
                                and client.output is not None and now_wall >= client.next_send):
                            client.next_send = max(client.next_send + client.output_period_s,
                                                   now_wall)
                            packages.append((client, self._data_package(client.output)))
            for client, package in packages:
                client.send(package)
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
            if time.monotonic() - next_tick > 1.0:  # fell behind (a loaded machine): resync
                next_tick = time.monotonic()
