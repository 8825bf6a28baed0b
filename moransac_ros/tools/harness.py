"""
Run the nodes as ``ros2 run`` would, and listen to them.

Running the nodes as ``ros2 run`` would, and listening to them: shared by the DDS tests,
``make demo`` and the latency benchmark.

* :func:`executable` finds ``<prefix>/lib/moransac_ros/<node>`` through the ament index
  (``AMENT_PREFIX_PATH``, else this Python's prefix, where ``pip install`` puts it).
* :class:`NodeProcess` starts one as a subprocess with ``--ros-args`` and stops it with
  SIGINT, returning its exit status and log.
* :class:`Probe` is an in-process node on its own context and domain that records every
  message of the topics it is given, with the time it arrived.
* :class:`Progress` prints the long tools' dated progress lines (``[  12.3 s] ...``) on
  stderr, so that what they print on stdout stays machine-readable.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from moransac_ros.qos import output_qos

__all__ = ['NodeProcess', 'Probe', 'Progress', 'Received', 'executable', 'ros_args']

PACKAGE = 'moransac_ros'


def executable(node: str, prefix: str | Path | None = None) -> Path:
    """Find the installed executable of ``node``, found the way ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix

    if prefix is None:
        os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
        prefix = get_package_prefix(PACKAGE)
    path = Path(prefix) / 'lib' / PACKAGE / node
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{path}: no executable (run `make install`)')
    return path


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    return str(value)


def ros_args(params: Mapping[str, Any] = {}, remaps: Mapping[str, str] = {},
             params_file: str | Path | None = None) -> list[str]:
    """``--ros-args`` with ``-p name:=value``, ``-r from:=to`` and ``--params-file``."""
    args = ['--ros-args']
    if params_file is not None:
        args += ['--params-file', str(params_file)]
    for name, value in params.items():
        args += ['-p', f'{name}:={_param_text(value)}']
    for source, target in remaps.items():
        args += ['-r', f'{source}:={target}']
    return args


class NodeProcess:
    """
    One node executable running as a subprocess; its stdout and stderr go to a log file.

    Use as a context manager or call :meth:`stop`.
    """

    def __init__(self, node: str, domain_id: int, *, params: Mapping[str, Any] = {},
                 remaps: Mapping[str, str] = {}, params_file: str | Path | None = None,
                 log_dir: str | Path | None = None, env: Mapping[str, str] = {}) -> None:
        self.node = node
        log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.mkdtemp())
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{node}.log'
        command = [str(executable(node)), *ros_args(params, remaps, params_file)]
        environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1',
                           RCUTILS_COLORIZED_OUTPUT='0', **env)
        self._log = self.log_path.open('w')
        self.process = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT,
                                        env=environment)

    @property
    def log(self) -> str:
        """What the node has written so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        """Return True while the process runs."""
        return self.process.poll() is None

    def wait_for_log(self, text: str, timeout_s: float,
                     pause: Callable[[float], None] = time.sleep) -> bool:
        """
        Wait until the log contains ``text``.

        Wait until the log contains ``text``; False when the process exits or ``timeout_s``
        passes first.

        ``pause(seconds)`` is called between looks: a probe's ``spin_for`` keeps its messages
        flowing while it waits.
        """
        deadline = time.monotonic() + timeout_s
        while text not in self.log:
            if not self.alive() or time.monotonic() > deadline:
                return False
            pause(0.2)
        return True

    def wait(self, timeout_s: float) -> int:
        """Wait for the process to exit on its own; return its exit status."""
        return self.process.wait(timeout=timeout_s)

    def stop(self, timeout_s: float = 20.0) -> int:
        """SIGINT (as Ctrl-C), then SIGKILL after ``timeout_s``; return the exit status."""
        if self.alive():
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()
        return self.process.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


@dataclass
class Received:
    """A message and the monotonic time it arrived."""

    msg: Any
    arrived_s: float


@dataclass
class Probe:
    """
    A listener node on its own context in ``domain_id``: ``topics`` maps names to types.

    Call :meth:`spin_until` to receive; :attr:`received` holds every message per topic, and
    ``on_message(topic, received)``, when given, is called as each one arrives (in the spin).
    """

    topics: Mapping[str, type]
    domain_id: int
    qos: QoSProfile = field(default_factory=lambda: output_qos(depth=50))
    name: str = 'moransac_probe'
    received: dict[str, list[Received]] = field(default_factory=dict)
    on_message: Callable[[str, Received], None] | None = None

    def __post_init__(self) -> None:
        self._context = Context()
        rclpy.init(context=self._context, domain_id=self.domain_id)
        self.node = Node(self.name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        for topic, msg_type in self.topics.items():
            self.received[topic] = []
            self.node.create_subscription(msg_type, topic, self._recorder(topic), self.qos)

    def _recorder(self, topic: str) -> Callable[[Any], None]:
        def record(msg: Any) -> None:
            received = Received(msg, time.monotonic())
            self.received[topic].append(received)
            if self.on_message is not None:
                self.on_message(topic, received)
        return record

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Receive until ``done()`` holds or ``timeout_s`` passes; return ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self._executor.spin_once(timeout_sec=0.05)
        return done()

    def spin_once(self, timeout_s: float) -> None:
        """Handle at most one message, waiting up to ``timeout_s``."""
        self._executor.spin_once(timeout_sec=timeout_s)

    def spin_for(self, seconds: float) -> None:
        """Receive for ``seconds``."""
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self._executor.shutdown()
        self.node.destroy_node()
        self._context.try_shutdown()

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Progress:
    """
    Dated progress lines of a long run: ``[  12.3 s] message``, the seconds since it began.

    Lines go to ``stream`` (default: ``sys.stderr`` at the time of the call), flushed at once;
    ``quiet`` silences them. ``clock`` (monotonic seconds) is replaceable for tests.
    """

    def __init__(self, quiet: bool = False, stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.quiet = quiet
        self._stream = stream
        self._clock = clock
        self._start_s = clock()

    @property
    def elapsed_s(self) -> float:
        """Seconds since this object was made."""
        return self._clock() - self._start_s

    def __call__(self, message: str) -> None:
        """Print ``message`` with the elapsed time (nothing when quiet)."""
        if self.quiet:
            return
        stream = self._stream if self._stream is not None else sys.stderr
        print(f'[{self.elapsed_s:6.1f} s] {message}', file=stream, flush=True)
