"""
Configuration of the robot layer: the driver, the safety envelope, the pick and the hand-eye.

Every field is a scalar (bool, int, float, str) or a tuple of floats, so that ROS parameters
can be declared from these dataclasses. Lists (from YAML) are accepted for the tuple fields and
stored as tuples of floats. :class:`RobotSetup` bundles the four and checks them against each
other (the observe and place poses lie inside the workspace, the pick's speeds under the caps);
:func:`load_robot_config` reads it from ``config/robot.yaml``, a parameter file of the
grasp_planner node, so the node and the core tools read the same calibration:

.. code-block:: yaml

    /**:
      ros__parameters:
        dry_run: true                                            # RobotConfig.dry_run
        robot: {backend: sim, ip: 192.168.1.10, ...}             # RobotConfig
        safety: {workspace_min_m: [0.25, -0.4, 0.0], ...}        # SafetyConfig
        pick: {observe_pose: [0.4, 0.0, 0.35, 3.14159..., 0.0, 0.0], ...}   # PickConfig
        hand_eye: {translation_m: [...], quaternion_xyzw: [...], calibrated: false}
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from moransac_core.config_checks import (
    build_dataclass,
    check_limits,
    fail,
    is_int,
    is_number,
    limited,
)
from moransac_core.errors import ConfigError
from moransac_core.geometry.transforms import translation_quaternion_to_matrix
from moransac_core.robot.errors import SafetyError
from moransac_core.robot.interface import CONTACT_MODES
from moransac_core.robot.kinematics import DH
from moransac_core.robot.safety import check_motion, check_pose

__all__ = [
    'BACKENDS',
    'CELL_CHECKS',
    'DEFAULT_TOOL_BODY_POINTS_M',
    'UR5_PAYLOAD_KG',
    'HandEye',
    'PickConfig',
    'RobotConfig',
    'RobotSetup',
    'SafetyConfig',
    'load_robot_config',
]

BACKENDS = ('sim', 'ur_rtde')
CELL_CHECKS = ('verify', 'set', 'off')
_LOOK_DOWN = (math.pi, 0.0, 0.0)  # rotation vector of a tool z axis pointing down (-z base)


def _vector_field(owner: object, name: str, size: int) -> None:
    """Check that ``owner.name`` holds ``size`` finite numbers; store it as a float tuple."""
    value = getattr(owner, name)
    if not (isinstance(value, (list, tuple)) and len(value) == size
            and all(is_number(v) for v in value)):
        fail(owner, name, f'{size} finite numbers')
    object.__setattr__(owner, name, tuple(float(v) for v in value))


def _positive(owner: object, name: str, upper: float = math.inf) -> None:
    value = getattr(owner, name)
    if not (is_number(value) and 0 < value <= upper):
        fail(owner, name, 'a number > 0' if upper == math.inf else f'a number in (0, {upper}]')


def _non_negative(owner: object, name: str) -> None:
    value = getattr(owner, name)
    if not (is_number(value) and value >= 0):
        fail(owner, name, 'a finite number >= 0')


def _flag(owner: object, name: str) -> None:
    if not isinstance(getattr(owner, name), bool):
        fail(owner, name, 'true or false')


UR5_PAYLOAD_KG = 5.0
"""A UR5's rated payload: the tool and the object it carries together."""


