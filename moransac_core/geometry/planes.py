"""Plane fitting and distances; a plane is ``(a, b, c, d)``, unit normal, ``n . x + d = 0``."""

from __future__ import annotations

import numpy as np

INVALID_PLANE = np.array([0.0, 0.0, 0.0, np.inf])
"""The plane of a degenerate sample: no point lies near it."""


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
    return d if signed else np.abs(d)


def fit_planes_by_label(xyz: np.ndarray, labels: np.ndarray, count: int) -> np.ndarray:
    """
    Least-squares plane (count, 4) of the points of every label in [0, count).

    ``labels`` (N,) int, negative entries ignored. The normal is the direction of least
    variance (the last right singular vector of the centred points), facing the origin;
    labels with fewer than three points or collinear points give :data:`INVALID_PLANE`.
    """
    points = np.asarray(xyz, dtype=np.float64)
    inside = labels >= 0
    planes = np.tile(INVALID_PLANE, (count, 1))
    if count == 0 or not inside.any():
        return planes
    reference = points[inside].mean(axis=0)
    centred = points[inside] - reference
    label = labels[inside]
    n = np.bincount(label, minlength=count).astype(np.float64)
    total = np.stack([np.bincount(label, centred[:, i], count) for i in range(3)], axis=1)
    outer = np.stack([np.bincount(label, centred[:, i] * centred[:, j], count)
                      for i in range(3) for j in range(3)], axis=1).reshape(count, 3, 3)
    ok = n >= 3
    mean = total[ok] / n[ok, None]
    covariance = outer[ok] / n[ok, None, None] - np.einsum('ki,kj->kij', mean, mean)
    values, vectors = np.linalg.eigh(covariance)
    normal = vectors[:, :, 0]
    fitted = orient_towards_origin(np.concatenate(
        [normal, -np.einsum('ki,ki->k', normal, mean + reference)[:, None]], axis=1))
    flat = values[:, 1] <= 1e-12 * np.maximum(values[:, 2], 1e-300)
    fitted[flat] = INVALID_PLANE
    planes[ok] = fitted
    return planes
