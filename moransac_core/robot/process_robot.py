"""
:class:`ProcessRobot`: a :class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot` in a child.

The robot runs in a child process, so that ur_rtde can freeze or crash only that process.

Why: ur_rtde's constructors hold the GIL while they connect, so a controller that answers the
pre-flight probe and then stalls freezes every thread of the process that made them; and an
interface abandoned after a fault can abort its process later (SIGABRT) when the controller
goes away (docs/UR_EMULATOR.md, findings 1 and 3). Neither can be bounded from inside the
process. Here the parent keeps only a pipe and a deadline per call:

* every interface call is forwarded to a worker (``multiprocessing``, the ``spawn`` context,
  so nothing of the parent is inherited) and answered within a deadline measured in the
  parent: ``io_timeout_s`` for reads, outputs and stops; the move's expected duration plus
  ``move_timeout_margin_s`` (and the worker's own pre-move reads) for a move; every connect
  attempt's constructors for :meth:`~ProcessRobot.connect`. The deadlines sit a little above
  the worker's own bounds, so a worker that can still answer reports its own, sharper error;
* the worker's :class:`~moransac_core.robot.errors.RobotError` is raised again in the parent
  as the same class with the same message (rebuilt from its name and text, never unpickled);
* a worker past its deadline is killed (:class:`~moransac_core.robot.errors.RobotTimeoutError`),
  a worker that dies (EOF on the pipe) is reaped
  (:class:`~moransac_core.robot.errors.RobotConnectionError` naming its exit status or
  signal); either way the robot is disconnected and the next :meth:`~ProcessRobot.connect`
  (or :meth:`~ProcessRobot.reconnect`, as the pick's release-on-abort path does) starts a
  fresh worker;
* the safety checks (:func:`~moransac_core.robot.safety.check_pose`,
  :func:`~moransac_core.robot.safety.check_motion`) run in the parent before anything is sent,
  and dry run is decided in the parent too: withheld commands never reach the worker;
* :meth:`~ProcessRobot.close` asks the worker to disconnect (bounded), then ends it:
  terminate, then kill. It never hangs and never raises.

Every connect starts a fresh worker, and every close ends it, so an interface abandoned during
one connection can never outlive it in a process anyone still uses. The worker ignores SIGINT
(Ctrl-C in a terminal reaches the whole process group; the parent decides when it ends) and
exits when the parent goes away. Its log records come back over the pipe and are logged in the
parent under their own logger names.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any, cast

import numpy as np

from moransac_core.robot import errors
from moransac_core.robot.config import RobotConfig, SafetyConfig
from moransac_core.robot.errors import RobotConnectionError, RobotError, RobotTimeoutError
from moransac_core.robot.interface import Robot
from moransac_core.robot.safety import CommandGate
from moransac_core.robot.sim import move_duration_s
from moransac_core.robot.ur_rtde_robot import stop_bound_s

__all__ = ['END_WAIT_S', 'SLACK_S', 'START_TIMEOUT_S', 'DriverFactory', 'ProcessRobot',
           'describe_exit']

log = logging.getLogger(__name__)

#: A robot built in the worker from the parent's configs; must pickle (a module-level name).
DriverFactory = Callable[[RobotConfig, SafetyConfig], Robot]

#: Added to every deadline above the worker's own bound, so the worker reports first when it
#: still can.
SLACK_S = 1.0
#: How long a fresh worker may take to import numpy, the robot layer and start serving.
START_TIMEOUT_S = 30.0
#: Per step of ending a worker (exit, terminate, kill): a frozen one is killed within it.
END_WAIT_S = 1.0
_CONTROL_DISCONNECT_S = 1.0  # UrRtdeRobot gives the control interface's disconnect this more
_SETTLE_PERIODS = 10  # UrRtdeRobot's wait, in RTDE periods, after a refused move
#: The errors a worker's failure is raised as in the parent, by class name.
_ERRORS: dict[str, type[RobotError]] = {name: getattr(errors, name) for name in errors.__all__}
#: What the parent may ask of the worker: ``name -> is it a property``.
_OFFERED = {'connect': False, 'connect_io': False, 'is_motion_ready': True,
            'tcp_pose': False, 'move_linear': False, 'move_until_contact': False,
            'suction': False, 'blow_off': False,
            'vacuum_ok': False, 'stop': False, 'is_connected': True, 'is_live': True,
            'watch_vacuum': False, 'clear_stop': False, 'set_payload': False}


def describe_exit(code: int | None) -> str:
    """``'killed by SIGABRT'``, ``'exit status 3'`` or ``'still running'`` for an exit code."""
    if code is None:
        return 'still running'
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit status {code}'


# -- the worker's side ------------------------------------------------------------------------


class _PipeHandler(logging.Handler):
    """Sends each log record's level, logger name and message to the parent."""

    def __init__(self, send: Callable[[tuple[Any, ...]], None], level: int) -> None:
        super().__init__(level)
        self._send = send

    def emit(self, record: logging.LogRecord) -> None:
        with contextlib.suppress(Exception):  # the parent is gone: nothing to tell
            self._send(('log', record.levelno, record.name, record.getMessage()))