@dataclass(frozen=True)
class RobotConfig:
    """
    Which robot to talk to, and how its suction ejector and vacuum sensor are wired.

    Attributes
    ----------
    backend : ``'sim'`` (:class:`~moransac_core.robot.sim.SimRobot`) or ``'ur_rtde'``
        (:class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot`, in a worker process unless
        ``isolate_driver`` is false).
    ip : the controller's address.
    dry_run : when true nothing that moves the arm or switches an output is sent; poses and
        inputs are still read. The default; set it false, on purpose, to move the arm.
    connect_timeout_s : bound on each ur_rtde constructor (they block on a silent listener).
    connect_retries : further attempts after a failed connect.
    retry_delay_s : pause between connect attempts.
    io_timeout_s : bound on every call that is not a move (reads, outputs, stop).
    move_timeout_margin_s : a move may take its estimated duration, stretched by the speed
        scaling the controller reports (the pendant's slider times its own scaling), plus
        this long; past that it is stopped (``stopL``) and reported.
    min_speed_scaling : below this speed scaling the stretch stops growing: a move that the
        slider holds near 0 for longer than its duration over this scaling, plus the margin,
        is stopped too.
    rtde_frequency_hz : RTDE update rate; 125 works on CB3 and e-Series (500 on e-Series).
    use_external_control_urcap : run the control script from the ExternalControl URCap
        (a program with its node must be playing) instead of uploading it.
    ur_cap_port : the URCap's script port.
    suction_output : ``'standard'`` (controller DO 0-7) or ``'tool'`` (tool DO 0-1) drives
        the ejector.
    suction_output_index : which output.
    suction_active_high : the output level that means suction on.
    blow_off_output_index : the output, on the same bank as the ejector's, of a blow-off
        valve pulsed after suction off so the object leaves the cup (``pick.blow_off_s``);
        -1: none. Same active level as the ejector's.
    vacuum_input : ``'digital'`` (a bit of ``getActualDigitalInputBits``: 0-7 standard,
        8-15 configurable, 16-17 tool) or ``'analog'`` (standard analog input 0 or 1).
    vacuum_input_index : which bit or analog input.
    vacuum_active_high : digital: the level that means vacuum; analog: vacuum is a reading
        ``>= vacuum_threshold`` when true, ``<=`` when false.
    vacuum_threshold : analog threshold, in the input's unit (V or mA).
    stop_accel_m_s2 : deceleration of ``stopL``.
    cell_check : at every connect, compare the controller's TCP offset (``getTCPOffset``)
        and payload (``getPayload``, where the controller reports it) with ``tcp_offset``
        and ``payload_kg``: ``'verify'`` refuses to connect on a mismatch (CellSetupError),
        ``'set'`` sends them (``setTcp``, ``setPayload``) and reads them back, ``'off'``
        trusts the pendant. A TCP left at the flange would drive the cup its own length
        into the object. Not in dry run (no control interface is opened).
    tcp_offset : (6,) the TCP in the flange frame, a UR pose (metres, rotation vector): the
        suction cup's tip. Measure yours (the pendant's TCP wizard).
    tcp_tolerance_m : how far the controller's TCP position may differ (its rotation by
        this over 0.1 m, in radians: 1 mm, about 0.6 degrees).
    payload_kg : the tool's mass (cup, holder, camera, hoses), what the controller's
        payload must say.
    payload_cog_m : (3,) the tool's centre of gravity in the flange frame.
    payload_tolerance_kg : how far the controller's payload may differ.
    object_mass_kg : the mass of the heaviest object the cup carries; while one is held the
        payload is ``payload_kg`` plus this, its centre of gravity moved toward the cup's tip
        (``setPayload`` after the seal, back after the release), so the controller's
        collision detection and dynamics know what the arm carries, and the cell check also
        accepts that payload (a part still held after an abort). 0 leaves the payload alone.
    watchdog_hz : ur_rtde's watchdog (``setWatchdog``): the control script stops the arm
        when this process has not kicked it for 1 / ``watchdog_hz`` seconds (a frozen or
        crashed driver); a thread kicks it ten times in that window (every 0.1 s at most).
        1 Hz leaves a loaded PC's scheduling pauses room; 0 switches it off.
    isolate_driver : run ur_rtde in a worker process
        (:class:`~moransac_core.robot.process_robot.ProcessRobot`), so that a controller that
        stalls it, or a crash inside it, ends that process with an error instead of freezing
        or killing this one. False runs it in this process (for debugging).

    """

    backend: str = limited('sim', choices=BACKENDS)
    ip: str = '192.168.1.10'
    dry_run: bool = True
    connect_timeout_s: float = 5.0
    connect_retries: int = 2
    retry_delay_s: float = 0.5
    io_timeout_s: float = 1.0
    move_timeout_margin_s: float = 5.0
    min_speed_scaling: float = 0.05
    rtde_frequency_hz: float = 125.0
    use_external_control_urcap: bool = False
    ur_cap_port: int = 50002
    suction_output: str = limited('standard', choices=('standard', 'tool'))
    suction_output_index: int = 0
    suction_active_high: bool = True
    blow_off_output_index: int = -1
    vacuum_input: str = limited('digital', choices=('digital', 'analog'))
    vacuum_input_index: int = 0
    vacuum_active_high: bool = True
    vacuum_threshold: float = 5.0
    stop_accel_m_s2: float = 4.0
    cell_check: str = limited('verify', choices=CELL_CHECKS)
    tcp_offset: tuple[float, ...] = (0.0, 0.0, 0.15, 0.0, 0.0, 0.0)
    tcp_tolerance_m: float = 0.001
    payload_kg: float = 0.5
    payload_cog_m: tuple[float, ...] = (0.0, 0.0, 0.05)
    payload_tolerance_kg: float = 0.05
    object_mass_kg: float = 0.0
    watchdog_hz: float = 1.0
    isolate_driver: bool = True

    def __post_init__(self) -> None:
        check_limits(self)  # the choices
        if not (isinstance(self.ip, str) and self.ip.strip()):
            fail(self, 'ip', 'a non-empty host name or address')
        for name in ('dry_run', 'use_external_control_urcap', 'suction_active_high',
                     'vacuum_active_high', 'isolate_driver'):
            _flag(self, name)
        for name in ('connect_timeout_s', 'io_timeout_s', 'move_timeout_margin_s'):
            _positive(self, name, 600.0)
        _non_negative(self, 'retry_delay_s')
        if not (is_int(self.connect_retries) and 0 <= self.connect_retries <= 10):
            fail(self, 'connect_retries', 'an int in [0, 10]')
        _positive(self, 'rtde_frequency_hz', 500.0)
        if not (is_int(self.ur_cap_port) and 0 < self.ur_cap_port < 65536):
            fail(self, 'ur_cap_port', 'a port number in [1, 65535]')
        top = 7 if self.suction_output == 'standard' else 1
        if not (is_int(self.suction_output_index) and 0 <= self.suction_output_index <= top):
            fail(self, 'suction_output_index', f'an int in [0, {top}] for a '
                 f'{self.suction_output} output')
        if not (is_int(self.blow_off_output_index) and -1 <= self.blow_off_output_index <= top
                and self.blow_off_output_index != self.suction_output_index):
            fail(self, 'blow_off_output_index', f'-1 (none) or an int in [0, {top}] other '
                 'than suction_output_index')
        top = 17 if self.vacuum_input == 'digital' else 1
        if not (is_int(self.vacuum_input_index) and 0 <= self.vacuum_input_index <= top):
            fail(self, 'vacuum_input_index', f'an int in [0, {top}] for a '
                 f'{self.vacuum_input} input')
        if not is_number(self.vacuum_threshold):
            fail(self, 'vacuum_threshold', 'a finite number')
        _positive(self, 'stop_accel_m_s2', 20.0)
        if not (is_number(self.min_speed_scaling) and 0 < self.min_speed_scaling <= 1):
            fail(self, 'min_speed_scaling', 'in (0, 1]')
        _vector_field(self, 'tcp_offset', 6)
        if max(abs(v) for v in self.tcp_offset[:3]) > 0.5:
            fail(self, 'tcp_offset', 'a TCP within 0.5 m of the flange')
        _positive(self, 'tcp_tolerance_m', 0.05)
        if not (is_number(self.payload_kg) and 0 <= self.payload_kg <= 5.0):
            fail(self, 'payload_kg', 'a number in [0, 5] kg (a UR5 carries 5 kg)')
        _vector_field(self, 'payload_cog_m', 3)
        _positive(self, 'payload_tolerance_kg', 5.0)
        if not (is_number(self.object_mass_kg) and 0 <= self.object_mass_kg
                <= UR5_PAYLOAD_KG - self.payload_kg):
            fail(self, 'object_mass_kg', f'a number in [0, {UR5_PAYLOAD_KG:g} - payload_kg] kg '
                 "(a UR5's rated payload: the tool and the object together)")
        if not (is_number(self.watchdog_hz) and 0 <= self.watchdog_hz <= 50):
            fail(self, 'watchdog_hz', 'a number in [0, 50] Hz (0: off)')


