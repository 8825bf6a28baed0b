"""
:class:`UrEmulator`: a loopback UR controller that the real ur_rtde connects to.

It listens on the controller's ports (ur_rtde's are fixed: RTDE 30004, dashboard 29999,
script 30003, and 30001/30002 answered the same way), speaks RTDE protocol version 2 with any
number of clients, each with its own output recipe and input recipes, runs a model of
ur_rtde's control script (the register handshake: ``output_int_register_0`` 1 ready, 2 done;
``input_int_register_0`` the command; the pose, speed and acceleration in the input double
registers) with ``movel`` and ``stopl`` moving the TCP linearly in the emulator's clock, and
injects faults: :meth:`UrEmulator.drop_connection`, :meth:`UrEmulator.stop_answering`,
:meth:`UrEmulator.set_protective_stop`, and the vacuum faults of :class:`VacuumModel`. The
safeguard and emergency stops, a stall after the port probe and frozen inputs are in
:mod:`~moransac_core.testing.ur_emulator.faults`; the TCP offset, payload, watchdog and contact
commands in :mod:`~moransac_core.testing.ur_emulator.cell`.

Every socket is served by a daemon thread; nothing runs until :meth:`UrEmulator.start` (or
``with UrEmulator() as emulator:``), and :meth:`UrEmulator.stop` closes everything.
"""

from __future__ import annotations

import contextlib
import logging
import re
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import TracebackType

from moransac_core.testing.ur_emulator import protocol as rtde
from moransac_core.testing.ur_emulator.cell import CellMixin
from moransac_core.testing.ur_emulator.faults import FaultsMixin
from moransac_core.testing.ur_emulator.model import (
    CONFIGURABLE_BIT_OFFSET,
    TOOL_BIT_OFFSET,
    ControllerState,
    LinearMove,
    VacuumModel,
)
from moransac_core.testing.ur_emulator.safety import (
    ROBOT_MODE_NAMES,
    SAFETY_MODE_NAMES,
    RobotMode,
    RuntimeState,
)

__all__ = ['EmulatorConfig', 'EmulatorPortError', 'UrEmulator']

log = logging.getLogger(__name__)

#: ur_rtde control script commands (``input_int_register_0``) the model runs.
CMD_NONE, CMD_MOVEL, CMD_STOPL, CMD_STOP_SCRIPT = 0, 3, 33, 255
#: Commands the script processes and at once signals ready (servo, speed, force modes,
#: tool contact and the other real-time queries; the list of ur_rtde 1.6.5's main loop).
_STREAMING_CMDS = frozenset({6, 9, 10, 11, 24, 25, 26, 27, 38, 58, 66, 67, 68, 69, 70, 71})
#: ``output_int_register_0`` values of the handshake.
READY, DONE = 1, 2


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


class _Client:
    """One accepted connection: its socket, a send lock, and for RTDE its recipes."""

    def __init__(self, kind: str, conn: socket.socket, peer: tuple) -> None:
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


