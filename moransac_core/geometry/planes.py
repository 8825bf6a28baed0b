"""Plane fitting and distances; a plane is ``(a, b, c, d)``, unit normal, ``n . x + d = 0``."""

from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt

__all__ = [
    'DEGENERATE_RATIO',
    'INVALID_PLANE',
    'fit_plane_svd',
    'fit_planes_by_label',
    'is_degenerate',
    'label_moments',
    'orient_towards_origin',
    'planes_from_moments',
    'point_plane_distance',
]

INVALID_PLANE = np.array([0.0, 0.0, 0.0, np.inf])
"""The plane of a degenerate sample: no point lies near it."""

DEGENERATE_RATIO = 1e-12
"""Point sets whose second-smallest covariance eigenvalue is at most this fraction of the
largest are collinear: their least-squares plane is :data:`INVALID_PLANE`."""


def orient_towards_origin(plane: np.ndarray) -> np.ndarray:
    """Flip plane(s) (..., 4) so the camera at the origin lies on the normal's side (d >= 0)."""
    plane = np.array(plane, dtype=np.float64, copy=True)
    flip = plane[..., 3] < 0
    plane[flip] *= -1
    return plane


def fit_plane_svd(points: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """
    Least-squares (optionally weighted) plane through (N >= 3, 3) points.

    Returns (4,) float64 with a unit normal facing the origin.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.shape[0] < 3:
        raise ValueError(f'need at least 3 points to fit a plane, got {points.shape[0]}')
    w = np.ones(len(points)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / max(w.sum(), 1e-12)
    centroid = w @ points
    centred = (points - centroid) * np.sqrt(w)[:, None]
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    normal = vt[-1]
    return orient_towards_origin(np.append(normal, -normal @ centroid))


def point_plane_distance(
    points: np.ndarray, plane: np.ndarray, signed: bool = False,
) -> np.ndarray:
    """Distance (N,) of (N, 3) points to one plane (4,); absolute unless ``signed``."""
    d = np.asarray(points, dtype=np.float64) @ np.asarray(plane[:3]) + plane[3]
    return cast(np.ndarray, d if signed else np.abs(d))


def is_degenerate(eigenvalues: np.ndarray) -> np.ndarray:
    """
    Tell whether point sets with covariance ``eigenvalues`` are collinear (or a point).

    Whether point sets with covariance ``eigenvalues`` (..., 3), ascending, are collinear (or
    a single point): their second-smallest eigenvalue is at most :data:`DEGENERATE_RATIO` of
    the largest, so no plane through them is defined.
    """
    values = np.asarray(eigenvalues, dtype=np.float64)
    return values[..., 1] <= DEGENERATE_RATIO * np.maximum(values[..., 2], 1e-300)


def label_moments(xyz: np.ndarray, labels: np.ndarray, count: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Compute per-label point moments: counts, centroids and covariances.

    Per-label point moments: ``(counts (count,), centroids (count, 3), covariances (count,
    3, 3))`` of the points ``xyz`` (N, 3) of each label in [0, count) (negative labels
    ignored; an empty label has a zero centroid and covariance).

    One ``np.bincount`` per moment, about the mean of all points, so that clouds far from
    the origin keep their precision.
    """
    points = np.asarray(xyz, dtype=np.float64)
    labels = np.asarray(labels)
    inside = labels >= 0
    counts = np.zeros(count, np.int64)
    centroids, covariances = np.zeros((count, 3)), np.zeros((count, 3, 3))
    if count == 0 or not inside.any():
        return counts, centroids, covariances
    reference = points[inside].mean(axis=0)
    centred = points[inside] - reference
    label = labels[inside]
    counts = np.bincount(label, minlength=count).astype(np.int64)
    n = np.maximum(counts, 1).astype(np.float64)
    mean = cast(npt.NDArray[np.float64],
                np.stack([np.bincount(label, centred[:, i], count) for i in range(3)], axis=1))
    mean /= n[:, None]
    for i in range(3):
        for j in range(i, 3):
            moment = np.bincount(label, centred[:, i] * centred[:, j], count) / n
            covariances[:, i, j] = covariances[:, j, i] = moment - mean[:, i] * mean[:, j]
    centroids = mean + reference
    centroids[counts == 0] = 0.0
    return counts, centroids, covariances


def planes_from_moments(centroids: np.ndarray, covariances: np.ndarray,
                        counts: np.ndarray) -> np.ndarray:
    """
    Fit the least-squares planes of point sets given by their moments.

    The least-squares planes (K, 4) of point sets given by their ``centroids`` (K, 3),
    ``covariances`` (K, 3, 3) and point ``counts`` (K,): the normal is the direction of
    least variance, facing the origin; sets of fewer than three points or collinear ones
    (:func:`is_degenerate`) give :data:`INVALID_PLANE`.
    """
    centroids = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
    covariances = np.asarray(covariances, dtype=np.float64).reshape(-1, 3, 3)
    counts = np.asarray(counts).reshape(-1)
    planes = np.tile(INVALID_PLANE, (len(counts), 1))
    ok = counts >= 3
    if not ok.any():
        return planes
    values, vectors = np.linalg.eigh(covariances[ok])
    normal = vectors[:, :, 0]
    fitted = orient_towards_origin(np.concatenate(
        [normal, -np.einsum('ki,ki->k', normal, centroids[ok])[:, None]], axis=1))
    fitted[is_degenerate(values)] = INVALID_PLANE
    planes[ok] = fitted
    return planes


def fit_planes_by_label(xyz: np.ndarray, labels: np.ndarray, count: int) -> np.ndarray:
    """
    Least-squares plane (count, 4) of the points of every label in [0, count).

    ``labels`` (N,) int, negative entries ignored. The normal is the direction of least
    variance, facing the origin; labels with fewer than three points or collinear points
    give :data:`INVALID_PLANE` (:func:`planes_from_moments` of :func:`label_moments`).
    """
    counts, centroids, covariances = label_moments(xyz, labels, count)
    return planes_from_moments(centroids, covariances, counts)