def _box_corners(centre: tuple[float, float, float],
                 half: tuple[float, float, float]) -> tuple[float, ...]:
    # Rounded to the 0.1 mm the file writes them with: the shipped YAML equals the default.
    return tuple(round(c + sign * h, 4) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)
                 for c, h, sign in zip(centre, half, (sx, sy, sz), strict=True))


#: The arms :attr:`SafetyConfig.arm` names (their reach is checked), and ``none``.
ARMS = (*DH, 'none')

DEFAULT_TOOL_BODY_POINTS_M = (
    *_box_corners((0.0, -0.075, -0.10), (0.045, 0.0125, 0.0125)),  # a D435 at the camera
    *_box_corners((0.0, 0.0, -0.035), (0.02, 0.02, 0.01)))  # the cup holder
"""The tool body of :class:`SafetyConfig` by default, TCP frame, flattened x, y, z."""


@dataclass(frozen=True)
class SafetyConfig:
    """
    The envelope every commanded tool pose and motion must stay in (base frame).

    The box and the height limit are convex, so a linear move whose two ends pass stays
    inside along its whole path.

    Attributes
    ----------
    workspace_min_m, workspace_max_m : (3,) corners of the box the TCP must stay in.
    table_z_m : height of the table top in the base frame.
    min_height_above_table_m : the TCP stays at least this far above the table top.
    max_speed_m_s : cap on every linear move's tool speed (a UR5 allows 1 m/s at most here).
    max_accel_m_s2 : cap on every linear move's tool acceleration.
    max_tool_tilt_deg : the tool z axis stays within this angle of straight down.
    cup_radius_m : the suction cup's rim, a circle about the TCP in the tool's xy plane: its
        lowest point (lower than the TCP whenever the tool tilts) stays above the floor too.
    tool_body_points_m : points of the tool's body in the TCP frame, x, y, z flattened (a
        multiple of 3 numbers), each kept above the floor. Each group of 8 points in turn
        is one shape (the box they span) of the path check
        (:mod:`~moransac_core.robot.clearance`): by default the eight corners of a D435
        (90 x 25 x 25 mm) at the default hand-eye's camera origin (0, -0.075, -0.10) and the
        eight of a 40 x 40 x 20 mm cup holder 25-45 mm up the tool. Measure your own tool.
    path_clearance_m : no point of the captured cloud may come closer than this to the
        tool's shapes along a pick's moves (the cup, the body shapes), and points less than
        this above the target's surface are the target's own.
    arm : the arm's model (``ur5``, ``ur5e``, ``ur3``, ``ur3e``, ``ur10``, ``ur10e``), whose
        reach every pose is checked against by inverse kinematics with ``robot.tcp_offset``
        (:mod:`~moransac_core.robot.kinematics`): the box's far corners lie beyond a UR5's
        reach. ``none`` skips the check (another arm).

    """

    workspace_min_m: tuple[float, ...] = (0.25, -0.40, 0.0)
    workspace_max_m: tuple[float, ...] = (0.65, 0.40, 0.40)
    table_z_m: float = 0.0
    min_height_above_table_m: float = 0.005
    max_speed_m_s: float = 0.25
    max_accel_m_s2: float = 1.2
    max_tool_tilt_deg: float = 45.0
    cup_radius_m: float = 0.015
    tool_body_points_m: tuple[float, ...] = DEFAULT_TOOL_BODY_POINTS_M
    path_clearance_m: float = 0.01
    arm: str = 'ur5'

    def __post_init__(self) -> None:
        if self.arm not in ARMS:
            fail(self, 'arm', f'one of {", ".join(ARMS)}')
        _vector_field(self, 'workspace_min_m', 3)
        _vector_field(self, 'workspace_max_m', 3)
        if not all(lo < hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m,
                                             strict=True)):
            fail(self, 'workspace_max_m', f'above workspace_min_m {self.workspace_min_m} on '
                 'every axis')
        if not is_number(self.table_z_m):
            fail(self, 'table_z_m', 'a finite number')
        _non_negative(self, 'min_height_above_table_m')
        _positive(self, 'max_speed_m_s', 1.0)
        _positive(self, 'max_accel_m_s2', 5.0)
        if not (is_number(self.max_tool_tilt_deg) and 0 <= self.max_tool_tilt_deg <= 180):
            fail(self, 'max_tool_tilt_deg', 'a number in [0, 180]')
        if not (is_number(self.cup_radius_m) and 0 <= self.cup_radius_m <= 0.2):
            fail(self, 'cup_radius_m', 'a number in [0, 0.2] m')
        points = self.tool_body_points_m
        if not (isinstance(points, (tuple, list)) and len(points) % 3 == 0
                and all(is_number(v) and abs(v) <= 1.0 for v in points)):
            fail(self, 'tool_body_points_m', 'x, y, z triples flattened, each within 1 m')
        object.__setattr__(self, 'tool_body_points_m', tuple(float(v) for v in points))
        if not (is_number(self.path_clearance_m) and 0.001 <= self.path_clearance_m <= 0.1):
            fail(self, 'path_clearance_m', 'a number in [0.001, 0.1] m')


