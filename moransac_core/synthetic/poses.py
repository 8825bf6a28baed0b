"""Small rigid-transform helpers; a transform ``T_a_b`` (4, 4) maps b-frame points into a."""

from __future__ import annotations

from typing import cast

import numpy as np

__all__ = ['look_at', 'make_transform', 'rot_x', 'rot_y', 'rot_z', 'transform_points']


def rot_x(angle_rad: float) -> np.ndarray:
    """Return the (3, 3) rotation about x by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    """Return the (3, 3) rotation about y by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    """Return the (3, 3) rotation about z by ``angle_rad``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Return the (4, 4) transform with rotation R (3, 3) and translation t (3,)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply T (4, 4) to (N, 3) points."""
    return cast('np.ndarray', points @ T[:3, :3].T + T[:3, 3])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """
    Return ``T_world_cam`` of an optical-frame camera (x right, y down, z forward) at ``eye``.

    The camera looks at ``target``; ``up`` (3,) is the world direction that appears upwards in
    the image and must not be parallel to the viewing direction.
    """
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        raise ValueError('look_at: up is parallel to the viewing direction')
    x /= norm
    y = np.cross(z, x)
    return make_transform(np.stack([x, y, z], axis=1), eye)
