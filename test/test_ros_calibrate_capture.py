"""
The ``calibrate_capture`` tool over real DDS with the simulated arm: the node runs in this
process (its own context and ROS_DOMAIN_ID), a stand-in RealSense on another context renders
the synthetic board for the arm's current pose and publishes it with camera_info, and the
views the tool writes solve back to the cell's true ``T_tcp_cam``. Without camera_info it
stops with one error before anything moves; a dry run moves nothing and takes no image.
"""

from __future__ import annotations

import itertools
import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image

from moransac_core.calibration import detect_views, load_views, solve_hand_eye
from moransac_core.calibration.synthetic import SyntheticCell, default_cell
from moransac_core.errors import ConfigError
from moransac_core.geometry.transforms import invert_transform, matrix_to_pose
from moransac_core.robot.sim import SimRobot
from moransac_ros.calibrate_capture import (
    CalibrateCaptureNode,
    load_poses_file,
    robot_params_file,
    run,
)
from moransac_ros.conversions import numpy_to_image
from moransac_ros.qos import output_qos

ROOT = Path(__file__).resolve().parents[1]
_DOMAINS = itertools.count()


def _domain_id() -> int:
    """A ROS domain of its own for each test (0-101 are safe with Fast DDS on Linux)."""
    return 10 + (os.getpid() * 13 + 3 + next(_DOMAINS)) % 90


class BoardCamera:
    """
    A stand-in RealSense: renders ``cell`` for the simulated arm's current pose (rgb8, as the
    driver publishes) and its camera_info, every ``period_s``, from a thread.
    """

    def __init__(self, domain_id: int, cell: SyntheticCell, robot: SimRobot, *,
                 camera_info: bool = True, period_s: float = 0.05,
                 prefix: str = '/camera/camera') -> None:
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id)
        self._node = Node('fake_realsense', context=self._context)
        self._color = self._node.create_publisher(Image, f'{prefix}/color/image_raw',
                                                  output_qos(depth=1))
        self._info = (self._node.create_publisher(
            CameraInfo, f'{prefix}/color/camera_info', output_qos(depth=1))
            if camera_info else None)
        self._cell, self._robot, self._period_s = cell, robot, period_s
        self._stop = threading.Event()
        self.published = 0
        self._thread = threading.Thread(target=self._publish, daemon=True)
        self._thread.start()

    def _camera_info(self) -> CameraInfo:
        i = self._cell.intrinsics
        return CameraInfo(width=i.width, height=i.height, distortion_model='plumb_bob',
                          d=[0.0] * 5, k=i.K.reshape(-1).tolist(),
                          r=np.eye(3).reshape(-1).tolist(),
                          p=np.hstack([i.K, np.zeros((3, 1))]).reshape(-1).tolist())

    def _publish(self) -> None:
        info = self._camera_info()
        while not self._stop.is_set():
            bgr = self._cell.render(self._robot.pose.copy())  # the pose as it is now
            self._color.publish(numpy_to_image(np.ascontiguousarray(bgr[..., ::-1]), 'rgb8'))
            if self._info is not None:
                self._info.publish(info)
            self.published += 1
            self._stop.wait(self._period_s)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10)
        self._node.destroy_node()
        self._context.try_shutdown()


@contextmanager
def _capture(cell: SyntheticCell, *, camera_info: bool = True, namespace: str = '',
             camera_prefix: str = '/camera/camera',
             **params: object) -> Iterator[CalibrateCaptureNode]:
    """The tool on its own context with the sim backend, and a camera publishing to it."""
    domain = _domain_id()
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = CalibrateCaptureNode(context=context, namespace=namespace, parameter_overrides=[
        Parameter(name, value=value)
        for name, value in {'robot.backend': 'sim', **params}.items()])
    assert isinstance(node.robot, SimRobot)
    camera = BoardCamera(domain, cell, node.robot, camera_info=camera_info,
                         prefix=camera_prefix)
    try:
        yield node
    finally:
        camera.close()
        node.close()
        node.destroy_node()
        context.try_shutdown()