@dataclass(frozen=True)
class PickConfig:
    """
    The poses, distances, speeds and waits of one suction pick.

    Attributes
    ----------
    observe_pose : (6,) UR pose (base frame) where the wrist camera captures the scene.
    place_pose : (6,) UR pose where the object is released.
    pre_grasp_offset_m : the pre-grasp pose lies this far back from the target along the
        approach direction.
    push_depth_m : the approach ends this far past the surface, compressing the cup.
    lift_height_m : after vacuum, the TCP rises this far straight up (base +z).
    move_speed_m_s : speed of the free moves (pre-grasp, place, observe).
    approach_speed_m_s : speed of the approach to contact (and of a retreat from it).
    lift_speed_m_s : speed of the lift with the object held.
    accel_m_s2 : acceleration of every move.
    vacuum_timeout_s : vacuum must be reached this soon after suction on.
    vacuum_poll_s : vacuum sensor polling period.
    release_s : wait after suction off before leaving the place pose.
    release_retries : on an abort after a lost link, reconnects tried to stop the arm (and, with
        no seal, to switch suction off).
    max_capture_drift_m : the TCP may have moved at most this far since the capture.
    retreat_on_vacuum_failure : after a vacuum failure (the arm is healthy) go back out and
        to the observe pose; other failures leave the arm where it stopped.
    contact : how the approach finds the surface: ``'vacuum'`` switches suction on at the
        pre-grasp and stops the approach when the cup seals; ``'force'`` stops it when the
        TCP force changes by ``contact_force_n``; both go at most ``contact_overtravel_m``
        past the estimated surface (less where the floor is nearer). ``'position'`` goes
        ``push_depth_m`` past it and trusts the estimate.
    contact_overtravel_m : how far past the estimated surface a vacuum or force approach may
        go looking for it (the depth's error at the range of the capture, plus the cup's
        compression).
    contact_force_n : the force change that means contact (``'force'``); on a CB3 the TCP
        force is estimated from joint currents, with noise of several newtons.
    blow_off_s : how long the blow-off valve (``robot.blow_off_output_index``) is pulsed
        after suction off, when there is one.
    release_check : after the release (``release_s``), the vacuum sensor must read no seal,
        else the pick fails with ReleaseError (the object still hangs on the cup) and the arm
        stays at the place pose for a person.

    """

    observe_pose: tuple[float, ...] = (0.40, 0.0, 0.35, *_LOOK_DOWN)
    place_pose: tuple[float, ...] = (0.30, -0.32, 0.20, *_LOOK_DOWN)
    pre_grasp_offset_m: float = 0.10
    push_depth_m: float = 0.005
    lift_height_m: float = 0.10
    move_speed_m_s: float = 0.20
    approach_speed_m_s: float = 0.03
    lift_speed_m_s: float = 0.10
    accel_m_s2: float = 0.5
    vacuum_timeout_s: float = 1.5
    vacuum_poll_s: float = 0.02
    release_s: float = 0.3
    release_retries: int = 2
    max_capture_drift_m: float = 0.01
    retreat_on_vacuum_failure: bool = True
    contact: str = limited('vacuum', choices=CONTACT_MODES)
    contact_overtravel_m: float = 0.015
    contact_force_n: float = 15.0
    blow_off_s: float = 0.2
    release_check: bool = True

    def __post_init__(self) -> None:
        check_limits(self)  # the choices
        _vector_field(self, 'observe_pose', 6)
        _vector_field(self, 'place_pose', 6)
        for name in ('pre_grasp_offset_m', 'lift_height_m'):
            _positive(self, name, 0.5)
        if not (is_number(self.push_depth_m) and 0 <= self.push_depth_m <= 0.05):
            fail(self, 'push_depth_m', 'a number in [0, 0.05]')
        for name in ('move_speed_m_s', 'approach_speed_m_s', 'lift_speed_m_s'):
            _positive(self, name, 1.0)
        _positive(self, 'accel_m_s2', 5.0)
        _positive(self, 'vacuum_timeout_s', 30.0)
        _positive(self, 'vacuum_poll_s', 1.0)
        _non_negative(self, 'release_s')
        if not (is_int(self.release_retries) and 0 <= self.release_retries <= 10):
            fail(self, 'release_retries', 'an int in [0, 10]')
        _positive(self, 'max_capture_drift_m')
        _flag(self, 'retreat_on_vacuum_failure')
        if not (is_number(self.contact_overtravel_m) and self.push_depth_m
                <= self.contact_overtravel_m <= 0.1):
            fail(self, 'contact_overtravel_m', f'a number in [push_depth_m '
                 f'({self.push_depth_m}), 0.1] m')
        _positive(self, 'contact_force_n', 500.0)
        if not (is_number(self.blow_off_s) and 0 <= self.blow_off_s <= 5.0):
            fail(self, 'blow_off_s', 'a number in [0, 5] s')
        _flag(self, 'release_check')


