"""
The coordinate frames of the cell, by name, and the transforms between them.

Three frames matter to a pick (``T_a_b`` maps points in ``b`` into ``a``, as in
:mod:`~moransac_core.geometry.transforms`):

``base``                         the controller's base frame: the one ``getActualTCPPose``
                                 reports in and ``moveL`` takes (the pendant's *Base*
                                 feature). The UR ROS driver names it ``base`` too (its
                                 ``base_link`` is turned 180 degrees about z).
``moransac_tcp``                 the TCP set on the pendant, the suction cup's tip. Not the
                                 driver's ``tool0`` (the flange), so that both can live in one
                                 TF tree: ``base -> moransac_tcp`` comes from the TCP pose.
``camera_color_optical_frame``   the RealSense colour optical frame (x right, y down,
                                 z forward), the frame the clusters arrive in;
                                 ``moransac_tcp -> camera`` is the hand-eye ``T_tcp_cam``.

A camera-frame grasp (a point and a tool rotation) lies in the base frame at
``T_base_tcp @ T_tcp_cam @ T_cam_grasp``, with ``T_base_tcp`` the TCP pose when the cloud was
captured. Everything here is pure (NumPy): the ROS node turns these into messages.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np

from moransac_core.config_checks import check_limits, fail, limited
from moransac_core.geometry.transforms import as_transform, pose_to_matrix
from moransac_core.robot.config import HandEye
from moransac_core.robot.pick import PickPlan

__all__ = [
    'FrameTransform',
    'FramesConfig',
    'camera_transform',
    'grasp_in_base',
    'planned_grasp_in_base',
    'tcp_transform',
    'waypoint_transforms',
]

_FRAME_ID = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_./-]*')


@dataclass(frozen=True)
class FramesConfig:
    """
    The frame ids the grasp planner publishes in, and whether it broadcasts TF.

    Attributes
    ----------
    base_frame : the robot base, the frame of TCP poses and waypoints (the UR driver's
        ``base``, not its ``base_link``).
    tcp_frame : the TCP (the cup tip set on the pendant); a frame of its own, not the
        driver's flange ``tool0``.
    camera_frame : the camera's colour optical frame, which the hand-eye maps into the TCP
        frame and the clusters arrive in (realsense2_camera's ``camera_color_optical_frame``).
    publish_tf : broadcast base to TCP on /tf and TCP to camera on /tf_static (when tf2_msgs
        is installed).
    tf_publish_hz : rate of the base to TCP transform, from the TCP pose read while the arm
        is idle.

    """

    base_frame: str = 'base'
    tcp_frame: str = 'moransac_tcp'
    camera_frame: str = 'camera_color_optical_frame'
    publish_tf: bool = True
    tf_publish_hz: float = limited(10.0, low=0.1, high=100.0)

    def __post_init__(self) -> None:
        names = ('base_frame', 'tcp_frame', 'camera_frame')
        for name in names:
            value = getattr(self, name)
            if not (isinstance(value, str) and _FRAME_ID.fullmatch(value)):
                fail(self, name, 'a non-empty frame id of letters, digits, _ . / - without a '
                     'leading /')
        seen: dict[str, str] = {}
        for name in names:
            other = seen.setdefault(getattr(self, name), name)
            if other != name:
                fail(self, name, f'distinct from {other}')
        if not isinstance(self.publish_tf, bool):
            fail(self, 'publish_tf', 'true or false')
        check_limits(self)

    @property
    def tf_period_s(self) -> float:
        """Seconds between two base to TCP transforms."""
        return 1.0 / float(self.tf_publish_hz)


class FrameTransform(NamedTuple):
    """One transform to publish: ``T`` (4, 4) maps points in ``child`` into ``parent``."""

    parent: str
    child: str
    T: np.ndarray


def tcp_transform(config: FramesConfig, tcp_pose: object) -> FrameTransform:
    """
    Return base to TCP from the (6,) UR TCP pose (or a (4, 4) ``T_base_tcp``).

    ValueError if bad.
    """
    return FrameTransform(config.base_frame, config.tcp_frame, as_transform(tcp_pose))


def camera_transform(config: FramesConfig, hand_eye: HandEye) -> FrameTransform:
    """TCP to camera optical frame: the hand-eye ``T_tcp_cam`` (static)."""
    return FrameTransform(config.tcp_frame, config.camera_frame, hand_eye.T_tcp_cam)


def grasp_in_base(T_base_tcp: object, T_tcp_cam: object, point_cam: object,
                  rotation_cam: object) -> np.ndarray:
    """
    Return the (4, 4) pose in the base frame of a grasp given in the camera frame.

    Parameters
    ----------
    T_base_tcp : the TCP pose at the capture, a (6,) UR pose or (4, 4).
    T_tcp_cam : (4, 4) the hand-eye.
    point_cam : (3,) the grasp point, camera optical frame.
    rotation_cam : (3, 3) the grasp's tool rotation in that frame (z = approach).

    """
    point = np.asarray(point_cam, dtype=float)
    rotation = np.asarray(rotation_cam, dtype=float)
    if point.shape != (3,) or rotation.shape != (3, 3) or not (
            np.all(np.isfinite(point)) and np.all(np.isfinite(rotation))):
        raise ValueError('grasp: a finite (3,) point and (3, 3) rotation are needed')
    T_cam_grasp = np.eye(4)
    T_cam_grasp[:3, :3], T_cam_grasp[:3, 3] = rotation, point
    return cast(np.ndarray,
                as_transform(T_base_tcp) @ np.asarray(T_tcp_cam, dtype=float) @ T_cam_grasp)


def waypoint_transforms(plan: PickPlan) -> tuple[tuple[str, np.ndarray], ...]:
    """Each waypoint of ``plan`` as ``(name, T_base_tcp (4, 4))``, in the order they run."""
    return tuple((w.name, pose_to_matrix(w.pose)) for w in plan.waypoints)


def planned_grasp_in_base(plan: PickPlan) -> np.ndarray:
    """
    Return the (4, 4) base-frame pose of a planned pick's target.

    The pose is at ``plan.target_base``, with the tool's rotation at contact (z = the
    approach, x kept from the capture pose).
    """
    T = pose_to_matrix(plan.waypoint('contact').pose)
    T[:3, 3] = plan.target_base
    return T

