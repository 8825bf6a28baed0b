"""
The suction target of a labelled cloud, by either strategy of :data:`STRATEGIES`.

Both start from the paper's reading of the scene: the table is the largest cluster, and a
cluster may be picked when it is big enough, planar, nearly parallel to the table, above it
and over it (inside the outline of the table's plane: the convex hull of every cluster within
5 degrees and 1 cm of it, since objects cut the table into pieces; not on a chair beside it);
every other cluster is skipped with its reason.

* ``highest_centroid`` (the paper's rule): one candidate per cluster, its centroid, approached
  along its plane normal; the score is the height above the table.
* ``seal_aware``: up to ``max_candidates_per_cluster`` cup spots per cluster
  (:func:`~moransac_core.grasp.seal.cup_spots`), scored by height, clearance from the edge,
  flatness under the cup and approach angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from moransac_core.geometry.cloud import valid_points as cloud_points
from moransac_core.geometry.clusters import ClusterSet, summarize_clusters
from moransac_core.geometry.transforms import rotation_from_approach
from moransac_core.grasp.candidates import GraspCandidates
from moransac_core.grasp.config import GraspConfig
from moransac_core.grasp.seal import clearance_score, cup_spots, max_tilt_cos, tilt_cos
from moransac_core.io.frames import Frame

_HULL_SAMPLE = 5000
_HULL_MARGIN_M = 0.005
_COPLANAR_COS = math.cos(math.radians(5.0))
_COPLANAR_M = 0.01

__all__ = ['GraspChoice', 'GraspSelection', 'SkippedCluster', 'select_grasp',
           'select_grasp_in_frame']


@dataclass(frozen=True)
class GraspChoice:
    """
    The chosen suction pose (camera frame).

    Attributes
    ----------
    point : (3,) contact point, metres.
    normal : (3,) unit surface normal, from the surface towards the camera.
    rotation : (3, 3) tool frame: z = approach = -normal, x = the cluster's longest axis.
    cluster : label of the cluster picked.
    score : its candidate score.
    height_m : height of the point above the table plane.

    """

    point: np.ndarray
    normal: np.ndarray
    rotation: np.ndarray
    cluster: int
    score: float
    height_m: float

    @property
    def approach(self) -> np.ndarray:
        """(3,) unit approach direction, into the surface."""
        return -self.normal


@dataclass(frozen=True)
class SkippedCluster:
    """A cluster that gave no candidate, and why."""

    label: int
    reason: str


@dataclass(frozen=True)
class GraspSelection:
    """
    Every candidate of a frame (best first), the clusters skipped, and the choice.

    ``best`` is None when there is no candidate; ``reason`` then says why. ``xyz`` (N, 3)
    and ``labels`` (N,) are the cloud the choice was made on (camera frame; references, not
    copies), which a pick checks its moves against; None when not kept.
    """

    candidates: GraspCandidates
    skipped: tuple[SkippedCluster, ...]
    table_label: int | None
    best: GraspChoice | None
    reason: str | None
    xyz: np.ndarray | None = None
    labels: np.ndarray | None = None


def _fmt_mm(value_m: float) -> str:
    return f'{value_m * 1e3:.0f} mm'


def _above_table(points: np.ndarray, clusters: ClusterSet, table: int) -> np.ndarray:
    """Signed distance of ``points`` (..., 3) above the table cluster's plane."""
    plane = clusters.planes[table]
    return cast(np.ndarray, points @ plane[:3] + plane[3])


