"""
Hand-eye calibration of the wrist camera (``T_tcp_cam``) with a ChArUco board.

The ``moransac calibrate`` command.

* :mod:`~moransac_core.calibration.charuco`: :class:`BoardSpec`, the printable board
  (:func:`write_board_image`), :func:`detect_board`, :func:`estimate_board_pose`.
* :mod:`~moransac_core.calibration.views`: the views folder (``views.yaml``, the images,
  :class:`Intrinsics`): :func:`load_views`, :func:`write_views`.
* :mod:`~moransac_core.calibration.hand_eye`: :func:`detect_views`, :func:`solve_hand_eye`
  (``cv2.calibrateHandEye``, five solvers) and the per-view residuals, the rotation diversity
  check.
* :mod:`~moransac_core.calibration.capture`: :func:`calibration_poses` and
  :func:`capture_views`, moving a :class:`~moransac_core.robot.interface.Robot` through them.
* :mod:`~moransac_core.calibration.robot_yaml`: :func:`write_hand_eye` into
  ``config/robot.yaml``, in place.
* :mod:`~moransac_core.calibration.touch_off`: the touch-off check.
* :mod:`~moransac_core.calibration.synthetic`: boards rendered at known poses (tests, demo).
* :mod:`moransac_core.commands.calibrate`: the sub-commands (``moransac calibrate``).

OpenCV (``cv2.aruco``, 4.8 or later) is imported only where it is used.
"""

from moransac_core.calibration.capture import calibration_poses, capture_views
from moransac_core.calibration.charuco import (
    BoardSpec,
    detect_board,
    estimate_board_pose,
    write_board_image,
)
from moransac_core.calibration.hand_eye import (
    HAND_EYE_METHODS,
    CalibrationResult,
    MethodResult,
    Observation,
    ViewResidual,
    detect_views,
    rotation_diversity_warnings,
    solve_hand_eye,
)
from moransac_core.calibration.robot_yaml import hand_eye_from_matrix, write_hand_eye
from moransac_core.calibration.touch_off import (
    TouchOff,
    TouchOffResult,
    load_touch_off,
    run_touch_off,
)
from moransac_core.calibration.views import Intrinsics, Views, load_views, write_views

__all__ = [
    'HAND_EYE_METHODS',
    'BoardSpec',
    'CalibrationResult',
    'Intrinsics',
    'MethodResult',
    'Observation',
    'TouchOff',
    'TouchOffResult',
    'ViewResidual',
    'Views',
    'calibration_poses',
    'capture_views',
    'detect_board',
    'detect_views',
    'estimate_board_pose',
    'hand_eye_from_matrix',
    'load_touch_off',
    'load_views',
    'rotation_diversity_warnings',
    'run_touch_off',
    'solve_hand_eye',
    'write_board_image',
    'write_hand_eye',
    'write_views',
]
