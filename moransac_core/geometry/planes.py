"""Plane fitting and distances; a plane is ``(a, b, c, d)``, unit normal, ``n . x + d = 0``."""

from __future__ import annotations

import numpy as np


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
