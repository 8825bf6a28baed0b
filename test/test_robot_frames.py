"""
The cell's frames (moransac_core.robot.frames): FramesConfig's checks, and the transforms the
grasp planner publishes agree with the pick's own plan.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from moransac_core.errors import ConfigError
from moransac_core.geometry.transforms import (
    matrix_to_pose,
    pose_to_matrix,
    rotation_from_approach,
    translation_quaternion_to_matrix,
)
from moransac_core.robot import HandEye, RobotSetup, plan_pick
from moransac_core.robot.frames import (
    FramesConfig,
    FrameTransform,
    camera_transform,
    grasp_in_base,
    planned_grasp_in_base,
    tcp_transform,
    waypoint_transforms,
)

# The default hand-eye and observe pose: the camera 0.45 m above the table, looking down, so a
# camera-frame point (x, y, z) lies at base (0.40 + x, 0.075 - y, 0.45 - z).
OBSERVE = RobotSetup().pick.observe_pose


def _camera_to_base(p: np.ndarray) -> np.ndarray:
    return np.array([0.40 + p[0], 0.075 - p[1], 0.45 - p[2]])


def test_defaults_name_the_ur_driver_and_realsense_frames() -> None:
    config = FramesConfig()
    assert (config.base_frame, config.tcp_frame, config.camera_frame) == (
        'base', 'moransac_tcp', 'camera_color_optical_frame')
    assert config.publish_tf is True and config.tf_period_s == pytest.approx(0.1)
    for field in fields(FramesConfig):  # each documented: `ros2 param describe` shows it
        assert f'    {field.name} : ' in (FramesConfig.__doc__ or ''), field.name


@pytest.mark.parametrize('kwargs,message', [
    ({'base_frame': '/base'}, 'FramesConfig.base_frame must be a non-empty frame id'),
    ({'tcp_frame': ''}, 'FramesConfig.tcp_frame must be a non-empty frame id'),
    ({'camera_frame': 'camera frame'}, 'FramesConfig.camera_frame must be a non-empty'),
    ({'camera_frame': 3}, 'FramesConfig.camera_frame must be a non-empty frame id'),
    ({'tcp_frame': 'base'}, 'FramesConfig.tcp_frame must be distinct from base_frame'),
    ({'camera_frame': 'moransac_tcp'}, 'camera_frame must be distinct from tcp_frame'),
    ({'publish_tf': 1}, 'FramesConfig.publish_tf must be true or false'),
    ({'tf_publish_hz': 0.0}, 'FramesConfig.tf_publish_hz must be a number in [0.1, 100.0]'),
    ({'tf_publish_hz': math.inf}, 'tf_publish_hz must be a number in [0.1, 100.0]'),
    ({'tf_publish_hz': True}, 'tf_publish_hz must be a number in [0.1, 100.0]'),
])
def test_bad_frames_config_raises_one_line(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        FramesConfig(**kwargs)
    assert message in str(caught.value) and '\n' not in str(caught.value)


def test_other_frame_ids_are_accepted() -> None:
    config = FramesConfig(base_frame='ur5/base', tcp_frame='cup-tip.1',
                          camera_frame='d435_color_optical_frame', tf_publish_hz=100)
    assert config.tf_period_s == pytest.approx(0.01)


def test_tcp_and_camera_transforms_chain_to_the_plans_camera_pose() -> None:
    config, setup = FramesConfig(), RobotSetup()
    tcp = tcp_transform(config, OBSERVE)
    camera = camera_transform(config, setup.hand_eye)
    assert isinstance(tcp, FrameTransform) and isinstance(tcp, tuple)
    assert (tcp.parent, tcp.child) == ('base', 'moransac_tcp')
    assert (camera.parent, camera.child) == ('moransac_tcp', 'camera_color_optical_frame')
    assert np.allclose(tcp.T, pose_to_matrix(OBSERVE))
    assert np.allclose(camera.T, setup.hand_eye.T_tcp_cam)
    plan = plan_pick([0.0, 0.0, 0.40], [0.0, 0.0, 1.0], OBSERVE, setup)
    assert np.allclose(tcp.T @ camera.T, plan.T_base_cam, atol=1e-12)
    # A (4, 4) TCP pose is taken as it is; a bad one is a ValueError.
    assert np.allclose(tcp_transform(config, tcp.T).T, tcp.T)
    with pytest.raises(ValueError):
        tcp_transform(config, [0.0, 0.0, math.nan, 0.0, 0.0, 0.0])


def test_a_calibrated_hand_eye_is_the_static_transform() -> None:
    q = (0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8))  # 45 degrees about z
    hand_eye = HandEye((0.01, -0.08, -0.12), q, calibrated=True)
    camera = camera_transform(FramesConfig(camera_frame='cam'), hand_eye)
    assert camera.child == 'cam'
    assert np.allclose(camera.T, translation_quaternion_to_matrix((0.01, -0.08, -0.12), q))


@pytest.mark.parametrize('point_cam', [(0.0, 0.0, 0.40), (0.05, -0.03, 0.38),
                                       (-0.1, 0.12, 0.43)])
def test_grasp_in_base_is_where_the_plan_puts_the_target(point_cam: tuple) -> None:
    setup = RobotSetup()
    p = np.array(point_cam)
    rotation = rotation_from_approach(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    T = grasp_in_base(OBSERVE, setup.hand_eye.T_tcp_cam, p, rotation)
    plan = plan_pick(p, rotation[:, 2], OBSERVE, setup)
    assert np.allclose(T[:3, 3], plan.target_base, atol=1e-12)
    assert np.allclose(T[:3, 3], _camera_to_base(p), atol=1e-9)
    assert np.allclose(T[:3, 2], plan.approach_base, atol=1e-12)  # z: down, into the surface
    assert np.allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)


def test_grasp_in_base_follows_a_tilted_capture() -> None:
    setup = RobotSetup()
    capture = np.array([0.45, 0.05, 0.30, math.pi * 0.9, 0.3, 0.0])
    p, rotation = np.array([0.02, 0.01, 0.3]), rotation_from_approach(np.array([0.1, 0.0, 1.0]))
    T = grasp_in_base(capture, setup.hand_eye.T_tcp_cam, p, rotation)
    T_base_cam = pose_to_matrix(capture) @ setup.hand_eye.T_tcp_cam
    assert np.allclose(T[:3, 3], T_base_cam[:3, :3] @ p + T_base_cam[:3, 3], atol=1e-12)
    assert np.allclose(T[:3, :3], T_base_cam[:3, :3] @ rotation, atol=1e-12)


@pytest.mark.parametrize('point,rotation', [
    ((0.0, 0.0), np.eye(3)), ((0.0, 0.0, math.nan), np.eye(3)), ((0.0, 0.0, 0.4), np.eye(2)),
])
def test_grasp_in_base_rejects_bad_input(point: tuple, rotation: np.ndarray) -> None:
    with pytest.raises(ValueError, match='grasp: a finite'):
        grasp_in_base(OBSERVE, np.eye(4), point, rotation)


def test_waypoints_and_planned_grasp_in_the_base_frame() -> None:
    setup = RobotSetup()
    plan = plan_pick([0.0, 0.0, 0.40], [0.0, 0.0, 1.0], OBSERVE, setup)
    named = waypoint_transforms(plan)
    assert [name for name, _ in named] == ['pre_grasp', 'contact', 'lift', 'place', 'observe']
    for (name, T), waypoint in zip(named, plan.waypoints, strict=True):
        assert name == waypoint.name and T.shape == (4, 4)
        assert np.allclose(matrix_to_pose(T), waypoint.pose, atol=1e-9)
    contact = named[1][1][:3, 3]  # past the surface, along the approach (straight down)
    assert np.allclose(contact[:2], [0.40, 0.075]) and contact[2] < 0.05
    assert np.allclose(named[3][1][:3, 3], setup.pick.place_pose[:3])
    target = planned_grasp_in_base(plan)
    assert np.allclose(target[:3, 3], plan.target_base) and np.allclose(
        target[:3, 3], [0.40, 0.075, 0.05])
    assert np.allclose(target[:3, :3], named[1][1][:3, :3])  # the tool's rotation at contact
    assert np.allclose(target[:3, 2], plan.approach_base)
