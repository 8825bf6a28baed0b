"""
Synthetic calibration views: the board rendered at known poses, for tests and the demo.

:func:`render_board_view` warps the board's image into a camera by the plane's homography
``K [r1 r2 t]`` (supersampled, then blurred and noised a little); :class:`SyntheticCell` holds a
ground truth (a ``T_tcp_cam``, the board's pose in the base frame, the intrinsics) and renders
what the wrist camera sees from a TCP pose, so a whole calibration can be run and checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from moransac_core.calibration.charuco import BoardSpec, board_image, require_cv2
from moransac_core.calibration.views import Intrinsics
from moransac_core.geometry.transforms import (
    invert_transform,
    pose_to_matrix,
    rotvec_to_matrix,
)

__all__ = ['LAB_INTRINSICS', 'SyntheticCell', 'default_cell', 'render_board_view']

LAB_INTRINSICS = Intrinsics(640, 480, 612.937, 613.173, 322.549, 248.158)
"""The D435 colour intrinsics of the bundled lab frames (``camera_params.json``)."""

_TEXTURE_PPM = 5000.0  # texture pixels per metre of board (150 px per 30 mm square)


def render_board_view(board: BoardSpec, intrinsics: Intrinsics, T_cam_board: np.ndarray,
                      rng: np.random.Generator | None = None, noise_sigma: float = 1.5,
                      blur_sigma: float = 0.5, supersample: int = 3,
                      background: int = 110, paper_margin_m: float = 0.01) -> np.ndarray:
    """
    Render the board as the camera sees it.

    Parameters
    ----------
    board : the board.
    intrinsics : the camera (its distortion is ignored: the image is a pinhole one).
    T_cam_board : (4, 4) the board frame in the camera optical frame.
    rng : noise source; None for a noise-free image.
    noise_sigma : Gaussian pixel noise, grey levels.
    blur_sigma : Gaussian blur, pixels (0: none).
    supersample : the board is warped at this many times the resolution each way and area-
        averaged down (anti-aliased edges, so corners are sub-pixel accurate).
    background : grey level around the paper.
    paper_margin_m : white paper around the board's squares.

    Returns
    -------
    (H, W, 3) uint8 BGR image of ``intrinsics``' size.

    """
    cv2 = require_cv2()
    T = np.asarray(T_cam_board, dtype=float)
    per_square = round(board.square_m * _TEXTURE_PPM)
    ppm = per_square / board.square_m
    margin = round(paper_margin_m * ppm)
    texture = board_image(board, per_square, margin).astype(np.float32)
    f = int(supersample)
    K = intrinsics.K.copy()
    K[:2] *= f
    K[0, 2] += (f - 1) / 2
    K[1, 2] += (f - 1) / 2
    # texture pixel (j, i) has its centre at board (j - margin + 0.5, i - margin + 0.5) / ppm
    A_inv = np.array([[1 / ppm, 0, (0.5 - margin) / ppm], [0, 1 / ppm, (0.5 - margin) / ppm],
                      [0, 0, 1]])
    H = K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]]) @ A_inv
    size = (intrinsics.width * f, intrinsics.height * f)
    warped = cv2.warpPerspective(texture, H, size, flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    image = np.where(warped < 0, float(background), warped)
    if f > 1:
        image = cv2.resize(image, (intrinsics.width, intrinsics.height),
                           interpolation=cv2.INTER_AREA)
    if blur_sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), blur_sigma)
    if rng is not None and noise_sigma > 0:
        image = image + rng.normal(0.0, noise_sigma, image.shape)
    grey = np.clip(np.round(image), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def _rotation_xyz_deg(rx: float, ry: float, rz: float) -> np.ndarray:
    R = np.eye(3)
    for axis, angle in zip(np.eye(3), (rx, ry, rz), strict=True):
        R = rotvec_to_matrix(axis * math.radians(angle)) @ R
    return R


@dataclass
class SyntheticCell:
    """
    A ground truth to render calibration views from.

    Attributes
    ----------
    board : the board.
    intrinsics : the colour camera.
    T_tcp_cam : (4, 4) the true hand-eye.
    T_base_board : (4, 4) the board's pose in the base frame.
    noise_sigma, blur_sigma : image noise (grey levels) and blur (pixels).
    seed : seed of the image noise; every render draws the next noise.

    """

    board: BoardSpec
    intrinsics: Intrinsics
    T_tcp_cam: np.ndarray
    T_base_board: np.ndarray
    noise_sigma: float = 1.5
    blur_sigma: float = 0.5
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    @property
    def board_centre_base(self) -> np.ndarray:
        """(3,) the board's centre in the base frame."""
        return cast(np.ndarray,
                    self.T_base_board[:3, :3] @ self.board.centre_m + self.T_base_board[:3, 3])

    def T_cam_board(self, tcp_pose: object) -> np.ndarray:  # noqa: N802
        """(4, 4) the board in the camera when the TCP is at the (6,) UR pose ``tcp_pose``."""
        T_base_cam = pose_to_matrix(tcp_pose) @ self.T_tcp_cam
        return cast(np.ndarray, invert_transform(T_base_cam) @ self.T_base_board)

    def render(self, tcp_pose: object) -> np.ndarray:
        """(H, W, 3) uint8 BGR image the camera takes with the TCP at ``tcp_pose``."""
        return render_board_view(self.board, self.intrinsics, self.T_cam_board(tcp_pose),
                                 self._rng, self.noise_sigma, self.blur_sigma)


def default_cell(seed: int = 0, board: BoardSpec | None = None) -> SyntheticCell:
    """
    Return the cell of the tests and the demo.

    The default board flat on the table about (0.45, 0.0, 0.0) m, turned 10 deg about the
    vertical, face up; a ``T_tcp_cam`` near the shipped placeholder (7.5 cm to the side, 10 cm
    behind the cup tip) but a few millimetres and degrees off it; the lab frames' intrinsics.
    """
    board = board if board is not None else BoardSpec()
    T_tcp_cam = np.eye(4)
    T_tcp_cam[:3, :3] = _rotation_xyz_deg(1.5, -2.0, 3.0)
    T_tcp_cam[:3, 3] = (0.004, -0.078, -0.097)
    T_base_board = np.eye(4)
    # face up: board z (into the board) points down, board x along base x turned 10 deg
    T_base_board[:3, :3] = _rotation_xyz_deg(180.0, 0.0, 10.0)
    centre = np.array([0.45, 0.0, 0.0])
    T_base_board[:3, 3] = centre - T_base_board[:3, :3] @ board.centre_m
    return SyntheticCell(board, LAB_INTRINSICS, T_tcp_cam, T_base_board, seed=seed)
