"""
The ChArUco board: its description, a printable image, detection and its pose in the camera.

The board frame is OpenCV's (4.6 and later): the origin at the board's outer corner that is
top-left in :func:`board_image`, x along the ``squares_x`` squares (right in the image), y along
the ``squares_y`` squares (down in the image), z into the board (away from a camera that sees
its face). Chessboard corner ``k`` (the inner corners, row-major) lies at
``((k % (squares_x - 1) + 1) * square_m, (k // (squares_x - 1) + 1) * square_m, 0)``.

OpenCV is imported inside the functions that need it (:func:`require_cv2`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from moransac_core.config_checks import (
    build_dataclass,
    check_limits,
    fail,
    is_int,
    is_number,
    limited,
)
from moransac_core.errors import ConfigError, MoransacError

__all__ = [
    'ARUCO_DICTIONARIES',
    'BoardDetection',
    'BoardPose',
    'BoardSpec',
    'board_image',
    'detect_board',
    'estimate_board_pose',
    'project_points',
    'require_cv2',
    'write_board_image',
]

ARUCO_DICTIONARIES = {
    **{f'DICT_{bits}X{bits}_{size}': size
       for bits in (4, 5, 6, 7) for size in (50, 100, 250, 1000)},
    'DICT_ARUCO_ORIGINAL': 1024, 'DICT_APRILTAG_16h5': 30, 'DICT_APRILTAG_25h9': 35,
    'DICT_APRILTAG_36h10': 2320, 'DICT_APRILTAG_36h11': 587, 'DICT_ARUCO_MIP_36h12': 250,
}
"""The ArUco dictionaries OpenCV predefines, by name, with the number of markers in each."""


def require_cv2() -> Any:
    """Return ``cv2`` with ``cv2.aruco``, or raise MoransacError saying what to install."""
    try:
        import cv2
    except ImportError as error:
        raise MoransacError('hand-eye calibration needs OpenCV: pip install '
                            "'opencv-python-headless>=4.8'") from error
    if not hasattr(cv2, 'aruco') or not hasattr(cv2.aruco, 'CharucoDetector'):
        raise MoransacError(f'OpenCV {cv2.__version__} has no cv2.aruco.CharucoDetector; '
                            "hand-eye calibration needs 'opencv-python-headless>=4.8'")
    return cv2


@dataclass(frozen=True)
class BoardSpec:
    """
    A ChArUco board.

    A chessboard of ``squares_x`` by ``squares_y`` squares with an ArUco marker in each white
    square.

    Attributes
    ----------
    squares_x, squares_y : squares along the board's x and y axes (each >= 2).
    square_m : side of a chessboard square, metres (measure the print).
    marker_m : side of a marker, metres, less than ``square_m``.
    dictionary : the ArUco dictionary's name, e.g. ``'DICT_5X5_100'``.
    legacy_pattern : the pre-4.6 OpenCV layout (only differs for an even ``squares_y``; boards
        from calib.io and older OpenCV use it).

    """

    squares_x: int = limited(7, low=2, high=100, integer=True)
    squares_y: int = limited(5, low=2, high=100, integer=True)
    square_m: float = limited(0.030, low=0.0, high=1.0, low_open=True)
    marker_m: float = limited(0.022, low=0.0, high=1.0, low_open=True)
    dictionary: str = limited('DICT_5X5_100', choices=tuple(ARUCO_DICTIONARIES),
                              words='an ArUco dictionary name such as DICT_5X5_100')
    legacy_pattern: bool = False

    def __post_init__(self) -> None:
        check_limits(self)
        if not self.marker_m < self.square_m:
            fail(self, 'marker_m', f'a length in (0, square_m = {self.square_m}) m')
        needed = self.squares_x * self.squares_y // 2
        if needed > ARUCO_DICTIONARIES[self.dictionary]:
            fail(self, 'dictionary', f'one with at least {needed} markers for '
                 f'{self.squares_x} x {self.squares_y} squares')
        if not isinstance(self.legacy_pattern, bool):
            fail(self, 'legacy_pattern', 'true or false')
        object.__setattr__(self, 'square_m', float(self.square_m))
        object.__setattr__(self, 'marker_m', float(self.marker_m))

    @classmethod
    def from_dict(cls, values: object, where: str = 'board') -> BoardSpec:
        """Build a board from a mapping of its fields (unknown keys are an error)."""
        return cast(BoardSpec, build_dataclass(cls, values, where, prefix_config_errors=True))

    def to_dict(self) -> dict[str, Any]:
        """Return the fields as a plain mapping (for YAML and JSON)."""
        return asdict(self)

    @property
    def size_m(self) -> tuple[float, float]:
        """The board's width (x) and height (y), metres."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    @property
    def centre_m(self) -> np.ndarray:
        """(3,) the board's centre in the board frame."""
        return np.array([self.size_m[0] / 2, self.size_m[1] / 2, 0.0])

    @property
    def corner_count(self) -> int:
        """Number of chessboard (ChArUco) corners."""
        return (self.squares_x - 1) * (self.squares_y - 1)

    @property
    def corners_m(self) -> np.ndarray:
        """(N, 3) every ChArUco corner in the board frame, indexed by corner id."""
        k = np.arange(self.corner_count)
        per_row = self.squares_x - 1
        return np.stack([(k % per_row + 1) * self.square_m, (k // per_row + 1) * self.square_m,
                         np.zeros(len(k))], axis=1)

    def corner_m(self, corner_id: int) -> np.ndarray:
        """(3,) corner ``corner_id`` in the board frame; ConfigError if there is none."""
        if not (is_int(corner_id) and 0 <= corner_id < self.corner_count):
            raise ConfigError(f'corner id {corner_id!r} is not on the board: ids run 0 to '
                              f'{self.corner_count - 1}')
        return cast(np.ndarray, self.corners_m[corner_id])

    def cv_board(self) -> Any:
        """Return the ``cv2.aruco.CharucoBoard`` of this description."""
        cv2 = require_cv2()
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        board = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m,
                                       self.marker_m, dictionary)
        if self.legacy_pattern:
            board.setLegacyPattern(True)
        return board

    def describe(self) -> str:
        """One line: squares, sizes, dictionary."""
        width, height = self.size_m
        return (f'{self.squares_x} x {self.squares_y} squares of {self.square_m * 1000:g} mm, '
                f'markers {self.marker_m * 1000:g} mm, {self.dictionary}: '
                f'{width * 1000:g} x {height * 1000:g} mm')


