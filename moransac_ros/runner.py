"""The canonical ``main()`` of the nodes: init, build, spin (or run), clean shutdown."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from typing import TypeVar

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from moransac_core.errors import MoransacError

__all__ = ['run_node', 'spin']

N = TypeVar('N', bound=Node)

SPIN_PERIOD_S = 0.1

STARTUP_ERRORS = (MoransacError, ParameterException, ValueError)
"""Errors of a node's constructor that mean "cannot start": one log line, exit status 1."""


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def spin(node: Node) -> int:
    """Spin until Ctrl-C or SIGTERM; return 0."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    while rclpy.ok(context=node.context):
        executor.spin_once(timeout_sec=SPIN_PERIOD_S)  # back in Python to see signals
    return 0


def run_node(name: str, make: Callable[[], N], work: Callable[[N], int] = spin,
             argv: list[str] | None = None) -> int:
    """
    Build the node with ``make`` and hand it to ``work``; return the exit status.

    A startup error is logged as one line under the logger ``name`` and gives 1.
    ``node.close()``, when the node has one, runs before the node is destroyed.
    """
    # Ctrl-C and SIGTERM raise KeyboardInterrupt in the main thread (not rclpy's handler,
    # which shuts the context down first), so close() still logs through a live context.
    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        node = make()
    except STARTUP_ERRORS as exc:
        rclpy.logging.get_logger(name).error(f'cannot start: {exc}')
        rclpy.try_shutdown()
        return 1
    status = 0
    try:
        status = work(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        close = getattr(node, 'close', None)
        if close is not None:
            close()
        node.destroy_node()
        rclpy.try_shutdown()
    return status