def _error_reply(error: RobotError) -> tuple[Any, ...]:
    """``('raise', class name, message)`` with the nearest class the parent knows."""
    name = next(c.__name__ for c in type(error).__mro__ if c.__name__ in _ERRORS)
    return ('raise', name, str(error))


def _serve(conn: Connection, config: RobotConfig, safety: SafetyConfig,
           driver: DriverFactory | None, log_level: int) -> None:
    """Run the worker: build the robot, answer ``(name, args)`` requests until close or EOF."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    send_lock = threading.Lock()

    def send(message: tuple[Any, ...]) -> None:
        with send_lock:
            conn.send(message)

    root = logging.getLogger()
    root.handlers[:] = [_PipeHandler(send, log_level)]  # the parent logs them, once
    root.setLevel(log_level)
    try:
        if driver is None:
            from moransac_core.robot.ur_rtde_robot import UrRtdeRobot

            driver = UrRtdeRobot
        robot = driver(config, safety)
    except Exception as error:
        send(('error', f'{type(error).__name__}: {error}'))
        os._exit(1)
    stop = getattr(robot, 'request_stop', None)
    if stop is not None:  # the parent's request_stop, during a move
        signal.signal(signal.SIGUSR1, lambda *_: stop())
    beats = {'last': 0.0}

    def alive() -> None:  # the parent's heartbeat during a move, at most every 0.2 s
        now = time.monotonic()
        if now - beats['last'] >= _HEARTBEAT_PERIOD_S:
            beats['last'] = now
            send(('alive',))

    if hasattr(robot, 'on_poll'):
        robot.on_poll = alive
    send(('ready', os.getpid()))
    while True:
        try:
            name, args = conn.recv()
        except (EOFError, OSError):  # the parent went away
            break
        if name == 'close':
            break
        try:
            value = getattr(robot, name)  # a property's value, or the method
            if not _OFFERED[name]:
                value = value(*args)
            if isinstance(value, np.ndarray):
                value = value.tolist()
        except RobotError as error:
            send(_error_reply(error))
        except Exception as error:  # a bug, or the driver raised something unexpected
            log.error('%s raised in the worker:\n%s', name, traceback.format_exc())
            send(('error', f'{type(error).__name__}: {error}'))
        else:
            send(('ok', value))
    robot.close()  # bounded inside UrRtdeRobot
    with contextlib.suppress(Exception):
        send(('ok', None))
    # Skip interpreter finalisation: a ur_rtde thread abandoned during a fault can abort it
    # (std::terminate), which would only add noise now.
    os._exit(0)


# -- the parent's side ------------------------------------------------------------------------


_HEARTBEAT_PERIOD_S = 0.2
"""The worker's heartbeat period during a move."""