def board_image(spec: BoardSpec, pixels_per_square: int, margin_px: int = 0) -> np.ndarray:
    """
    Return the board drawn with exactly ``pixels_per_square`` pixels a square.

    Parameters
    ----------
    spec : the board.
    pixels_per_square : side of a square in pixels (the image is ``squares * this`` plus the
        margins each way).
    margin_px : white margin on every side.

    Returns
    -------
    (H, W) uint8 image, white paper and black squares and markers; pixel ``(i, j)`` (row,
    column) covers board points ``x in [j - margin, j - margin + 1) / ppm`` (``ppm`` the pixels
    a metre), likewise ``y`` with ``i``.

    """
    if not (is_int(pixels_per_square) and pixels_per_square >= 8):
        raise ConfigError(f'pixels_per_square must be an int >= 8, got {pixels_per_square!r}')
    if not (is_int(margin_px) and margin_px >= 0):
        raise ConfigError(f'margin_px must be an int >= 0, got {margin_px!r}')
    width = spec.squares_x * pixels_per_square
    height = spec.squares_y * pixels_per_square
    inner = spec.cv_board().generateImage((width, height), marginSize=0, borderBits=1)
    out = np.full((height + 2 * margin_px, width + 2 * margin_px), 255, dtype=np.uint8)
    out[margin_px:margin_px + height, margin_px:margin_px + width] = inner
    return out