def _eligible(clusters: ClusterSet, table: int, config: GraspConfig,
              ) -> tuple[list[int], list[SkippedCluster], np.ndarray]:
    """Cluster indices that may be picked, the skipped ones, and every cluster's height."""
    heights = _above_table(clusters.centroids, clusters, table)
    cos_tilt = tilt_cos(clusters.normals, clusters.normals[table])
    keep, skipped = [], []
    for i in range(len(clusters)):
        label = int(clusters.labels[i])
        if i == table:
            continue
        reason = None
        if clusters.counts[i] < config.min_cluster_points:
            reason = f'{clusters.counts[i]} points, fewer than {config.min_cluster_points}'
        elif heights[i] < config.min_height_m:
            reason = f'{_fmt_mm(heights[i])} above the table, under {_fmt_mm(config.min_height_m)}'
        elif cos_tilt[i] < max_tilt_cos(config):
            tilt = float(np.degrees(np.arccos(np.clip(cos_tilt[i], -1, 1))))
            reason = f'tilted {tilt:.0f} deg from the table, over {config.max_tilt_deg:g} deg'
        elif clusters.rms[i] > config.max_plane_rms_m:
            reason = (f'not planar (RMS {clusters.rms[i] * 1e3:.1f} mm, over '
                      f'{config.max_plane_rms_m * 1e3:g} mm)')
        elif clusters.extents[i].min() < 2 * config.cup_radius_m:
            a, b = clusters.extents[i]
            reason = (f'smaller than the cup ({_fmt_mm(a)} x {_fmt_mm(b)} for a '
                      f'{_fmt_mm(2 * config.cup_radius_m)} cup)')
        if reason is None:
            keep.append(i)
        else:
            skipped.append(SkippedCluster(label, reason))
    return keep, skipped, heights


