"""
Capturing calibration views with the arm.

A spread of poses that look at the board, and the loop that moves through them and writes the
views folder.

:func:`calibration_poses` proposes TCP poses whose camera (through a nominal ``T_tcp_cam``,
the shipped placeholder by default) looks at the board's centre from a ring of tilts, azimuths
and rolls about the optical axis, each one inside the safety envelope: rotation about several
axes is what makes ``AX = XB`` well conditioned. :func:`capture_views` checks every pose and
every move between them before the first move, then moves, waits, grabs and records the
actual TCP pose for each.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import cast

import numpy as np

from moransac_core.calibration.charuco import BoardSpec, require_cv2
from moransac_core.calibration.views import Intrinsics, write_views
from moransac_core.config_checks import is_number
from moransac_core.errors import ConfigError
from moransac_core.geometry.transforms import (
    invert_transform,
    matrix_to_pose,
    rotvec_to_matrix,
)
from moransac_core.robot.config import HandEye, SafetyConfig
from moransac_core.robot.errors import SafetyError
from moransac_core.robot.interface import Robot
from moransac_core.robot.safety import check_motion, check_path, check_pose

__all__ = ['calibration_poses', 'capture_views', 'check_capture_plan', 'look_at_pose']

log = logging.getLogger(__name__)


def look_at_pose(target_base: object, camera_base: object, roll_deg: float,
                 T_tcp_cam: np.ndarray) -> np.ndarray:
    """
    Return the (6,) UR TCP pose whose camera sits at ``camera_base``, looking at ``target_base``.

    Parameters
    ----------
    target_base : (3,) the point the optical axis goes through, base frame.
    camera_base : (3,) the camera's optical centre, base frame.
    roll_deg : turn about the optical axis; at 0 the image's x axis is as close to base +x
        as the view direction allows (base +y when looking along x).
    T_tcp_cam : (4, 4) the hand-eye used to place the camera.

    """
    target = np.asarray(target_base, dtype=float)
    camera = np.asarray(camera_base, dtype=float)
    z = target - camera
    if np.linalg.norm(z) < 1e-6:
        raise ConfigError('the camera cannot look at a point it stands on')
    z = z / np.linalg.norm(z)
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ z) * z
    x = x / np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1) @ rotvec_to_matrix(
        np.array([0.0, 0.0, math.radians(roll_deg)]))
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3], T_base_cam[:3, 3] = R, camera
    return matrix_to_pose(T_base_cam @ invert_transform(T_tcp_cam))


def calibration_poses(board_centre_base: object, n: int = 12, *,
                      distance_m: float = 0.40, min_tilt_deg: float = 12.0,
                      max_tilt_deg: float | None = None, roll_deg: float = 25.0,
                      T_tcp_cam: np.ndarray | None = None,
                      safety: SafetyConfig | None = None) -> np.ndarray:
    """
    Propose ``n`` TCP poses that look at the board from different tilts, azimuths and rolls.

    The camera stands on a ring around the vertical through the board's centre and looks at
    it: azimuths evenly spread, tilts (of the optical axis from straight down) alternating
    between ``min_tilt_deg`` and ``max_tilt_deg``, rolls about the optical axis alternating
    ``+roll_deg`` and ``-roll_deg``, distances cycling through 0.85, 1 and 1.15 times
    ``distance_m`` (at one distance the board's centre would be a fixed point of every camera
    motion, which leaves the linear Andreff solver a one-parameter family of answers). Poses
    the envelope refuses (the workspace box, the tilt limit, the floor) are dropped; the ring
    is sampled more densely until ``n`` pass. Consecutive poses are neighbours on the ring
    (short moves).

    Parameters
    ----------
    board_centre_base : (3,) the board's centre in the base frame (jog the cup tip onto it
        and read the pendant, or take it from a first view).
    n : poses wanted (3 at the very least; 10 to 20 are good).
    distance_m : camera to board centre, on average.
    min_tilt_deg, max_tilt_deg : the tilts; the maximum defaults to 35 deg or 5 deg under
        ``safety.max_tool_tilt_deg``, whichever is smaller.
    roll_deg : turn about the optical axis, alternating sign.
    T_tcp_cam : (4, 4) nominal hand-eye to aim with (default: the shipped placeholder).
    safety : the envelope (default: :class:`SafetyConfig`).

    Returns
    -------
    (n, 6) UR poses, base frame.

    Raises
    ------
    ConfigError : fewer than ``n`` poses of the ring fit the envelope.

    """
    safety = safety if safety is not None else SafetyConfig()
    T_tcp_cam = HandEye().T_tcp_cam if T_tcp_cam is None else np.asarray(T_tcp_cam, float)
    centre = np.asarray(board_centre_base, dtype=float)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise ConfigError(f'the board centre must be 3 finite numbers, got {board_centre_base!r}')
    if not (isinstance(n, int) and 3 <= n <= 200):
        raise ConfigError(f'the number of poses must be an int in [3, 200], got {n!r}')
    if not (is_number(distance_m) and 0.05 <= distance_m <= 2.0):
        raise ConfigError(f'distance_m must be in [0.05, 2] m, got {distance_m!r}')
    top = min(35.0, safety.max_tool_tilt_deg - 5.0) if max_tilt_deg is None else max_tilt_deg
    if not (0 <= min_tilt_deg <= top < 90):
        raise ConfigError(f'tilts must satisfy 0 <= min ({min_tilt_deg}) <= max ({top}) < 90 '
                          'deg')
    best: list[np.ndarray] = []
    for count in range(n, 4 * n + 1):
        poses = []
        for k in range(count):
            azimuth = 2 * math.pi * k / count
            tilt = math.radians(min_tilt_deg if k % 2 == 0 else top)
            direction = np.array([math.sin(tilt) * math.cos(azimuth),
                                  math.sin(tilt) * math.sin(azimuth), math.cos(tilt)])
            distance = distance_m * (0.85, 1.0, 1.15)[k % 3]
            pose = look_at_pose(centre, centre + distance * direction,
                                roll_deg if k % 4 < 2 else -roll_deg, T_tcp_cam)
            try:
                check_pose(pose, safety, 'calibration pose')
            except SafetyError:
                continue
            poses.append(pose)
        if len(poses) >= n:
            step = len(poses) / n
            return np.stack([poses[int(i * step)] for i in range(n)])
        best = poses if len(poses) > len(best) else best
    raise ConfigError(f'only {len(best)} of the poses looking at {np.round(centre, 3).tolist()} '
                      f'from {distance_m} m fit the safety envelope, {n} wanted; move the '
                      'board, change the distance or the tilts')


def check_capture_plan(start_pose: object, poses: Sequence[object], safety: SafetyConfig,
                       speed_m_s: float, accel_m_s2: float) -> np.ndarray:
    """
    Check the poses, the linear moves, the speed and acceleration; return an (n, 6) array.

    Every pose and every linear move (from ``start_pose`` through ``poses`` in order) is checked;
    the poses are returned as an (n, 6) array.

    Raises
    ------
    SafetyError : the first pose, move or motion the envelope refuses (nothing has moved).

    """
    check_motion(speed_m_s, accel_m_s2, safety, 'calibration move')
    targets = [check_pose(p, safety, f'calibration pose {i}') for i, p in enumerate(poses)]
    previous = np.asarray(start_pose, dtype=float)
    for i, target in enumerate(targets):
        check_path(previous, target, safety, f'calibration pose {i}')
        previous = target
    return np.stack(targets) if targets else np.zeros((0, 6))


def capture_views(robot: Robot, grab_image: Callable[[], np.ndarray], poses: Sequence[object],
                  out_dir: str | Path, board: BoardSpec, intrinsics: Intrinsics, *,
                  safety: SafetyConfig | None = None, speed_m_s: float = 0.10,
                  accel_m_s2: float = 0.30, settle_s: float = 1.0, progress: bool = True,
                  ) -> Path:
    """
    Move through ``poses``, take an image at each and write the views folder.

    Every pose and every move between them is checked first (:func:`check_capture_plan`):
    if one is refused nothing moves. At each pose the loop waits ``settle_s`` (on the
    robot's clock), calls ``grab_image()``, reads the actual TCP pose and writes the image
    and ``views.yaml`` (rewritten after every view, so an interruption keeps the views
    taken so far).

    Parameters
    ----------
    robot : a connected robot (its own envelope checks every move again).
    grab_image : returns the newest (H, W, 3) BGR or (H, W) grey colour image, taken after
        the call began (e.g. the next frame of the colour topic).
    poses : (6,) UR TCP poses, base frame, e.g. from :func:`calibration_poses`.
    out_dir : the views folder (made if missing); images are ``view_000.png``, ...
    board : the board, recorded in ``views.yaml``.
    intrinsics : the colour camera's, written to ``intrinsics.json``.
    safety : the envelope to check against (default: the robot's ``safety`` attribute, else
        :class:`SafetyConfig`).
    speed_m_s, accel_m_s2 : of every move.
    settle_s : wait after each move before grabbing (vibration, auto exposure).
    progress : show a progress bar on stderr.

    Returns
    -------
    The path of ``views.yaml``.

    Raises
    ------
    SafetyError : a pose or move refused (before any move).
    ConfigError : ``grab_image`` returned something that is not an image of the
        intrinsics' size.
    RobotError : from the robot's moves.

    """
    from tqdm import tqdm

    cv2 = require_cv2()
    safety = safety if safety is not None else getattr(robot, 'safety', None) or SafetyConfig()
    if not (is_number(settle_s) and 0 <= settle_s <= 60):
        raise ConfigError(f'settle_s must be in [0, 60] s, got {settle_s!r}')
    targets = check_capture_plan(robot.tcp_pose(), poses, safety, speed_m_s, accel_m_s2)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recorded: list[tuple[str, np.ndarray]] = []
    views_path = write_views(out, board, intrinsics,
                             cast('list[tuple[str, object]]', recorded))
    for i, target in enumerate(tqdm(targets, desc='calibration views', unit='view',
                                    disable=not progress)):
        robot.move_linear(target, speed_m_s, accel_m_s2)
        robot.clock.sleep(settle_s)
        image = np.asarray(grab_image())
        if image.dtype != np.uint8 or image.shape[:2] != (intrinsics.height, intrinsics.width):
            raise ConfigError(f'view {i}: grab_image returned a {image.dtype} image of shape '
                              f'{image.shape}, expected uint8 {intrinsics.height} x '
                              f'{intrinsics.width}')
        name = f'view_{i:03d}.png'
        if not cv2.imwrite(str(out / name), image):
            raise ConfigError(f'{out / name}: cannot write the image')
        recorded.append((name, robot.tcp_pose()))
        views_path = write_views(out, board, intrinsics,
                                 cast('list[tuple[str, object]]', recorded))
        log.info('view %d of %d at %s', i + 1, len(targets), np.round(recorded[-1][1], 4))
    return views_path