def write_board_image(spec: BoardSpec, path: str | Path, dpi: float = 300.0,
                      margin_mm: float = 10.0) -> str:
    """
    Write a printable PNG of the board (its resolution stored in the file) and say its size.

    A square is rounded to a whole number of pixels at ``dpi``, so the printed square is
    ``round(square_m * dpi / 0.0254) / dpi`` inches; the returned line states the sizes to
    expect on paper (print at 100 %, no fit-to-page, and measure a square: ``square_m`` in
    the views' ``board`` must be the measured size).

    Returns
    -------
    One line describing the file: pixels, dpi, board and paper size in millimetres.

    """
    from PIL import Image

    if not (is_number(dpi) and 50 <= dpi <= 2400):
        raise ConfigError(f'dpi must be a number in [50, 2400], got {dpi!r}')
    if not (is_number(margin_mm) and 0 <= margin_mm <= 100):
        raise ConfigError(f'margin must be in [0, 100] mm, got {margin_mm!r}')
    pixels_per_m = dpi / 0.0254
    per_square = round(spec.square_m * pixels_per_m)
    if per_square < 8:
        raise ConfigError(f'{dpi:g} dpi gives {per_square} px per {spec.square_m * 1000:g} mm '
                          'square; use a higher dpi')
    margin_px = round(margin_mm / 1000 * pixels_per_m)
    image = board_image(spec, per_square, margin_px)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        Image.fromarray(image).save(path, dpi=(dpi, dpi))
    except (ValueError, KeyError) as error:  # an unknown file extension
        raise ConfigError(f'{path}: cannot write the board image ({error})') from error
    square_mm = per_square / pixels_per_m * 1000
    height_px, width_px = image.shape
    return (f'{path}: {width_px} x {height_px} px at {dpi:g} dpi = '
            f'{width_px / pixels_per_m * 1000:.1f} x {height_px / pixels_per_m * 1000:.1f} mm '
            f'with the margin; board {spec.squares_x * square_mm:.1f} x '
            f'{spec.squares_y * square_mm:.1f} mm, squares {square_mm:.2f} mm, markers '
            f'{square_mm * spec.marker_m / spec.square_m:.2f} mm ({spec.dictionary}); print at '
            '100 % and measure a square')


@dataclass(frozen=True)
class BoardDetection:
    """
    The ChArUco corners found in one image.

    Attributes
    ----------
    corners_px : (N, 2) sub-pixel image positions ``(u, v)``.
    ids : (N,) their corner ids (rows of :attr:`BoardSpec.corners_m`).
    markers : number of ArUco markers found.

    """

    corners_px: np.ndarray
    ids: np.ndarray
    markers: int


def detect_board(image: np.ndarray, spec: BoardSpec, board: Any = None) -> BoardDetection:
    """
    Find the board's ChArUco corners in ``image``.

    Parameters
    ----------
    image : (H, W) grey or (H, W, 3) BGR uint8 image.
    spec : the board.
    board : its ``cv2.aruco.CharucoBoard`` when the caller already made one.

    Returns
    -------
    The corners found, possibly none (``len(ids) == 0``).

    """
    cv2 = require_cv2()
    board = spec.cv_board() if board is None else board
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    corners, ids, marker_corners, marker_ids = cv2.aruco.CharucoDetector(board).detectBoard(
        grey)
    markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or corners is None or len(ids) == 0:
        return BoardDetection(np.zeros((0, 2)), np.zeros(0, dtype=int), markers)
    corners = np.asarray(corners, dtype=np.float32).reshape(-1, 2)
    marker_points = (np.concatenate([np.asarray(m, dtype=np.float32).reshape(-1, 2)
                                     for m in marker_corners]) if markers else None)
    return BoardDetection(_refine_corners(cv2, grey, corners, marker_points),
                          np.asarray(ids, dtype=int).ravel(), markers)


def _refine_corners(cv2: Any, grey: np.ndarray, corners: np.ndarray,
                    marker_points: np.ndarray | None) -> np.ndarray:
    """
    (N, 2) the saddle points of the chessboard near ``corners``, by ``cornerSubPix`` again.

    OpenCV's ChArUco detector shifts its refined corners by +0.5 px in x and y in releases
    before opencv/opencv#28380 (4.8.1 measured: the board 0.3 mm off at 0.4 m). ``cornerSubPix``
    converges to the saddle whatever its start, so the corners are refined once more here,
    with a window kept inside the white gap between each corner and its nearest marker corner,
    which makes the result the same on every OpenCV version.
    """
    out = corners.astype(np.float32).copy()
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    for i, corner in enumerate(corners):
        if marker_points is not None and len(marker_points):
            gap = float(np.min(np.linalg.norm(marker_points - corner, axis=1)))
        else:
            gap = 8.0
        half = int(min(5, math.floor(0.5 * gap)))
        if half < 2:
            continue
        point = out[i:i + 1].reshape(1, 1, 2)
        out[i] = cv2.cornerSubPix(grey, point, (half, half), (-1, -1), criteria).reshape(2)
    return out.astype(float)


