"""
:class:`EmulatorProcess`: an emulator in a child process, driven over a pipe.

The emulator is a :class:`~moransac_core.testing.ur_emulator.server.UrEmulator`.

Why a process: ur_rtde's Python constructors (``RTDEReceiveInterface(...)`` and the others)
hold the GIL while they connect and handshake, so an emulator in the same interpreter cannot
answer them and the process deadlocks. The child runs the emulator; the parent calls its
methods and reads its state by name (:meth:`EmulatorProcess.call`, :meth:`EmulatorProcess.get`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, cast

from moransac_core.testing.ur_emulator.model import VacuumModel
from moransac_core.testing.ur_emulator.server import EmulatorConfig, EmulatorPortError

__all__ = [
    'LOCK_PATH', 'EmulatorProcess', 'config_from_json', 'config_to_json', 'port_lock',
    'serve_stdio',
]

#: Names the parent may read with :meth:`EmulatorProcess.get` (attributes or properties).
_READABLE = frozenset({
    'tcp_pose', 'moving', 'suction_on', 'vacuum', 'program_running', 'commands', 'scripts',
    'dashboard_log', 'rtde_log', 'releases', 'runtime_state', 'safety_status_bits',
    'safety_mode', 'robot_mode', 'tcp_force', 'tcp_offset', 'payload', 'watchdog_hz',
    'contact_surface_z_m',
})
#: Methods the parent may call with :meth:`EmulatorProcess.call`.
_CALLABLE = frozenset({
    'drop_connection', 'stop_answering', 'resume', 'set_protective_stop', 'output_bit',
    'connections', 'reset', 'fault_on_move', 'set_vacuum', 'now', 'set_pose',
    'set_speed_slider', 'set_registers_in_use', 'set_safeguard_stop', 'safeguard_reset',
    'set_emergency_stop', 'power_on', 'brake_release', 'set_safety_bits', 'stall_after_probe',
    'freeze_inputs', 'late_tick', 'lose_vacuum', 'set_remote_control',
})


LOCK_PATH = Path('/tmp/moransac-ur-emulator.lock')


@contextlib.contextmanager
def port_lock(timeout_s: float = 60.0, path: Path = LOCK_PATH) -> Iterator[bool]:
    """
    Hold an exclusive lock that serialises emulators on this machine.

    ur_rtde's ports are fixed, so two cannot run at once; yields False when it could not be had
    in ``timeout_s``.
    """
    with open(path, 'a+') as handle:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    yield False
                    return
                time.sleep(0.05)
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def config_to_json(config: EmulatorConfig) -> str:
    """Return the config as one JSON object (the vacuum model nested)."""
    return json.dumps(dataclasses.asdict(config))


def config_from_json(text: str) -> EmulatorConfig:
    """Inverse of :func:`config_to_json`."""
    values = json.loads(text)
    values['vacuum'] = VacuumModel(**values['vacuum'])
    for name in ('script_ports', 'controller_version', 'start_pose', 'tcp_offset',
                 'payload_cog_m'):
        values[name] = tuple(values[name])
    return EmulatorConfig(**values)


def serve_stdio(config: EmulatorConfig) -> int:
    """
    Run an emulator and answer JSON requests ``[verb, name, args]``, one a line on stdin.

    Answers are ``[status, value]`` lines on stdout, until stdin closes or
    ``["stop", "", []]``.
    """
    from moransac_core.testing.ur_emulator.server import UrEmulator

    def answer(status: str, value: Any) -> None:
        sys.stdout.write(json.dumps([status, value]) + '\n')
        sys.stdout.flush()

    emulator = UrEmulator(config)
    try:
        emulator.start()
    except EmulatorPortError as error:
        answer('error', str(error))
        return 2
    answer('ready', os.getpid())
    try:
        for line in sys.stdin:
            verb, name, args = json.loads(line)
            try:
                if verb == 'stop':
                    answer('ok', None)
                    return 0
                if verb == 'get' and name in _READABLE:
                    value = getattr(emulator, name)
                elif verb == 'call' and name in _CALLABLE:
                    value = getattr(emulator, name)(*args)
                else:
                    raise AttributeError(f'{verb} {name!r} is not offered')
                answer('ok', value)
            except Exception as error:
                answer('raise', f'{type(error).__name__}: {error}')
    finally:
        emulator.stop()
    return 0


class EmulatorProcess:
    """
    A UR emulator in a child process (spawned, so nothing of the parent is inherited).

    Parameters
    ----------
    config : passed to the child's :class:`~moransac_core.testing.ur_emulator.server.UrEmulator`.
    start_timeout_s : how long the child may take to import and bind.
    log_level : the child's logging level.

    """

    def __init__(self, config: EmulatorConfig | None = None, start_timeout_s: float = 20.0,
                 log_level: int = 30) -> None:
        self.config = config if config is not None else EmulatorConfig()
        self.start_timeout_s = start_timeout_s
        self.log_level = log_level
        self._process: subprocess.Popen[str] | None = None
        self._lock = threading.Lock()

    def __enter__(self) -> EmulatorProcess:
        self.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.stop()

    @property
    def pid(self) -> int | None:
        """The child's process id while it runs."""
        return self._process.pid if self._process is not None else None

    def start(self) -> None:
        """Start the child and wait until it listens; EmulatorPortError when a port is taken."""
        command = [sys.executable, '-m', 'moransac_core.testing.ur_emulator', '--serve-stdio',
                   config_to_json(self.config), '--log-level', str(self.log_level)]
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         text=True, bufsize=1)
        status, detail = self._read(self.start_timeout_s, 'start')
        if status == 'error':
            self.stop()
            raise EmulatorPortError(98, detail)

    def _read(self, timeout_s: float, what: str) -> list[Any]:
        process = self._process
        assert process is not None and process.stdout is not None
        result: list[str] = []

        def read() -> None:
            line = process.stdout.readline() if process.stdout is not None else ''
            result.append(line)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        reader.join(timeout_s)
        if not result:
            self.stop()
            raise TimeoutError(f'the UR emulator did not answer {what} within {timeout_s} s')
        if not result[0]:
            code = process.poll()
            self.stop()
            raise RuntimeError(f'the UR emulator exited (status {code}) during {what}')
        return cast('list[Any]', json.loads(result[0]))

    def _request(self, verb: str, name: str, args: tuple[Any, ...], timeout_s: float) -> Any:
        if self._process is None or self._process.stdin is None:
            raise RuntimeError('the UR emulator process is not running')
        with self._lock:
            self._process.stdin.write(json.dumps([verb, name, list(args)]) + '\n')
            self._process.stdin.flush()
            status, value = self._read(timeout_s, f'{verb} {name}')
        if status == 'raise':
            raise RuntimeError(f'UR emulator: {value}')
        return value

    def call(self, name: str, *args: Any, timeout_s: float = 5.0) -> Any:
        """Call the emulator's method ``name`` in the child and return its result (JSON)."""
        return self._request('call', name, args, timeout_s)

    def get(self, name: str, timeout_s: float = 5.0) -> Any:
        """Read the emulator's attribute or property ``name`` (as JSON: tuples are lists)."""
        return self._request('get', name, (), timeout_s)

    def stop(self) -> None:
        """Stop the child (politely, then by terminate and kill)."""
        process, self._process = self._process, None
        if process is None:
            return
        try:
            if process.stdin is not None:
                process.stdin.close()
        except OSError:
            pass
        try:
            process.wait(3.0)
        except subprocess.TimeoutExpired:
            process.terminate()
            try:
                process.wait(2.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(2.0)
        if process.stdout is not None:
            process.stdout.close()
