"""
The suction target of the MO-RANSAC paper: the centroid of the plane cluster farthest from
the supporting table plane, approached along the cluster's normal, into the surface.

The table is the largest cluster. Candidates are the other clusters with enough points whose
plane is nearly parallel to the table (a suction cup pressed from above); the one whose
centroid lies highest above the table (towards the camera) wins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from moransac_core.config_checks import fail, is_int, is_number
from moransac_core.grasp.clusters import ClusterSet, rotation_to_quaternion

__all__ = ['GraspTarget', 'GraspTargetConfig', 'pick_suction_target']


@dataclass(frozen=True)
class GraspTargetConfig:
    """
    Which clusters may be picked.

    Attributes
    ----------
    min_cluster_points : candidates (and the table) need at least this many points.
    max_tilt_deg : a candidate's normal is at most this far from the table's normal.
    min_height_m : a candidate's centroid is at least this far above the table plane.

    """

    min_cluster_points: int = 200
    max_tilt_deg: float = 30.0
    min_height_m: float = 0.01

    def __post_init__(self) -> None:
        if not (is_int(self.min_cluster_points) and self.min_cluster_points >= 3):
            fail(self, 'min_cluster_points', 'an int >= 3')
        if not (is_number(self.max_tilt_deg) and 0 <= self.max_tilt_deg <= 90):
            fail(self, 'max_tilt_deg', 'a number in [0, 90]')
        if not (is_number(self.min_height_m) and self.min_height_m >= 0):
            fail(self, 'min_height_m', 'a finite number >= 0')


@dataclass(frozen=True)
class GraspTarget:
    """
    A suction pose in the camera frame.

    Attributes
    ----------
    label : the cluster picked.
    table_label : the cluster taken as the table.
    position : (3,) the cluster's centroid, metres.
    rotation : (3, 3) columns ``x, y, z`` of the tool frame; ``z`` is the approach
        direction, into the surface (minus the cluster's normal), ``x`` the cluster's
        longest in-plane axis.
    height_m : distance of the centroid above the table plane.

    """

    label: int
    table_label: int
    position: np.ndarray
    rotation: np.ndarray
    height_m: float

    @property
    def quaternion(self) -> np.ndarray:
        """``(x, y, z, w)`` of :attr:`rotation`."""
        return rotation_to_quaternion(self.rotation)

    @property
    def approach(self) -> np.ndarray:
        """(3,) unit approach direction (the tool's z axis)."""
        return self.rotation[:, 2]


def pick_suction_target(
    clusters: ClusterSet, config: GraspTargetConfig = GraspTargetConfig(),
) -> GraspTarget | None:
    """Return the paper's suction target among ``clusters``, or None when none qualifies."""
    big = np.flatnonzero(clusters.counts >= config.min_cluster_points)
    if len(big) < 2:
        return None
    table = big[np.argmax(clusters.counts[big])]
    table_normal = clusters.normals[table]
    table_d = -float(table_normal @ clusters.centroids[table])
    others = big[big != table]
    heights = clusters.centroids[others] @ table_normal + table_d
    cos_tilt = np.abs(clusters.normals[others] @ table_normal)
    ok = (cos_tilt >= math.cos(math.radians(config.max_tilt_deg))) & (
        heights >= config.min_height_m)
    if not ok.any():
        return None
    best = others[ok][np.argmax(heights[ok])]
    a1, a2, normal = clusters.rotations[best].T
    rotation = np.stack([a1, -a2, -normal], axis=1)
    return GraspTarget(int(clusters.labels[best]), int(clusters.labels[table]),
                       clusters.centroids[best].copy(), rotation,
                       float(heights[ok].max()))
