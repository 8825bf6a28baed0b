"""
The tool's swept volume against the captured cloud: no neighbour may lie in a move's path.

:func:`check_pose` keeps the tool's body above the table, but the table is not the only thing
below it: the diagonal descent from the observe pose to the pre-grasp passes over the
neighbours, and a camera 7.5 cm beside the cup reaches a taller neighbour the cup itself
misses. Here the tool is a few boxes in the TCP frame (:func:`tool_boxes`): the cup, a
square prism of the cup's radius from the tip back to the nearest body shape, and one box per
shape of ``SafetyConfig.tool_body_points_m`` (each group of 8 points, a box's corners). Each
box is grown by ``SafetyConfig.path_clearance_m`` and swept along a linear move in steps no
longer than that clearance, so consecutive grown boxes overlap and a point the unenlarged
tool would touch anywhere along the path is inside one of them.

Only points higher than the target's surface (along the approach, by more than the
clearance) are obstacles: the tool never goes below that surface but at the contact, where
the cup sits on the target (whose own points, ``target_label``, are never obstacles), so the
table, the target's sides and lower neighbours cannot be hit and are left out. What is not
modelled: the carried object below the cup during the transfer (the lift raises it
``pick.lift_height_m`` above its own top first), and anything the camera did not see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np

from moransac_core.geometry.transforms import rotvec_to_matrix, transform_points
from moransac_core.robot.errors import SafetyError
from moransac_core.robot.safety import interpolate_pose

if TYPE_CHECKING:
    from moransac_core.robot.config import SafetyConfig

__all__ = ['BODY_SHAPE_POINTS', 'MIN_OBSTACLE_POINTS', 'SceneCloud', 'check_clearance',
           'obstacles_above_target', 'tool_boxes']

BODY_SHAPE_POINTS = 8
"""Points of ``tool_body_points_m`` that make one shape of the path check (a box's corners)."""

MIN_OBSTACLE_POINTS = 5
"""A grown tool box must hold this many scene points at once to be blocked: a surface in the
way shows as many, while a few flying pixels at depth edges do not stop a pick."""


@dataclass(frozen=True)
class SceneCloud:
    """
    The cloud a pick was planned on, for the path check.

    Attributes
    ----------
    points_cam : (N, 3) points in the camera's optical frame at the capture, metres; rows
        with a non-finite coordinate are ignored.
    labels : (N,) the cluster label of each point (0 unassigned).
    target_label : the label of the cluster picked: its points are the target, never an
        obstacle. None when unknown.

    """

    points_cam: np.ndarray
    labels: np.ndarray
    target_label: int | None = None

    def __post_init__(self) -> None:
        points = np.asarray(self.points_cam, dtype=float)
        labels = np.asarray(self.labels)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f'scene points must have shape (N, 3), got {points.shape}')
        if labels.shape != (len(points),):
            raise ValueError(f'scene labels must have shape ({len(points)},), got '
                             f'{labels.shape}')
        object.__setattr__(self, 'points_cam', points)
        object.__setattr__(self, 'labels', labels.astype(np.int64, copy=False))


def tool_boxes(safety: SafetyConfig) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """
    Return the tool as ``(name, lo (3,), hi (3,))`` boxes in the TCP frame.

    In that frame z is along the approach and the body at negative z; the boxes are not yet
    grown by the clearance.

    The body shapes are the bounding boxes of consecutive groups of :data:`BODY_SHAPE_POINTS`
    points of ``tool_body_points_m`` (a shorter last group makes one too); the cup runs from
    the tip (z = 0) back to the body shape nearest the tip, or one cup radius without a body.
    """
    body = np.asarray(safety.tool_body_points_m, dtype=float).reshape(-1, 3)
    boxes = []
    for start in range(0, len(body), BODY_SHAPE_POINTS):
        group = body[start:start + BODY_SHAPE_POINTS]
        boxes.append((f'tool body shape {start // BODY_SHAPE_POINTS + 1}', group.min(axis=0),
                      group.max(axis=0)))
    r = safety.cup_radius_m
    behind = [lo_hi[2][2] for lo_hi in boxes if lo_hi[2][2] < 0]
    back = max(behind) if behind else -max(r, 1e-3)
    boxes.insert(0, ('cup', np.array([-r, -r, min(back, 0.0)]), np.array([r, r, 0.0])))
    return boxes


