"""
The grasp_planner's frames: the grasp pose in the robot base frame, the planned waypoints as
markers, TF (where tf2_msgs is installed) and the held-object rule at shutdown.

The TF message conversions and the markers are checked as functions; the topics over real DDS
with the node as its installed executable (the simulated arm); the shutdown rule with the node
in this process, so that the test can give its SimRobot a held object.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from std_msgs.msg import Header, String
from test_ros_grasp_services import Cell, _cloud
from visualization_msgs.msg import Marker, MarkerArray

from moransac_core.geometry.transforms import quaternion_to_matrix, rotvec_to_matrix
from moransac_core.robot import RobotConnectionError, RobotError, RobotSetup, plan_pick
from moransac_core.robot.frames import FramesConfig, FrameTransform, waypoint_transforms
from moransac_ros.grasp_planner import GraspPlannerNode, grasp_planner_specs
from moransac_ros.markers import WAYPOINT_LIFETIME_S, waypoint_markers
from moransac_ros.tf_frames import (
    pose_from_matrix,
    static_tf_qos,
    tf_message_type,
    tf_qos,
    transform_from_msg,
    transform_msg,
)
from moransac_ros.tools.harness import NodeProcess, Probe

# The box of test_ros_grasp_services: its top at camera (0, 0, 0.40), at base (0.40, 0.075,
# 0.05) from the default observe pose and hand-eye.
TARGET_BASE = (0.40, 0.075, 0.05)
NAMES = ['pre_grasp', 'contact', 'lift', 'place', 'observe']
FAST = {'clear.capture_latency_s': 0.3, 'clear.fresh_cloud_timeout_s': 5.0}
LIVE_SIM = {'robot.backend': 'sim', 'dry_run': False, **FAST}
_DOMAINS = itertools.count()


def _domain_id() -> int:
    """A ROS domain of its own for each test (0-101 are safe with Fast DDS on Linux)."""
    return 10 + (os.getpid() * 13 + 3 + next(_DOMAINS)) % 90


def _rotation(q) -> np.ndarray:
    return quaternion_to_matrix((q.x, q.y, q.z, q.w))


def _xyz(point) -> tuple[float, float, float]:
    return (point.x, point.y, point.z)


# -- conversions and markers, no DDS --------------------------------------------------------


def test_transform_msg_round_trips_with_the_quaternion_x_y_z_w() -> None:
    T = np.eye(4)
    T[:3, :3] = rotvec_to_matrix([0.0, 0.0, math.pi / 2])  # 90 degrees about z
    T[:3, 3] = [0.1, -0.2, 0.3]
    msg = transform_msg(FrameTransform('base', 'moransac_tcp', T), Time(sec=5, nanosec=7))
    assert (msg.header.frame_id, msg.child_frame_id) == ('base', 'moransac_tcp')
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 7)
    q = msg.transform.rotation
    assert np.allclose([q.x, q.y, q.z, q.w], [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)])
    assert np.allclose(_xyz(msg.transform.translation), [0.1, -0.2, 0.3])
    back = transform_from_msg(msg)
    assert (back.parent, back.child) == ('base', 'moransac_tcp')
    assert np.allclose(back.T, T, atol=1e-12)


@pytest.mark.parametrize('rotvec', [(math.pi, 0.0, 0.0), (0.3, -2.0, 1.1), (0.0, 0.0, 0.0),
                                    (0.0, math.pi - 1e-9, 0.0)])
def test_pose_from_matrix_keeps_the_rotation(rotvec: tuple) -> None:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotvec_to_matrix(rotvec), [0.4, 0.0, 0.35]
    pose = pose_from_matrix(T)
    assert np.allclose(_xyz(pose.position), [0.4, 0.0, 0.35])
    assert np.allclose(_rotation(pose.orientation), T[:3, :3], atol=1e-9)


@pytest.mark.parametrize('T', [np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]),
                               np.full((4, 4), math.nan), 2 * np.eye(4)])
def test_non_rigid_transforms_are_refused(T: np.ndarray) -> None:
    with pytest.raises(ValueError, match='transform'):
        transform_msg(FrameTransform('a', 'b', T), Time())
    with pytest.raises(ValueError, match='transform'):
        pose_from_matrix(T)


def test_tf_qos_as_tf2_ros_broadcasters_offer_it() -> None:
    static, dynamic = static_tf_qos(), tf_qos()
    assert (static.depth, static.reliability, static.durability) == (
        1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    assert (dynamic.depth, dynamic.reliability, dynamic.durability) == (
        100, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    message, why = tf_message_type()
    try:
        import tf2_msgs.msg
    except ImportError:
        assert message is None and 'tf2_msgs' in why
    else:
        assert message is tf2_msgs.msg.TFMessage and why == ''


def test_waypoint_markers_of_a_plan() -> None:
    setup = RobotSetup()
    plan = plan_pick([0.0, 0.0, 0.40], [0.0, 0.0, 1.0], setup.pick.observe_pose, setup)
    header = Header(frame_id='base', stamp=Time(sec=3))
    markers = waypoint_markers(waypoint_transforms(plan), header).markers
    assert markers[0].action == Marker.DELETEALL
    spheres = [m for m in markers if m.ns == 'waypoint']
    labels = [m for m in markers if m.ns == 'waypoint_label']
    (path,) = [m for m in markers if m.ns == 'waypoint_path']
    assert [m.type for m in spheres] == [Marker.SPHERE] * 5 and [m.id for m in spheres] == [
        0, 1, 2, 3, 4]
    assert [m.text for m in labels] == NAMES
    assert path.type == Marker.LINE_STRIP and len(path.points) == 5
    for sphere, point, waypoint in zip(spheres, path.points, plan.waypoints, strict=True):
        assert np.allclose(_xyz(sphere.pose.position), waypoint.pose[:3])
        assert np.allclose(_xyz(point), waypoint.pose[:3])
    for marker in markers:
        assert marker.header.frame_id == 'base' and marker.header.stamp.sec == 3
    for marker in markers[1:]:
        assert marker.lifetime.sec + marker.lifetime.nanosec * 1e-9 == WAYPOINT_LIFETIME_S
        assert marker.color.a > 0
    assert spheres[0].color.g > spheres[0].color.r  # green: planned
    failed = waypoint_markers(waypoint_transforms(plan), header, ok=False, lifetime_s=2.5)
    assert failed.markers[1].color.r > failed.markers[1].color.g  # red: failed after planning
    assert (failed.markers[1].lifetime.sec, failed.markers[1].lifetime.nanosec) == (
        2, 500_000_000)
    (cleared,) = waypoint_markers([], header).markers
    assert cleared.action == Marker.DELETEALL


def test_frames_parameters_are_declared_read_only() -> None:
    specs = {s.name: s for s in grasp_planner_specs() if s.name.startswith('frames.')}
    assert {name: s.default for name, s in specs.items()} == {
        'frames.base_frame': 'base', 'frames.tcp_frame': 'moransac_tcp',
        'frames.camera_frame': 'camera_color_optical_frame', 'frames.publish_tf': True,
        'frames.tf_publish_hz': 10.0}
    assert all(s.read_only for s in specs.values())
    assert (specs['frames.tf_publish_hz'].low, specs['frames.tf_publish_hz'].high) == (
        0.1, 100.0)
    assert FramesConfig().tf_publish_hz == specs['frames.tf_publish_hz'].default


# -- over DDS ---------------------------------------------------------------------------


def _publish_until(cell: Cell, done, timeout_s: float) -> bool:
    """Publish a cloud every quarter second until ``done()`` holds."""
    for _ in range(int(timeout_s / 0.25)):
        cell.publish()
        if cell.probe.spin_until(done, 0.25):
            return True
    return done()


def _check_base_pose(pose: PoseStamped) -> None:
    assert pose.header.frame_id == 'base'
    assert np.allclose(_xyz(pose.pose.position), TARGET_BASE, atol=1e-3)
    assert np.allclose(_rotation(pose.pose.orientation)[:, 2], [0, 0, -1], atol=1e-3)  # down


def _stamp(header: Header) -> tuple[int, int]:
    return header.stamp.sec, header.stamp.nanosec


def test_grasp_pose_in_the_base_frame_and_waypoints_in_a_dry_run(tmp_path: Path) -> None:
    domain = _domain_id()
    topics = {'/moransac/grasp_pose': PoseStamped, '/moransac/grasp_pose_base': PoseStamped,
              '/moransac/grasp_waypoints': MarkerArray, '/moransac/grasp_state': String}
    with Probe(topics, domain) as probe, \
            NodeProcess('grasp_planner', domain, params=FAST, log_dir=tmp_path) as node:
        cell = Cell(probe, 'grasp_planner')
        received = probe.received
        assert _publish_until(cell, lambda: len(received['/moransac/grasp_pose_base']) >= 3,
                              60), node.log
        # Each is the cloud's grasp, stamped as the cloud (and its grasp_pose) was.
        cloud_stamps = {_stamp(r.msg.header) for r in received['/moransac/grasp_pose']}
        for r in received['/moransac/grasp_pose_base']:
            _check_base_pose(r.msg)
            assert _stamp(r.msg.header) in cloud_stamps
        planned = cell.call('pick')
        assert planned.success and planned.message.startswith('dry run: pick of cluster 2')
        assert probe.spin_until(lambda: received['/moransac/grasp_waypoints'], 10), node.log
        markers = received['/moransac/grasp_waypoints'][-1].msg.markers
        assert markers[0].action == Marker.DELETEALL
        spheres = [m for m in markers if m.ns == 'waypoint']
        assert [m.text for m in markers if m.ns == 'waypoint_label'] == NAMES
        assert all(m.header.frame_id == 'base' for m in markers)
        setup = RobotSetup()  # the node's defaults: the plan this process makes of the box
        plan = plan_pick([0.0, 0.0, 0.40], [0.0, 0.0, 1.0], setup.pick.observe_pose, setup)
        for sphere, waypoint in zip(spheres, plan.waypoints, strict=True):
            assert np.allclose(_xyz(sphere.pose.position), waypoint.pose[:3], atol=1e-3)
        assert spheres[0].color.g > spheres[0].color.r
        # The plan's own base pose: at its target, the tool's rotation at contact.
        cloud_stamps = {_stamp(r.msg.header) for r in received['/moransac/grasp_pose']}
        assert probe.spin_until(lambda: any(
            _stamp(r.msg.header) not in cloud_stamps
            for r in received['/moransac/grasp_pose_base']), 5)
        for r in received['/moransac/grasp_pose_base']:
            _check_base_pose(r.msg)
        # A refused plan clears the markers.
        cell.box_x_m = 0.3  # base x = 0.7 m, outside the workspace
        count = len(received['/moransac/grasp_waypoints'])
        _publish_until(cell, lambda: False, 1.0)  # let the new cloud be the latest
        refused = cell.call('pick')
        assert not refused.success and 'refused' in refused.message, refused.message
        assert probe.spin_until(lambda: len(received['/moransac/grasp_waypoints']) > count, 5)
        assert [m.action for m in received['/moransac/grasp_waypoints'][-1].msg.markers] == [
            Marker.DELETEALL]
        assert node.alive()
    assert node.process.returncode == 0, node.log
    if tf_message_type()[0] is None:
        assert 'TF not published (frames.publish_tf is true): tf2_msgs' in node.log


def test_live_pick_on_the_simulated_arm_in_a_namespace(tmp_path: Path) -> None:
    """Relative topics follow the node's namespace, its clusters input too."""
    domain = _domain_id()
    topics = {'/cell1/moransac/grasp_pose_base': PoseStamped,
              '/cell1/moransac/grasp_waypoints': MarkerArray,
              '/moransac/grasp_pose_base': PoseStamped}
    with Probe(topics, domain) as probe, \
            NodeProcess('grasp_planner', domain, params=LIVE_SIM, remaps={'__ns': '/cell1'},
                        log_dir=tmp_path) as node:
        cell = Cell(probe, 'cell1/grasp_planner', clusters='/cell1/moransac/clusters')
        received = probe.received
        assert _publish_until(cell, lambda: received['/cell1/moransac/grasp_pose_base'], 60), \
            node.log
        picked = cell.call('pick')
        assert picked.success and picked.message.startswith(
            'picked cluster 2 at [0.4, 0.075, 0.05]'), (picked.message, node.log)
        assert probe.spin_until(lambda: received['/cell1/moransac/grasp_waypoints'], 10)
        markers = received['/cell1/moransac/grasp_waypoints'][-1].msg.markers
        assert [m.text for m in markers if m.ns == 'waypoint_label'] == NAMES
        assert all(m.color.g > m.color.r for m in markers if m.ns == 'waypoint')  # done
        # Back at the observe pose after the pick: the next clouds' poses are the same.
        count = len(received['/cell1/moransac/grasp_pose_base'])
        assert _publish_until(
            cell, lambda: len(received['/cell1/moransac/grasp_pose_base']) > count + 1, 30)
        for r in received['/cell1/moransac/grasp_pose_base']:
            _check_base_pose(r.msg)
        assert received['/moransac/grasp_pose_base'] == []
    assert node.process.returncode == 0, node.log
    assert 'on shutdown: suction off (no seal, nothing held)' in node.log