def test_captures_views_that_solve_to_the_true_hand_eye(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    cell = default_cell(seed=3)
    out = tmp_path / 'views'
    # grab_margin_s above the stand-in camera's latency (a render takes ~0.1 s)
    with _capture(cell, out=str(out), board_centre=cell.board_centre_base.tolist(), n=6,
                  dry_run=False, grab_margin_s=0.5, settle_s=0.5) as node:
        status = run(node)
        commands = node.robot.commands
    stdout, stderr = capfd.readouterr()
    assert status == 0, stderr
    assert commands.count('move_linear') == 6 and commands[-1] == 'close', commands
    assert 'stop' not in commands
    assert 'THE ARM WILL MOVE through 6 calibration poses' in stderr
    for i in range(1, 7):
        assert f'view {i} of 6 at' in stderr, stderr
    assert '[ERROR]' not in stderr, stderr
    assert stdout.strip().splitlines()[-1] == (
        f'next: moransac calibrate solve {out} --json {out / "result.json"}')
    views = load_views(out)
    assert views.intrinsics == cell.intrinsics and views.board == cell.board
    observations, skipped = detect_views(views)
    assert not skipped and len(observations) == 6
    result = solve_hand_eye(observations, views.board, views.intrinsics)
    error = invert_transform(cell.T_tcp_cam) @ result.chosen.T_tcp_cam
    assert np.linalg.norm(error[:3, 3]) * 1000 < 2.0, result.chosen.T_tcp_cam
    assert np.degrees(np.linalg.norm(matrix_to_pose(error)[3:])) < 0.3


def test_ctrl_c_stops_the_arm_and_keeps_the_views_taken(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    cell = default_cell()
    out = tmp_path / 'views'
    with _capture(cell, out=str(out), board_centre=cell.board_centre_base.tolist(), n=6,
                  dry_run=False, grab_margin_s=0.5) as node:
        robot = node.robot

        def press_ctrl_c() -> None:  # while view 3 waits for its frame
            deadline = time.monotonic() + 30
            while robot.commands.count('move_linear') < 3 and time.monotonic() < deadline:
                time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGINT)

        threading.Thread(target=press_ctrl_c, daemon=True).start()
        status = run(node)
        commands = robot.commands
    stderr = capfd.readouterr().err
    assert status == 130, stderr
    assert commands.count('move_linear') == 3 and commands[-2:] == ['stop', 'close'], commands
    assert 'interrupted (Ctrl-C); the arm is stopped; 2 views kept' in stderr, stderr
    assert len(load_views(out).entries) == 2


def test_no_camera_info_is_one_error_and_nothing_moves(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    cell = default_cell()
    out = tmp_path / 'views'
    with _capture(cell, camera_info=False, out=str(out), n=6, dry_run=False,
                  board_centre=cell.board_centre_base.tolist(), camera_timeout_s=2.0) as node:
        status = run(node)
        commands = node.robot.commands
    stderr = capfd.readouterr().err
    assert status == 1
    assert 'move_linear' not in commands and 'connect' not in commands, commands
    errors = [line for line in stderr.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1, stderr
    assert 'no message on /camera/camera/color/camera_info within 2 s' in errors[0]
    assert 'nothing moved' in errors[0] and 'Traceback' not in stderr
    assert not out.exists()


def test_dry_run_checks_and_prints_the_poses_and_moves_nothing(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    cell = default_cell()
    out = tmp_path / 'views'
    with _capture(cell, out=str(out), n=6,
                  board_centre=cell.board_centre_base.tolist()) as node:  # dry_run default
        status = run(node)
        commands, poses = node.robot.commands, node.poses
    stdout, stderr = capfd.readouterr()
    assert status == 0, stderr
    assert 'move_linear' not in commands and commands == ['connect', 'close'], commands
    assert not out.exists()  # no image, no views.yaml
    assert 'DRY RUN: the 6 poses are planned and checked' in stderr
    assert 'DRY RUN done: 6 poses checked; nothing moved, no image taken' in stderr
    assert 'camera: 640x480' in stderr  # the camera is checked too
    printed = tmp_path / 'poses.yaml'
    printed.write_text(stdout.split('next:')[0])  # the printed plan is a poses_file
    assert np.allclose(load_poses_file(printed), poses, atol=1e-4)


def test_robot_params_come_from_the_grasp_planner_section_of_a_params_file(
        tmp_path: Path) -> None:
    robot_yaml = str(ROOT / 'config' / 'robot.yaml')
    other = tmp_path / 'other.yaml'
    other.write_text('calibrate_capture:\n  ros__parameters:\n    n: 8\n')
    argv = ['calibrate_capture', '--ros-args', '--params-file', robot_yaml, '--params-file',
            str(other), '-p', 'out:=x']
    assert robot_params_file(argv) == robot_yaml
    assert robot_params_file(['calibrate_capture', '--params-file', robot_yaml]) is None
    old = tmp_path / 'old_robot.yaml'  # the node-name key of files written before /**
    old.write_text('grasp_planner:\n  ros__parameters:\n    dry_run: true\n')
    planner = tmp_path / 'planner.yaml'  # a /** file of another node is no robot YAML
    planner.write_text("'/**':\n  ros__parameters:\n    target: {max_tilt_deg: 20.0}\n")
    assert robot_params_file(['c', '--ros-args', '--params-file', str(old), '--params-file',
                              str(planner)]) == str(old)
    bad = tmp_path / 'poses.yaml'
    bad.write_text('poses:\n  - [0.4, 0.0, 0.3, 3.14, 0.0, 0.0]\n')
    with pytest.raises(ConfigError, match='1 poses; the solve needs 3 at least'):
        load_poses_file(bad)
    context = Context()
    rclpy.init(context=context, domain_id=_domain_id())
    try:
        node = CalibrateCaptureNode(robot_yaml, context=context, parameter_overrides=[
            Parameter('out', value=str(tmp_path / 'v')),
            Parameter('board_centre', value=[0.45, 0.0, 0.0]),
            Parameter('safety.max_speed_m_s', value=0.2)])
        assert node.robot_file == robot_yaml and node.dry_run  # robot.yaml's dry_run: true
        assert node.setup.safety.max_speed_m_s == 0.2  # -p wins over the file
        assert len(node.poses) == 12
        node.destroy_node()
        with pytest.raises(ConfigError, match='no poses: pass -p board_centre'):
            CalibrateCaptureNode(context=context, parameter_overrides=[
                Parameter('out', value=str(tmp_path / 'v'))])
    finally:
        context.try_shutdown()


def test_a_namespaced_tool_reads_the_camera_in_its_namespace(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    cell = default_cell()
    # The camera under /cell1 reaches the tool in /cell1; one left at /camera/camera does not.
    with _capture(cell, namespace='cell1', camera_prefix='/cell1/camera/camera', n=6,
                  out=str(tmp_path / 'views'), camera_timeout_s=10.0,
                  board_centre=cell.board_centre_base.tolist()) as node:
        assert node.topics.camera_info == '/cell1/camera/camera/color/camera_info'
        assert run(node) == 0
    stderr = capfd.readouterr().err
    size = f'camera: {cell.intrinsics.width}x{cell.intrinsics.height}, fx'
    assert size in stderr, stderr
    assert 'a capture would stop here' not in stderr, stderr
    with _capture(cell, namespace='cell1', n=6, out=str(tmp_path / 'views'),
                  camera_timeout_s=2.0, board_centre=cell.board_centre_base.tolist()) as node:
        assert run(node) == 0  # a dry run: warns instead of stopping
    stderr = capfd.readouterr().err
    assert ('no message on /cell1/camera/camera/color/camera_info or '
            '/cell1/camera/camera/color/image_raw within 2 s') in stderr, stderr