def obstacles_above_target(scene: SceneCloud, T_base_cam: np.ndarray,
                           target_base: np.ndarray, approach_base: np.ndarray,
                           safety: SafetyConfig) -> np.ndarray:
    """
    Return the (M, 3) base-frame points of ``scene`` that a pick's tool could reach.

    Those are the points that are finite, not on the target cluster, and higher than the
    target's surface along the approach by more than ``path_clearance_m``.
    """
    points = transform_points(T_base_cam, scene.points_cam)
    keep = np.isfinite(points).all(axis=1)
    if scene.target_label is not None:
        keep &= scene.labels != scene.target_label
    approach = np.asarray(approach_base, dtype=float)
    approach = approach / np.linalg.norm(approach)
    height = (np.asarray(target_base, dtype=float) - points) @ approach  # up, out of the surface
    keep &= height > safety.path_clearance_m
    return cast(np.ndarray, points[keep])


def check_clearance(start: object, end: object, obstacles_base: np.ndarray,
                    safety: SafetyConfig, what: str = 'move') -> None:
    """
    Raise SafetyError if points of ``obstacles_base`` (M, 3) lie in the tool's swept volume.

    The volume is the one the tool sweeps on the linear move from ``start`` to ``end`` (UR
    poses, base frame), each of :func:`tool_boxes` grown by ``safety.path_clearance_m`` (at
    least :data:`MIN_OBSTACLE_POINTS` of them in one box at one step).
    """
    points = np.asarray(obstacles_base, dtype=float).reshape(-1, 3)
    if not len(points):
        return
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    clearance = safety.path_clearance_m
    boxes = tool_boxes(safety)
    reach = max(float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
                for _, lo, hi in boxes) + clearance
    # Only points near the segment can be reached: a cheap first cut.
    axis = b[:3] - a[:3]
    length = float(np.linalg.norm(axis))
    unit = axis / length if length > 0 else np.zeros(3)
    along = np.clip((points - a[:3]) @ unit, 0.0, length)
    nearest = a[:3] + along[:, None] * unit
    points = points[np.linalg.norm(points - nearest, axis=1) <= reach]
    if not len(points):
        return
    # Steps no longer than the clearance (and a turn of the tool no larger than that at its
    # reach), so that consecutive grown boxes overlap along the path.
    r0, r1 = rotvec_to_matrix(a[3:6]), rotvec_to_matrix(b[3:6])
    turn = math.acos(max(-1.0, min(1.0, (float(np.trace(r0.T @ r1)) - 1.0) / 2.0)))
    steps = max(1, math.ceil(max(length, turn * reach) / max(clearance, 1e-3)))
    for t in np.linspace(0.0, 1.0, steps + 1):
        pose = interpolate_pose(a, b, float(t))
        rotation = rotvec_to_matrix(pose[3:6])
        local = (points - pose[:3]) @ rotation  # into the TCP frame
        for name, lo, hi in boxes:
            inside = np.all((local >= lo - clearance) & (local <= hi + clearance), axis=1)
            if np.count_nonzero(inside) >= MIN_OBSTACLE_POINTS:
                hit = points[np.flatnonzero(inside)[0]]
                raise SafetyError(
                    f'{what}: a point of the scene at {np.round(hit, 3).tolist()} m (base '
                    f'frame) lies in the path of the {name} ({t:.0%} of the way, clearance '
                    f'{clearance} m); another object stands in the way')
