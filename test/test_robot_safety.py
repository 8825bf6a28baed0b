"""The tool as a body, and the path between two poses (issue 14, finding 4)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from moransac_core.geometry.transforms import (
    matrix_to_rotvec,
    rotvec_to_matrix,
    translation_quaternion_to_matrix,
)
from moransac_core.robot import RobotSetup, SafetyConfig, SafetyError, plan_pick
from moransac_core.robot.safety import (
    check_path,
    check_pose,
    interpolate_pose,
    tool_tilt_deg,
)

SAFETY = SafetyConfig()
FLOOR = SAFETY.table_z_m + SAFETY.min_height_above_table_m
DOWN = np.array([math.pi, 0.0, 0.0])


def _tilted(angle_deg: float, about: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> np.ndarray:
    """The rotation vector of the tool pointing down, tilted ``angle_deg`` about a base axis."""
    axis = np.asarray(about, dtype=float) / np.linalg.norm(about)
    tilt = rotvec_to_matrix(np.radians(angle_deg) * axis)
    return matrix_to_rotvec(tilt @ rotvec_to_matrix(DOWN))


def test_the_cup_rim_is_kept_above_the_floor_when_the_tool_tilts() -> None:
    bare = replace(SAFETY, tool_body_points_m=())
    # The TCP at the floor, straight down: the rim is level with it, allowed.
    check_pose([0.45, 0.0, FLOOR, *DOWN], bare)
    # Tilted 45 deg the 15 mm rim reaches 10.6 mm lower: refused (a point tool passed it).
    pose = [0.45, 0.0, FLOOR + 0.005, *_tilted(45.0)]
    assert tool_tilt_deg(pose) == pytest.approx(45.0)
    with pytest.raises(SafetyError, match='the cup rim reaches z'):
        check_pose(pose, bare)
    check_pose(pose, replace(bare, cup_radius_m=0.0))  # the old point tool
    # 0.015 sin(45 deg) = 10.6 mm above the floor is enough.
    check_pose([0.45, 0.0, FLOOR + 0.0107, *_tilted(45.0)], bare)


def test_the_tool_body_is_kept_above_the_floor() -> None:
    # A bracket 5 cm to the side of the cup, level with the TCP: tilted 30 deg it swings
    # 2.5 cm down; at 2 cm the TCP and the rim pass, the bracket does not.
    bracket = replace(SAFETY, tool_body_points_m=(0.05, 0.0, 0.0, -0.05, 0.0, 0.0))
    pose = [0.45, 0.0, 0.02, *_tilted(30.0, (0.0, 1.0, 0.0))]
    with pytest.raises(SafetyError, match=r'the tool body \(point \[-?0\.05'):
        check_pose(pose, bracket)
    check_pose(pose, replace(SAFETY, tool_body_points_m=()))
    # The default body (a camera 10 cm up the tool, a cup holder 3 cm up) over the table.
    for tilt in (0.0, 30.0, 45.0):
        check_pose([0.45, 0.0, 0.02, *_tilted(tilt)], SAFETY)
    # Straight down at the floor, nothing of the tool is below the TCP.
    check_pose([0.45, 0.0, FLOOR, *DOWN], SAFETY)


def _random_pose(rng: np.random.Generator, max_tilt_deg: float) -> np.ndarray:
    """A TCP pose at (0.45, 0, 0.2), its orientation uniform among those tilted at most
    ``max_tilt_deg`` (any turn about the tool axis)."""
    while True:
        quaternion = rng.normal(size=4)
        rotation = translation_quaternion_to_matrix((0, 0, 0), quaternion /
                                                    np.linalg.norm(quaternion))[:3, :3]
        pose = np.array([0.45, 0.0, 0.2, *matrix_to_rotvec(rotation)])
        if tool_tilt_deg(pose) <= max_tilt_deg:
            return pose


def test_a_path_can_tilt_further_than_both_of_its_ends() -> None:
    # Two poses within the 45 deg limit whose shortest rotation between them passes beyond
    # it (the tool turning about its axis while it tilts): the ends pass, the path does not.
    rng = np.random.default_rng(3)
    for _ in range(2000):
        start, end = _random_pose(rng, 44.0), _random_pose(rng, 44.0)
        worst = max(tool_tilt_deg(interpolate_pose(start, end, t))
                    for t in np.linspace(0, 1, 41))
        if worst > 47.0:
            break
    else:
        pytest.fail('no pose pair tilts beyond its ends (the search should find one)')
    check_pose(start, SAFETY)
    check_pose(end, SAFETY)
    with pytest.raises(SafetyError, match='of the way from the previous pose'):
        check_path(start, end, SAFETY, 'pre_grasp')


def test_interpolation_ends_at_both_poses_and_moves_straight() -> None:
    start = np.array([0.4, 0.1, 0.3, *_tilted(20.0)])
    end = np.array([0.5, -0.1, 0.1, *_tilted(30.0, (0.0, 1.0, 0.0))])
    for t, expected in ((0.0, start), (1.0, end)):
        pose = interpolate_pose(start, end, t)
        np.testing.assert_allclose(pose[:3], expected[:3])
        np.testing.assert_allclose(rotvec_to_matrix(pose[3:]), rotvec_to_matrix(expected[3:]),
                                   atol=1e-12)
    np.testing.assert_allclose(interpolate_pose(start, end, 0.5)[:3], (start[:3] + end[:3]) / 2)


def test_a_pick_plan_is_checked_along_its_moves() -> None:
    # The default plan from the observe pose passes, moves and ends alike.
    setup = RobotSetup()
    observe = np.array(setup.pick.observe_pose)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotvec_to_matrix(observe[3:]), observe[:3]
    plan = plan_pick((0.05, 0.075, 0.40), (0.0, 0.0, 1.0), T, setup)
    assert plan.waypoints[0].name == 'pre_grasp'
    # A rim so wide that the tilted approach to a sloped top would graze the table.
    wide = replace(setup, safety=replace(setup.safety, cup_radius_m=0.2))
    with pytest.raises(SafetyError, match='cup rim'):
        plan_pick((0.05, 0.075, 0.40), (0.0, 0.5, 1.0), T, wide)