class UrEmulator(CellMixin, FaultsMixin):
    """
    A UR controller on loopback for ur_rtde: RTDE, dashboard and script servers, a control
    script model, a kinematic arm, a vacuum sensor and fault injection.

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
        self.commands: list[tuple[str, tuple, float]] = []
        #: Scripts received on the script ports, in order.
        self.scripts: list[str] = []
        #: Dashboard commands received, in order.
        self.dashboard_log: list[str] = []
        #: RTDE packages received: ``(peer port, type letter, payload size)``.
        self.rtde_log: list[tuple[int, str, int]] = []
        #: Where suction was switched off: ``(pose, held, emulator time)``.
        self.releases: list[tuple[list[float], bool, float]] = []
        self._listeners: list[socket.socket] = []
        self._clients: list[_Client] = []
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
        """A bit of ``actual_digital_output_bits`` (0-7 standard, 16-17 tool)."""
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

    def drop_connection(self, refuse_s: float = 0.0) -> None:
        """
        Close every client connection at once, as a pulled cable does; the control script
        and a move in progress go on, as on a real controller. New connections are accepted
        and closed at once for ``refuse_s`` wall seconds.
        """
        self._refuse_until = time.monotonic() + refuse_s
        for client in list(self._clients):
            client.close()
        log.warning('UR emulator: every connection dropped (refusing for %.3g s)', refuse_s)

    def stop_answering(self) -> None:
        """Keep every socket open but send nothing (no data, no replies) until resume()."""
        self._silent = True
        log.warning('UR emulator: stopped answering')

    def resume(self) -> None:
        """Answer again after :meth:`stop_answering`, and accept connections again."""
        self._silent = False
        self._refuse_until = 0.0

    def set_protective_stop(self, on: bool = True) -> None:
        """
        Enter a protective stop: the arm stops where it is, the control script stops (a new
        upload or a reconnect starts it again), outputs keep their level. ``on=False``
        clears it, as ``unlock protective stop`` on the dashboard does.
        """
        with self.lock:
            state = self.state
            if on:
                state.safety.protective = True
                self._stop_program(self.now(), None, 'protective_stop')
            else:
                state.safety.protective = False
        log.warning('UR emulator: protective stop %s', 'set' if on else 'cleared')

    def on_move(self, number: int, fraction: float, action: Callable[[], None]) -> None:
        """
        Call ``action`` (from the tick thread) when move ``number`` (1-based, counted from
        now on) has covered ``fraction`` of its path: e.g. ``emulator.drop_connection``.
        """
        with self.lock:
            self._move_hooks.append((self._move_count + number, float(fraction), action))

    def fault_on_move(self, number: int, fraction: float, fault: str) -> None:
        """
        Inject ``fault`` (``'drop'``, ``'silent'``, ``'protective_stop'``,
        ``'safeguard_stop'``, ``'emergency_stop'`` or ``'freeze_inputs'``) when move
        ``number`` (1-based, counted from now on) has covered ``fraction`` of its path.
        """
        actions = {'drop': self.drop_connection, 'silent': self.stop_answering,
                   'protective_stop': self.set_protective_stop,
                   'safeguard_stop': self.set_safeguard_stop,
                   'emergency_stop': self.set_emergency_stop,
                   'freeze_inputs': self.freeze_inputs}
        if fault not in actions:
            raise ValueError(f'fault must be one of {", ".join(actions)}, got {fault!r}')
        self.on_move(number, fraction, actions[fault])

    def set_vacuum(self, never: bool = False, lost_after_s: float | None = None,
                   contact_z_m: float | None = None) -> None:
        """Change the vacuum faults (and the contact height) from now on."""
        with self.lock:
            vacuum = self.config.vacuum
            vacuum.never, vacuum.lost_after_s = bool(never), lost_after_s
            if contact_z_m is not None:
                vacuum.contact_z_m = float(contact_z_m)

    def set_registers_in_use(self, on: bool = True) -> None:
        """Answer every input-register setup with ``IN_USE``, as a controller whose
        EtherNet/IP, PROFINET or MODBUS adapter (or another RTDE client) holds them."""
        with self.lock:
            self._registers_in_use = bool(on)

    def set_speed_slider(self, fraction: float) -> None:
        """Set the pendant's speed slider (0-1): moves run at that fraction of their speed,
        also the one under way, and RTDE reports it as ``target_speed_fraction``."""
        with self.lock:
            self.state.speed_slider = min(1.0, max(0.0, float(fraction)))

    def set_pose(self, pose: list[float]) -> None:
        """Put the TCP at ``pose`` (no move), e.g. back at the observe pose between tests."""
        with self.lock:
            self.state.move = None
            self.state.pose = [float(v) for v in pose]

    def reset(self) -> None:
        """
        Clear every fault, close every connection, stop the control script, switch every
        output off and put the TCP at the start pose: a fresh controller for the next test.
        """
        self.drop_connection()
        self.resume()
        with self.lock:
            self._registers_in_use = False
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
            client = _Client(kind, conn, peer)
            if kind == 'rtde':
                client.stall = self._stalls_new_connection()
            self._clients = [c for c in self._clients if not c.closed] + [client]
            serve = {'rtde': self._serve_rtde, 'dashboard': self._serve_dashboard,
                     'script': self._serve_script}[kind]
            self._spawn(f'emulator {kind} {peer[1]}', self._serve, client, serve)

    def _serve(self, client: _Client, serve: Callable[[_Client], None]) -> None:
        try:
            serve(client)
        except Exception as error:  # a broken client must not take the emulator down
            log.warning('UR emulator: %s client %s: %s', client.kind, client.peer, error)
        finally:
            client.close()

    def _chunks(self, client: _Client) -> Iterable[bytes]:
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

    def _reply(self, client: _Client, data: bytes) -> None:
        if not self._silent:
            client.send(data)

    # RTDE

    def _serve_rtde(self, client: _Client) -> None:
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

    def _rtde_package(self, client: _Client, kind: int, payload: bytes) -> None:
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

    def _input_package(self, client: _Client, payload: bytes) -> None:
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

    # dashboard

    def _serve_dashboard(self, client: _Client) -> None:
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

    def _dashboard_answer(self, command: str) -> str:
        state = self.state
        with self.lock:
            lowered = command.lower()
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
                return 'true'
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

    # script

    def _serve_script(self, client: _Client) -> None:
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

    # control script model and streaming

    def _tick_loop(self) -> None:
        period = 1.0 / self.config.tick_hz
        next_tick = time.monotonic()
        while self._running.is_set():
            now_wall = time.monotonic()
            with self.lock:
                t = self.now()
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
    Take one whole program from ``buffer``: a ``def name():`` ... ``end`` block (with an
    optional ``run program`` line), or one line of script outside a definition.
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