def test_no_base_pose_while_the_robot_is_offline(tmp_path: Path) -> None:
    """The TCP pose at the capture is unknown: the camera-frame pose only (said at debug)."""
    pytest.importorskip('rtde_receive')
    domain = _domain_id()
    params = {**FAST, 'robot.backend': 'ur_rtde', 'robot.ip': '192.0.2.1',  # TEST-NET-1
              'robot.connect_timeout_s': 0.3, 'robot.connect_retries': 0}
    topics = {'/moransac/grasp_pose': PoseStamped, '/moransac/grasp_pose_base': PoseStamped}
    with Probe(topics, domain) as probe, \
            NodeProcess('grasp_planner', domain, params=params, log_dir=tmp_path) as node:
        cell = Cell(probe, 'grasp_planner')
        assert _publish_until(cell, lambda: len(probe.received['/moransac/grasp_pose']) >= 4,
                              60), node.log
        probe.spin_for(0.5)
        assert probe.received['/moransac/grasp_pose_base'] == []
        assert 'robot not connected' in node.log
    assert node.process.returncode == 0, node.log


def test_tf_of_the_tcp_and_the_camera(tmp_path: Path) -> None:
    tf2_msgs = pytest.importorskip('tf2_msgs.msg')
    domain = _domain_id()
    with Probe({'/tf': tf2_msgs.TFMessage}, domain) as probe, \
            NodeProcess('grasp_planner', domain, params=LIVE_SIM, log_dir=tmp_path) as node:
        static: list = []
        probe.node.create_subscription(tf2_msgs.TFMessage, '/tf_static', static.append,
                                       static_tf_qos())
        assert probe.spin_until(lambda: static and len(probe.received['/tf']) >= 3, 30), \
            node.log
        (camera,) = static[-1].transforms
        setup = RobotSetup()
        found = transform_from_msg(camera)
        assert (found.parent, found.child) == ('moransac_tcp', 'camera_color_optical_frame')
        assert np.allclose(found.T, setup.hand_eye.T_tcp_cam, atol=1e-9)
        for received in probe.received['/tf']:
            (tcp,) = received.msg.transforms
            found = transform_from_msg(tcp)
            assert (found.parent, found.child) == ('base', 'moransac_tcp')
            assert np.allclose(found.T[:3, 3], setup.pick.observe_pose[:3], atol=1e-9)
            assert np.allclose(found.T[:3, :3], rotvec_to_matrix(setup.pick.observe_pose[3:]),
                               atol=1e-9)
    assert node.process.returncode == 0, node.log