class _Worker:
    """One worker process and its end of the pipe."""

    def __init__(self, process: Any, conn: Connection, ip: str) -> None:
        self.process, self.conn, self.ip = process, conn, ip
        self.pid: int = process.pid

    def alive(self) -> bool:
        return bool(self.process.is_alive())

    def exchange(self, what: str, message: tuple[Any, ...], timeout_s: float,
                 heartbeat_s: float | None = None) -> tuple[Any, ...]:
        """Send ``message``, return the reply; RobotTimeoutError / RobotConnectionError."""
        try:
            self.conn.send(message)
        except (OSError, ValueError) as error:
            raise self._died(what) from error
        return self.reply(what, timeout_s, heartbeat_s=heartbeat_s)

    def reply(self, what: str, timeout_s: float, why: str | None = None,
              heartbeat_s: float | None = None) -> tuple[Any, ...]:
        """
        Return the next reply within ``timeout_s`` (log records on the way are logged).

        Past it the worker is killed and RobotTimeoutError names ``why`` (by default a stalled
        controller). With ``heartbeat_s`` the worker must also say it is alive (a move's every
        poll) at least that often: a frozen worker is found in seconds, not at the end of a
        long move.
        """
        why = why if why is not None else (f'ur_rtde is stuck, as on a controller at {self.ip} '
                                           'that stopped answering')
        start = time.monotonic()
        deadline = start + timeout_s
        stall = start + heartbeat_s if heartbeat_s is not None else deadline
        while True:
            now = time.monotonic()
            left = min(deadline, stall) - now
            try:
                ready = left > 0 and self.conn.poll(left)
                if not ready:
                    self.kill()
                    stalled = heartbeat_s is not None and time.monotonic() < deadline
                    waited = heartbeat_s if stalled else timeout_s
                    raise RobotTimeoutError(
                        f'{what}: the ur_rtde worker (pid {self.pid}) gave no answer within '
                        f'{waited:.3g} s ({why}); worker killed; reconnect')
                message = self.conn.recv()
            except (EOFError, OSError) as error:
                raise self._died(what) from error
            if message[0] == 'log':
                _, level, name, text = message
                logging.getLogger(name).log(level, 'ur_rtde worker: %s', text)
                continue
            if message[0] == 'alive':
                if heartbeat_s is not None:
                    stall = time.monotonic() + heartbeat_s
                continue
            return cast(tuple[Any, ...], message)

    def _died(self, what: str) -> RobotConnectionError:
        code = self.end(wait_s=END_WAIT_S)
        return RobotConnectionError(f'{what}: the ur_rtde worker (pid {self.pid}) died, '
                                    f'{describe_exit(code)}; the link to {self.ip} is gone; '
                                    'reconnect')

    def kill(self) -> None:
        try:
            self.process.kill()
            self.process.join(END_WAIT_S)
        except Exception as error:  # already reaped by another thread
            log.debug('kill worker %d: %s', self.pid, error)
        self.conn.close()

    def end(self, wait_s: float) -> int | None:
        """Wait ``wait_s`` for the worker to exit, then terminate, then kill; its exit code."""
        process = self.process
        try:
            process.join(wait_s)
            for stop in (process.terminate, process.kill):
                if process.exitcode is not None:
                    break
                stop()
                process.join(END_WAIT_S)
        except Exception as error:  # reaped by another thread meanwhile
            log.debug('end worker %d: %s', self.pid, error)
        self.conn.close()
        return cast('int | None', process.exitcode)


