"""
Per-cluster geometry of a labelled point cloud, from first and second moments.

All arrays are in the camera optical frame (metres).
:func:`~moransac_core.geometry.planes.label_moments` gives every cluster's centroid and
covariance; the plane of a cluster is the eigenvector of
its smallest covariance eigenvalue, oriented towards the camera at the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from moransac_core.geometry.planes import label_moments

__all__ = ['ClusterSet', 'summarize_clusters']


@dataclass(frozen=True)
class ClusterSet:
    """
    The clusters of a labelled cloud, as a struct of arrays (M clusters).

    Attributes
    ----------
    labels : (M,) int64 cluster labels (> 0), increasing.
    counts : (M,) int64 points per cluster.
    centroids : (M, 3) float64 mean of each cluster's points.
    rotations : (M, 3, 3) float64, columns ``[a1, a2, n]``: the in-plane principal axes
        (largest spread first) and the unit plane normal facing the camera
        (``n . centroid <= 0``); right-handed.
    extents : (M, 2) float64 side lengths along ``a1, a2`` of the rectangle with the same
        spread (``sqrt(12 * variance)``).
    rms : (M,) float64 RMS distance of the points to their plane.

    """

    labels: np.ndarray
    counts: np.ndarray
    centroids: np.ndarray
    rotations: np.ndarray
    extents: np.ndarray
    rms: np.ndarray

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    @property
    def normals(self) -> np.ndarray:
        """(M, 3) unit plane normals facing the camera."""
        return self.rotations[:, :, 2]

    @property
    def planes(self) -> np.ndarray:
        """(M, 4) ``(n, d)`` with ``n . x + d = 0`` for points on each plane."""
        d = -np.einsum('ij,ij->i', self.normals, self.centroids)
        return np.concatenate([self.normals, d[:, None]], axis=1)


_DIRECT_LABELS = 1 << 16
"""Labels below this index the per-cluster moments directly (no ``np.unique``)."""


def summarize_clusters(xyz: np.ndarray, labels: np.ndarray, min_points: int = 3) -> ClusterSet:
    """
    Summarise the clusters of ``xyz`` (N, 3) with ``labels`` (N,) (0 = unassigned, skipped).

    Clusters with fewer than ``min_points`` points (at least 3) or non-finite points are
    left out.
    """
    xyz = np.asarray(xyz, np.float64)
    labels = np.asarray(labels).astype(np.int64, copy=False)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or labels.shape != (len(xyz),):
        raise ValueError(f'need xyz (N, 3) and labels (N,), got {xyz.shape} and {labels.shape}')
    keep = (labels > 0) & np.isfinite(xyz).all(axis=1)
    xyz, labels = xyz[keep], labels[keep]
    # Moments per distinct label through its index: labels may be any size (2**32 - 1);
    # a label image's (a few hundred at most) index the moments directly, without a sort.
    if len(labels) and labels.max() < _DIRECT_LABELS:
        size = int(labels.max()) + 1
        values = np.arange(size)
    else:
        values, labels = np.unique(labels, return_inverse=True)
        size = len(values)
    counts, centroids, covariance = label_moments(xyz, labels, size)
    used = np.flatnonzero(counts >= max(min_points, 3))
    centroids, covariance = centroids[used], covariance[used]
    eigenvalues, eigenvectors = np.linalg.eigh(covariance)  # ascending
    normals = eigenvectors[:, :, 0]
    flip = np.einsum('ij,ij->i', normals, centroids) > 0
    normals[flip] *= -1
    major = eigenvectors[:, :, 2]
    minor = np.cross(normals, major)
    rotations = np.stack([major, minor, normals], axis=2)
    spread = np.clip(eigenvalues, 0.0, None)
    return ClusterSet(
        labels=values[used].astype(np.int64), counts=counts[used].astype(np.int64),
        centroids=centroids, rotations=rotations,
        extents=np.sqrt(12.0 * spread[:, [2, 1]]), rms=np.sqrt(spread[:, 0]))