# -- the held-object rule, the node in this process ---------------------------------------


@contextmanager
def _planner(**params: object) -> Iterator[GraspPlannerNode]:
    """A grasp_planner on its own context (not spun: close() is what is tested)."""
    context = Context()
    rclpy.init(context=context, domain_id=_domain_id())
    node = GraspPlannerNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in params.items()])
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()


@pytest.mark.parametrize('case', ['held_over_the_table', 'held_at_the_place_pose', 'no_seal',
                                  'dry_run'])
def test_shutdown_releases_only_what_cannot_fall_on_the_clutter(
        case: str, capfd: pytest.CaptureFixture[str]) -> None:
    dry_run = case == 'dry_run'
    with _planner(**{'robot.backend': 'sim', 'dry_run': dry_run}) as node:
        robot = node._robot  # the SimRobot the node holds
        assert robot.is_connected
        robot.object_present = case != 'no_seal'
        robot.suction(True)
        end = list(robot.tcp_pose())  # a move with suction on ends with the cup on the object
        if case == 'held_at_the_place_pose':
            place = node._setup.pick.place_pose
            end = [place[0] + 0.005, *place[1:]]  # within the drift
        robot.move_linear(end, 0.2, 0.5)
        robot.clock.sleep(1.0)  # the seal forms (when an object is under the cup)
        assert robot.vacuum_ok() == (case != 'no_seal')
        before = len(robot.log)
        node.close()
        after = robot.log[before:]
    err = capfd.readouterr().err
    if dry_run:
        assert after == [('close', ())]  # nothing sent in a dry run
        return
    assert after[0] == ('stop', ()) and after[-1] == ('close', ())
    if case == 'held_over_the_table':
        assert ('suction', (False,)) not in after and robot.suction_on
        lines = [line for line in err.splitlines() if '[ERROR]' in line]
        assert len(lines) == 1, err
        assert 'on shutdown: an object is held with suction ON' in lines[0]
        assert 'm from the place pose' in lines[0] and '~/release' in lines[0]
        assert 'pendant' in lines[0]
    else:
        assert ('suction', (False,)) in after and not robot.suction_on
        why = 'at the place pose' if case == 'held_at_the_place_pose' else 'no seal'
        assert f'on shutdown: suction off ({why}' in err
        assert '[ERROR]' not in err