@dataclass(frozen=True)
class HandEye:
    """
    The hand-eye calibration of the wrist camera: ``T_tcp_cam``.

    ``T_tcp_cam`` maps points in the camera's optical frame (x right, y down, z forward, as
    the depth image is back-projected) into the TCP frame; the camera's pose in the base
    frame at a capture is ``T_base_cam = T_base_tcp @ T_tcp_cam``.

    Attributes
    ----------
    translation_m : (3,) the optical frame's origin in the TCP frame.
    quaternion_xyzw : (4,) the optical frame's orientation in the TCP frame, unit norm.
    calibrated : false for the shipped placeholder; a live robot (dry_run off) refuses to
        pick until a measured calibration sets it true.

    """

    translation_m: tuple[float, ...] = (0.0, -0.075, -0.10)
    quaternion_xyzw: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    calibrated: bool = False

    def __post_init__(self) -> None:
        _vector_field(self, 'translation_m', 3)
        _vector_field(self, 'quaternion_xyzw', 4)
        if abs(float(np.linalg.norm(self.quaternion_xyzw)) - 1.0) > 1e-3:
            fail(self, 'quaternion_xyzw', 'a unit quaternion (norm within 1e-3 of 1)')
        if max(abs(v) for v in self.translation_m) > 0.5:
            fail(self, 'translation_m', 'within 0.5 m of the TCP on every axis')
        _flag(self, 'calibrated')

    @property
    def T_tcp_cam(self) -> np.ndarray:  # noqa: N802 (the transform naming of STYLE.md)
        """(4, 4) transform mapping camera optical-frame points into the TCP frame."""
        return translation_quaternion_to_matrix(self.translation_m, self.quaternion_xyzw)


