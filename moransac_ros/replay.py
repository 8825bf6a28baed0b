"""
The ``replay`` node (``ros2 run moransac_ros replay --ros-args -p bag:=PATH``).

Republishes the messages of a rosbag2 folder (sqlite3 or mcap) as recorded: raw CDR on each
topic with its recorded type and QoS (reliable unless the recording says best-effort),
spaced as recorded divided by ``rate``, optionally looping and publishing ``/clock``. Exits
when done (status 0) unless looping; a missing or corrupt bag gives one error line and 1.

Each topic is published under its recorded name made relative (``/camera/camera/color/...``
goes out on ``camera/camera/color/...``), so a bag of an un-namespaced camera replays into
the node's namespace (``-r __ns:=/robot1``) and ``-r`` remaps apply; the ROS-wide topics of
:data:`GLOBAL_TOPICS` (``/tf``, ``/tf_static``, ...) stay absolute. The ``topics`` parameter
names topics as recorded.
"""

from __future__ import annotations

import importlib
import sys
import time
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from moransac_core.errors import ConfigError
from moransac_core.io.bag import BagError, BagReader, open_bag
from moransac_ros.conversions import ns_to_stamp
from moransac_ros.params import ParamSpec, declare_parameters
from moransac_ros.qos import output_qos, replay_qos
from moransac_ros.runner import run_node

__all__ = ['GLOBAL_TOPICS', 'ReplayNode', 'main', 'message_class', 'publish_name',
           'replay_specs']

ACK_TIMEOUT_S = 5.0
CLOCK_HZ = 50.0
"""How often ``/clock`` is published between a bag's messages (wall time)."""
GLOBAL_TOPICS = frozenset({'/tf', '/tf_static', '/clock', '/diagnostics', '/rosout',
                           '/parameter_events'})
"""Recorded topics replayed under their absolute name: ROS-wide by convention."""


def publish_name(recorded: str) -> str:
    """Return the name a recorded topic is replayed on: relative, except :data:`GLOBAL_TOPICS`."""
    return recorded if recorded in GLOBAL_TOPICS else recorded.lstrip('/')


def replay_specs() -> list[ParamSpec]:
    """Every parameter of the node; ``config/replay.yaml`` mirrors the defaults."""
    return [
        ParamSpec('bag', '', 'rosbag2 folder to replay (sqlite3 or mcap).', read_only=True),
        ParamSpec('rate', 1.0, 'Playback speed: recorded time between messages / rate.',
                  1e-3, 1000.0, read_only=True),
        ParamSpec('loop', False, 'Start again at the end instead of exiting.', read_only=True),
        ParamSpec('delay', 1.0, 'Seconds to wait before the first message, for subscribers to '
                  'be discovered.', 0.0, 3600.0, read_only=True),
        ParamSpec('topics', [], 'Topics to replay; empty: all.', read_only=True),
        ParamSpec('start_offset', 0.0, 'Skip the first seconds of the bag.', 0.0, 1e9,
                  read_only=True),
        ParamSpec('clock', False, 'Publish the recorded time on /clock before each message.',
                  read_only=True),
    ]


def message_class(msgtype: str) -> Any:
    """Import the Python class of ``pkg/msg/Name``; ConfigError when it is not installed."""
    package, _, name = msgtype.replace('/msg/', '/').partition('/')
    if not (package.isidentifier() and name.isidentifier()):
        raise ConfigError(f'message type {msgtype!r} is not a pkg/msg/Name type name')
    try:
        cls = getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f'message type {msgtype} is not installed') from exc
    if not (isinstance(cls, type) and hasattr(cls, 'get_fields_and_field_types')):
        raise ConfigError(f'message type {msgtype} is not a ROS message')
    return cls


class ReplayNode(Node):
    """Publishers for the bag's topics; :meth:`play` runs the playback."""

    def __init__(self) -> None:
        super().__init__('replay')
        self._values = declare_parameters(self, replay_specs())
        if not self._values['bag']:
            raise ConfigError('no bag given: pass --ros-args -p bag:=PATH')
        self._reader: BagReader = open_bag(self._values['bag'])
        wanted = self._values['topics'] or list(self._reader.topics)
        missing = sorted(set(wanted) - set(self._reader.topics))
        if missing:
            raise ConfigError(f'{self._reader.path}: no topic {", ".join(missing)} in the bag')
        self._outputs: dict[str, Any] = {}
        for name in wanted:
            topic = self._reader.topics[name]
            try:
                cls = message_class(topic.msgtype)
            except ConfigError as exc:
                self.get_logger().warning(f'not replaying {name}: {exc}')
                continue
            self._outputs[name] = self.create_publisher(
                cls, publish_name(name), replay_qos(topic.reliable, topic.transient_local))
        if not self._outputs:
            raise ConfigError(f'{self._reader.path}: nothing to replay')
        self._clock = (self.create_publisher(Clock, '/clock', output_qos(depth=10))
                       if self._values['clock'] else None)
        self._clock_ns = 0  # the last /clock published: it never goes back within a pass

    def play(self) -> int:
        """Publish the bag (again and again with ``loop``); return the exit status."""
        time.sleep(self._values['delay'])
        matched = sum(p.get_subscription_count() > 0 for p in self._outputs.values())
        self.get_logger().info(f'replaying {self._reader.path}: {matched} of '
                               f'{len(self._outputs)} topics have subscribers')
        rate, offset_ns = self._values['rate'], round(self._values['start_offset'] * 1e9)
        total = 0
        try:
            while rclpy.ok():
                total += self._play_once(rate, offset_ns)
                if not self._values['loop']:
                    break
        except BagError as exc:
            self.get_logger().error(str(exc))
            return 1
        for publisher in self._outputs.values():
            publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        self.get_logger().info(f'replayed {total} messages on {len(self._outputs)} topics '
                               f'from {self._reader.path}')
        return 0

    def _play_once(self, rate: float, offset_ns: int) -> int:
        start_wall, first_ns, count = time.monotonic(), None, 0
        self._clock_ns = 0  # a loop starts the bag's time again
        for message in self._reader.messages(self._outputs, offset_ns):
            first_ns = message.timestamp_ns if first_ns is None else first_ns
            due = start_wall + (message.timestamp_ns - first_ns) * 1e-9 / rate
            while (wait := due - time.monotonic()) > 0:
                # Sim time runs on between messages too (as ros2 bag play --clock does):
                # timers of nodes on /clock do not stall in a gap of the bag.
                if self._clock is not None and count:
                    now_ns = first_ns + round((time.monotonic() - start_wall) * rate * 1e9)
                    self._publish_clock(min(now_ns, message.timestamp_ns - 1))
                time.sleep(min(wait, 1.0 / CLOCK_HZ) if self._clock is not None else wait)
            if not rclpy.ok():
                break
            if self._clock is not None:
                self._publish_clock(message.timestamp_ns)
            self._outputs[message.topic].publish(message.data)
            count += 1
        return count

    def _publish_clock(self, stamp_ns: int) -> None:
        """Publish ``stamp_ns`` on ``/clock``, never going back."""
        stamp_ns = max(stamp_ns, self._clock_ns)
        self._clock_ns = stamp_ns
        self._clock.publish(Clock(clock=ns_to_stamp(stamp_ns)))

    def close(self) -> None:
        """Close the bag."""
        self._reader.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run moransac_ros replay``."""
    return run_node('replay', ReplayNode, ReplayNode.play, argv=argv)


if __name__ == '__main__':
    sys.exit(main())
