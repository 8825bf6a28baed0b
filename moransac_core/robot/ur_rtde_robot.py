"""
The UR backend: :class:`UrRtdeRobot` over ur_rtde's control, receive and IO interfaces.

ur_rtde is imported inside :meth:`UrRtdeRobot.connect`, never at import time. Its constructors
block on a listener that never answers, and any call can block on a controller that stops
answering, so every call runs in a daemon thread with a bound (``connect_timeout_s`` for the
constructors, ``io_timeout_s`` for reads, outputs and stops); a call past its bound raises
:class:`~moransac_core.robot.errors.RobotTimeoutError` and marks the link broken (a constructor
that answers late is disconnected at once). ``moveL`` is sent asynchronously and watched
(:meth:`UrRtdeRobot._watch_move`): the TCP polled until it is steady at the target, the
safety status read every poll, the move's estimated duration stretched by the speed scaling
the controller reports (the pendant's slider) plus ``move_timeout_margin_s``; a move past
that bound, or stopped on request (:meth:`UrRtdeRobot.request_stop`), gets a ``stopL`` over
the healthy link before its error is raised. The thread bound cannot cover ur_rtde's
constructors on its own: their Python bindings hold the GIL while they connect and handshake,
so a controller that accepts the connection and then says nothing freezes every thread of the
process, the one waiting on the bound included. Before each constructor the controller is
therefore probed in pure Python, bounded by ``connect_timeout_s``: the RTDE port must answer a
protocol-version request, and for the control interface the dashboard must greet; a silent or
absent controller raises before ur_rtde is called. (A controller that answers the probe and
stalls a moment later can still freeze the process: the probe narrows the window, it cannot
close it. See docs/UR_EMULATOR.md.) A failed call is diagnosed: every stopping bit of the
safety status (protective, safeguard and emergency stops, violation, fault, recovery mode,
stopped due to safety) its subclass of
:class:`~moransac_core.robot.errors.ProtectiveStopError` (:func:`safety_error`), lost link
:class:`~moransac_core.robot.errors.RobotConnectionError`, anything else
:class:`~moransac_core.robot.errors.RobotError`.

With ``dry_run`` (the default) only the receive interface is opened: poses and inputs are read,
while moves, outputs and stops are checked, logged and appended to
:attr:`UrRtdeRobot.dry_run_log`, never sent. The control interface (which uploads a script and
takes the arm) and the IO interface are not even constructed.
"""

from __future__ import annotations

import importlib.machinery
import logging
import math
import socket
import struct
import threading
import time
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from moransac_core.geometry.transforms import rotvec_to_matrix
from moransac_core.robot.config import RobotConfig, SafetyConfig
from moransac_core.robot.errors import (
    CellSetupError,
    DriverMissingError,
    EmergencyStopError,
    MotionStoppedError,
    ProtectiveStopError,
    RegistersInUseError,
    RobotConnectionError,
    RobotError,
    RobotTimeoutError,
    SafeguardStopError,
    SafetyFaultError,
    VacuumError,
)
from moransac_core.robot.interface import Robot
from moransac_core.robot.safety import CommandGate
from moransac_core.robot.sim import move_duration_s

__all__ = ['DASHBOARD_PORT', 'RTDE_PORT', 'UrRtdeRobot', 'dashboard_command', 'import_rtde',
           'probe_controller', 'rotation_angle', 'safety_error', 'stop_bound_s',
           'watchdog_stop_bound_s']

log = logging.getLogger(__name__)

_PROTECTIVE_STOP_BIT = 2
# ``getSafetyStatusBits`` (ur_rtde): 0 normal mode, 1 reduced mode, 2 protective stop,
# 3 recovery mode, 4 safeguard stop, 5 system emergency stop, 6 robot emergency stop,
# 7 emergency stop, 8 violation, 9 fault, 10 stopped due to safety. Every bit but 0 and 1
# means the arm does not move: each maps to its typed error, checked in this order.
_STOP_BITS: tuple[tuple[int, type[ProtectiveStopError], str], ...] = (
    (5, EmergencyStopError, 'the system emergency stop is pressed; release it and clear the '
                            'stop on the pendant'),
    (6, EmergencyStopError, 'the robot emergency stop is pressed; release it and clear the '
                            'stop on the pendant'),
    (7, EmergencyStopError, 'the robot is emergency stopped; release the e-stop and clear it '
                            'on the pendant'),
    (9, SafetyFaultError, "the safety system reports a fault; see the pendant's log"),
    (8, SafetyFaultError, "the safety system reports a violation; see the pendant's log"),
    (3, SafetyFaultError, 'the robot is in recovery mode (outside a safety limit); move it '
                          'back by hand on the pendant'),
    (4, SafeguardStopError, 'a safeguard stop is active (a light curtain, a door): make the '
                            'cell safe and reset it'),
    (_PROTECTIVE_STOP_BIT, ProtectiveStopError, 'the robot is in a protective stop; clear it '
                                                'on the pendant'),
    (10, SafetyFaultError, 'the robot stopped due to safety; see the pendant'),
)
_AT_TARGET_M = 5e-4
"""A move has arrived when its profile's time (stretched by the speed scaling) has run out
and the TCP is this close to its target, on two polls in a row..."""
_AT_TARGET_RAD = 5e-3
_POLL_PERIOD_S = 0.02
"""A move is polled at most this often (each poll: one bounded read of the cached state)."""
_STEADY_M = 2e-5
"""...and has moved less than this since the previous poll (the arm at rest, not creeping
through the last fraction of a millimetre)."""
RTDE_PORT = 30004
_CONTROL_DISCONNECT_S = 1.0
_RUNTIME_STOPPED = 1  # getRuntimeState: 0 stopping, 1 stopped, 2 playing, 3 pausing, 4 paused
_TCP_LEVER_M = 0.1  # a TCP rotation error counts as the tip's shift this far from the flange
_SETTLE_PERIODS = 10  # RTDE periods to wait for the receive stream to show why a move failed
DASHBOARD_PORT = 29999
# An RTDE 'V' (request protocol version) package asking for version 2: size 5, type 86, 2.
_RTDE_VERSION_REQUEST = struct.pack('>HBH', 5, ord('V'), 2)


