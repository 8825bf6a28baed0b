"""
The safety envelope: every commanded pose and motion is checked here before it is sent.

:func:`check_pose` refuses a TCP pose outside the workspace box, too close to the table or
tilted too far from straight down, and one whose cup rim or tool body (camera, cup holder:
``SafetyConfig.cup_radius_m``, ``tool_body_points_m``) reaches below the floor;
:func:`check_motion` refuses a speed or acceleration above the caps. Both raise
:class:`~moransac_core.robot.errors.SafetyError` saying what, where and by how much. The box
and the floor are convex for the TCP, but tilt and the tool's body are not: :func:`check_path`
checks poses along each linear move too, and :func:`check_waypoints` a whole plan before its
first command.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from moransac_core.geometry.transforms import matrix_to_rotvec, rotvec_to_matrix
from moransac_core.robot.errors import SafetyError
from moransac_core.robot.kinematics import DH, flange_pose, reachable

if TYPE_CHECKING:
    from moransac_core.robot.config import RobotConfig, SafetyConfig

__all__ = ['PATH_SAMPLES', 'CommandGate', 'check_motion', 'check_path', 'check_pose',
           'check_waypoints', 'interpolate_pose', 'tool_tilt_deg']

_AXES = 'xyz'
_TOLERANCE_M = 1e-9  # rounding of the rotation: a tool straight down at the floor passes


def tool_tilt_deg(pose: object) -> float:
    """Angle between the tool z axis of a (6,) UR pose and straight down (base -z), degrees."""
    z_axis = rotvec_to_matrix(np.asarray(pose, dtype=float)[3:6])[:, 2]
    return math.degrees(math.acos(max(-1.0, min(1.0, -float(z_axis[2])))))


def check_pose(pose: object, safety: SafetyConfig, what: str = 'target',
               tcp_offset: Sequence[float] | None = None) -> np.ndarray:
    """
    Return ``pose`` as a (6,) array, or raise SafetyError if the envelope refuses it.

    Parameters
    ----------
    pose : (6,) UR pose ``[x, y, z, rx, ry, rz]`` of the TCP in the base frame.
    safety : the envelope.
    what : the pose's name in the message (``'pre_grasp'``, ``'pick.place_pose'``, ...).
    tcp_offset : (6,) flange to TCP (``robot.tcp_offset``): with it, the pose must also be in
        the reach of ``safety.arm`` (an inverse kinematics solution); None skips that.

    """
    p = np.asarray(pose, dtype=float)
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise SafetyError(f'{what}: a pose must be 6 finite numbers, got {pose!r}')
    for axis, (value, lo, hi) in enumerate(zip(p[:3], safety.workspace_min_m,
                                               safety.workspace_max_m, strict=True)):
        if value < lo:
            raise SafetyError(f'{what}: {_AXES[axis]} = {value:.4f} m is {lo - value:.4f} m '
                              f'below the workspace minimum {lo:.4f} m')
        if value > hi:
            raise SafetyError(f'{what}: {_AXES[axis]} = {value:.4f} m is {value - hi:.4f} m '
                              f'above the workspace maximum {hi:.4f} m')
    floor = safety.table_z_m + safety.min_height_above_table_m
    if p[2] < floor:
        raise SafetyError(f'{what}: z = {p[2]:.4f} m is {floor - p[2]:.4f} m below the lowest '
                          f'allowed height {floor:.4f} m ({safety.min_height_above_table_m} m '
                          f'above the table at {safety.table_z_m} m)')
    tilt = tool_tilt_deg(p)
    if tilt > safety.max_tool_tilt_deg:
        raise SafetyError(f'{what}: tool tilted {tilt:.1f} deg from straight down, '
                          f'{tilt - safety.max_tool_tilt_deg:.1f} deg over the '
                          f'{safety.max_tool_tilt_deg} deg limit')
    # The tool is a body, not a point: the cup's rim and the tool's body points too.
    rotation = rotvec_to_matrix(p[3:6])
    rim_z = p[2] - safety.cup_radius_m * math.hypot(rotation[2, 0], rotation[2, 1])
    if rim_z < floor - _TOLERANCE_M:
        raise SafetyError(f'{what}: the cup rim reaches z = {rim_z:.4f} m, {floor - rim_z:.4f} '
                          f'm below the lowest allowed height {floor:.4f} m (tool tilted '
                          f'{tilt:.1f} deg, rim radius {safety.cup_radius_m} m)')
    body = np.asarray(safety.tool_body_points_m, dtype=float).reshape(-1, 3)
    if len(body):
        heights = p[2] + body @ rotation[2]
        lowest = int(np.argmin(heights))
        if heights[lowest] < floor - _TOLERANCE_M:
            point = np.round(body[lowest], 4).tolist()
            raise SafetyError(f'{what}: the tool body (point {point} m of the TCP frame: '
                              f'camera, cup holder) reaches z = {heights[lowest]:.4f} m, '
                              f'{floor - heights[lowest]:.4f} m below the lowest allowed '
                              f'height {floor:.4f} m')
    if tcp_offset is not None and safety.arm != 'none':
        _check_reach(p, safety.arm, tcp_offset, what)
    return p


PATH_SAMPLES = 24
"""Poses checked along each linear move, besides its ends (:func:`check_path`)."""


def interpolate_pose(start: np.ndarray, end: np.ndarray, t: float) -> np.ndarray:
    """
    Return the TCP pose a fraction ``t`` along a linear move from ``start`` to ``end`` (6,).

    The position is on the segment, the orientation on the shortest rotation between the two
    (spherical interpolation, as the controller's ``moveL`` turns the tool).
    """
    r0, r1 = rotvec_to_matrix(start[3:6]), rotvec_to_matrix(end[3:6])
    step = matrix_to_rotvec(r0.T @ r1)
    rotation = r0 @ rotvec_to_matrix(t * step)
    return np.concatenate([start[:3] + t * (end[:3] - start[:3]), matrix_to_rotvec(rotation)])


def _check_reach(pose: np.ndarray, arm: str, tcp_offset: Sequence[float], what: str) -> None:
    """Raise SafetyError when no joint solution of ``arm`` puts the TCP at ``pose``."""
    if not reachable(pose, tcp_offset, DH[arm]):
        flange = flange_pose(pose, tcp_offset)
        shoulder = np.array([0.0, 0.0, DH[arm].d1])
        distance = float(np.linalg.norm(flange[:3, 3] - shoulder))
        raise SafetyError(f"{what}: out of the {arm.upper()}'s reach (no joint solution for "
                          f'the TCP at {np.round(pose[:3], 4).tolist()} m, the flange '
                          f'{distance:.3f} m from the shoulder)')


def check_path(start: object, end: object, safety: SafetyConfig, what: str = 'move',
               tcp_offset: Sequence[float] | None = None) -> None:
    """
    Raise SafetyError if a pose along the linear move from ``start`` to ``end`` is refused.

    The box and the height floor are convex for the TCP, but the tilt, the cup's rim, the
    tool's body and the arm's reach are not: a tool that turns while it moves can tilt further
    mid-way than at either end. So :data:`PATH_SAMPLES` poses along the path are checked as
    well (the reach too, with ``tcp_offset``).
    """
    a = check_pose(start, safety, f'{what} (start)', tcp_offset)
    b = check_pose(end, safety, what, tcp_offset)
    for t in np.arange(1, PATH_SAMPLES + 1) / (PATH_SAMPLES + 1):
        check_pose(interpolate_pose(a, b, float(t)), safety,
                   f'{what} ({t:.0%} of the way from the previous pose)', tcp_offset)


def check_motion(speed_m_s: float, accel_m_s2: float, safety: SafetyConfig,
                 what: str = 'move') -> None:
    """Raise SafetyError unless ``0 < speed <= max_speed`` and ``0 < accel <= max_accel``."""
    for name, value, cap in (('speed', speed_m_s, safety.max_speed_m_s),
                             ('acceleration', accel_m_s2, safety.max_accel_m_s2)):
        unit = 'm/s' if name == 'speed' else 'm/s^2'
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise SafetyError(f'{what}: {name} must be a finite number > 0, got {value!r}')
        if value > cap:
            raise SafetyError(f'{what}: {name} {value} {unit} is {value - cap:.4g} {unit} over '
                              f'the cap {cap} {unit}')


def check_waypoints(waypoints: Iterable[tuple[str, object, float, float]],
                    safety: SafetyConfig) -> None:
    """Check every ``(name, pose, speed_m_s, accel_m_s2)``; raise on the first refused."""
    for name, pose, speed, accel in waypoints:
        check_pose(pose, safety, name)
        check_motion(speed, accel, safety, name)


class CommandGate:
    """
    What stands between a real arm's backend and its driver.

    Every move is checked against ``safety`` first, and in ``dry_run`` every command that
    moves or switches is recorded in ``dry_run_log`` and logged, never sent. A mixin of
    :class:`~moransac_core.robot.ur_rtde_robot.UrRtdeRobot` and
    :class:`~moransac_core.robot.process_robot.ProcessRobot`, which set the four attributes.
    """

    config: RobotConfig
    safety: SafetyConfig
    dry_run_log: list[tuple[str, tuple[Any, ...]]]

    if TYPE_CHECKING:
        @property
        def dry_run(self) -> bool:
            """Whether commands are recorded instead of sent (a property of the subclasses)."""

    def _withheld(self, name: str, *args: object) -> None:
        self.dry_run_log.append((name, args))
        logging.getLogger(type(self).__module__).info('dry run: %s%s not sent', name, args)

    def _gated_move(self, pose: object, speed_m_s: float, accel_m_s2: float,
                    ) -> np.ndarray | None:
        """Return the checked (6,) target (SafetyError when refused), or None in dry run."""
        target = check_pose(pose, self.safety, 'move_linear', self.config.tcp_offset)
        check_motion(speed_m_s, accel_m_s2, self.safety, 'move_linear')
        if self.dry_run:
            self._withheld('move_linear', tuple(float(v) for v in target), float(speed_m_s),
                           float(accel_m_s2))
            return None
        return target
