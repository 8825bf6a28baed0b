"""The depth camera: D435-like intrinsics and random poses looking down at the clutter."""

from __future__ import annotations

import numpy as np

from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.synthetic.kinds import KIND_SPECS
from moransac_core.synthetic.obb import obb_overlaps
from moransac_core.synthetic.poses import look_at, rot_z
from moransac_core.synthetic.scene import Scene

__all__ = ['camera_tilt_deg', 'intrinsics', 'orbit_pose', 'sample_camera_pose']

_EYE_CLEARANCE_M = 0.08  # the camera keeps this far from every object's bounding box


def intrinsics(config: SyntheticConfig | None = None) -> np.ndarray:
    """Return the (3, 3) pinhole matrix of ``config`` (D435 640x480 by default)."""
    config = config if config is not None else SyntheticConfig()
    return np.array([[config.fx_px, 0.0, config.cx_px],
                     [0.0, config.fy_px, config.cy_px],
                     [0.0, 0.0, 1.0]])


def camera_tilt_deg(T_world_cam: np.ndarray) -> float:
    """Angle between the optical axis and straight down, degrees."""
    return float(np.degrees(np.arccos(np.clip(-T_world_cam[2, 2], -1.0, 1.0))))


def orbit_pose(target: np.ndarray, tilt_rad: float, distance_m: float, azimuth_rad: float,
               roll_rad: float = 0.0) -> np.ndarray:
    """
    Return ``T_world_cam`` of a camera ``distance_m`` from ``target`` (3,), looking at it.

    The camera looks at ``target`` from ``tilt_rad`` off vertical at ``azimuth_rad`` (from +x,
    counter-clockwise), image top away from the eye's side, rolled by ``roll_rad`` about the
    optical axis.
    """
    offset = np.array([np.sin(tilt_rad) * np.cos(azimuth_rad),
                       np.sin(tilt_rad) * np.sin(azimuth_rad), np.cos(tilt_rad)])
    forward = -np.array([np.cos(azimuth_rad), np.sin(azimuth_rad), 0.0])
    T = look_at(target + distance_m * offset, target, forward)
    T[:3, :3] = T[:3, :3] @ rot_z(roll_rad)
    return T


def sample_camera_pose(rng: np.random.Generator, scene: Scene,
                       config: SyntheticConfig | None = None, attempts: int = 50) -> np.ndarray:
    """
    Return ``T_world_cam`` (4, 4; optical frame) looking down at the scene's clutter.

    The optical axis passes near ``scene.focus_xy_m`` at the kind's distance, tilted
    ``camera_tilt_deg_min..max`` from vertical, at a random azimuth (the side facing away from
    a wall, if any), with a little roll. Poses whose eye comes near an object are redrawn.
    """
    config = config if config is not None else SyntheticConfig()
    spec = KIND_SPECS[scene.kind]
    boxes = [o.oriented_box() for o in scene.objects]
    centres = np.array([b[0] for b in boxes]).reshape(-1, 3)
    axes = np.array([b[1] for b in boxes]).reshape(-1, 3, 3)
    halves = np.array([b[2] for b in boxes]).reshape(-1, 3)
    T = np.eye(4)
    for _ in range(attempts):
        target = np.append(scene.focus_xy_m + rng.normal(0.0, spec.focus_jitter_m, 2),
                           rng.uniform(0.0, 0.03))
        tilt = np.deg2rad(rng.uniform(config.camera_tilt_deg_min, config.camera_tilt_deg_max))
        distance = rng.uniform(*spec.camera_distance_m)
        if scene.has_wall:  # the wall is at +y: look from the -y side
            azimuth = -np.pi / 2 + rng.uniform(-1.2, 1.2)
        else:
            azimuth = rng.uniform(0.0, 2 * np.pi)
        roll = np.deg2rad(rng.uniform(-config.camera_roll_deg_max, config.camera_roll_deg_max))
        T = orbit_pose(target, tilt, distance, azimuth, roll)
        eye = T[:3, 3]
        near = obb_overlaps(eye, np.eye(3), np.full(3, _EYE_CLEARANCE_M), centres, axes, halves)
        if not near.any():
            return T
    return T
