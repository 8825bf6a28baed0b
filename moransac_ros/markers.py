"""RViz markers of plane clusters, grasp poses and planned picks (visualization_msgs)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from moransac_core.geometry.clusters import ClusterSet
from moransac_core.geometry.transforms import rotation_to_quaternion
from moransac_core.visualize import label_colors

if TYPE_CHECKING:  # the segmenter draws planes without importing grasping
    from moransac_core.grasp import GraspChoice

__all__ = ['NORMAL_LENGTH_M', 'WAYPOINT_LIFETIME_S', 'grasp_marker', 'plane_markers', 'pose_msg',
           'waypoint_markers']

NORMAL_LENGTH_M = 0.05
PLANE_THICKNESS_M = 0.002
WAYPOINT_LIFETIME_S = 60.0
"""How long a pick's waypoint markers stay in RViz (the next pick replaces them sooner)."""
WAYPOINT_SPHERE_M = 0.015


def _point(xyz: np.ndarray) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def pose_msg(position: np.ndarray, rotation: np.ndarray) -> Pose:
    """Build a Pose at ``position`` (3,) with orientation ``rotation`` (3, 3)."""
    x, y, z, w = rotation_to_quaternion(rotation)
    return Pose(position=_point(position),
                orientation=Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)))


def _colour(rgb: np.ndarray, alpha: float) -> ColorRGBA:
    r, g, b = (np.asarray(rgb, np.float64) / 255.0).tolist()
    return ColorRGBA(r=r, g=g, b=b, a=alpha)


def plane_markers(clusters: ClusterSet, header: Header) -> MarkerArray:
    """
    DELETEALL, then per cluster a plane patch, its normal arrow and its id as text.

    Namespaces ``plane``, ``normal`` and ``id``, marker id = cluster label; colours are
    those of :func:`moransac_core.visualize.label_colors`, as in the overlays.
    """
    table = label_colors(int(clusters.labels.max(initial=0)))
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    for i, label in enumerate(clusters.labels.tolist()):
        centre, normal = clusters.centroids[i], clusters.normals[i]
        colour = table[label]
        length, width = np.maximum(clusters.extents[i], 1e-3)
        markers.append(Marker(
            header=header, ns='plane', id=label, type=Marker.CUBE, action=Marker.ADD,
            pose=pose_msg(centre, clusters.rotations[i]),
            scale=Vector3(x=float(length), y=float(width), z=PLANE_THICKNESS_M),
            color=_colour(colour, 0.6)))
        markers.append(Marker(
            header=header, ns='normal', id=label, type=Marker.ARROW, action=Marker.ADD,
            points=[_point(centre), _point(centre + NORMAL_LENGTH_M * normal)],
            scale=Vector3(x=0.004, y=0.008, z=0.01), color=_colour(colour, 1.0)))
        markers.append(Marker(
            header=header, ns='id', id=label, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD,
            pose=pose_msg(centre + 1.2 * NORMAL_LENGTH_M * normal, np.eye(3)),
            scale=Vector3(z=0.03), color=_colour(colour, 1.0), text=str(label)))
    return MarkerArray(markers=markers)


def grasp_marker(target: GraspChoice, header: Header, length_m: float = 0.1) -> Marker:
    """Build an arrow along the approach direction, ending at the suction point."""
    tip = target.point
    return Marker(header=header, ns='grasp', id=0, type=Marker.ARROW, action=Marker.ADD,
                  points=[_point(tip - length_m * target.approach), _point(tip)],
                  scale=Vector3(x=0.01, y=0.02, z=0.02),
                  color=ColorRGBA(r=1.0, g=0.1, b=0.6, a=1.0))


def waypoint_markers(waypoints: Sequence[tuple[str, np.ndarray]], header: Header, ok: bool = True,
                     lifetime_s: float = WAYPOINT_LIFETIME_S) -> MarkerArray:
    """
    Build the markers of a planned pick's waypoints, after a DELETEALL.

    DELETEALL, then the waypoints of a planned pick: a sphere and a text label (the name)
    per waypoint and a line strip through them in order, all in ``header``'s frame (the base).

    ``waypoints`` holds ``(name, T_base_tcp (4, 4))`` pairs
    (:func:`moransac_core.robot.frames.waypoint_transforms`); namespaces ``waypoint``,
    ``waypoint_label`` (marker id = the waypoint's index) and ``waypoint_path`` (id 0).
    Green for a pick planned (or done), red for one that failed after planning; every marker
    expires after ``lifetime_s``. No waypoints: the DELETEALL alone (clears the last plan).
    """
    colour = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0) if ok else ColorRGBA(r=0.9, g=0.15, b=0.1,
                                                                         a=1.0)
    lifetime_ns = round(max(0.0, float(lifetime_s)) * 1e9)
    lifetime = Duration(sec=lifetime_ns // 10**9, nanosec=lifetime_ns % 10**9)
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    points = [_point(np.asarray(T, np.float64)[:3, 3]) for _, T in waypoints]
    for index, ((name, _), point) in enumerate(zip(waypoints, points, strict=True)):
        at = pose_msg(np.array([point.x, point.y, point.z]), np.eye(3))
        markers.append(Marker(
            header=header, ns='waypoint', id=index, type=Marker.SPHERE, action=Marker.ADD,
            pose=at, scale=Vector3(x=WAYPOINT_SPHERE_M, y=WAYPOINT_SPHERE_M,
                                   z=WAYPOINT_SPHERE_M),
            color=colour, lifetime=lifetime))
        label = pose_msg(np.array([point.x, point.y, point.z + 2 * WAYPOINT_SPHERE_M]),
                         np.eye(3))
        markers.append(Marker(
            header=header, ns='waypoint_label', id=index, type=Marker.TEXT_VIEW_FACING,
            action=Marker.ADD, pose=label, scale=Vector3(z=0.025),
            color=ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0), text=name, lifetime=lifetime))
    if len(points) >= 2:
        markers.append(Marker(
            header=header, ns='waypoint_path', id=0, type=Marker.LINE_STRIP, action=Marker.ADD,
            pose=pose_msg(np.zeros(3), np.eye(3)), points=points, scale=Vector3(x=0.004),
            color=ColorRGBA(r=colour.r, g=colour.g, b=colour.b, a=0.7), lifetime=lifetime))
    return MarkerArray(markers=markers)
