"""
``python -m moransac_ros.trigger``, the Trigger client for pip installs (no ros2cli), over real
DDS: it calls a service in another process, prints the answer, and its exit status says
success, failure, or a call that could not be made (one line, in bounded time).
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from moransac_ros.tools.trigger import TriggerError, service_name

ROOT = Path(__file__).resolve().parents[1]
_DOMAINS = itertools.count()


def _domain_id() -> int:
    """A ROS domain of its own for each test (0-101 are safe with Fast DDS on Linux)."""
    return 10 + (os.getpid() * 23 + 7 + next(_DOMAINS)) % 90


@contextmanager
def _server(domain: int, namespace: str, answers: dict[str, tuple[bool, str]],
            delay_s: float = 0.0) -> Iterator[list[str]]:
    """``<namespace>/<name>`` Trigger services answering ``answers``; yields the calls seen."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('grasp_planner', namespace=namespace, context=context)
    calls: list[str] = []

    def answer(name: str):
        def handle(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            calls.append(name)
            time.sleep(delay_s)
            response.success, response.message = answers[name]
            return response
        return handle

    for name in answers:
        node.create_service(Trigger, f'~/{name}', answer(name))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield calls
    finally:
        executor.shutdown(timeout_sec=10)  # after a handler still running
        thread.join(timeout=10)
        node.destroy_node()
        context.try_shutdown()


def _trigger(domain: int, *args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get('PYTHONPATH', '')]))
    return subprocess.run([sys.executable, '-m', 'moransac_ros.trigger', *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_service_names() -> None:
    assert service_name('pick') == '/grasp_planner/pick'
    assert service_name('/robot1/grasp_planner/stop') == '/robot1/grasp_planner/stop'
    with pytest.raises(TriggerError, match='no service name'):
        service_name(' ')


def test_calls_the_planner_services_and_reports_the_answer() -> None:
    domain = _domain_id()
    answers = {'pick': (True, 'dry run: pick of cluster 3 at [0.4, 0.0, 0.1] planned'),
               'clear_table': (False, 'no clusters captured at rest within 10.0 s')}
    with _server(domain, '/', answers) as calls:
        picked = _trigger(domain, 'pick')
        cleared = _trigger(domain, '/grasp_planner/clear_table')
    assert picked.returncode == 0, picked.stderr
    assert picked.stdout.splitlines() == [
        'success: true', 'message: dry run: pick of cluster 3 at [0.4, 0.0, 0.1] planned']
    assert cleared.returncode == 1, cleared.stderr
    assert cleared.stdout.splitlines()[0] == 'success: false'
    assert calls == ['pick', 'clear_table']


def test_a_namespaced_planner_is_called_by_its_full_name() -> None:
    domain = _domain_id()
    with _server(domain, '/robot1', {'stop': (True, 'stopped')}) as calls:
        result = _trigger(domain, '/robot1/grasp_planner/stop')
    assert result.returncode == 0 and calls == ['stop'], result.stderr


def test_a_missing_service_or_bad_argument_is_one_line_and_status_2() -> None:
    domain = _domain_id()
    missing = _trigger(domain, 'pick', '--wait', '1')
    assert missing.returncode == 2 and missing.stdout == ''
    assert missing.stderr.strip() == (
        f'error: service /grasp_planner/pick not found within 1 s (is the node running, on '
        f'ROS_DOMAIN_ID {domain}?)')
    bad = _trigger(domain, '/grasp planner/pick')
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert 'is not a valid service name' in bad.stderr
    negative = _trigger(domain, 'pick', '--timeout', '0')
    assert negative.returncode == 2
    assert negative.stderr.strip() == 'error: --timeout must be > 0, got 0'


def test_no_answer_in_time_is_status_2() -> None:
    domain = _domain_id()
    with _server(domain, '/', {'pick': (True, 'late')}, delay_s=4.0) as calls:
        late = _trigger(domain, 'pick', '--timeout', '1')
    assert late.returncode == 2 and calls == ['pick'], late.stderr
    assert late.stderr.strip() == 'error: service /grasp_planner/pick gave no answer within 1 s'
