"""
Call a ``std_srvs/Trigger`` service and print its answer.

Call a ``std_srvs/Trigger`` service and print its answer: ``ros2 service call`` for installs
without ros2cli (the pip-installed wheels).

    python -m moransac_ros.trigger pick                      # /grasp_planner/pick
    python -m moransac_ros.trigger clear_table --timeout 600
    python -m moransac_ros.trigger /robot1/grasp_planner/stop

A bare name (no ``/``) is one of the grasp planner's services, ``/grasp_planner/<name>``; any
other name is used as given (relative names resolve in the root namespace). The answer is
printed as ``success: true|false`` and ``message: ...``. Exit status: 0 on success, 1 when the
service answered ``success: false``, 2 when it could not be called (not found within
``--wait``, no answer within ``--timeout``, a bad name). ``ROS_DOMAIN_ID`` picks the domain.
"""

from __future__ import annotations

import argparse
import os
import sys

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidServiceNameException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

__all__ = ['DEFAULT_NODE', 'TriggerError', 'call_trigger', 'main', 'service_name']

DEFAULT_NODE = 'grasp_planner'
"""The node whose services a bare name calls."""


class TriggerError(RuntimeError):
    """The service could not be called: not found, no answer in time, or a bad name."""


def service_name(name: str) -> str:
    """``pick`` -> ``/grasp_planner/pick``; a name with a ``/`` is kept as given."""
    name = name.strip()
    if not name:
        raise TriggerError('no service name given')
    return name if '/' in name else f'/{DEFAULT_NODE}/{name}'


def call_trigger(service: str, *, wait_s: float = 10.0, timeout_s: float = 300.0,
                 context: Context | None = None) -> Trigger.Response:
    """
    Call ``service`` once and return the response.

    Call ``service`` once (waiting up to ``wait_s`` for it to appear and ``timeout_s`` for its
    answer) on ``context`` (initialised by the caller) and return the response.
    """
    node = Node(f'moransac_trigger_{os.getpid()}', context=context)
    try:
        try:
            client = node.create_client(Trigger, service)
        except InvalidServiceNameException as error:
            raise TriggerError(f'{service!r} is not a valid service name: '
                               f'{str(error).splitlines()[0]}') from error
        if not client.wait_for_service(timeout_sec=wait_s):
            raise TriggerError(f'service {service} not found within {wait_s:g} s (is the node '
                               f'running, on ROS_DOMAIN_ID {os.environ.get("ROS_DOMAIN_ID", 0)}?)')
        future = client.call_async(Trigger.Request())
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            future.cancel()
            raise TriggerError(f'service {service} gave no answer within {timeout_s:g} s')
        return future.result()
    finally:
        node.destroy_node()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='python -m moransac_ros.trigger',
        description="Call a std_srvs/Trigger service (the grasp planner's pick, clear_table, "
                    'stop, observe, release) and print its answer.')
    parser.add_argument('service', help='a grasp planner service (pick, clear_table, stop, '
                        'observe, release) or a full service name')
    parser.add_argument('--wait', type=float, default=10.0, metavar='S',
                        help='seconds to wait for the service to appear (default 10)')
    parser.add_argument('--timeout', type=float, default=300.0, metavar='S',
                        help='seconds to wait for the answer (default 300; a clear_table '
                        'of a full table takes minutes)')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    for flag, value in (('--wait', args.wait), ('--timeout', args.timeout)):
        if not value > 0:
            print(f'error: {flag} must be > 0, got {value:g}', file=sys.stderr)
            return 2
    context = Context()
    rclpy.init(context=context)
    try:
        service = service_name(args.service)
        response = call_trigger(service, wait_s=args.wait, timeout_s=args.timeout,
                                context=context)
    except TriggerError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('interrupted: no answer awaited (the call may still run)', file=sys.stderr)
        return 130
    finally:
        context.try_shutdown()
    print(f'success: {str(response.success).lower()}')
    print(f'message: {response.message}')
    return 0 if response.success else 1


if __name__ == '__main__':
    sys.exit(main())