def test_a_reconnect_after_an_aborted_pick_releases_under_the_abort_rule(
        capfd: pytest.CaptureFixture[str]) -> None:
    with _planner(**{'robot.backend': 'sim', 'dry_run': False}) as node:
        robot = node._robot
        robot.suction(True)
        robot.close()  # the link dropped before the aborted pick could switch suction off
        node._release_pending = True  # what _after_attempt books for such a pick
        before = len(robot.log)
        node._retry_release()  # the 2 s timer
        assert robot.is_connected and not robot.suction_on
        # Over an I/O link: the retry does not take the arm (on a UR: no control script).
        assert robot.log[before:before + 2] == [('connect_io', ()), ('suction', (False,))]
        assert not robot.is_motion_ready and not node._release_pending
        with pytest.raises(RobotConnectionError, match='I/O only'):
            robot.move_linear(robot.tcp_pose(), 0.1, 0.5)
        assert node._connect()  # what ~/observe, ~/place and ~/pick do first: in full
        assert robot.log[-1] == ('connect', ()) and robot.is_motion_ready
        node.close()
    err = capfd.readouterr().err
    assert 'abort rule: suction switched off after reconnecting' in err


def test_no_cloud_counts_as_at_rest_from_a_capture_until_the_pick_rests_the_arm(
        capfd: pytest.CaptureFixture[str]) -> None:
    """What keeps ``grasp_pose_base`` off clouds taken while the arm moves (and the pick's
    capture consistent with it)."""
    with _planner(**{**LIVE_SIM, 'clear.capture_latency_s': 0.0}) as node:
        node._on_clusters(_cloud(0.0, Header(frame_id='camera_color_optical_frame')))
        pose, _ = node._capture_pose(time.monotonic_ns())
        assert np.allclose(pose, node._setup.pick.observe_pose)
        captured = node._capture()  # what ~/pick does, then the pick moves the arm
        assert captured is not None
        assert node._capture_pose(time.monotonic_ns()) == (None, 'the arm may be moving')
        for _ in range(2):  # warned once
            node._on_clusters(_cloud(0.0, Header(frame_id='camera_depth_optical_frame')))
        attempt = node._clearer.pick(*captured)
        assert attempt is not None and attempt.ok, attempt
        node._after_attempt(attempt)  # rests the arm: at the observe pose again
        pose, why = node._capture_pose(time.monotonic_ns())
        assert pose is not None and why == ''
        node.close()
    err = capfd.readouterr().err
    assert err.count("clusters arrive in 'camera_depth_optical_frame'") == 1, err