# Section names as the grasp_planner node's parameters spell them (``robot.backend``, ...),
# and the RobotSetup attribute each fills; ``dry_run`` stands alone at the top.
_SECTIONS = {'robot': ('driver', RobotConfig), 'safety': ('safety', SafetyConfig),
             'pick': ('pick', PickConfig), 'hand_eye': ('hand_eye', HandEye)}
_TOP_KEYS = ('dry_run', *_SECTIONS)


@dataclass(frozen=True)
class RobotSetup:
    """
    Everything the robot layer needs, checked as a whole.

    Attributes
    ----------
    driver : the backend and its wiring.
    safety : the envelope.
    pick : the pick's poses and speeds; the observe and place poses must pass ``safety``
        and its speeds and acceleration must be under the caps.
    hand_eye : the wrist camera's calibration.

    """

    driver: RobotConfig = field(default_factory=RobotConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    pick: PickConfig = field(default_factory=PickConfig)
    hand_eye: HandEye = field(default_factory=HandEye)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.values():
            if not isinstance(getattr(self, name), cls):
                fail(self, name, f'a {cls.__name__}')
        pick = self.pick
        try:
            tcp = self.driver.tcp_offset
            check_pose(pick.observe_pose, self.safety, 'pick.observe_pose', tcp)
            check_pose(pick.place_pose, self.safety, 'pick.place_pose', tcp)
            for name in ('move_speed_m_s', 'approach_speed_m_s', 'lift_speed_m_s'):
                check_motion(getattr(pick, name), pick.accel_m_s2, self.safety, f'pick.{name}')
        except SafetyError as error:
            raise ConfigError(f'RobotSetup: {error}') from error

    def to_dict(self) -> dict[str, Any]:
        """
        Return the setup as the grasp_planner node's parameter tree (tuples become lists).

        The tree holds ``dry_run``, then the sections ``robot`` (without dry_run), ``safety``,
        ``pick``, ``hand_eye``.
        """
        tree: dict[str, Any] = {'dry_run': self.driver.dry_run}
        for key, (name, _) in _SECTIONS.items():
            tree[key] = {field: list(value) if isinstance(value, tuple) else value
                         for field, value in asdict(getattr(self, name)).items()
                         if (key, field) != ('robot', 'dry_run')}
        return tree

    @classmethod
    def from_dict(cls, values: object) -> RobotSetup:
        """Build a setup from :meth:`to_dict` output or YAML; missing keys take defaults."""
        if not isinstance(values, dict):
            raise ConfigError(f'ros__parameters must be a mapping of {", ".join(_TOP_KEYS)}, '
                              f'got {type(values).__name__}')
        unknown = sorted(str(key) for key in set(values) - set(_TOP_KEYS))
        if unknown:
            raise ConfigError(f'unknown key(s) {", ".join(unknown)}; a robot config takes '
                              f'{", ".join(_TOP_KEYS)}')
        sections = {}
        for key, (name, section) in _SECTIONS.items():
            given = values.get(key) or {}
            if key == 'robot' and isinstance(given, dict):
                if 'dry_run' in given:
                    raise ConfigError('robot.dry_run is spelled dry_run, at the top level')
                given = {**given, **({'dry_run': values['dry_run']} if 'dry_run' in values
                                     else {})}
            sections[name] = build_dataclass(section, given, key, prefix_config_errors=True)
        return cls(**sections)


def _nest(tree: object) -> object:
    """Dotted keys (``robot.ip: x``, which ROS parameter files allow) as nested mappings."""
    if not isinstance(tree, dict):
        return tree
    out: dict[str, Any] = {}
    for key, value in tree.items():
        head, _, rest = str(key).partition('.')
        value = _nest({rest: value}) if rest else _nest(value)
        if isinstance(out.get(head), dict) and isinstance(value, dict):
            out[head] = {**out[head], **value}
        else:
            out[head] = value
    return out


def load_robot_config(path: str | Path) -> RobotSetup:
    """
    Read a :class:`RobotSetup` from a ROS 2 parameter file of the grasp_planner node.

    The layout is ``/**: {ros__parameters: {dry_run, robot, safety, pick, hand_eye}}``, as
    ``config/robot.yaml`` ships it (``/**`` matches every node, so a namespaced or renamed
    grasp planner and ``calibrate_capture`` read the same file with ``--params-file``); the
    older key ``grasp_planner:`` in place of ``/**:`` is still read. Missing keys take their
    defaults; an unreadable file, invalid YAML, another layout, an unknown key or a bad value
    raises :class:`~moransac_core.errors.ConfigError` with one line naming the file and the
    dotted key.
    """
    from moransac_core.io.yaml_files import read_yaml

    values = read_yaml(path, 'the robot config')
    keys = list(values) if isinstance(values, dict) else []
    node = cast(dict[Any, Any], values)[keys[0]] \
        if len(keys) == 1 and keys[0] in ('/**', 'grasp_planner') \
        else None
    if not (isinstance(node, dict) and list(node) == ['ros__parameters']):
        got = keys if isinstance(values, dict) else type(values).__name__
        raise ConfigError(f'{path}: expected grasp_planner: or /**: {{ros__parameters: ...}}, '
                          f'got {got}')
    try:
        return RobotSetup.from_dict(_nest(node['ros__parameters'] or {}))
    except ConfigError as error:
        raise ConfigError(f'{path}: {error}') from error
