"""
The hand-eye, end to end and not circular (issue 14, finding 8): the pick tests build their
camera points from the same placeholder hand-eye the planner uses, so an error in how the
planner composes ``T_base_tcp @ T_tcp_cam`` would cancel out. Here a synthetic cell has a
true, tilted and offset camera mount; the camera sees an object through that truth;
``moransac calibrate``'s solver measures the mount from rendered board views taken by the
simulated arm, writes it into a copy of config/robot.yaml, and the pick planned with the file
read back reaches the object's true position, where the placeholder misses it by centimetres.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from moransac_core.calibration import (
    calibration_poses,
    capture_views,
    detect_views,
    hand_eye_from_matrix,
    load_views,
    solve_hand_eye,
    write_hand_eye,
)
from moransac_core.calibration.synthetic import default_cell
from moransac_core.robot import SimRobot, load_robot_config, plan_pick

ROOT = Path(__file__).resolve().parents[1]
OBJECT_BASE = np.array([0.47, 0.03, 0.05])  # the top of an object, base frame, metres


def _seen_by_the_true_camera(T_base_tcp: np.ndarray, T_tcp_cam_true: np.ndarray) -> np.ndarray:
    """The object in the true camera's frame, composed with scipy (not the code under test)."""
    mount = Rotation.from_matrix(T_tcp_cam_true[:3, :3])
    arm = Rotation.from_matrix(T_base_tcp[:3, :3])
    camera_in_base = arm * mount
    camera_origin = T_base_tcp[:3, 3] + arm.apply(T_tcp_cam_true[:3, 3])
    return camera_in_base.inv().apply(OBJECT_BASE - camera_origin)


@pytest.fixture(scope='module')
def calibrated(tmp_path_factory: pytest.TempPathFactory):
    """The synthetic cell and a robot.yaml copy with its measured hand-eye written in."""
    cell = default_cell(seed=5)
    folder = tmp_path_factory.mktemp('views')
    with SimRobot() as robot:
        capture_views(robot, lambda: cell.render(robot.tcp_pose()),
                      calibration_poses(cell.board_centre_base, 12), folder, cell.board,
                      cell.intrinsics, settle_s=0.2, progress=False)
    views = load_views(folder)
    observations, skipped = detect_views(views)
    assert not skipped
    result = solve_hand_eye(observations, views.board, views.intrinsics)
    config = tmp_path_factory.mktemp('config') / 'robot.yaml'
    shutil.copy(ROOT / 'config' / 'robot.yaml', config)
    write_hand_eye(config, hand_eye_from_matrix(result.chosen.T_tcp_cam))
    return cell, load_robot_config(config)


def test_the_measured_hand_eye_reaches_the_true_object(calibrated) -> None:
    cell, setup = calibrated
    assert setup.hand_eye.calibrated
    observe = np.array(setup.pick.observe_pose)
    T_base_tcp = np.eye(4)
    T_base_tcp[:3, :3] = Rotation.from_rotvec(observe[3:6]).as_matrix()
    T_base_tcp[:3, 3] = observe[:3]
    point_cam = _seen_by_the_true_camera(T_base_tcp, cell.T_tcp_cam)
    # The approach straight down in the base frame, as the true camera sees that direction.
    approach_cam = Rotation.from_matrix(T_base_tcp[:3, :3] @ cell.T_tcp_cam[:3, :3]).inv() \
        .apply([0.0, 0.0, -1.0])
    plan = plan_pick(point_cam, approach_cam, observe, setup)
    # The solver's error on these views is a fraction of a millimetre at the mount; at the
    # 0.3 m to the object it stays well under 1 mm.
    assert np.linalg.norm(plan.target_base - OBJECT_BASE) < 1e-3
    np.testing.assert_allclose(plan.approach_base, [0.0, 0.0, -1.0], atol=2e-3)
    # The shipped placeholder (7.5 cm aside, 10 cm back, not rotated) misses it by far.
    placeholder = replace(setup, hand_eye=type(setup.hand_eye)())
    miss = np.linalg.norm(plan_pick(point_cam, approach_cam, observe, placeholder).target_base
                          - OBJECT_BASE)
    assert miss > 0.005
