"""
The robot layer: a UR5 with a suction cup and a wrist camera, behind one interface.

* :mod:`~moransac_core.robot.interface`: :class:`Robot`, the interface (connect, TCP pose,
  linear moves, suction, vacuum, stop, close; a context manager).
* :mod:`~moransac_core.robot.ur_rtde_robot`: :class:`UrRtdeRobot` over ur_rtde (imported at
  connect), every call bounded in time, ``dry_run`` by default.
* :mod:`~moransac_core.robot.sim`: :class:`SimRobot`, kinematic, records every command,
  injects :class:`SimFaults`.
* :mod:`~moransac_core.robot.safety`: the workspace box, height, tilt, speed and acceleration
  checks, :class:`~moransac_core.robot.errors.SafetyError` before anything is sent.
* :mod:`~moransac_core.robot.pick`: :func:`plan_pick` and :class:`PickController`, the pick
  sequence with its clean-up on every abort.
* :mod:`~moransac_core.robot.config`: :class:`RobotConfig`, :class:`SafetyConfig`,
  :class:`PickConfig`, :class:`HandEye` bundled in :class:`RobotSetup`, read from
  ``config/robot.yaml`` by :func:`load_robot_config`.
* :mod:`~moransac_core.geometry.transforms`: UR pose vectors and (4, 4) transforms.
* :mod:`~moransac_core.robot.factory`: :func:`make_robot`, the backend chosen by config.
* :mod:`~moransac_core.robot.errors`: what every failure raises.
"""

from moransac_core.robot.config import (
    HandEye,
    PickConfig,
    RobotConfig,
    RobotSetup,
    SafetyConfig,
    load_robot_config,
)
from moransac_core.robot.errors import (
    CellSetupError,
    DriverMissingError,
    EmergencyStopError,
    MotionStoppedError,
    ProtectiveStopError,
    RegistersInUseError,
    ReleaseError,
    RobotConnectionError,
    RobotError,
    RobotTimeoutError,
    SafeguardStopError,
    SafetyError,
    SafetyFaultError,
    VacuumError,
)
from moransac_core.robot.factory import make_robot
from moransac_core.robot.interface import Clock, Robot
from moransac_core.robot.pick import (
    PickController,
    PickOutcome,
    PickPlan,
    Waypoint,
    execute_pick,
    plan_pick,
)
from moransac_core.robot.process_robot import ProcessRobot
from moransac_core.robot.safety import check_motion, check_pose, check_waypoints
from moransac_core.robot.sim import SimClock, SimFaults, SimRobot
from moransac_core.robot.ur_rtde_robot import UrRtdeRobot

__all__ = [
    'CellSetupError',
    'Clock',
    'DriverMissingError',
    'EmergencyStopError',
    'HandEye',
    'MotionStoppedError',
    'PickConfig',
    'PickController',
    'PickOutcome',
    'PickPlan',
    'ProcessRobot',
    'ProtectiveStopError',
    'RegistersInUseError',
    'ReleaseError',
    'Robot',
    'RobotConfig',
    'RobotConnectionError',
    'RobotError',
    'RobotSetup',
    'RobotTimeoutError',
    'SafeguardStopError',
    'SafetyConfig',
    'SafetyError',
    'SafetyFaultError',
    'SimClock',
    'SimFaults',
    'SimRobot',
    'UrRtdeRobot',
    'VacuumError',
    'Waypoint',
    'check_motion',
    'check_pose',
    'check_waypoints',
    'execute_pick',
    'load_robot_config',
    'make_robot',
    'plan_pick',
]
