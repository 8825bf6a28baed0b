"""
How a pick's approach finds the surface (PickConfig.contact, issue 14 finding 5): a position
contact trusts the depth estimate, so a surface a centimetre lower than estimated is never
touched; a vacuum contact (suction on before the approach, the seal stops it) or a force
contact goes up to contact_overtravel_m further and stops at the surface, wherever it is
within that. Against SimRobot with a surface model; the ur_rtde backend's watcher is
test_robot_ur_rtde.py's, through the real client test_robot_slider.py's.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from moransac_core.geometry.transforms import invert_transform, pose_to_matrix, transform_points
from moransac_core.robot import PickConfig, PickController, RobotSetup, SimRobot, plan_pick

BASE = replace(RobotSetup(), driver=replace(RobotSetup().driver, dry_run=False))
OBSERVE = np.array(BASE.pick.observe_pose)
DOWN_CAM = np.array([0.0, 0.0, 1.0])
ESTIMATE = np.array([0.45, 0.0, 0.05])  # where the depth image puts the object's top


def _setup(contact: str, **pick: object) -> RobotSetup:
    return replace(BASE, pick=replace(BASE.pick, contact=contact, **pick))


def _pick(setup: RobotSetup, surface_z_m: float):
    robot = SimRobot(setup.safety, start_pose=OBSERVE, surface_z_m=surface_z_m)
    robot.connect()
    T_base_cam = pose_to_matrix(OBSERVE) @ setup.hand_eye.T_tcp_cam
    point = transform_points(invert_transform(T_base_cam), ESTIMATE)
    return PickController(robot, setup).pick(point, DOWN_CAM, OBSERVE), robot


def _moves(robot: SimRobot) -> list[np.ndarray]:
    return [np.array(args[0]) for name, args in robot.log if name == 'move_linear']


def test_vacuum_contact_switches_suction_on_first_and_stops_at_the_surface() -> None:
    outcome, robot = _pick(_setup('vacuum'), surface_z_m=0.05)
    assert outcome.ok, outcome.reason
    assert robot.commands == ['connect', 'move_linear', 'suction', 'move_linear', 'move_linear',
                              'move_linear', 'suction', 'move_linear']
    contact = _moves(robot)[1]
    assert contact[2] == pytest.approx(0.05, abs=1e-9)  # stopped at the surface, not beyond
    assert outcome.plan.waypoint('contact').pose[2] == pytest.approx(0.05 - 0.015)


@pytest.mark.parametrize('contact', ['vacuum', 'force'])
def test_a_surface_lower_than_estimated_is_found_within_the_overtravel(contact: str) -> None:
    # 1 cm lower than the depth said: twice the 5 mm push of a position contact.
    outcome, robot = _pick(_setup(contact), surface_z_m=0.04)
    assert outcome.ok, outcome.reason
    assert _moves(robot)[1][2] == pytest.approx(0.04, abs=1e-9)
    # What a position contact does with the same object: the cup stops 5 mm short of it.
    outcome, robot = _pick(_setup('position'), surface_z_m=0.04)
    assert not outcome.ok and outcome.stage == 'vacuum' and outcome.released
    assert 'vacuum not reached' in outcome.reason


def test_a_surface_beyond_the_overtravel_is_a_vacuum_failure_that_retreats() -> None:
    outcome, robot = _pick(_setup('vacuum'), surface_z_m=0.05 - 0.025)
    assert not outcome.ok and outcome.stage == 'vacuum' and outcome.released
    assert not robot.suction_on
    assert np.allclose(robot.pose, OBSERVE)  # back out and to the observe pose


def test_force_contact_switches_suction_on_at_the_surface() -> None:
    outcome, robot = _pick(_setup('force'), surface_z_m=0.05)
    assert outcome.ok, outcome.reason
    assert robot.commands == ['connect', 'move_linear', 'move_linear', 'suction', 'move_linear',
                              'move_linear', 'suction', 'move_linear']
    assert _moves(robot)[1][2] == pytest.approx(0.05, abs=1e-9)


def test_the_overtravel_stops_at_the_floor() -> None:
    setup = _setup('vacuum')
    floor = setup.safety.table_z_m + setup.safety.min_height_above_table_m
    T_base_cam = pose_to_matrix(OBSERVE) @ setup.hand_eye.T_tcp_cam
    low = np.array([0.45, 0.0, floor + 0.008])  # 8 mm above the floor: less than 15 mm
    plan = plan_pick(transform_points(invert_transform(T_base_cam), low), DOWN_CAM, OBSERVE,
                     setup)
    assert plan.waypoint('contact').pose[2] == pytest.approx(floor)


def test_overtravel_is_at_least_the_push_depth() -> None:
    with pytest.raises(Exception, match='contact_overtravel_m'):
        PickConfig(push_depth_m=0.01, contact_overtravel_m=0.005)
    with pytest.raises(Exception, match='contact'):
        PickConfig(contact='touch')