class ProcessRobot(CommandGate, Robot):
    """
    A UR arm driven through ur_rtde in a worker process (see the module docstring).

    Parameters
    ----------
    config : as for :class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot`; its timeouts
        also set the parent's deadlines.
    safety : every move is checked against it here, before it is sent.
    driver : what the worker builds from ``(config, safety)``; a module-level callable (it is
        pickled by name). None: :class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot`. Tests
        pass fakes that hang or die.

    """

    def __init__(self, config: RobotConfig | None = None, safety: SafetyConfig | None = None,
                 driver: DriverFactory | None = None) -> None:
        self.config = config if config is not None else RobotConfig(backend='ur_rtde')
        self.safety = safety if safety is not None else SafetyConfig()
        self.driver = driver
        #: What dry run withheld, in order: ``(name, args)`` (as UrRtdeRobot records it).
        self.dry_run_log: list[tuple[str, tuple[Any, ...]]] = []
        self._worker: _Worker | None = None
        self._lock = threading.RLock()
        #: Seconds the latest worker took from spawn to ready (its interpreter and imports:
        #: it grows with the machine's load; the connect deadline starts after it).
        self.last_start_s: float | None = None

    # -- deadlines ---------------------------------------------------------------------------

    @property
    def io_deadline_s(self) -> float:
        """The parent's bound on a read or an output."""
        return self.config.io_timeout_s + SLACK_S

    @property
    def stop_deadline_s(self) -> float:
        """The parent's bound on a stop: stopL, or the end of a paused program."""
        return stop_bound_s(self.config) + SLACK_S

    @property
    def connect_deadline_s(self) -> float:
        """
        The parent's bound on :meth:`connect` once the worker runs.

        Each of the ``1 + connect_retries`` attempts may spend ``connect_timeout_s`` on each of
        its three constructors and then close what it opened.
        """
        cfg = self.config
        attempt = 3 * cfg.connect_timeout_s + self._close_bound_s
        return (1 + cfg.connect_retries) * attempt + cfg.connect_retries * cfg.retry_delay_s \
            + SLACK_S

    @property
    def _close_bound_s(self) -> float:
        """UrRtdeRobot.close: three bounded disconnects, the control one a second longer."""
        return 3 * self.config.io_timeout_s + _CONTROL_DISCONNECT_S

    @property
    def heartbeat_s(self) -> float:
        """
        The longest silence of a moving worker before it counts as frozen.

        During a move the worker says it is alive every poll; a gap longer than this (its
        three bounded reads of one poll, and some slack) means it froze.
        """
        return 3 * self.config.io_timeout_s + SLACK_S

    def move_deadline_s(self, start: object, target: object, speed_m_s: float,
                        accel_m_s2: float) -> float:
        """
        Return the parent's bound on a move.

        The bound covers the worker's own bound at the slowest speed scaling it waits for (the
        move's duration plus the margin, over ``min_speed_scaling``), its reads, the stop it
        sends past that bound or after a safety stop (:func:`stop_bound_s`), its settling.
        """
        cfg = self.config
        duration = move_duration_s(np.asarray(start, dtype=float),
                                   np.asarray(target, dtype=float), speed_m_s, accel_m_s2)
        return ((duration + cfg.move_timeout_margin_s) / cfg.min_speed_scaling
                + 4 * cfg.io_timeout_s + stop_bound_s(cfg)
                + _SETTLE_PERIODS / cfg.rtde_frequency_hz + SLACK_S)

    # -- the worker --------------------------------------------------------------------------

    @property
    def pid(self) -> int | None:
        """The worker's process id while one runs."""
        worker = self._worker
        return worker.pid if worker is not None else None

    def _start(self) -> _Worker:
        started = time.monotonic()
        context = multiprocessing.get_context('spawn')
        parent_end, child_end = context.Pipe()
        level = logging.getLogger('moransac_core').getEffectiveLevel()
        process = context.Process(target=_serve, name='ur_rtde worker', daemon=True,
                                  args=(child_end, self.config, self.safety, self.driver, level))
        process.start()
        child_end.close()  # so that the worker's death reads as EOF here
        worker = _Worker(process, parent_end, self.config.ip)
        reply = worker.reply('starting the ur_rtde worker', START_TIMEOUT_S,
                             why='a worker that cannot import and start')
        if reply[0] != 'ready':
            worker.end(wait_s=END_WAIT_S)
            raise RobotConnectionError(f'the ur_rtde worker could not start: {reply[-1]}')
        self.last_start_s = time.monotonic() - started
        log.info('ur_rtde worker started (pid %d) in %.2f s', worker.pid, self.last_start_s)
        return worker

    def _call(self, what: str, name: str, *args: Any, timeout_s: float | None = None,
              heartbeat_s: float | None = None) -> Any:
        """Forward ``name(*args)`` to the worker within ``timeout_s``; its answer or error."""
        with self._lock:
            worker = self._worker
            if worker is None:
                raise RobotConnectionError(f'{what}: not connected to {self.config.ip}; call '
                                           'connect()')
            try:
                reply = worker.exchange(what, (name, args), timeout_s or self.io_deadline_s,
                                        heartbeat_s)
            except RobotConnectionError:
                if self._worker is worker:
                    self._worker = None
                raise
        if reply[0] == 'ok':
            return reply[1]
        if reply[0] == 'raise':
            _, kind, text = reply
            raise _ERRORS.get(kind, RobotError)(text)
        raise RobotError(f'{what}: the ur_rtde worker failed: {reply[-1]}')

    # -- link --------------------------------------------------------------------------------

    @property
    def dry_run(self) -> bool:
        """True when nothing that moves or switches an output is sent."""
        return self.config.dry_run

    @property
    def is_connected(self) -> bool:
        """True when a worker runs and its robot reports every link up; never raises."""
        if self._worker is None:
            return False
        try:
            return bool(self._call('is_connected', 'is_connected'))
        except RobotError:
            return False

    @property
    def is_live(self) -> bool:
        """
        True when connected with motion enabled.

        Fail-closed: a worker that cannot answer counts as live (the interlocks that ask, such
        as the hand-eye one, then hold).
        """
        if self.dry_run or self._worker is None:
            return False
        try:
            return bool(self._call('is_live', 'is_live'))
        except RobotError:
            return True

    @property
    def is_motion_ready(self) -> bool:
        """True when the worker's robot is connected for motion, not for I/O only."""
        if self._worker is None:
            return False
        try:
            return bool(self._call('is_motion_ready', 'is_motion_ready'))
        except RobotError:
            return False

    def connect(self) -> None:
        """
        Start a fresh worker and connect it (``connect_retries`` inside the worker).

        Raises what the worker's connect raised, RobotTimeoutError when the worker froze (it is
        killed), RobotConnectionError when it died. A robot connected for motion is left as it
        is; one :meth:`connect_io` connected gets a fresh worker.
        """
        with self._lock:
            if self.is_motion_ready:
                return
            self._fresh_worker('connect')

    def connect_io(self) -> None:
        """
        Start a fresh worker and open its I/O link only (:meth:`UrRtdeRobot.connect_io`).

        A connected robot is left as it is.
        """
        with self._lock:
            if self.is_connected:
                return
            self._fresh_worker('connect_io')

    def _fresh_worker(self, name: str) -> None:
        self.close()
        self._worker = self._start()
        try:
            self._call(name, name, timeout_s=self.connect_deadline_s)
        except RobotError:
            self.close()
            raise

    def close(self) -> None:
        """Ask the worker to disconnect (bounded), then end it; never hangs, never raises."""
        acquired = self._lock.acquire(timeout=self.io_deadline_s)
        try:
            worker, self._worker = self._worker, None
            if worker is None:
                return
            if acquired and worker.alive():
                try:
                    worker.exchange('close', ('close', ()), self._close_bound_s + SLACK_S)
                except RobotError as error:
                    log.warning('close: %s', error)
            code = worker.end(wait_s=END_WAIT_S)
            log.info('ur_rtde worker %d ended: %s', worker.pid, describe_exit(code))
        finally:
            if acquired:
                self._lock.release()

    # -- reads -------------------------------------------------------------------------------

    def tcp_pose(self) -> np.ndarray:
        """Return the (6,) actual TCP pose, read by the worker."""
        return np.asarray(self._call('getActualTCPPose', 'tcp_pose'), dtype=float)

    def vacuum_ok(self) -> bool:
        """Read the vacuum sensor in the worker."""
        return bool(self._call('vacuum input', 'vacuum_ok'))

    # -- commands ----------------------------------------------------------------------------

    def move_linear(self, pose: object, speed_m_s: float, accel_m_s2: float) -> None:
        """
        Check the move here (SafetyError), then ``moveL`` in the worker.

        The move is bounded by its expected duration from the pose the worker reads first.
        """
        target = self._gated_move(pose, speed_m_s, accel_m_s2)
        if target is None:
            return
        with self._lock:
            start = self.tcp_pose()
            bound = self.move_deadline_s(start, target, speed_m_s, accel_m_s2)
            self._call('moveL', 'move_linear', [float(v) for v in target], float(speed_m_s),
                       float(accel_m_s2), timeout_s=bound, heartbeat_s=self.heartbeat_s)

    def move_until_contact(self, pose: object, speed_m_s: float, accel_m_s2: float,
                           mode: str, force_n: float = 15.0) -> bool:
        """
        Check the move here, then :meth:`UrRtdeRobot.move_until_contact` in the worker.

        The move is bounded as :meth:`move_linear`; True when a contact stopped it.
        """
        if mode not in ('vacuum', 'force'):
            raise ValueError(f"contact mode must be 'vacuum' or 'force', got {mode!r}")
        target = self._gated_move(pose, speed_m_s, accel_m_s2)
        if target is None:
            return False
        with self._lock:
            start = self.tcp_pose()
            bound = self.move_deadline_s(start, target, speed_m_s, accel_m_s2)
            return bool(self._call('moveL until contact', 'move_until_contact',
                                   [float(v) for v in target], float(speed_m_s),
                                   float(accel_m_s2), mode, float(force_n), timeout_s=bound,
                                   heartbeat_s=self.heartbeat_s))

    def suction(self, on: bool) -> None:
        """Switch the ejector's output in the worker."""
        if self.dry_run:
            self._withheld('suction', bool(on))
            return
        self._call('suction output', 'suction', bool(on))

    def set_payload(self, mass_kg: float, cog_m: Sequence[float]) -> None:
        """Set the controller's payload in the worker."""
        if self.dry_run:
            self._withheld('set_payload', float(mass_kg), [float(v) for v in cog_m])
            return
        self._call('payload', 'set_payload', float(mass_kg), [float(v) for v in cog_m])

    def blow_off(self, on: bool) -> None:
        """Switch the blow-off valve's output in the worker."""
        if self.dry_run:
            self._withheld('blow_off', bool(on))
            return
        self._call('blow-off output', 'blow_off', bool(on))

    def watch_vacuum(self, on: bool) -> None:
        """Make the worker's move watcher read the vacuum sensor every poll while on."""
        if self.dry_run or self._worker is None:
            return
        self._call('watch vacuum', 'watch_vacuum', bool(on))

    def request_stop(self) -> None:
        """
        Stop the worker's move in progress; returns at once, from any thread.

        The stop is SIGUSR1: its handler sets the move watcher's stop flag, which sends stopL.
        """
        worker = self._worker
        if worker is not None and worker.alive() and not self.dry_run:
            with contextlib.suppress(OSError):
                os.kill(worker.pid, signal.SIGUSR1)

    def clear_stop(self) -> None:
        """
        Allow the worker's moves again after :meth:`request_stop`.

        A worker that cannot answer is replaced at the next connect, with no stop pending.
        """
        if self.dry_run or self._worker is None:
            return
        with contextlib.suppress(RobotError):
            self._call('clear stop', 'clear_stop')

    def stop(self) -> None:
        """``stopL`` in the worker."""
        if self.dry_run:
            self._withheld('stop')
            return
        self._call('stopL', 'stop', timeout_s=self.stop_deadline_s)
