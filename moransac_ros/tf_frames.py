"""
TF messages of the cell's frames (:mod:`moransac_core.robot.frames`), and their QoS.

:func:`transform_msg` turns a :class:`~moransac_core.robot.frames.FrameTransform` into a
``geometry_msgs/TransformStamped`` (quaternion ``x, y, z, w``); :func:`transform_from_msg` is
its inverse. ``tf2_msgs/TFMessage``, the type of ``/tf`` and ``/tf_static``, comes from a
package that may be missing (it has no PyPI wheel): :func:`tf_message_type` gives it, or None
with the reason.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Quaternion, Transform, TransformStamped, Vector3
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from moransac_core.geometry.transforms import (
    rotation_to_quaternion,
    translation_quaternion_to_matrix,
)
from moransac_core.robot.frames import FrameTransform

__all__ = [
    'STATIC_TF_TOPIC',
    'TF_TOPIC',
    'pose_from_matrix',
    'static_tf_qos',
    'tf_message_type',
    'tf_qos',
    'transform_from_msg',
    'transform_msg',
]

TF_TOPIC = '/tf'
STATIC_TF_TOPIC = '/tf_static'


def tf_qos() -> QoSProfile:
    """``/tf``, as tf2_ros's TransformBroadcaster offers it: reliable, volatile, depth 100."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def static_tf_qos() -> QoSProfile:
    """
    Return the QoS of ``/tf_static``, as tf2_ros's StaticTransformBroadcaster offers it.

    ``/tf_static``, as tf2_ros's StaticTransformBroadcaster offers it: reliable,
    transient-local, depth 1 (a late listener still gets the last message).
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def tf_message_type() -> tuple[type | None, str]:
    """``(TFMessage, '')`` when tf2_msgs imports, else ``(None, why)``."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError as error:
        return None, f'tf2_msgs cannot be imported ({error}); install ros-jazzy-tf2-msgs'
    return TFMessage, ''


def _rigid(T: object) -> np.ndarray:
    M = np.asarray(T, dtype=float)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ValueError(f'transform must be a finite (4, 4) matrix, got shape {M.shape}')
    R = M[:3, :3]
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        raise ValueError('transform: the rotation part is not a rotation')
    return M


def _quaternion(R: np.ndarray) -> Quaternion:
    x, y, z, w = rotation_to_quaternion(R).tolist()
    return Quaternion(x=x, y=y, z=z, w=w)


def transform_msg(transform: FrameTransform, stamp: Time) -> TransformStamped:
    """
    Build the TransformStamped of ``transform`` at ``stamp``.

    The TransformStamped of ``transform`` at ``stamp``: ``header.frame_id`` its parent,
    ``child_frame_id`` its child (ValueError when ``T`` is not a finite rigid transform).
    """
    M = _rigid(transform.T)
    x, y, z = M[:3, 3].tolist()
    return TransformStamped(
        header=Header(stamp=stamp, frame_id=transform.parent),
        child_frame_id=transform.child,
        transform=Transform(translation=Vector3(x=x, y=y, z=z), rotation=_quaternion(M[:3, :3])))


def transform_from_msg(msg: TransformStamped) -> FrameTransform:
    """Return the :class:`FrameTransform` of a TransformStamped (its quaternion normalised)."""
    t, q = msg.transform.translation, msg.transform.rotation
    T = translation_quaternion_to_matrix((t.x, t.y, t.z), (q.x, q.y, q.z, q.w))
    return FrameTransform(msg.header.frame_id, msg.child_frame_id, T)


def pose_from_matrix(T: object) -> Pose:
    """Return the Pose of a (4, 4) rigid transform (position and ``x, y, z, w`` orientation)."""
    M = _rigid(T)
    x, y, z = M[:3, 3].tolist()
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    pose.orientation = _quaternion(M[:3, :3])
    return pose
