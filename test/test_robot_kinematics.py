"""The UR arms' forward and inverse kinematics, and the reach check built on them (issue 24,
finding 7: the default box's far top corners lie beyond a UR5's reach)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from moransac_core.robot import RobotConfig, RobotSetup, SafetyConfig, SafetyError
from moransac_core.robot.kinematics import (
    DH,
    flange_pose,
    forward_kinematics,
    inverse_kinematics,
    reachable,
)
from moransac_core.robot.pick import plan_place
from moransac_core.robot.safety import check_path, check_pose

DOWN = [math.pi, 0.0, 0.0]
TCP = RobotConfig().tcp_offset


def _wrapped(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs((a - b + math.pi) % (2 * math.pi) - math.pi).max())


def test_the_zero_pose_is_where_universal_robots_documents_it() -> None:
    # All joints at 0: the arm stretched along -x, the flange pointing along -y.
    arm = DH['ur5']
    T = forward_kinematics(np.zeros(6), arm)
    assert T[:3, 3] == pytest.approx([arm.a2 + arm.a3, -(arm.d4 + arm.d6), arm.d1 - arm.d5],
                                     abs=1e-12)


@pytest.mark.parametrize('name', sorted(DH))
def test_inverse_kinematics_finds_the_joints_forward_kinematics_came_from(name: str) -> None:
    arm, rng = DH[name], np.random.default_rng(7)
    for _ in range(100):
        q = rng.uniform(-math.pi, math.pi, 6)
        T = forward_kinematics(q, arm)
        solutions = inverse_kinematics(T, arm)
        assert 1 <= len(solutions) <= 8
        assert min(_wrapped(s, q) for s in solutions) < 1e-6  # the joints it came from
        for s in solutions:  # and every other solution puts the flange there as well
            assert np.abs(forward_kinematics(s, arm) - T).max() <= 1e-6


def test_a_flange_beyond_the_stretched_arm_has_no_solution() -> None:
    arm = DH['ur5']
    reach = abs(arm.a2) + abs(arm.a3)  # shoulder to wrist, stretched
    for distance in (reach + arm.d6 + 0.2, 1.5):
        T = np.eye(4)
        T[:3, 3] = [distance, 0.0, arm.d1]
        assert len(inverse_kinematics(T, arm)) == 0
    assert len(inverse_kinematics(np.eye(4), arm)) == 0  # on the base axis: inside the shoulder


def test_the_default_box_far_top_corners_are_out_of_a_ur5s_reach() -> None:
    safety = SafetyConfig()
    lo, hi = np.array(safety.workspace_min_m), np.array(safety.workspace_max_m)
    grid = [lo + (hi - lo) * np.array([i, j, k]) / 8
            for i in range(9) for j in range(9) for k in range(9)]
    out = [p for p in grid if not reachable([*p, *DOWN], TCP, DH['ur5'])]
    assert len(out) == 8  # the tool down, the default TCP: x >= 0.6, |y| >= 0.3, z >= 0.35
    assert all(p[0] >= 0.6 - 1e-9 and abs(p[1]) >= 0.3 - 1e-9 and p[2] >= 0.35 - 1e-9
               for p in out)
    corner = [*hi, *DOWN]
    check_pose(corner, safety, 'corner')  # the box alone lets it through
    with pytest.raises(SafetyError, match="corner: out of the UR5's reach"):
        check_pose(corner, safety, 'corner', TCP)
    check_pose(corner, replace(safety, arm='none'), 'corner', TCP)  # another arm: no check
    with pytest.raises(SafetyError, match="up: out of the UR5's reach"):  # a move there
        check_path([0.65, 0.40, 0.20, *DOWN], corner, safety, 'up', TCP)


def test_a_plan_to_a_place_out_of_reach_is_refused_before_moving() -> None:
    setup = RobotSetup()
    with pytest.raises(SafetyError, match='reach'):
        plan_place([0.65, 0.35, 0.40, *DOWN], setup)


def test_the_flange_pose_takes_the_tcp_offset_off() -> None:
    T = flange_pose([0.4, 0.1, 0.2, *DOWN], TCP)  # the tool points down: the flange is above
    assert T[:3, 3] == pytest.approx([0.4, 0.1, 0.2 + TCP[2]])
