"""
Plan and run suction picks from plane clusters: the ``grasp_planner`` node.

The ``grasp_planner`` node (``ros2 run moransac_ros grasp_planner``): plane clusters in, a
suction pose out, and picks on a UR5 (or the simulated arm) on request.

Topics (relative names, so a namespace applies: ``moransac/clusters`` is
``/moransac/clusters`` without one and ``/robot1/moransac/clusters`` under ``-r
__ns:=/robot1``): subscribes to ``moransac/clusters``; publishes, for every cloud with a
target, ``moransac/grasp_pose`` (PoseStamped in the cloud's frame and stamp; z axis = approach
direction, into the surface) and ``moransac/grasp_marker`` (an arrow along the approach),
and ``moransac/grasp_state`` (std_msgs/String, one JSON object per change: state, detail,
picks, failures). ``/tf``, ``/tf_static`` and ``/diagnostics`` stay absolute.

Frames (``frames.*``, :class:`moransac_core.robot.frames.FramesConfig`): with each target, when
the TCP pose the cloud was captured at is known (the arm at rest, the cloud arrived
``clear.capture_latency_s`` after it came to rest), ``moransac/grasp_pose_base`` (relative:
``/moransac/grasp_pose_base`` without a namespace) is the same grasp in ``frames.base_frame``,
``T_base_tcp @ T_tcp_cam @`` the grasp, stamped as the cloud. For each planned pick (dry run
included) it is published again at the plan's target with the tool's rotation at contact, and
``moransac/grasp_waypoints`` (MarkerArray, base frame: DELETEALL, then a sphere and a label
per waypoint and a line through them, expiring after a minute) shows the moves; a refused plan
clears them. With ``frames.publish_tf`` and tf2_msgs installed, ``base -> moransac_tcp`` goes on
``/tf`` at ``frames.tf_publish_hz`` (the TCP pose, read in the motion callback group, so not
during a move: the backends serialise their calls) and ``moransac_tcp ->
camera_color_optical_frame`` (the hand-eye) on ``/tf_static`` (reliable, transient local,
depth 1). Without tf2_msgs the node says so once and publishes no TF.

Services (std_srvs/Trigger): ``~/pick`` runs one pick from the latest clusters captured with
the arm at rest at the observe pose (it moves there first when it stands elsewhere, as after
an abort); ``~/clear_table`` repeats picks until no target is left or a limit is hit
(:class:`moransac_core.robot.clearing.TableClearer`: an object that fails twice in a row is
reported and skipped); ``~/stop`` stops the move in progress at once (its own callback group,
so it answers during a pick; the pick's abort then applies the hold rule) and ends a
clearing; ``~/observe`` moves to the observe pose; ``~/place`` carries a part held after an
abort to the place pose, releases it there and goes to observe (every check as for a pick);
``~/release`` switches suction off where the arm stands. ``~/stop``, ``~/place`` and
``~/release`` have callback groups of their own and answer in every state: ``~/place``
answers at once that the arm is busy while another operation runs, and ``~/release`` stops
that operation first, waits for its abort (``RELEASE_WAIT_S``), then lets go. A
cloud counts as captured at rest when it arrived ``clear.capture_latency_s`` or more after
the arm came to rest, by this machine's clock (camera and bag stamps run on other clocks).

Suction rules. The abort rule (the pick's hold rule, :mod:`moransac_core.robot.pick`): a pick
that aborts stops the arm; while the cup reads sealed or cannot be read, suction stays on and
the arm at rest, and the node refuses ``~/pick`` and ``~/clear_table`` until the part is placed
(``~/place``) or released (``~/release``). Only with no seal does the abort switch suction off;
when that fails (a lost link), the node switches it off right after the next reconnect, from a
2 s retry over an I/O-only link (``connect_io``: no control script is uploaded, so the retry
never takes the arm; ``~/release`` connects the same way, and only ``~/observe``, ``~/place``,
``~/pick`` and ``~/clear_table`` take the arm). The held-object rule (shutdown,
:meth:`GraspPlannerNode.close`): the arm is stopped; suction is switched off only when the
vacuum sensor shows no seal (nothing held) or the TCP is at the place pose (within
``pick.max_capture_drift_m``); otherwise it is left ON, since an object dropped over the
clutter from wherever the arm stopped is worse than one held, and an error says so and how to
release it (``~/release`` before shutting down, or the pendant). ``~/release`` always switches
suction off, wherever the arm is. Never in dry run.

Diagnostics: every second a DiagnosticArray on ``/diagnostics`` (one status,
``moransac: grasp_planner``; :func:`planner_diagnostics`): the robot link (connected, backend,
dry run), the last pick's outcome, suction as known (a part held after an abort, or a
release pending after a pick that could not switch it off) and whether a clearing runs.
ERROR when the robot is not connected outside a dry run, a part is held after an abort or
suction may still be on, WARN after a failed pick, else OK. The link is
read in the motion group (a backend serialises its calls), so during a move it is the last
reading, and says so.

The robot: ``robot.backend`` (``sim`` or ``ur_rtde``), ``robot.ip`` and the other
``robot.*`` wiring, ``safety.*`` (workspace box, caps), ``pick.*`` (poses, speeds),
``hand_eye.*`` (``T_tcp_cam``); ``dry_run`` (default true) plans and checks every pick but
sends nothing that moves. ``config/robot.yaml`` holds the cell's values. Motion runs in its own
callback group on a second executor thread, so clusters keep arriving during a pick.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from moransac_core.errors import MoransacError
from moransac_core.grasp import GraspConfig, GraspSelection, select_grasp
from moransac_core.robot import (
    HandEye,
    MotionStoppedError,
    PickConfig,
    PickController,
    PickOutcome,
    RobotConfig,
    RobotError,
    RobotSetup,
    SafetyConfig,
    SafetyError,
    VacuumError,
    make_robot,
)
from moransac_core.robot.clearing import Attempt, ClearConfig, TableClearer
from moransac_core.robot.frames import (
    FramesConfig,
    camera_transform,
    grasp_in_base,
    planned_grasp_in_base,
    tcp_transform,
    waypoint_transforms,
)
from moransac_ros.conversions import ConversionError, pointcloud2_to_array
from moransac_ros.markers import grasp_marker, pose_msg, waypoint_markers
from moransac_ros.params import (
    ParamSpec,
    dataclass_from_params,
    declare_parameters,
    specs_from_dataclass,
)
from moransac_ros.qos import latched_qos, output_qos
from moransac_ros.runner import run_node, spin
from moransac_ros.segmenter import CLUSTERS_TOPIC
from moransac_ros.tf_frames import (
    STATIC_TF_TOPIC,
    TF_TOPIC,
    pose_from_matrix,
    static_tf_qos,
    tf_message_type,
    tf_qos,
    transform_msg,
)

__all__ = ['DIAGNOSTICS_PERIOD_S', 'DIAGNOSTICS_TOPIC', 'MARKER_TOPIC', 'POSE_BASE_TOPIC',
           'POSE_TOPIC', 'STATE_TOPIC', 'WAYPOINTS_TOPIC', 'GraspPlannerNode', 'PlannerHealth',
           'grasp_planner_specs', 'main', 'planner_diagnostics', 'setup_from_params']

# Relative names: ``/moransac/...`` without a namespace, ``/robot1/moransac/...`` under
# ``-r __ns:=/robot1``; remappable either way. TF and diagnostics stay absolute.
POSE_TOPIC = 'moransac/grasp_pose'
MARKER_TOPIC = 'moransac/grasp_marker'
STATE_TOPIC = 'moransac/grasp_state'
POSE_BASE_TOPIC = 'moransac/grasp_pose_base'
WAYPOINTS_TOPIC = 'moransac/grasp_waypoints'
DIAGNOSTICS_TOPIC = '/diagnostics'  # absolute, as diagnostic aggregators expect
DIAGNOSTICS_PERIOD_S = 1.0
LOG_PERIOD_S = 5.0
RELEASE_RETRY_S = 2.0
#: How long ``~/release`` waits for an operation it stopped to end (its abort) before it
#: answers that it could not release.
RELEASE_WAIT_S = 15.0


def grasp_planner_specs() -> list[ParamSpec]:
    """
    Return every parameter of the node.

    Every parameter of the node; ``config/grasp_planner.yaml`` and ``config/robot.yaml``
    mirror the defaults.
    """
    driver = [f.name for f in fields(RobotConfig) if f.name != 'dry_run']
    specs = [
        ParamSpec('dry_run', RobotConfig().dry_run, 'Plan and check every pick but send '
                  'nothing that moves the arm or switches an output. Set false, on purpose, '
                  'to move a real robot.', read_only=True),
        *specs_from_dataclass('target', GraspConfig, read_only=True),
        *specs_from_dataclass('robot', RobotConfig, fields=driver, read_only=True),
        *specs_from_dataclass('safety', SafetyConfig, read_only=True),
        *specs_from_dataclass('pick', PickConfig, read_only=True),
        *specs_from_dataclass('hand_eye', HandEye, read_only=True),
        *specs_from_dataclass('clear', ClearConfig, read_only=True),
        *specs_from_dataclass('frames', FramesConfig, read_only=True),
    ]
    return specs


def setup_from_params(values: dict) -> RobotSetup:
    """
    Build the :class:`RobotSetup` of the robot parameters (ConfigError when invalid).

    The :class:`RobotSetup` of the ``robot.*``, ``safety.*``, ``pick.*``, ``hand_eye.*``
    and ``dry_run`` parameters (ConfigError when invalid).
    """
    driver = dataclass_from_params('robot', RobotConfig, {**values,
                                                          'robot.dry_run': values['dry_run']})
    return RobotSetup(driver, dataclass_from_params('safety', SafetyConfig, values),
                      dataclass_from_params('pick', PickConfig, values),
                      dataclass_from_params('hand_eye', HandEye, values))


@dataclass(frozen=True)
class PlannerHealth:
    """
    What the grasp planner's ``/diagnostics`` status reports.

    Attributes
    ----------
    connected : the robot link as last read (True: every link up).
    backend : ``robot.backend``.
    dry_run : nothing moves and no output switches.
    release_pending : a pick could not switch suction off (a lost link): it may still be on.
    held : an abort kept suction on, a part may hang on the cup (``~/place``, ``~/release``).
    clearing : a ``~/clear_table`` runs.
    moving : a pick, clearing or move holds the arm (the link reading is from before it).
    last_pick_ok : the last pick's (or clearing attempt's) result; None before the first.
    last_pick : what it answered.
    picks, failures : attempts since start that succeeded and failed.

    """

    connected: bool
    backend: str
    dry_run: bool
    release_pending: bool = False
    held: bool = False
    clearing: bool = False
    moving: bool = False
    last_pick_ok: bool | None = None
    last_pick: str = ''
    picks: int = 0
    failures: int = 0


def planner_diagnostics(health: PlannerHealth, header: Header,
                        name: str = 'moransac: grasp_planner',
                        hardware_id: str = 'grasp_planner') -> DiagnosticArray:
    """
    One status of the grasp planner's health.

    ERROR when a part is held after an abort, suction may still be on (a release pending) or
    the robot is not connected outside a dry run; WARN after a failed pick (or with no link in
    a dry run, which plans from the arm's pose); else OK.
    """
    h = health
    suction = ('ON, a part held after an abort (~/place or ~/release)' if h.held else
               'may be on: release pending (retried every 2 s; ~/release)' if
               h.release_pending else 'off, as known')
    link = 'connected' if h.connected else 'not connected'
    if h.held or h.release_pending:
        level, message = DiagnosticStatus.ERROR, f'suction {suction}'
    elif not h.connected and not h.dry_run:
        level, message = DiagnosticStatus.ERROR, f'robot ({h.backend}) not connected'
    elif h.last_pick_ok is False:
        level, message = DiagnosticStatus.WARN, f'last pick failed: {h.last_pick}'
    elif not h.connected:
        level, message = DiagnosticStatus.WARN, f'dry run: robot ({h.backend}) not connected'
    else:
        activity = 'clearing the table' if h.clearing else 'moving' if h.moving else 'idle'
        mode = 'dry run' if h.dry_run else 'motion enabled'
        level, message = DiagnosticStatus.OK, f'robot {link} ({h.backend}, {mode}), {activity}'
    values = {
        'robot_connected': h.connected, 'backend': h.backend, 'dry_run': h.dry_run,
        'link_reading': 'before the move in progress' if h.moving else 'current',
        'suction': suction, 'release_pending': h.release_pending, 'held': h.held,
        'clearing': h.clearing,
        'last_pick': 'none yet' if h.last_pick_ok is None else
        ('ok: ' if h.last_pick_ok else 'failed: ') + h.last_pick,
        'picks': h.picks, 'failures': h.failures,
    }
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    return DiagnosticArray(header=header, status=[status])


class GraspPlannerNode(Node):
    """Suction targets of every cluster cloud and picks on request; see the module docstring."""

    def __init__(self, **node_options: Any) -> None:
        """``node_options`` go to :class:`rclpy.node.Node` (a test's context, overrides)."""
        super().__init__('grasp_planner', **node_options)
        values = declare_parameters(self, grasp_planner_specs())
        self._config = dataclass_from_params('target', GraspConfig, values)
        self._setup = setup_from_params(values)
        self._clearer_config = dataclass_from_params('clear', ClearConfig, values)
        self._frames = dataclass_from_params('frames', FramesConfig, values)
        self._robot = make_robot(self._setup)
        driver = self._setup.driver
        self.get_logger().warning(
            f'robot: {driver.backend}{f" at {driver.ip}" if driver.backend != "sim" else ""}, '
            f'{"DRY RUN: nothing moves" if driver.dry_run else "MOTION ENABLED"}')
        self._controller = PickController(self._robot, self._setup)
        self._clearer = TableClearer(self._controller, self._clearer_config)
        self._latest: tuple[GraspSelection, int] | None = None
        self._fresh = threading.Condition()
        self._rest_since_ns: int | None = None  # clouds stamped before this saw the arm move
        self._rest_pose: np.ndarray | None = None
        self._moving = False  # a move may be under way: no cloud now was taken at rest
        self._counts = {'picks': 0, 'failures': 0}
        self._arm_fault: str | None = None  # a pick's arm fault: reconnect before the next
        self._release_pending = False  # the pick could not switch suction off: on reconnect
        self._held = False  # an abort kept suction on: ~/place or ~/release before a pick
        # Held by every operation that moves the arm or switches suction: the motion group's
        # services wait for it, ~/place answers busy, ~/release stops the holder first.
        self._operation = threading.Lock()
        self._connected = False  # the link as last read in the motion group
        self._clearing = False
        self._last_pick: tuple[bool, str] | None = None
        self._pose = self.create_publisher(PoseStamped, POSE_TOPIC, output_qos())
        self._marker = self.create_publisher(Marker, MARKER_TOPIC, output_qos())
        # Transient local: a subscriber that joins later still gets the latest state.
        self._state = self.create_publisher(String, STATE_TOPIC, latched_qos(depth=10))
        self._pose_base = self.create_publisher(PoseStamped, POSE_BASE_TOPIC, output_qos())
        self._waypoints = self.create_publisher(MarkerArray, WAYPOINTS_TOPIC, output_qos())
        clouds, motion = MutuallyExclusiveCallbackGroup(), MutuallyExclusiveCallbackGroup()
        self.create_subscription(PointCloud2, CLUSTERS_TOPIC, self._on_clusters,
                                 output_qos(depth=1), callback_group=clouds)
        self.create_service(Trigger, '~/pick', self._on_pick, callback_group=motion)
        self.create_service(Trigger, '~/clear_table', self._on_clear, callback_group=motion)
        self.create_service(Trigger, '~/observe', self._on_observe, callback_group=motion)
        # ~/stop, ~/place and ~/release have groups of their own: they must answer while a
        # pick holds the motion group.
        self.create_service(Trigger, '~/stop', self._on_stop,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(Trigger, '~/place', self._on_place,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(Trigger, '~/release', self._on_release,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._stop_requested = threading.Event()
        # Suction a failed pick could not switch off is retried at once, not at the next pick.
        self.create_timer(RELEASE_RETRY_S, self._retry_release, callback_group=motion)
        self._tf: Any = None  # the /tf publisher, when TF is broadcast
        self._tf_static: Any = None
        self._tf_message: type | None = None
        self._start_tf(motion)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        # The link is read in the motion group (never during a move); published from the
        # default group, so the status goes on during a pick.
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._read_link, callback_group=motion)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._connect()
        self._publish_state('idle', 'ready' if self._robot.is_connected else 'robot offline')

    # -- robot -------------------------------------------------------------------------

    def _connect(self, motion: bool = True) -> bool:
        """
        Connect to the robot; log and carry on on failure.

        For motion (the default) in full (bounded by ``robot.connect_timeout_s``), afresh
        after an arm fault (a cleared safety stop leaves the control script stopped). For a
        release an I/O link is enough (``connect_io``): the arm is not taken, and a program on
        the pendant is not stopped. Suction an aborted pick could not switch off is switched
        off once connected.
        """
        robot = self._robot
        if motion and self._arm_fault is not None:
            self.get_logger().warning(f'reconnecting after: {self._arm_fault}')
            self._arm_fault = None
            robot.close()
        if (robot.is_motion_ready if motion else robot.is_connected):
            self._connected = True
            return True
        try:
            if motion:
                robot.connect()
            else:
                robot.connect_io()
            if self._release_pending:
                robot.suction(False)
                self._release_pending = False
                self.get_logger().warning(
                    'abort rule: suction switched off after reconnecting (a pick that aborts '
                    'releases suction; the aborted pick could not, its link was down)')
            self._rest_pose = robot.tcp_pose()
        except RobotError as exc:
            self.get_logger().error(f'robot not connected: {exc}')
            self._connected = robot.is_connected
            return False
        self._connected = True
        self._rest_since_ns = time.monotonic_ns()
        self._moving = False
        return True

    def _read_link(self) -> None:
        self._connected = self._robot.is_connected

    def _publish_diagnostics(self) -> None:
        last = self._last_pick
        health = PlannerHealth(
            connected=self._connected, backend=self._setup.driver.backend,
            dry_run=self._setup.driver.dry_run, release_pending=self._release_pending,
            held=self._held,
            clearing=self._clearing, moving=self._moving,
            last_pick_ok=None if last is None else last[0],
            last_pick='' if last is None else last[1], **self._counts)
        header = Header(stamp=self.get_clock().now().to_msg())
        self._diagnostics.publish(planner_diagnostics(health, header))

    def _retry_release(self) -> None:
        """Retry a pending suction-off (every 2 s) over an I/O link, the arm not taken."""
        if self._release_pending and self._operation.acquire(blocking=False):
            try:
                self._connect(motion=False)
            finally:
                self._operation.release()

    def _arm_rested(self) -> None:
        """
        Note that the arm moved and came to rest now.

        After the arm moved: only clouds that arrive from now on (plus the segmentation's
        latency) were taken at rest.
        """
        self._rest_since_ns = time.monotonic_ns()
        try:
            self._rest_pose = self._robot.tcp_pose()
        except RobotError as exc:
            self._rest_pose = None
            self.get_logger().error(f'cannot read the TCP pose after the move: {exc}')
        self._moving = False

    def _capture_pose(self, arrived_ns: int) -> tuple[np.ndarray | None, str]:
        """
        Return the TCP pose a cloud that arrived at ``arrived_ns`` was captured at.

        The TCP pose a cloud that arrived at ``arrived_ns`` (this machine's monotonic clock)
        was captured at, as :meth:`_capture` judges it: ``(pose, '')``, or ``(None, why)``.
        """
        moving, pose, since = self._moving, self._rest_pose, self._rest_since_ns
        if moving:
            return None, 'the arm may be moving'
        if pose is None:
            return None, 'the TCP pose at rest is not known (robot not connected, or unread)'
        latency_ns = round(self._clearer_config.capture_latency_s * 1e9)
        if since is not None and arrived_ns < since + latency_ns:
            return None, ('the cloud may have been taken before the arm came to rest '
                          '(clear.capture_latency_s)')
        return pose, ''

    def _capture(self) -> tuple[GraspSelection, np.ndarray] | None:
        """
        Wait for the latest selection captured with the arm at rest at the observe pose.

        The latest selection captured with the arm at rest at the observe pose (moving there
        first when it is elsewhere, as after an abort), waiting for one; None when none
        arrives in time or the arm cannot get there.

        Freshness is by arrival on this machine's clock: a cloud counts when it arrived
        ``capture_latency_s`` or more after the arm came to rest (camera, device and bag
        stamps run on other clocks).
        """
        if self._stop_requested.is_set():
            return None
        if not self._at_observe():
            return None
        config = self._clearer_config
        deadline = time.monotonic() + config.fresh_cloud_timeout_s
        latency_ns = round(config.capture_latency_s * 1e9)
        with self._fresh:
            while True:
                latest = self._latest
                if latest is not None and self._rest_pose is not None and (
                        self._rest_since_ns is None
                        or latest[1] >= self._rest_since_ns + latency_ns):
                    # The pick that follows moves the arm: clouds from now on are not at rest.
                    self._moving = not self._setup.driver.dry_run
                    return latest[0], self._rest_pose
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._fresh.wait(min(left, 0.2))

    # -- callbacks ---------------------------------------------------------------------

    def _on_clusters(self, msg: PointCloud2) -> None:
        try:
            points = pointcloud2_to_array(msg).reshape(-1)
            xyz = np.stack([points['x'], points['y'], points['z']], axis=1)
            labels = points['label']
        except (ConversionError, ValueError) as exc:  # a missing field: ValueError
            self.get_logger().warning(f'skipping cloud: {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S)
            return
        try:
            selection = select_grasp(xyz, labels, self._config)
        except (MoransacError, ValueError, MemoryError) as exc:  # absurd values in the cloud
            self.get_logger().warning(f'skipping cloud: {type(exc).__name__}: {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S)
            return
        arrived_ns = time.monotonic_ns()  # by arrival, see _capture
        with self._fresh:
            self._latest = (selection, arrived_ns)
            self._fresh.notify_all()
        target = selection.best
        if target is None:
            self.get_logger().info(f'no suction target: {selection.reason}',
                                   throttle_duration_sec=LOG_PERIOD_S)
            return
        self._pose.publish(PoseStamped(header=msg.header,
                                       pose=pose_msg(target.point, target.rotation)))
        self._marker.publish(grasp_marker(target, msg.header))
        if msg.header.frame_id != self._frames.camera_frame:
            self.get_logger().warning(
                f'clusters arrive in {msg.header.frame_id!r}, not frames.camera_frame '
                f'{self._frames.camera_frame!r}: the hand-eye maps the latter', once=True)
        pose, why = self._capture_pose(arrived_ns)
        if pose is None:
            self.get_logger().debug(f'no grasp pose in the base frame: {why}',
                                    throttle_duration_sec=LOG_PERIOD_S)
            return
        try:
            base = grasp_in_base(pose, self._setup.hand_eye.T_tcp_cam, target.point,
                                 target.rotation)
            self._pose_base.publish(PoseStamped(
                header=Header(stamp=msg.header.stamp, frame_id=self._frames.base_frame),
                pose=pose_from_matrix(base)))
        except ValueError as exc:  # a pose or rotation that is not rigid
            self.get_logger().warning(f'no grasp pose in the base frame: {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S)

    def _after_attempt(self, attempt: Attempt) -> None:
        self._counts['picks' if attempt.ok else 'failures'] += 1
        outcome = attempt.outcome
        if isinstance(outcome.error, RobotError) and not isinstance(
                outcome.error, VacuumError | SafetyError | MotionStoppedError):
            self._arm_fault = outcome.reason  # reconnect before the next command
        if outcome.held:  # the hold rule: suction stays on until ~/place or ~/release
            self._held = True
        elif not outcome.released:  # no seal, but suction off failed: retry it
            self._release_pending = True
        if not outcome.dry_run:
            self._arm_rested()
        self._publish_plan(outcome)
        if outcome.ok:
            result = 'dry run, planned' if outcome.dry_run else 'picked'
        else:
            result = f'dry run, refused: {outcome.reason}' if outcome.dry_run else \
                outcome.reason
        where = np.round(attempt.target_base, 3).tolist()
        self._last_pick = (attempt.ok, f'cluster {attempt.cluster} at {where}: {result}')
        self._publish_state('picking', f'cluster {attempt.cluster} at {where}: {result}')

    def _publish_plan(self, outcome: PickOutcome) -> None:
        """
        Publish the planned pick in the base frame.

        The planned pick in the base frame: its target pose and its waypoints' markers
        (a plan refused before planning clears the last one's markers).
        """
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self._frames.base_frame)
        plan = outcome.plan
        if plan is None:
            self._waypoints.publish(waypoint_markers([], header))
            return
        if any(w.name == 'contact' for w in plan.waypoints):  # a pick's (a place has none)
            self._pose_base.publish(PoseStamped(
                header=header, pose=pose_from_matrix(planned_grasp_in_base(plan))))
        self._waypoints.publish(waypoint_markers(waypoint_transforms(plan), header,
                                                 ok=outcome.ok))

    def _on_pick(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._operation:
            response.success, response.message = self._run_pick()
        self._last_pick = (response.success, response.message)
        self._publish_state('idle', response.message)
        return response

    def _refused_while_held(self) -> str:
        return ('a part is held on the cup after an abort: ~/place carries it to the place '
                'pose, ~/release lets it go where the arm stands') if self._held else ''

    def _run_pick(self) -> tuple[bool, str]:
        refusal = self._refused_while_held()
        if refusal:
            return False, refusal
        self._stop_requested.clear()
        self._robot.clear_stop()
        if not self._connect():
            return False, 'robot not connected'
        self._publish_state('picking', 'waiting for clusters captured at rest')
        captured = self._capture()
        if captured is None:
            if self._stop_requested.is_set():
                return False, 'stopped on request (~/stop)'
            return False, (f'no clusters captured at rest at the observe pose within '
                           f'{self._clearer_config.fresh_cloud_timeout_s} s')
        try:
            attempt = self._clearer.pick(*captured)
        except MoransacError as exc:
            self._after_move()
            return False, f'pick failed: {exc}'
        if attempt is None:
            self._moving = False  # nothing was sent
            return False, f'no target: {captured[0].reason or "only skipped objects"}'
        self._after_attempt(attempt)
        where = np.round(attempt.target_base, 3).tolist()
        # A refused plan is a failure in a dry run too: the dry run is what an operator
        # trusts before enabling motion.
        if attempt.outcome.dry_run:
            if attempt.ok:
                return True, f'dry run: pick of cluster {attempt.cluster} at {where} planned'
            return False, (f'dry run: pick of cluster {attempt.cluster} at {where} refused: '
                           f'{attempt.outcome.reason}')
        if attempt.ok:
            return True, f'picked cluster {attempt.cluster} at {where}'
        return False, f'pick of cluster {attempt.cluster} at {where} failed: ' \
                      f'{attempt.outcome.reason}'

    def _on_clear(self, request: Trigger.Request, response: Trigger.Response,
                  ) -> Trigger.Response:
        with self._operation:
            return self._run_clear(response)

    def _run_clear(self, response: Trigger.Response) -> Trigger.Response:
        refusal = self._refused_while_held()
        if refusal:
            response.success, response.message = False, refusal
            self._publish_state('idle', response.message)
            return response
        self._stop_requested.clear()
        self._robot.clear_stop()
        if not self._connect():
            response.success, response.message = False, 'robot not connected'
        else:
            self._clearer.reset()
            self._publish_state('clearing', 'started')
            self._clearing = True
            try:
                report = self._clearer.clear(self._capture, self._after_attempt)
            except BaseException:
                self._after_move()
                raise
            finally:
                self._clearing = False
            self._moving = False  # every pick rested the arm; a last one found no target
            response.success = report.stopped.startswith('no target left') or (
                report.stopped.startswith('dry run: the first pick was planned'))
            response.message = report.summary()
            self.get_logger().info(f'clear_table: {response.message}')
        self._publish_state('idle', response.message)
        return response

    def _at_observe(self) -> bool:
        """
        Put the arm at the observe pose if it is not there; False if it cannot.

        Put the arm at the observe pose if it is not there (not in a dry run, which never
        moves: there the capture pose is wherever the arm is); False, logged, if it cannot.
        """
        if self._setup.driver.dry_run:
            return True
        observe = np.asarray(self._setup.pick.observe_pose, dtype=float)
        try:
            here = self._robot.tcp_pose()
            if float(np.linalg.norm(here[:3] - observe[:3])) <= \
                    self._setup.pick.max_capture_drift_m:
                return True
            self._publish_state('picking', 'moving to the observe pose before the capture')
            self._moving = True
            self._controller.observe()
        except RobotError as exc:
            self.get_logger().error(f'cannot reach the observe pose: {exc}')
            if not isinstance(exc, VacuumError | SafetyError | MotionStoppedError):
                self._arm_fault = str(exc)  # a safety stop ended the program: reconnect
            if self._moving:
                self._arm_rested()  # wherever it stopped
            return False
        self._arm_rested()
        return True

    def _after_move(self) -> None:
        """After an operation that may have moved the arm: read where it rests now."""
        if self._setup.driver.dry_run:
            self._moving = False
        else:
            self._arm_rested()

    def _on_observe(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        """Move to the observe pose (checked; not in a dry run)."""
        with self._operation:
            return self._run_observe(response)

    def _run_observe(self, response: Trigger.Response) -> Trigger.Response:
        self._stop_requested.clear()
        self._robot.clear_stop()
        if not self._connect():
            response.success, response.message = False, 'robot not connected'
        elif self._setup.driver.dry_run:
            response.success, response.message = True, 'dry run: nothing moves'
        else:
            response.success = self._at_observe()
            response.message = 'at the observe pose' if response.success else \
                'could not reach the observe pose (see the log)'
        self._publish_state('idle', response.message)
        return response

    def _on_place(self, request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        """Carry a part held after an abort to the place pose and release it there."""
        if not self._operation.acquire(blocking=False):
            response.success, response.message = False, (
                'busy: another operation holds the arm; ~/stop it first')
            return response
        try:
            self._stop_requested.clear()
            self._robot.clear_stop()
            if not self._connect():
                response.success, response.message = False, 'robot not connected'
            else:
                outcome = self._controller.place_held()
                if not outcome.dry_run:
                    self._after_move()
                if outcome.stage != 'plan' or not outcome.held:  # a refusal changes nothing
                    self._held = outcome.held
                if not outcome.released and not outcome.held and outcome.stage != 'plan':
                    self._release_pending = True
                self._publish_plan(outcome)
                response.success = outcome.ok
                response.message = (
                    ('dry run: place planned, nothing moves' if outcome.dry_run else
                     'placed: released at the place pose, back at the observe pose')
                    if outcome.ok else f'place failed: {outcome.reason}')
        finally:
            self._operation.release()
        self._publish_state('idle', response.message)
        return response

    def _on_release(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        """
        Switch suction off where the arm stands, on an operator's request.

        A held object drops here. An operation in progress is stopped first and its abort
        awaited (``RELEASE_WAIT_S``).
        """
        if not self._operation.acquire(blocking=False):
            self.get_logger().warning('~/release: stopping the operation in progress first')
            self._stop_requested.set()
            self._robot.request_stop()
            if not self._operation.acquire(timeout=RELEASE_WAIT_S):
                response.success, response.message = False, (
                    f'release failed: the operation in progress did not end within '
                    f'{RELEASE_WAIT_S} s of its stop')
                self._publish_state('stopping', response.message)
                return response
        try:
            if not self._connect(motion=False):  # a release needs no control of the arm
                response.success, response.message = False, 'robot not connected'
            else:
                try:
                    self._controller.release()
                    self._release_pending = self._held = False
                    response.success, response.message = True, (
                        'dry run: suction not switched' if self._setup.driver.dry_run
                        else 'suction off')
                except RobotError as exc:
                    response.success, response.message = False, f'release failed: {exc}'
        finally:
            self._operation.release()
        self._publish_state('idle', response.message)
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response,
                 ) -> Trigger.Response:
        """
        Stop the move in progress at once and end a ~/clear_table after it.

        Stop the move in progress at once (stopL; the pick's abort then applies the hold rule:
        a sealed part stays on the cup) and end a ~/clear_table after it.
        """
        self._stop_requested.set()
        self._robot.request_stop()
        self.get_logger().warning('~/stop: stopping the arm')
        response.success, response.message = True, 'stop requested'
        self._publish_state('stopping', response.message)
        return response

    def _publish_state(self, state: str, detail: str) -> None:
        self._state.publish(String(data=json.dumps({'state': state, 'detail': detail,
                                                    **self._counts})))

    # -- TF --------------------------------------------------------------------------

    def _start_tf(self, motion: MutuallyExclusiveCallbackGroup) -> None:
        """
        Start publishing TF: ``/tf_static`` once and a ``/tf`` timer.

        ``/tf_static`` once (TCP to camera) and a ``/tf`` timer (base to TCP) in the motion
        group: a TCP read there never waits for a move (a backend serialises its calls, and
        ProcessRobot holds its lock for a whole move) and ``~/stop`` keeps its thread.
        """
        if not self._frames.publish_tf:
            return
        message, why = tf_message_type()
        if message is None:
            self.get_logger().info(f'TF not published (frames.publish_tf is true): {why}')
            return
        self._tf_message = message
        self._tf = self.create_publisher(message, TF_TOPIC, tf_qos())
        self._tf_static = self.create_publisher(message, STATIC_TF_TOPIC, static_tf_qos())
        static = transform_msg(camera_transform(self._frames, self._setup.hand_eye),
                               self.get_clock().now().to_msg())
        self._tf_static.publish(message(transforms=[static]))
        self.create_timer(self._frames.tf_period_s, self._publish_tcp_tf,
                          callback_group=motion)

    def _publish_tcp_tf(self) -> None:
        """
        Publish base to TCP on ``/tf``.

        Base to TCP from the TCP pose, while connected; a failed read is logged (throttled).
        """
        if self._tf is None or not self._robot.is_connected:
            return
        try:
            pose = self._robot.tcp_pose()
            transform = transform_msg(tcp_transform(self._frames, pose),
                                      self.get_clock().now().to_msg())
        except (RobotError, ValueError) as exc:
            self.get_logger().warning(f'TF: cannot read the TCP pose: {exc}',
                                      throttle_duration_sec=LOG_PERIOD_S)
            return
        self._tf.publish(self._tf_message(transforms=[transform]))

    # -- shutdown ----------------------------------------------------------------------

    def close(self) -> None:
        """
        Stop the arm, apply the held-object rule to suction, then disconnect.

        Stop the arm, apply the held-object rule to suction (see the module docstring; never
        in dry run), then disconnect.
        """
        try:
            if self._setup.driver.dry_run:
                pass
            elif self._robot.is_connected:
                self._robot.stop()
                self._suction_on_shutdown()
            elif self._release_pending:
                self.get_logger().error(
                    'on shutdown: suction may still be on: an aborted pick could not switch it '
                    'off and the robot is not connected; switch the output off on the pendant '
                    f'({self._setup.driver.suction_output} digital output '
                    f'{self._setup.driver.suction_output_index}) once the arm is over a safe '
                    'spot')
        except RobotError as exc:
            self.get_logger().error(f'on shutdown: {exc}')
        finally:
            self._robot.close()

    def _suction_on_shutdown(self) -> None:
        """
        Apply the held-object rule to suction at shutdown.

        The held-object rule: suction off when nothing is held (no seal) or the TCP is at the
        place pose; else left on, with an error saying how to release it.
        """
        notes = []
        try:
            sealed: bool | None = self._robot.vacuum_ok()
        except RobotError as exc:
            sealed = None
            notes.append(f'vacuum unreadable: {exc}')
        distance: float | None = None
        if sealed is not False:
            place = np.asarray(self._setup.pick.place_pose, dtype=float)
            try:
                distance = float(np.linalg.norm(self._robot.tcp_pose()[:3] - place[:3]))
            except RobotError as exc:
                notes.append(f'TCP pose unreadable: {exc}')
        limit = self._setup.pick.max_capture_drift_m
        if sealed is False or (distance is not None and distance <= limit):
            self._robot.suction(False)
            why = 'no seal, nothing held' if sealed is False else 'at the place pose'
            self.get_logger().info(f'on shutdown: suction off ({why})')
            return
        where = f'{distance:.3f} m from the place pose' if distance is not None else \
            'TCP pose unknown'
        held = 'an object is held' if sealed else 'an object may be held (seal unknown)'
        extra = ''.join(f'; {note}' for note in notes)
        self.get_logger().error(
            f'on shutdown: {held} with suction ON ({where}{extra}): '
            'suction is left on (dropping it here would land it on the clutter). Release it '
            'with ~/release before shutting down, or on the pendant once the arm is over a '
            f'safe spot ({self._setup.driver.suction_output} digital output '
            f'{self._setup.driver.suction_output_index})')


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run moransac_ros grasp_planner``."""
    return run_node('grasp_planner', GraspPlannerNode, lambda node: spin(node, threads=2),
                    argv=argv)


if __name__ == '__main__':
    sys.exit(main())