def import_rtde() -> tuple[ModuleType, ModuleType, ModuleType]:
    """Return the ``rtde_control``, ``rtde_receive`` and ``rtde_io`` modules."""
    try:
        import rtde_control
        import rtde_io
        import rtde_receive
    except ImportError as error:
        raise DriverMissingError(f'the ur_rtde backend needs ur_rtde ({error}); '
                                 'pip install ur_rtde') from error
    return rtde_control, rtde_receive, rtde_io


def _is_compiled(module: ModuleType) -> bool:
    """Return True for a compiled extension module (the real ur_rtde), not a test's fake."""
    path = getattr(module, '__file__', None) or ''
    return path.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))


def probe_controller(ip: str, timeout_s: float, dashboard: bool = False) -> None:
    """
    Check in pure Python, within ``timeout_s`` per port, that the controller answers.

    The RTDE port must answer a protocol-version request with a package of the same type; with
    ``dashboard`` the dashboard server must send its greeting line. Raises
    RobotTimeoutError when a port accepts and stays silent, RobotConnectionError when it
    refuses, closes or answers garbage.
    """
    checks = [('RTDE', RTDE_PORT)] + ([('dashboard', DASHBOARD_PORT)] if dashboard else [])
    for name, port in checks:
        try:
            with socket.create_connection((ip, port), timeout=timeout_s) as conn:
                conn.settimeout(timeout_s)
                if port == RTDE_PORT:
                    conn.sendall(_RTDE_VERSION_REQUEST)
                    reply = conn.recv(3)
                    ok = len(reply) == 3 and reply[2] == ord('V')
                else:
                    reply = conn.recv(64)
                    ok = bool(reply)
        except OSError as error:
            raise _socket_error(f'{name} port {ip}:{port}', timeout_s, error,
                                ' (ur_rtde would hang here)') from error
        if not ok:
            raise RobotConnectionError(f'{name} port {ip}:{port}: the controller closed the '
                                       'connection or answered something else')


def dashboard_command(ip: str, command: str, timeout_s: float) -> str:
    """
    Send one command to the controller's dashboard server (port 29999), return its answer.

    The answer line comes within ``timeout_s`` for the connect and each read (pure Python: no
    ur_rtde object to leave behind).
    """
    try:
        with socket.create_connection((ip, DASHBOARD_PORT), timeout=timeout_s) as conn:
            conn.settimeout(timeout_s)
            reader = conn.makefile('rb')
            reader.readline()  # the greeting
            conn.sendall(command.encode() + b'\n')
            return reader.readline().decode(errors='replace').strip()
    except OSError as error:
        raise _socket_error(f'dashboard {command!r} at {ip}', timeout_s, error) from error


def _socket_error(what: str, timeout_s: float, error: OSError, hang_note: str = '',
                  ) -> RobotConnectionError:
    """Return the robot error of a failed socket exchange: a timeout, or a refused or lost link."""
    if isinstance(error, TimeoutError):
        return RobotTimeoutError(f'{what}: no answer within {timeout_s:.3g} s{hang_note}')
    return RobotConnectionError(f'{what}: {error.strerror or error}')


def rotation_angle(pose_a: np.ndarray, pose_b: np.ndarray) -> float:
    """
    Return the angle (rad) between the orientations of two (6,) UR poses.

    Their rotation vectors are compared as rotations (a tool straight down reads [pi, 0, 0]
    or [-pi, 0, 0] alike).
    """
    relative = rotvec_to_matrix(pose_a[3:6]).T @ rotvec_to_matrix(pose_b[3:6])
    return math.acos(max(-1.0, min(1.0, (float(np.trace(relative)) - 1.0) / 2.0)))


def safety_error(what: str, bits: int) -> ProtectiveStopError | None:
    """Return the typed error of ``getSafetyStatusBits`` ``bits`` that stop the arm, or None."""
    for bit, kind, why in _STOP_BITS:
        if bits >> bit & 1:
            return kind(f'{what}: {why}')
    return None


def watchdog_stop_bound_s(config: RobotConfig) -> float:
    """
    Return how long a starved RTDE watchdog may take to end the program (0: none is set).

    The controller acts 1 / ``watchdog_hz`` after the last kick; two periods and half a
    second are allowed, since its reaction is not specified closer than a period.
    """
    hz = config.watchdog_hz
    return 2.0 / hz + 0.5 if hz > 0 else 0.0


def stop_bound_s(config: RobotConfig) -> float:
    """
    Return the longest :meth:`UrRtdeRobot.stop` may take.

    A safety-status read, the kick thread's end and the dashboard's connect, greeting and
    answer (each within ``io_timeout_s``), then the watchdog's stop
    (:func:`watchdog_stop_bound_s`) and a last runtime-state read.
    """
    return 6 * config.io_timeout_s + watchdog_stop_bound_s(config)


def _disconnect_quietly(interface: Any) -> None:
    try:
        interface.disconnect()
    except Exception as error:  # a late or broken interface: nothing more to do
        log.debug('disconnect failed: %s', error)