class _TableHull:
    """The table cluster's outline: the convex hull of its points in the table plane."""

    def __init__(self, points: np.ndarray, centroid: np.ndarray, rotation: np.ndarray) -> None:
        from scipy.spatial import ConvexHull, QhullError

        self.centroid, self.axes = centroid, rotation[:, :2]
        step = max(1, len(points) // _HULL_SAMPLE)
        try:
            self.equations = ConvexHull((points[::step] - centroid) @ self.axes).equations
        except (QhullError, ValueError):  # degenerate: do not restrict
            self.equations = np.zeros((0, 3))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(K,) whether each of ``points`` (K, 3) lies over the table."""
        uv = (np.atleast_2d(points) - self.centroid) @ self.axes
        return cast(np.ndarray,
                    np.all(uv @ self.equations[:, :2].T + self.equations[:, 2] <= _HULL_MARGIN_M,
                           axis=1))


def _centroid_candidates(clusters: ClusterSet, keep: list[int],
                         heights: np.ndarray) -> GraspCandidates:
    index = np.asarray(keep, np.int64)
    return GraspCandidates(heights[index].astype(np.float64), clusters.centroids[index].copy(),
                           -clusters.normals[index], clusters.labels[index].copy())


def _seal_candidates(xyz: np.ndarray, labels: np.ndarray, clusters: ClusterSet,
                     keep: list[int], table: int, config: GraspConfig,
                     ) -> tuple[GraspCandidates, list[SkippedCluster]]:
    table_normal = clusters.normals[table]
    order = np.argsort(labels, kind='stable')
    starts = np.searchsorted(labels[order], clusters.labels)
    parts, skipped = [], []
    for i in keep:
        members = order[starts[i]:starts[i] + clusters.counts[i]]
        spots = cup_spots(xyz[members], clusters.centroids[i], clusters.rotations[i], config)
        if not len(spots):
            skipped.append(SkippedCluster(int(clusters.labels[i]), spots.reason))
            continue
        cos_tilt = tilt_cos(spots.normal, table_normal)
        rms_term = np.clip(1.0 - spots.rms_m / config.max_footprint_rms_m, 0.0, 1.0)
        heights = _above_table(spots.point, clusters, table)
        score = (config.height_weight * heights / config.height_scale_m
                 + config.edge_weight * clearance_score(spots.clearance_m, config)
                 + config.flatness_weight * rms_term + config.angle_weight * cos_tilt)
        ok = cos_tilt >= max_tilt_cos(config)
        if not ok.any():
            skipped.append(SkippedCluster(int(clusters.labels[i]),
                                          'every cup spot tilted from the table over '
                                          f'{config.max_tilt_deg:g} deg'))
            continue
        parts.append(GraspCandidates(score[ok], spots.point[ok], -spots.normal[ok],
                                     np.full(int(ok.sum()), clusters.labels[i], np.int64)))
    return GraspCandidates.concatenate(parts), skipped


def select_grasp(xyz: np.ndarray, labels: np.ndarray,
                 config: GraspConfig | None = None) -> GraspSelection:
    """
    Choose a suction target among the clusters of ``xyz`` (N, 3) with ``labels`` (N,).

    Points are in the camera frame (metres), label 0 is unassigned; ``config`` defaults to
    ``GraspConfig()``. See the module docstring.
    """
    config = config if config is not None else GraspConfig()
    xyz = np.asarray(xyz, np.float64)
    labels = np.asarray(labels).astype(np.int64, copy=False)
    clusters = summarize_clusters(xyz, labels)
    big = np.flatnonzero(clusters.counts >= config.min_cluster_points)
    if len(big) == 0:
        return GraspSelection(GraspCandidates.empty(), (), None, None,
                              f'no cluster of {config.min_cluster_points} points or more')
    table = int(big[np.argmax(clusters.counts[big])])
    keep, skipped, heights = _eligible(clusters, table, config)
    if config.strategy == 'seal_aware':
        finite = (labels > 0) & np.isfinite(xyz).all(axis=1)
        candidates, more = _seal_candidates(xyz[finite], labels[finite], clusters, keep,
                                            table, config)
        skipped += more
    else:
        candidates = _centroid_candidates(clusters, keep, heights)
    table_label = int(clusters.labels[table])
    if config.over_table_only and len(candidates):
        # The table is often cut into pieces by the objects on it: its outline is that of
        # every cluster in its plane.
        coplanar = (tilt_cos(clusters.normals, clusters.normals[table]) >= _COPLANAR_COS) & (
            np.abs(heights) <= _COPLANAR_M)
        hull = _TableHull(xyz[np.isin(labels, clusters.labels[coplanar])],
                          clusters.centroids[table], clusters.rotations[table])
        over = hull.contains(candidates.point)
        for label in np.unique(candidates.cluster[~over]):
            if not np.any(over & (candidates.cluster == label)):
                skipped.append(SkippedCluster(int(label), 'not over the table'))
        candidates = candidates.take(over)
    candidates = candidates.sort_by_score()
    if not len(candidates):
        reason = (f'no cluster to pick besides the table (label {table_label})' if not skipped
                  else f'all {len(skipped)} clusters skipped; first: label '
                  f'{skipped[0].label}: {skipped[0].reason}')
        return GraspSelection(candidates, tuple(skipped), table_label, None, reason, xyz,
                              labels)
    position = int(np.searchsorted(clusters.labels, candidates.cluster[0]))
    point = candidates.point[0]
    best = GraspChoice(
        point=point.copy(), normal=-candidates.approach[0],
        rotation=rotation_from_approach(candidates.approach[0],
                                        clusters.rotations[position][:, 0]),
        cluster=int(candidates.cluster[0]), score=float(candidates.score[0]),
        height_m=float(_above_table(point, clusters, table)))
    return GraspSelection(candidates, tuple(skipped), table_label, best, None, xyz, labels)


def select_grasp_in_frame(frame: Frame, labels: np.ndarray,
                          config: GraspConfig | None = None,
                          valid_points: tuple[np.ndarray, np.ndarray] | None = None,
                          ) -> GraspSelection:
    """
    Run :func:`select_grasp` on the valid pixels of ``frame`` with per-pixel ``labels`` (H, W).

    ``valid_points`` (flat indices, points) of those pixels when the caller has them
    (``FrameResult.valid_points``), else they are back-projected here.
    """
    labels = np.asarray(labels)
    if labels.shape != frame.shape:
        raise ValueError(f'labels {labels.shape} do not match the frame {frame.shape}')
    valid, xyz = (cloud_points(frame.depth_m, frame.K) if valid_points is None
                  else valid_points)
    return select_grasp(xyz, labels.reshape(-1)[valid], config)
