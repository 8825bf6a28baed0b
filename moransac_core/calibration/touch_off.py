"""
The touch-off check: jog the cup tip onto a point the camera saw, and compare.

The calibration predicts where a point seen in a view lies in the base frame:
``p_base = T_base_tcp @ T_tcp_cam @ p_cam``, with ``p_cam`` either a ChArUco corner through
the board's pose in that view (``T_cam_board @ corner``) or a pixel and its depth
(``depth * K^-1 [u, v, 1]``). The touched point is the TCP position (the cup tip) read from the
pendant with the tip on that point. Their distance is the calibration's error there, and the
robot's own positioning error, at that point.

The input is a small YAML file:

.. code-block:: yaml

    views: calib_views          # a views folder (board, intrinsics), relative to this file
    image: view_003.png         # the view that saw the point (in that folder)
    # tcp_pose: [...]           # its TCP pose; default: the pose views.yaml lists for it
    corner_id: 12               # a ChArUco corner of the board ...
    # pixel: [412.5, 260.0]     # ... or a marked dot's pixel in the image
    # depth_m: 0.412            #     and its depth along the optical axis (metres)
    touched_tcp_pose: [0.452, 0.031, 0.0021, 3.1416, 0.0, 0.0]   # pendant, tip on the point
    threshold_mm: 5.0           # optional; pass when the error is below it
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np

from moransac_core.calibration.charuco import BoardSpec, require_cv2
from moransac_core.calibration.hand_eye import observe
from moransac_core.calibration.views import Intrinsics, load_views
from moransac_core.config_checks import is_int, is_number
from moransac_core.errors import ConfigError
from moransac_core.geometry.transforms import pose_to_matrix

__all__ = ['DEFAULT_THRESHOLD_MM', 'TouchOff', 'TouchOffResult', 'load_touch_off',
           'predict_corner_base', 'predict_pixel_base', 'run_touch_off']

DEFAULT_THRESHOLD_MM = 5.0
"""A touch-off passes when the predicted and touched points are closer than this."""

_KEYS = ('views', 'image', 'tcp_pose', 'corner_id', 'pixel', 'depth_m', 'touched_tcp_pose',
         'threshold_mm')


def predict_corner_base(T_base_tcp: np.ndarray, T_tcp_cam: np.ndarray,
                        T_cam_board: np.ndarray, board: BoardSpec, corner_id: int,
                        ) -> np.ndarray:
    """
    (3,) where the calibration puts ChArUco corner ``corner_id`` in the base frame.

    Parameters
    ----------
    T_base_tcp : (4, 4) the TCP pose of the view.
    T_tcp_cam : (4, 4) the hand-eye.
    T_cam_board : (4, 4) the board's pose in that view's camera.
    board : the board.
    corner_id : the corner (row of :attr:`BoardSpec.corners_m`).

    """
    corner = np.append(board.corner_m(corner_id), 1.0)
    return cast(np.ndarray, (T_base_tcp @ T_tcp_cam @ T_cam_board @ corner)[:3])


def predict_pixel_base(T_base_tcp: np.ndarray, T_tcp_cam: np.ndarray, K: np.ndarray,
                       pixel: object, depth_m: float) -> np.ndarray:
    """
    (3,) where the calibration puts the point seen at ``pixel`` with depth ``depth_m``.

    Parameters
    ----------
    T_base_tcp : (4, 4) the TCP pose of the view.
    T_tcp_cam : (4, 4) the hand-eye.
    K : (3, 3) camera matrix of the (undistorted) image.
    pixel : (2,) ``(u, v)``.
    depth_m : the point's z in the camera optical frame (the aligned depth image's value).

    """
    u, v = (float(x) for x in np.asarray(pixel, dtype=float).ravel()[:2])
    p_cam = float(depth_m) * (np.linalg.inv(K) @ np.array([u, v, 1.0]))
    return cast(np.ndarray, (T_base_tcp @ T_tcp_cam @ np.append(p_cam, 1.0))[:3])


@dataclass(frozen=True)
class TouchOff:
    """
    A touch-off as read from its YAML (see the module's documentation).

    Attributes
    ----------
    board, intrinsics : those of the views folder.
    image : the view's image.
    tcp_pose : (6,) the view's TCP pose.
    corner_id : the touched ChArUco corner, or None when ``pixel`` is given.
    pixel : (2,) the touched dot's pixel, or None.
    depth_m : its depth, or None.
    touched_tcp_pose : (6,) the TCP pose with the cup tip on the point.
    threshold_mm : pass limit from the file, or None.

    """

    board: BoardSpec
    intrinsics: Intrinsics
    image: Path
    tcp_pose: tuple[float, ...]
    corner_id: int | None
    pixel: tuple[float, float] | None
    depth_m: float | None
    touched_tcp_pose: tuple[float, ...]
    threshold_mm: float | None = None


def _six(value: object, name: str, path: Path) -> tuple[float, ...]:
    if not (isinstance(value, (list, tuple)) and len(value) == 6
            and all(is_number(v) for v in value)):
        raise ConfigError(f'{path}: {name} must be 6 finite numbers [x, y, z, rx, ry, rz], got '
                          f'{value!r}')
    return tuple(float(v) for v in value)


def load_touch_off(path: str | Path) -> TouchOff:
    """Read a touch-off YAML; ConfigError (one line naming the file) when it is bad."""
    from moransac_core.io.yaml_files import read_yaml

    path = Path(path)
    values = read_yaml(path, 'the touch-off')
    if not isinstance(values, dict):
        raise ConfigError(f'{path}: expected a mapping with keys {", ".join(_KEYS)}')
    unknown = sorted(str(k) for k in set(values) - set(_KEYS))
    if unknown:
        raise ConfigError(f'{path}: unknown key(s) {", ".join(unknown)}; a touch-off takes '
                          f'{", ".join(_KEYS)}')
    for key in ('views', 'image', 'touched_tcp_pose'):
        if key not in values:
            raise ConfigError(f'{path}: missing {key}')
    if not (isinstance(values['views'], str) and isinstance(values['image'], str)):
        raise ConfigError(f'{path}: views and image must be file names')
    views = load_views(path.parent / values['views'])
    image = views.folder / values['image']
    if 'tcp_pose' in values:
        tcp_pose = _six(values['tcp_pose'], 'tcp_pose', path)
    else:
        listed = [e for e in views.entries if e.image is not None and e.image == image]
        if not listed or listed[0].tcp_pose is None:
            raise ConfigError(f'{path}: {values["image"]} has no usable tcp_pose in '
                              f'{views.folder}/views.yaml; give tcp_pose here')
        tcp_pose = listed[0].tcp_pose
    corner_id = values.get('corner_id')
    pixel = values.get('pixel')
    depth = values.get('depth_m')
    if (corner_id is None) == (pixel is None):
        raise ConfigError(f'{path}: give either corner_id, or pixel and depth_m')
    if corner_id is not None:
        if not is_int(corner_id):
            raise ConfigError(f'{path}: corner_id must be an int, got {corner_id!r}')
        views.board.corner_m(corner_id)
    else:
        if not (isinstance(pixel, (list, tuple)) and len(pixel) == 2
                and all(is_number(v) for v in pixel)):
            raise ConfigError(f'{path}: pixel must be 2 numbers [u, v], got {pixel!r}')
        if not (is_number(depth) and cast(float, depth) > 0):
            raise ConfigError(f'{path}: depth_m must be a number > 0 with pixel, got {depth!r}')
        pixel = (float(pixel[0]), float(pixel[1]))
    threshold = values.get('threshold_mm')
    if threshold is not None and not (is_number(threshold) and threshold > 0):
        raise ConfigError(f'{path}: threshold_mm must be a number > 0, got {threshold!r}')
    return TouchOff(views.board, views.intrinsics, image, tcp_pose, corner_id, pixel,
                    None if depth is None else float(depth),
                    _six(values['touched_tcp_pose'], 'touched_tcp_pose', path),
                    None if threshold is None else float(threshold))


@dataclass(frozen=True)
class TouchOffResult:
    """
    The outcome of a touch-off.

    Attributes
    ----------
    predicted_base : (3,) the point as the calibration puts it, base frame, metres.
    touched_base : (3,) the TCP position with the tip on it.
    error_mm : their distance.
    threshold_mm : the pass limit.
    what : the point, in words (``'corner 12'``, ``'pixel (412.5, 260.0) at 0.412 m'``).

    """

    predicted_base: np.ndarray
    touched_base: np.ndarray
    error_mm: float
    threshold_mm: float
    what: str

    @property
    def passed(self) -> bool:
        """True when the error is under the threshold."""
        return self.error_mm < self.threshold_mm

    @property
    def delta_mm(self) -> np.ndarray:
        """(3,) touched minus predicted, base frame, millimetres."""
        return cast(np.ndarray, (self.touched_base - self.predicted_base) * 1000)


def run_touch_off(touch: TouchOff, T_tcp_cam: np.ndarray,
                  threshold_mm: float | None = None) -> TouchOffResult:
    """
    Compare the touched point with the calibration's prediction.

    Parameters
    ----------
    touch : the touch-off.
    T_tcp_cam : (4, 4) the hand-eye to check.
    threshold_mm : overrides the file's; default :data:`DEFAULT_THRESHOLD_MM`.

    Raises
    ------
    ConfigError : the image is unreadable, or (for a corner) the board or that corner is
        not found in it.

    """
    cv2 = require_cv2()
    T_base_tcp = pose_to_matrix(touch.tcp_pose)
    T_tcp_cam = np.asarray(T_tcp_cam, dtype=float)
    if touch.corner_id is not None:
        image = cv2.imread(str(touch.image), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ConfigError(f'{touch.image}: no such or unreadable image')
        try:
            seen = observe(touch.image.name, image, touch.tcp_pose, touch.board,
                           touch.intrinsics, min_corners=4)
        except ConfigError as error:
            raise ConfigError(f'{touch.image}: {error}') from error
        if touch.corner_id not in seen.ids:
            raise ConfigError(f'{touch.image}: corner {touch.corner_id} is not among the '
                              f'corners found ({", ".join(map(str, sorted(seen.ids)))})')
        predicted = predict_corner_base(T_base_tcp, T_tcp_cam, seen.T_cam_board, touch.board,
                                        touch.corner_id)
        what = f'corner {touch.corner_id}'
    else:
        assert touch.pixel is not None and touch.depth_m is not None
        pixel = np.asarray(touch.pixel, dtype=float)
        K = touch.intrinsics.K
        if touch.intrinsics.distortion:  # to the pixel an undistorted image would show
            pixel = cv2.undistortPoints(pixel.reshape(1, 1, 2), K, touch.intrinsics.dist,
                                        P=K).reshape(2)
        predicted = predict_pixel_base(T_base_tcp, T_tcp_cam, K, pixel, touch.depth_m)
        what = f'pixel ({touch.pixel[0]:g}, {touch.pixel[1]:g}) at {touch.depth_m:g} m'
    touched = np.asarray(touch.touched_tcp_pose[:3], dtype=float)
    limit = (threshold_mm if threshold_mm is not None else touch.threshold_mm
             if touch.threshold_mm is not None else DEFAULT_THRESHOLD_MM)
    return TouchOffResult(predicted, touched, float(np.linalg.norm(touched - predicted)) * 1000,
                          float(limit), what)