def test_shutdown_offline_with_suction_maybe_on_says_so(
        capfd: pytest.CaptureFixture[str]) -> None:
    with _planner(**{'robot.backend': 'sim', 'dry_run': False}) as node:
        node._robot.close()  # the link is down and an aborted pick could not release
        node._release_pending = True
        node.close()
    lines = [line for line in capfd.readouterr().err.splitlines() if '[ERROR]' in line]
    assert len(lines) == 1 and 'on shutdown: suction may still be on' in lines[0], lines


class _StandInTF:
    """What the node builds a TFMessage with, where tf2_msgs is not installed."""

    def __init__(self, transforms: list) -> None:
        self.transforms = transforms


class _Recorder:
    def __init__(self, qos: object) -> None:
        self.qos, self.messages = qos, []

    def publish(self, message: object) -> None:
        self.messages.append(message)


def test_tf_timer_in_the_motion_group_with_a_stand_in_message(
        monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]) -> None:
    """The TF logic without tf2_msgs: its publishers are recorded instead of created."""
    import moransac_ros.grasp_planner as planner

    published: dict[str, _Recorder] = {}
    create = GraspPlannerNode.create_publisher

    def create_publisher(self, kind, topic, qos, **kwargs):
        if kind is _StandInTF:
            return published.setdefault(topic, _Recorder(qos))
        return create(self, kind, topic, qos, **kwargs)

    monkeypatch.setattr(GraspPlannerNode, 'create_publisher', create_publisher)
    monkeypatch.setattr(planner, 'tf_message_type', lambda: (_StandInTF, ''))
    with _planner(**LIVE_SIM) as node:
        assert set(published) == {'/tf', '/tf_static'}
        assert published['/tf_static'].qos == static_tf_qos()
        (static,) = published['/tf_static'].messages
        (camera,) = static.transforms
        assert transform_from_msg(camera).child == 'camera_color_optical_frame'
        (timer,) = [t for t in node.timers if t.callback == node._publish_tcp_tf]
        (pick,) = [s for s in node.services if s.srv_name == '~/pick']
        assert timer.callback_group is pick.callback_group  # never during a pick's move
        assert timer.timer_period_ns == 100_000_000
        node._publish_tcp_tf()
        (tcp,) = published['/tf'].messages[-1].transforms
        found = transform_from_msg(tcp)
        assert (found.parent, found.child) == ('base', 'moransac_tcp')
        assert np.allclose(found.T[:3, 3], node._setup.pick.observe_pose[:3])

        def broken() -> np.ndarray:
            raise RobotError('sim: no answer')

        monkeypatch.setattr(node._robot, 'tcp_pose', broken)
        count = len(published['/tf'].messages)
        for _ in range(3):
            node._publish_tcp_tf()  # logged once in the throttle period, and carries on
        node._robot.close()
        node._publish_tcp_tf()  # not connected: nothing read, nothing said
        assert len(published['/tf'].messages) == count
        node.close()
    assert capfd.readouterr().err.count('TF: cannot read the TCP pose: sim: no answer') == 1