class UrRtdeRobot(CommandGate, Robot):
    """
    A UR arm driven through ur_rtde, with bounded calls and a dry-run mode.

    Parameters
    ----------
    config : address, timeouts, wiring of the ejector and vacuum sensor, ``dry_run``.
    safety : every move is checked against it before it is sent (or logged in dry run).

    """

    #: Probe the controller before each ur_rtde constructor (:func:`probe_controller`);
    #: None: when ur_rtde is the compiled package (a test's fake modules need no probe).
    preflight: bool | None = None

    def __init__(self, config: RobotConfig | None = None,
                 safety: SafetyConfig | None = None) -> None:
        self.config = config if config is not None else RobotConfig(backend='ur_rtde')
        self.safety = safety if safety is not None else SafetyConfig()
        #: What dry run withheld, in order: ``(name, args)``.
        self.dry_run_log: list[tuple[str, tuple[Any, ...]]] = []
        self._control: Any = None
        self._receive: Any = None
        self._io: Any = None
        self._broken = False
        self._stop_requested = threading.Event()
        self._watching_vacuum = False
        self._abandoned: list[threading.Thread] = []  # calls past their bound, maybe inside
        # ur_rtde's control commands are a register handshake each: one at a time (the
        # watchdog's kicks come from a thread of their own).
        self._control_lock = threading.Lock()
        self._script_stopped = False  # stop() ended the control script (dashboard stop)
        self._suction_set: bool | None = None  # the ejector's output as last commanded
        self._watchdog_stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        #: Called at every poll of a move (ProcessRobot's worker sends its heartbeat here).
        self.on_poll: Callable[[], None] | None = None

    @property
    def dry_run(self) -> bool:
        """True when nothing that moves or switches an output is sent."""
        return self.config.dry_run

    @property
    def is_live(self) -> bool:
        """True when connected with motion enabled."""
        return not self.dry_run and self._control is not None

    @property
    def is_connected(self) -> bool:
        """True when every opened interface reports its link up and no call has hung."""
        opened = [i for i in (self._receive, self._control, self._io) if i is not None]
        if self._broken or self._receive is None:
            return False
        try:
            return all(bool(i.isConnected()) for i in opened)
        except Exception:  # a broken binding is a broken link
            return False

    # -- bounded calls -------------------------------------------------------------------

    def _bounded(self, what: str, fn: Callable[..., Any], *args: Any, timeout_s: float,
                 on_late: Callable[[Any], None] | None = None, track: bool = True) -> Any:
        """
        Run ``fn(*args)`` in a daemon thread; raise RobotTimeoutError past ``timeout_s``.

        With ``track`` (a call on an open interface) an abandoned thread is remembered, so
        that :meth:`close` lets it return before disconnecting under it.
        """
        outcome: dict[str, Any] = {}
        lock = threading.Lock()

        def run() -> None:
            try:
                value = fn(*args)
            except BaseException as error:
                outcome['error'] = error
                return
            with lock:
                outcome['value'] = value
                late = outcome.get('abandoned', False)
            if late and on_late is not None:
                on_late(value)

        thread = threading.Thread(target=run, name=f'ur_rtde {what}', daemon=True)
        thread.start()
        thread.join(timeout_s)
        with lock:
            if 'value' not in outcome and 'error' not in outcome:
                outcome['abandoned'] = True
                self._broken = True
                if track:
                    self._abandoned.append(thread)
                raise RobotTimeoutError(f'{what}: no answer from {self.config.ip} within '
                                        f'{timeout_s:.3g} s')
        if 'error' in outcome:
            raise outcome['error']
        return outcome['value']

    def _call(self, what: str, fn: Callable[..., Any], *args: Any,
              timeout_s: float | None = None) -> Any:
        """Make a bounded call on an open interface, its failures diagnosed."""
        if self._broken:
            raise RobotConnectionError(f'{what}: the link to {self.config.ip} is broken; '
                                       'reconnect')
        try:
            return self._bounded(what, fn, *args,
                                 timeout_s=timeout_s or self.config.io_timeout_s)
        except RobotError:
            raise
        except Exception as error:
            raise self._diagnose(what, error) from error

    def _diagnose(self, what: str, error: BaseException | None) -> RobotError:
        """Return the clearest exception for a failed or refused call."""
        receive = self._receive
        try:
            bits = int(receive.getSafetyStatusBits()) if receive is not None else 0
            stopped = bool(receive.isProtectiveStopped()) if receive is not None else False
        except Exception:
            bits, stopped = 0, False
        if stopped:
            bits |= 1 << _PROTECTIVE_STOP_BIT
        safety = safety_error(what, bits)
        if safety is not None:
            return safety
        if not self.is_connected:
            self._broken = True
            return RobotConnectionError(f'{what}: the connection to {self.config.ip} was lost')
        detail = f': {error}' if error is not None else ''
        return RobotError(f'{what} failed{detail}')

    def _need(self, name: str) -> Any:
        interface = getattr(self, f'_{name}')
        if interface is None:
            raise RobotConnectionError(f'not connected to {self.config.ip}; call connect()')
        return interface

    # -- link ----------------------------------------------------------------------------

    @property
    def is_motion_ready(self) -> bool:
        """True when connected with the control interface (or in dry run), not for I/O only."""
        return self.is_connected and (self.dry_run or self._control is not None)

    def connect(self) -> None:
        """
        Open the interfaces, each constructor bounded by ``connect_timeout_s``.

        Tries ``1 + connect_retries`` times; raises RobotTimeoutError when the last attempt
        hung, RobotConnectionError when it failed, DriverMissingError without ur_rtde. A link
        :meth:`connect_io` opened is opened again in full.
        """
        if self.is_motion_ready:
            return
        mode = 'DRY RUN (receive only, nothing moves)' if self.dry_run else 'MOTION ENABLED'
        self._connect_with(self._open, mode)

    def connect_io(self) -> None:
        """
        Open the receive and IO interfaces only: inputs read, outputs switch, the arm not taken.

        No control script is uploaded (the upload stops a program on the pendant and takes
        the arm) and no watchdog is set; moves, stops and the payload need :meth:`connect`.
        For a release after an abort. A connected robot is left as it is.
        """
        if self.is_connected:
            return
        self._connect_with(self._open_io, 'I/O ONLY (outputs and reads, the arm not taken)')

    def _connect_with(self, opener: Callable[[ModuleType, ModuleType, ModuleType], None],
                      mode: str) -> None:
        """Close, then try ``opener`` ``1 + connect_retries`` times (see :meth:`connect`)."""
        self.close()
        modules = import_rtde()
        cfg = self.config
        attempts = 1 + cfg.connect_retries
        last: RobotConnectionError | None = None
        for attempt in range(1, attempts + 1):
            try:
                opener(*modules)
            except (RegistersInUseError, CellSetupError):
                self.close()
                raise  # another client holds the registers, or the cell is set up
                # otherwise: trying again cannot help
            except RobotConnectionError as error:
                last = error
                self.close()
                log.warning('connect to %s, attempt %d of %d: %s', cfg.ip, attempt, attempts,
                            error)
                if attempt < attempts:
                    time.sleep(cfg.retry_delay_s)
                continue
            log.warning('connected to UR at %s: %s', cfg.ip, mode)
            return
        assert last is not None
        raise type(last)(f'cannot connect to UR at {cfg.ip} after {attempts} attempt(s): '
                         f'{last}') from last

    def _open_io(self, control_mod: ModuleType, receive_mod: ModuleType,
                 io_mod: ModuleType) -> None:
        """Construct the receive interface and, unless in dry run, the IO interface."""
        probe = self._open_receive(receive_mod, dashboard=False)
        if not self.config.dry_run:
            self._open_io_interface(io_mod, probe)

    def _open_receive(self, receive_mod: ModuleType, dashboard: bool) -> bool:
        """
        Probe the controller (with its dashboard when asked), construct the receive interface.

        Return whether the controller is probed before each constructor (:attr:`preflight`).
        """
        cfg = self.config
        self._script_stopped = False
        probe = self.preflight if self.preflight is not None else _is_compiled(receive_mod)
        if probe:
            probe_controller(cfg.ip, cfg.connect_timeout_s, dashboard=dashboard)
        self._receive = self._construct('RTDEReceiveInterface', receive_mod.RTDEReceiveInterface,
                                        cfg.ip, cfg.rtde_frequency_hz)
        return probe

    def _open_io_interface(self, io_mod: ModuleType, probe: bool) -> None:
        if probe:
            probe_controller(self.config.ip, self.config.connect_timeout_s)
        self._io = self._construct('RTDEIOInterface', io_mod.RTDEIOInterface, self.config.ip)

    def _open(self, control_mod: ModuleType, receive_mod: ModuleType,
              io_mod: ModuleType) -> None:
        cfg = self.config
        # A fresh lock for the fresh interfaces: a call abandoned on the old ones (a silent
        # controller) may hold the old lock forever.
        self._control_lock = threading.Lock()
        probe = self._open_receive(receive_mod, dashboard=not cfg.dry_run)
        if cfg.dry_run:
            return
        control = control_mod.RTDEControlInterface
        if cfg.use_external_control_urcap:
            args: tuple[Any, ...] = (cfg.ip, cfg.rtde_frequency_hz, control.FLAG_USE_EXT_UR_CAP,
                           cfg.ur_cap_port)
        else:
            args = (cfg.ip, cfg.rtde_frequency_hz)
        if probe:
            probe_controller(cfg.ip, cfg.connect_timeout_s)
        self._control = self._construct('RTDEControlInterface', control, *args)
        self._open_io_interface(io_mod, probe)
        self._check_cell()
        self._start_watchdog()

    def _control_call(self, what: str, name: str, *args: Any) -> Any:
        """Make a bounded call of the control interface's ``name``, one command at a time."""
        method, lock = getattr(self._need('control'), name), self._control_lock

        def locked(*values: Any) -> Any:
            with lock:
                return method(*values)

        return self._call(what, locked, *args)

    def _check_cell(self) -> None:
        """
        Compare the controller's TCP offset and payload with the configuration.

        With ``cell_check: set`` they are first sent; CellSetupError on a mismatch.
        """
        cfg = self.config
        if cfg.cell_check == 'off':
            log.warning('cell_check is off: the TCP offset and payload on the controller at '
                        '%s are not checked', cfg.ip)
            return
        expected = np.asarray(cfg.tcp_offset, dtype=float)
        if cfg.cell_check == 'set':
            if self._control_call('setTcp', 'setTcp', expected.tolist()) is False:
                raise CellSetupError(f'setTcp({expected.tolist()}) was refused by {cfg.ip}')
            if self._control_call('setPayload', 'setPayload', float(cfg.payload_kg),
                                  [float(v) for v in cfg.payload_cog_m]) is False:
                raise CellSetupError(f'setPayload({cfg.payload_kg} kg) was refused by '
                                     f'{cfg.ip}')
        tcp = np.asarray(self._control_call('getTCPOffset', 'getTCPOffset'), dtype=float)
        if tcp.shape != (6,) or not np.all(np.isfinite(tcp)):
            raise CellSetupError(f'getTCPOffset returned {tcp.tolist()!r}, not 6 numbers')
        shift = float(np.linalg.norm(tcp[:3] - expected[:3]))
        turn = rotation_angle(tcp, expected)
        if shift > cfg.tcp_tolerance_m or turn * _TCP_LEVER_M > cfg.tcp_tolerance_m:
            at_flange = ' (the flange: no TCP set)' if not np.any(tcp) else ''
            raise CellSetupError(
                f'the controller at {cfg.ip} has the TCP {np.round(tcp, 4).tolist()}'
                f'{at_flange}, robot.tcp_offset is {np.round(expected, 4).tolist()} '
                f'({shift * 1e3:.1f} mm, {math.degrees(turn):.1f} deg apart): set the TCP on the '
                "pendant (Installation > TCP) or robot.tcp_offset to the cup's tip, or "
                'robot.cell_check: set to send it at connect')
        payload = self._read_payload()
        carrying = cfg.object_mass_kg > 0 and payload is not None and abs(
            payload - cfg.payload_kg - cfg.object_mass_kg) <= cfg.payload_tolerance_kg
        if carrying:  # the payload a held part's pick set: an abort left the part on the cup
            log.warning('cell check at %s: the payload (%.3f kg) counts a held object '
                        '(robot.object_mass_kg); it is set back at the release', cfg.ip,
                        payload)
        elif payload is not None and abs(payload - cfg.payload_kg) > cfg.payload_tolerance_kg:
            raise CellSetupError(
                f'the controller at {cfg.ip} has a payload of {payload:.3f} kg, '
                f'robot.payload_kg is {cfg.payload_kg} kg: set it on the pendant '
                '(Installation > Payload) or in the config, or robot.cell_check: set')
        if payload is None and cfg.cell_check == 'verify':
            log.warning('cell check at %s: the controller does not report its payload (no '
                        'getPayload in its RTDE): robot.payload_kg (%g kg) is not checked; '
                        'compare Installation > Payload by hand, or set robot.cell_check: set '
                        'to send it at connect', cfg.ip, cfg.payload_kg)
        log.info('cell check at %s: TCP %s, payload %s', cfg.ip, np.round(tcp, 4).tolist(),
                 'not reported' if payload is None else f'{payload:.3f} kg')

    def _read_payload(self) -> float | None:
        """Return the controller's payload mass, or None where its RTDE does not report it."""
        receive = self._need('receive')
        getter = getattr(receive, 'getPayload', None)
        if getter is None:
            return None
        try:
            value = float(self._call('getPayload', getter))
        except RobotTimeoutError:
            raise
        except RobotError as error:  # not in the controller's output recipe (older CB3)
            log.info('payload not reported by %s: %s', self.config.ip, error)
            return None
        return value if math.isfinite(value) else None

    def _start_watchdog(self) -> None:
        """``setWatchdog(watchdog_hz)`` and a thread that kicks it 5 times as often."""
        hz = self.config.watchdog_hz
        if hz <= 0:
            return
        if self._control_call('setWatchdog', 'setWatchdog', float(hz)) is False:
            raise RobotConnectionError(f'setWatchdog({hz}) was refused by {self.config.ip}')
        control, stop, lock = self._control, threading.Event(), self._control_lock
        self._watchdog_stop = stop
        period = min(0.1, 1.0 / (10.0 * hz))  # ten kicks at least in every window

        def kick() -> None:
            # Unbounded on purpose: a kick that hangs starves the watchdog, and the
            # controller then stops the arm, which is what the watchdog is for. A kick that
            # fails (a link that drops and comes back) is tried again at the next period.
            while not stop.wait(period):
                try:
                    with lock:
                        if stop.is_set():
                            return
                        control.kickWatchdog()
                except Exception as error:  # the controller acts on missing kicks itself
                    log.debug('kickWatchdog: %s', error)

        self._watchdog = threading.Thread(target=kick, name='ur_rtde watchdog', daemon=True)
        self._watchdog.start()

    def _construct(self, what: str, cls: Callable[..., Any], *args: Any) -> Any:
        try:
            return self._bounded(what, cls, *args, timeout_s=self.config.connect_timeout_s,
                                 on_late=_disconnect_quietly, track=False)
        except RobotError:
            raise
        except Exception as error:
            if 'already in use' in str(error):
                raise RegistersInUseError(
                    f"{what}({self.config.ip}): the controller's RTDE input registers are "
                    'taken by another client (EtherNet/IP, PROFINET or MODBUS enabled in the '
                    'installation, or the UR ROS driver running): disable it, or stop that '
                    f'client, before moransac connects ({error})') from error
            raise RobotConnectionError(f'{what}({self.config.ip}): {error}') from error

    def close(self) -> None:
        """Disconnect every interface (bounded, errors ignored); outputs keep their level."""
        # A call abandoned past its bound may still be inside an interface: give it the
        # I/O bound to return before the interface is disconnected under it (ur_rtde then
        # crashes the process).
        deadline = time.monotonic() + self.config.io_timeout_s
        self._stop_kicking()
        for thread in self._abandoned:
            thread.join(max(0.0, deadline - time.monotonic()))
        self._abandoned = [thread for thread in self._abandoned if thread.is_alive()]
        for name in ('_control', '_io', '_receive'):
            interface = getattr(self, name)
            setattr(self, name, None)
            if interface is not None:
                # RTDEControlInterface.disconnect joins its receive thread and then sleeps
                # 0.5 s by design; a bound below that abandons a healthy interface, whose
                # thread can later abort the process when the controller goes away.
                extra = _CONTROL_DISCONNECT_S if name == '_control' else 0.0
                try:
                    self._bounded(f'{name[1:]} disconnect', interface.disconnect,
                                  timeout_s=self.config.io_timeout_s + extra, track=False)
                except Exception as error:
                    log.debug('%s disconnect: %s', name[1:], error)
        self._broken = False

    # -- reads ---------------------------------------------------------------------------

    def tcp_pose(self) -> np.ndarray:
        """Return the (6,) actual TCP pose (``getActualTCPPose``), also in dry run."""
        receive = self._need('receive')
        pose = np.asarray(self._call('getActualTCPPose', receive.getActualTCPPose), dtype=float)
        if pose.shape != (6,) or not np.all(np.isfinite(pose)):
            raise RobotError(f'getActualTCPPose returned {pose.tolist()!r}, not 6 numbers')
        return pose

    def vacuum_ok(self) -> bool:
        """Read the vacuum sensor as configured (digital bit or analog threshold)."""
        receive = self._need('receive')
        return bool(self._call('vacuum input', self._vacuum_reading, receive))

    def _vacuum_reading(self, receive: Any) -> bool:
        """Return the sensor's reading on ``receive`` (unbounded: the caller bounds it)."""
        cfg = self.config
        if cfg.vacuum_input == 'digital':
            bits = int(receive.getActualDigitalInputBits())
            return bool(bits >> cfg.vacuum_input_index & 1) == cfg.vacuum_active_high
        value = float(getattr(receive, f'getStandardAnalogInput{cfg.vacuum_input_index}')())
        if cfg.vacuum_active_high:
            return value >= cfg.vacuum_threshold
        return value <= cfg.vacuum_threshold

    def _links_up(self) -> bool:
        """Whether every opened interface says its link is up (whatever a timeout marked)."""
        opened = [i for i in (self._receive, self._control, self._io) if i is not None]
        try:
            return bool(opened) and all(bool(i.isConnected()) for i in opened)
        except Exception:
            return False

    def protective_stopped(self) -> bool:
        """
        Return True while any safety-status bit but normal and reduced mode is set.

        Such a bit is a protective, safeguard or emergency stop, a violation, a fault, recovery
        mode.
        """
        receive = self._need('receive')
        bits = int(self._call('getSafetyStatusBits', receive.getSafetyStatusBits))
        return safety_error('safety status', bits) is not None

    def watch_vacuum(self, on: bool) -> None:
        """See :meth:`Robot.watch_vacuum`: the move watcher reads the sensor every poll."""
        self._watching_vacuum = bool(on)

    def request_stop(self) -> None:
        """
        Stop the move in progress from another thread (the node's ``~/stop``).

        The move's watcher sends ``stopL`` and raises MotionStoppedError; later moves are
        refused (MotionStoppedError, nothing sent) until :meth:`clear_stop`.
        """
        self._stop_requested.set()

    def clear_stop(self) -> None:
        """Allow moves again after :meth:`request_stop`."""
        self._stop_requested.clear()

    # -- commands ------------------------------------------------------------------------

    def move_linear(self, pose: object, speed_m_s: float, accel_m_s2: float) -> None:
        """
        ``moveL`` to ``pose``; returns when the TCP is steady there (:meth:`_watch_move`).

        The pose and motion are checked against the safety config first (SafetyError), and a
        stopping safety status is reported before sending (ProtectiveStopError and its
        subclasses). A move past its bound is stopped and raises RobotTimeoutError, one
        stopped by :meth:`request_stop` MotionStoppedError (and so is every move after it
        until :meth:`clear_stop`); the link stays usable.
        """
        self._move(pose, speed_m_s, accel_m_s2, None)

    def move_until_contact(self, pose: object, speed_m_s: float, accel_m_s2: float,
                           mode: str, force_n: float = 15.0) -> bool:
        """
        See :meth:`Robot.move_until_contact`.

        An asynchronous ``moveL`` whose watcher also reads the vacuum sensor (``'vacuum'``) or
        ``getActualTCPForce`` (``'force'``, its change from the first reading of the move)
        every poll, and sends ``stopL`` at the contact. A seal already made before the move
        started is refused (VacuumError: the cup is blocked or the sensor is wired wrongly),
        since it would stop nothing.
        """
        if mode not in ('vacuum', 'force'):
            raise ValueError(f"contact mode must be 'vacuum' or 'force', got {mode!r}")
        return bool(self._move(pose, speed_m_s, accel_m_s2, (mode, float(force_n))))

    def _move(self, pose: object, speed_m_s: float, accel_m_s2: float,
              contact: tuple[str, float] | None) -> bool:
        """
        Run the checked, watched ``moveL`` of :meth:`move_linear` and :meth:`move_until_contact`.

        Return True when a contact stopped it.
        """
        target = self._gated_move(pose, speed_m_s, accel_m_s2)
        if target is None:
            return False
        self._need('control')
        if self.protective_stopped():
            raise self._diagnose('moveL', None)
        if self._script_stopped:
            raise RobotConnectionError('moveL: not sent: the control script was stopped after '
                                       'a safety stop; reconnect (after the stop is cleared)')
        if self._stop_requested.is_set():  # requested between moves: none is sent after it
            raise MotionStoppedError('moveL: not sent, a stop was requested (clear_stop() '
                                     'allows moves again)')
        start = self.tcp_pose()
        if contact is not None and contact[0] == 'vacuum' and self.vacuum_ok():
            raise VacuumError('vacuum before the approach touched anything: the cup is '
                              'blocked or the vacuum input is wired or configured wrongly')
        # Asynchronous: ur_rtde's control script runs the move in a thread and keeps reading
        # commands, so a stopL reaches the arm during the move (a blocking moveL runs inline
        # and cannot be stopped until it ends).
        try:
            done = self._control_call('moveL', 'moveL', [float(v) for v in target],
                                      float(speed_m_s), float(accel_m_s2), True)
            if done is False:
                self._settled_error('moveL')
            return self._watch_move(target, move_duration_s(start, target, speed_m_s,
                                                            accel_m_s2), contact)
        except ProtectiveStopError as error:
            # Whoever called (a pick, observe, clearing, calibration, the hardware check): a
            # safety stop ends the program here, so that the interrupted move cannot resume
            # by itself when the safeguard closes (automatic reset).
            raise self._ended_after(error) from error

    def _ended_after(self, error: ProtectiveStopError) -> ProtectiveStopError:
        """
        End the program after a safety stop (:meth:`stop`) and check the suction output kept.

        Return ``error``, or the same class with what could not be done added.
        """
        notes = []
        try:
            self.stop()
        except RobotError as failure:
            notes.append(f'the program could not be ended ({failure}): the interrupted move '
                         'may resume when the stop clears; end the program on the pendant')
        mismatch = self._suction_output_mismatch()
        if mismatch:
            notes.append(mismatch)
            log.critical('%s', mismatch)
        if not notes:
            return error
        return type(error)(f'{error}; ' + '; '.join(notes))

    def _suction_output_mismatch(self) -> str:
        """
        Return a warning when the ejector's output no longer reads what was last set ('' if so).

        A UR installation can set an output on program stop; the hold rule needs the ejector's
        output kept (docs/UR5_LIVE.md, the bring-up checklist).
        """
        expected = self._suction_set
        receive = self._receive
        if expected is None or receive is None or self._broken:
            return ''
        cfg = self.config
        try:
            bits = int(self._bounded('getActualDigitalOutputBits',
                                     receive.getActualDigitalOutputBits,
                                     timeout_s=cfg.io_timeout_s))
        except Exception as failure:
            return f'the suction output could not be read back after the stop ({failure})'
        on = self._output_level(bits, cfg.suction_output_index) == cfg.suction_active_high
        if on == expected:
            return ''
        return (f'the suction output reads {"on" if on else "OFF"} after the program stop, '
                f'but was set {"on" if expected else "off"}: the installation changes the '
                f'ejector output ({cfg.suction_output} DO {cfg.suction_output_index}) on '
                'program stop; set its action to none (docs/UR5_LIVE.md)')

    def _settled_error(self, what: str) -> None:
        """Raise the clearest error for a refused or failed move."""
        # The control interface saw the stop on its own stream; the receive interface's
        # next package may not have arrived yet: give it a few periods before diagnosing.
        deadline = time.monotonic() + _SETTLE_PERIODS / self.config.rtde_frequency_hz
        while time.monotonic() < deadline:
            error = self._diagnose(what, None)
            if type(error) is not RobotError:
                raise error
            time.sleep(1.0 / self.config.rtde_frequency_hz)
        raise self._diagnose(what, None)

    def _watch_move(self, target: np.ndarray, duration_s: float,
                    contact: tuple[str, float] | None = None) -> bool:
        """
        Poll an asynchronous move until the TCP is steady at ``target`` or until the contact.

        It returns False at ``target`` or, with ``contact`` (``(mode, force_n)``), True at the
        contact, where it is stopped.

        The move may take ``duration_s`` stretched by the controller's speed scaling (the
        slider times its own scaling: ``getSpeedScalingCombined``, read every poll and
        integrated, so a slider moved during the move counts), plus ``move_timeout_margin_s``;
        the scaling counts at ``min_speed_scaling`` at least. Past that, on a request to stop,
        or when the safety status stops the arm, ``stopL`` is sent (the link is not blamed)
        and the matching error raised.
        """
        cfg = self.config
        receive = self._need('receive')
        period = max(1.0 / cfg.rtde_frequency_hz, _POLL_PERIOD_S)
        budget = duration_s + cfg.move_timeout_margin_s  # in move seconds at full speed
        progress, last, steady = 0.0, time.monotonic(), 0
        started, previous = last, None

        mode, force_limit = contact if contact is not None else (None, math.inf)
        sense_vacuum = self._watching_vacuum or mode == 'vacuum'
        tare: np.ndarray | None = None

        def read() -> tuple[int, list[float], float, bool | None, list[float] | None, int]:
            # One bounded call (one thread) for the whole poll: the receive interface's
            # cached state.
            return (int(receive.getSafetyStatusBits()), list(receive.getActualTCPPose()),
                    float(receive.getSpeedScalingCombined()),
                    self._vacuum_reading(receive) if sense_vacuum else None,
                    list(receive.getActualTCPForce()) if mode == 'force' else None,
                    int(receive.getRuntimeState()))

        while True:
            if self.on_poll is not None:
                self.on_poll()
            # ur_rtde's getters on an interface whose link dropped can crash the process:
            # ask each interface first, and diagnose a lost link as such.
            if not self.is_connected:
                raise self._diagnose('moveL', None)
            try:
                bits, reading, scaling, sealed, force, runtime = self._call('moveL state', read)
            except RobotTimeoutError as error:
                if not self._links_up():
                    raise RobotConnectionError(f'moveL: the connection to {cfg.ip} was '
                                               'lost') from error
                raise
            safety = safety_error('moveL', bits)
            if safety is not None:
                raise safety  # the controller has stopped the arm itself
            if runtime == _RUNTIME_STOPPED:
                raise RobotError('moveL: the control script stopped during the move (the '
                                 "ur_rtde watchdog starved, or the pendant's stop); the arm "
                                 'was stopped by the controller; reconnect')
            if self._stop_requested.is_set():
                self._stop_after('moveL', MotionStoppedError('moveL: stopped on request'))
            if self._watching_vacuum and sealed is False:
                self._stop_after('moveL', VacuumError('vacuum lost during the move; the arm '
                                                      'was stopped'))
            if mode == 'vacuum' and sealed:
                self.stop()
                log.info('moveL: the cup sealed; stopped at the contact')
                return True
            if force is not None:
                wrench = np.asarray(force, dtype=float)
                if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
                    raise RobotError(f'getActualTCPForce returned {force!r}, not 6 numbers')
                tare = wrench[:3] if tare is None else tare
                change = float(np.linalg.norm(wrench[:3] - tare))
                if change > force_limit:
                    self.stop()
                    log.info('moveL: the TCP force changed by %.1f N; stopped at the contact',
                             change)
                    return True
            pose = np.asarray(reading, dtype=float)
            if pose.shape != (6,) or not np.all(np.isfinite(pose)):
                raise RobotError(f'getActualTCPPose returned {reading!r}, not 6 numbers')
            still = previous is not None and float(
                np.linalg.norm(pose[:3] - previous[:3])) <= _STEADY_M
            previous = pose
            # Arrived: at the target, at rest, and the profile's time run out (a slow arm
            # creeping through its last fraction of a millimetre is not at rest yet).
            if (still and progress >= duration_s
                    and float(np.linalg.norm(pose[:3] - target[:3])) <= _AT_TARGET_M
                    and rotation_angle(pose, target) <= _AT_TARGET_RAD):
                steady += 1
                if steady >= 2:
                    return False
            else:
                steady = 0
            now = time.monotonic()
            progress += (now - last) * max(min(scaling, 1.0), cfg.min_speed_scaling)
            last = now
            if progress > budget:
                self._stop_after('moveL', RobotTimeoutError(
                    f'moveL: not at the target after {now - started:.1f} s (the move should '
                    f'take {duration_s:.1f} s at full speed, speed scaling now {scaling:.2f}, '
                    f'margin {cfg.move_timeout_margin_s:g} s); the arm was stopped'))
            time.sleep(period)

    def _stop_after(self, what: str, error: RobotError) -> None:
        """Send stopL, then raise ``error`` (with the stop's own failure if it fails)."""
        try:
            self.stop()
        except RobotError as stop_error:
            raise type(error)(f'{error}; stopL failed too: {stop_error}') from stop_error
        raise error

    def suction(self, on: bool) -> None:
        """Set the ejector's digital output (standard or tool) to the level meaning ``on``."""
        if self.dry_run:
            self._withheld('suction', bool(on))
            return
        self._suction_set = bool(on)
        self._switch(self.config.suction_output_index, on, confirm=not on)

    def set_payload(self, mass_kg: float, cog_m: Sequence[float]) -> None:
        """``setPayload(mass_kg, cog_m)`` on the control interface."""
        if self.dry_run:
            self._withheld('set_payload', float(mass_kg), [float(v) for v in cog_m])
            return
        if self._control_call('setPayload', 'setPayload', float(mass_kg),
                              [float(v) for v in cog_m]) is False:
            raise RobotError(f'setPayload({mass_kg:.3f} kg) was refused by {self.config.ip}')

    def blow_off(self, on: bool) -> None:
        """Set the blow-off valve's output (``blow_off_output_index``, the ejector's bank)."""
        cfg = self.config
        if cfg.blow_off_output_index < 0:
            raise RobotError('robot.blow_off_output_index is -1: no blow-off valve is wired')
        if self.dry_run:
            self._withheld('blow_off', bool(on))
            return
        self._switch(cfg.blow_off_output_index, on, confirm=True)

    def _switch(self, index: int, on: bool, confirm: bool) -> None:
        """Drive output ``index`` of the ejector's bank to the level meaning ``on``."""
        cfg = self.config
        io = self._need('io')
        level = bool(on) == cfg.suction_active_high
        if cfg.suction_output == 'standard':
            what, setter = f'setStandardDigitalOut({index})', io.setStandardDigitalOut
        else:
            what, setter = f'setToolDigitalOut({index})', io.setToolDigitalOut
        if self._call(what, setter, index, level) is False:
            raise self._diagnose(what, None)
        if confirm:  # releasing is safety: see the output actually switch, or say so
            self._confirm_output(what, setter, level, index)

    def _output_level(self, bits: int, index: int) -> bool:
        """Return the level of output ``index`` of the ejector's bank in ``bits``."""
        return bool(bits >> (index + (16 if self.config.suction_output == 'tool' else 0)) & 1)

    def _confirm_output(self, what: str, setter: Callable[..., Any], level: bool,
                        index: int) -> None:
        """
        Wait until ``getActualDigitalOutputBits`` shows output ``index`` at ``level``.

        The wait is ``_SETTLE_PERIODS`` RTDE periods, sending it once more if not; RobotError
        if it still does not.
        """
        cfg = self.config
        receive = self._need('receive')
        period = 1.0 / cfg.rtde_frequency_hz
        for attempt in range(2):
            if attempt:
                self._call(what, setter, index, level)
            deadline = time.monotonic() + _SETTLE_PERIODS * period
            while True:
                bits = int(self._call('getActualDigitalOutputBits',
                                      receive.getActualDigitalOutputBits))
                if self._output_level(bits, index) == level:
                    return
                if time.monotonic() >= deadline:
                    break
                time.sleep(period)
        device = 'suction' if index == cfg.suction_output_index else 'the blow-off valve'
        raise RobotError(f'{what}: the output still reads {"high" if not level else "low"} '
                         f'after two tries; {device} may still be on')

    def stop(self) -> None:
        """
        ``stopL`` with ``stop_accel_m_s2``; after a safety stop, end the program instead.

        A safety stop (a safeguard stop above all) only pauses the program, which resumes the
        interrupted move once the safeguard closes (automatic reset), and a paused script reads
        no command: ur_rtde does not even send stopL or stopScript then (it finds the script
        not running). So the program is ended (:meth:`_end_program`) and the next move needs
        a reconnect, which uploads the script again.
        """
        if self.dry_run:
            self._withheld('stop')
            return
        if self._control is None and self._io is not None:
            log.info('stop: connected for I/O only, no program of this driver runs at %s',
                     self.config.ip)
            return
        if self._safety_holds_arm():
            self._end_program()
            return
        self._control_call('stopL', 'stopL', self.config.stop_accel_m_s2)

    def _end_program(self) -> None:
        """
        End the program the safety system paused: the dashboard's stop, else the watchdog.

        The watchdog's kicks stop first. The dashboard's ``stop`` ends the program at once where
        the dashboard obeys (Remote Control on an e-Series; a CB3 always). Where it refuses
        (Local mode, the ExternalControl URCap's usual set-up) or cannot be reached, the
        starved RTDE watchdog ends it: ur_rtde sets it with the action "stop", which the
        controller takes 1 / ``watchdog_hz`` after the last kick; this waits up to
        :func:`watchdog_stop_bound_s` for the runtime state to read stopped. RobotError when
        neither ended it (or no watchdog is set), saying so.
        """
        self._script_stopped = True  # reconnect (a fresh script) before moving again
        self._stop_kicking()
        cfg = self.config
        try:
            answer = dashboard_command(cfg.ip, 'stop', cfg.io_timeout_s)
        except RobotError as error:
            answer = str(error)
        if answer.lower().startswith('stopped'):
            log.warning('the dashboard stop ended the program at %s (a safety stop paused it)',
                        cfg.ip)
            return
        why = f'the dashboard did not end the program ({answer!r})'
        if cfg.watchdog_hz <= 0:
            raise RobotError(f'{why}, and robot.watchdog_hz is 0, so nothing else can: end '
                             'the program on the pendant before the stop is reset')
        bound = watchdog_stop_bound_s(cfg)
        log.warning('%s: ending it through the RTDE watchdog (kicks stopped; the controller '
                    'stops the program %.2g s after the last kick)', why, 1.0 / cfg.watchdog_hz)
        receive, period = self._need('receive'), 1.0 / cfg.rtde_frequency_hz
        deadline, runtime = time.monotonic() + bound, None
        while True:
            if self.on_poll is not None:
                self.on_poll()  # ProcessRobot's heartbeat: this worker is alive
            try:
                runtime = int(self._bounded('getRuntimeState', receive.getRuntimeState,
                                            timeout_s=cfg.io_timeout_s))
            except Exception as error:  # the wait goes on to its bound
                log.debug('getRuntimeState: %s', error)
            if runtime == _RUNTIME_STOPPED:
                log.warning('the RTDE watchdog ended the program at %s', cfg.ip)
                return
            if time.monotonic() >= deadline:
                break
            time.sleep(max(period, _POLL_PERIOD_S))
        raise RobotError(f'{why}, and it still runs {bound:.2g} s after the watchdog kicks '
                         f'stopped (runtime state {runtime}): end the program on the pendant '
                         'before the stop is reset')

    def _stop_kicking(self) -> None:
        """Stop the watchdog's kick thread (the next connect starts another)."""
        self._watchdog_stop.set()
        thread, self._watchdog = self._watchdog, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(self.config.io_timeout_s)

    def _safety_holds_arm(self) -> bool:
        """
        Return True when a stopping safety-status bit is set.

        False when unreadable: stopL is tried then.
        """
        receive = self._receive
        if receive is None or self._broken:
            return False
        try:
            bits = int(self._bounded('getSafetyStatusBits', receive.getSafetyStatusBits,
                                     timeout_s=self.config.io_timeout_s))
        except Exception:
            return False
        return safety_error('stop', bits) is not None