@dataclass(frozen=True)
class BoardPose:
    """
    The board's pose in the camera from one view's corners.

    Attributes
    ----------
    T_cam_board : (4, 4) maps board-frame points into the camera optical frame.
    rms_px : RMS reprojection error of the corners under this pose, pixels.

    """

    T_cam_board: np.ndarray
    rms_px: float


def _check_spread(points: np.ndarray) -> None:
    centred = points[:, :2] - points[:, :2].mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    if len(singular) < 2 or singular[1] < 1e-6 * max(1.0, float(singular[0])):
        raise ConfigError('the corners found lie on one line; the board pose is undefined')


def project_points(T_cam_obj: np.ndarray, points: np.ndarray, K: np.ndarray,
                   distortion: np.ndarray | None = None) -> np.ndarray:
    """
    Project (N, 3) points of an object frame into the image.

    Parameters
    ----------
    T_cam_obj : (4, 4) the object frame in the camera optical frame.
    points : (N, 3) object-frame points.
    K : (3, 3) camera matrix.
    distortion : OpenCV distortion coefficients, or None for none.

    Returns
    -------
    (N, 2) pixel positions ``(u, v)``.

    """
    cv2 = require_cv2()
    rvec, _ = cv2.Rodrigues(np.asarray(T_cam_obj[:3, :3], dtype=float))
    dist = np.zeros(5) if distortion is None else np.asarray(distortion, dtype=float)
    pixels, _ = cv2.projectPoints(np.asarray(points, dtype=float).reshape(-1, 1, 3), rvec,
                                  np.asarray(T_cam_obj[:3, 3], dtype=float), K, dist)
    return cast(np.ndarray, pixels.reshape(-1, 2))


def estimate_board_pose(detection: BoardDetection, spec: BoardSpec, K: np.ndarray,
                        distortion: np.ndarray | None = None) -> BoardPose:
    """
    Estimate the board's pose from its corners.

    ``solvePnP`` (IPPE, for a plane) refined by ``SOLVEPNP_ITERATIVE`` (Levenberg-Marquardt from
    that guess).

    Parameters
    ----------
    detection : at least 4 corners, not all on one line.
    spec : the board.
    K : (3, 3) camera matrix of the image.
    distortion : its OpenCV distortion coefficients (None: none).

    Raises
    ------
    ConfigError : too few or collinear corners, or no solution in front of the camera.

    """
    cv2 = require_cv2()
    if len(detection.ids) < 4:
        raise ConfigError(f'{len(detection.ids)} ChArUco corners; a board pose needs 4')
    object_points = spec.corners_m[detection.ids]
    _check_spread(object_points)
    image_points = detection.corners_px.reshape(-1, 1, 2).astype(np.float64)
    obj = object_points.reshape(-1, 1, 3).astype(np.float64)
    dist = np.zeros(5) if distortion is None else np.asarray(distortion, dtype=float)
    ok, rvec, tvec = cv2.solvePnP(obj, image_points, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise ConfigError('solvePnP found no board pose')
    ok, rvec, tvec = cv2.solvePnP(obj, image_points, K, dist, rvec, tvec,
                                  useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ConfigError('solvePnP could not refine the board pose')
    T = np.eye(4)
    T[:3, :3], _ = cv2.Rodrigues(rvec)
    T[:3, 3] = np.asarray(tvec, dtype=float).ravel()
    if not (np.all(np.isfinite(T)) and T[2, 3] > 0):
        raise ConfigError('solvePnP put the board behind the camera')
    error = project_points(T, object_points, K, dist) - detection.corners_px
    rms = math.sqrt(float(np.mean(np.sum(error**2, axis=1))))
    return BoardPose(T, rms)
