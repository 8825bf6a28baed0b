r"""
Capture the hand-eye calibration views of a ChArUco board with the arm.

The ``calibrate_capture`` tool (``ros2 run moransac_ros calibrate_capture``): moves the arm
through calibration poses and takes a colour frame of the ChArUco board at each, writing the
views folder that ``moransac calibrate solve`` reads.

.. code-block:: sh

    ros2 run moransac_ros calibrate_capture --ros-args -p out:=views \
        -p board_centre:=[0.45,0.0,0.0] [-p poses_file:=poses.yaml] [-p n:=12] \
        [-p dry_run:=false] --params-file config/robot.yaml

Topics: subscribes to the RealSense colour image and its camera_info (:class:`RgbdTopics`'
names, remappable; ``reliability`` reliable by default: Fast DDS drops most large images
best-effort) and keeps the newest of each with the time it arrived.

The robot is the grasp planner's, built the same way (:func:`setup_from_params`,
:func:`make_robot`) from the same parameters (``dry_run``, ``robot.*``, ``safety.*``,
``pick.*``, ``hand_eye.*``). ``config/robot.yaml`` is keyed ``/**``, so ROS applies it to
this node as to the grasp planner (``--params-file config/robot.yaml``; a later ``-p``
overrides it, an earlier one does not: put the file first). Their defaults come from the
robot YAML too: ``robot_config``, else the last ``--params-file`` with a robot section
(``/**`` or, in older files, ``grasp_planner``, holding a robot group), else
:class:`RobotSetup`'s.

The poses: ``poses_file`` (a YAML list of ``[x, y, z, rx, ry, rz]``, or ``poses:`` holding
one, as ``moransac calibrate poses`` and this tool's dry run print), else
:func:`calibration_poses` around ``board_centre`` (base frame) aimed through ``hand_eye``.

With ``dry_run`` (the default) every pose and every move from the current TCP pose is
checked and the poses are printed; nothing moves and no image is taken. Otherwise the
capture (:func:`capture_views`) runs on a worker thread while the main thread spins the
subscriptions: at each pose, after ``settle_s``, it takes the first frame that arrived
``grab_margin_s`` or more after it asked (``grab_timeout_s`` at most). Ctrl-C (or SIGTERM)
stops the arm at once; any error stops it too; the robot is closed either way, and the views
taken so far stay in ``out``. The last line printed is the ``moransac calibrate solve``
command to run next. Exit status: 0 done, 1 an error (one line), 130 interrupted.
"""

from __future__ import annotations

import array
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import CameraInfo, Image

from moransac_core.calibration.capture import (
    calibration_poses,
    capture_views,
    check_capture_plan,
)
from moransac_core.calibration.charuco import BoardSpec
from moransac_core.calibration.views import VIEWS_FILE, Intrinsics, load_views
from moransac_core.config_checks import is_number
from moransac_core.errors import ConfigError, MoransacError
from moransac_core.io.bag import RgbdTopics
from moransac_core.robot import RobotError, RobotSetup, load_robot_config, make_robot
from moransac_core.robot.interface import Robot
from moransac_ros.conversions import (
    ConversionError,
    camera_info_to_intrinsics,
    image_to_numpy,
    rgb_from_image,
)
from moransac_ros.grasp_planner import grasp_planner_specs, setup_from_params
from moransac_ros.params import (
    ParamSpec,
    dataclass_from_params,
    declare_parameters,
    specs_from_dataclass,
)
from moransac_ros.qos import RELIABILITY, input_qos
from moransac_ros.runner import run_node

__all__ = ['CalibrateCaptureNode', 'CaptureInterruptedError', 'calibrate_capture_specs',
           'detector_image', 'intrinsics_from_camera_info', 'load_poses_file', 'main',
           'robot_params_file', 'run']

NODE_NAME = 'calibrate_capture'
SPIN_PERIOD_S = 0.05
INTERRUPTED = 130
"""Exit status after Ctrl-C or SIGTERM."""
ROBOT_GROUPS = ('robot', 'safety', 'pick', 'hand_eye')
"""The grasp planner's parameter groups that make the robot (with ``dry_run``)."""
_OPENCV_MODELS = ('plumb_bob', 'rational_polynomial')


class CaptureInterruptedError(MoransacError):
    """Ctrl-C or SIGTERM during the capture."""


def calibrate_capture_specs(robot: RobotSetup | None = None) -> list[ParamSpec]:
    """
    Every parameter of the node but ``board_centre`` (declared on its own, untyped).

    Parameters
    ----------
    robot : the defaults of ``dry_run`` and the ``robot.*``, ``safety.*``, ``pick.*`` and
        ``hand_eye.*`` parameters (the robot YAML's); None: :class:`RobotSetup`'s.

    """
    board = specs_from_dataclass('board', BoardSpec, read_only=True)
    return [
        ParamSpec('out', '', 'Views folder to write (views.yaml, intrinsics.json, '
                  'view_000.png, ...).', read_only=True),
        ParamSpec('overwrite', False, 'Write into an out folder that already holds a '
                  f'{VIEWS_FILE} (its images are replaced).', read_only=True),
        ParamSpec('poses_file', '', 'YAML list of TCP poses [x, y, z, rx, ry, rz] (base frame), '
                  'or poses: holding one (what moransac calibrate poses prints); empty: '
                  'propose n poses around board_centre.', read_only=True),
        ParamSpec('n', 12, 'Number of poses proposed around board_centre.', 3, 200,
                  read_only=True),
        ParamSpec('distance_m', 0.40, 'Camera to board centre, on average, of the proposed '
                  'poses.', 0.05, 2.0, read_only=True),
        ParamSpec('speed_m_s', 0.10, 'Speed of every move (safety.* caps it).', 0.0, 10.0,
                  read_only=True),
        ParamSpec('accel_m_s2', 0.30, 'Acceleration of every move (safety.* caps it).',
                  0.0, 100.0, read_only=True),
        ParamSpec('settle_s', 1.0, 'Wait after each move before asking for a frame '
                  '(vibration, auto exposure).', 0.0, 60.0, read_only=True),
        ParamSpec('grab_margin_s', 0.1, 'A view takes the first frame that arrived this long '
                  'after it was asked for (more than the camera latency).', 0.0, 10.0,
                  read_only=True),
        ParamSpec('grab_timeout_s', 5.0, 'Give up (stop, error) when no such frame arrives '
                  'within this.', 0.1, 600.0, read_only=True),
        ParamSpec('camera_timeout_s', 10.0, 'Wait this long at the start for camera_info and '
                  'a first colour frame (an error unless dry_run).', 0.1, 600.0,
                  read_only=True),
        ParamSpec('reliability', 'reliable', 'Reliability of the camera subscriptions '
                  '(qos_overrides.<topic>.subscription.* take precedence).',
                  choices=tuple(RELIABILITY), read_only=True),
        ParamSpec('robot_config', '', 'Robot YAML (/**: {ros__parameters: ...}) whose '
                  'values are the defaults of dry_run, robot.*, safety.*, pick.* and '
                  'hand_eye.*; empty: the last --params-file that is a robot YAML.',
                  read_only=True),
        *board,
        *_robot_specs(robot if robot is not None else RobotSetup()),
    ]


def _robot_specs(setup: RobotSetup) -> list[ParamSpec]:
    sections = {'robot': setup.driver, 'safety': setup.safety, 'pick': setup.pick,
                'hand_eye': setup.hand_eye}
    specs = []
    for spec in grasp_planner_specs():
        group, _, name = spec.name.partition('.')
        if spec.name == 'dry_run':
            value: Any = setup.driver.dry_run
            spec = replace(spec, description='Plan and check every pose and print them, but '
                           'move nothing and take no image. Set false, on purpose, to move the '
                           'arm and capture.')
        elif group in ROBOT_GROUPS:
            value = getattr(sections[group], name)
        else:
            continue
        if isinstance(spec.default, tuple):
            value = tuple(float(v) for v in value)
        elif isinstance(spec.default, float) and not isinstance(value, bool):
            value = float(value)
        specs.append(replace(spec, default=value))
    return specs


def robot_params_file(argv: Sequence[str]) -> str | None:
    """
    Return the last ``--params-file`` of ``argv``'s ``--ros-args`` that is a robot YAML.

    The last ``--params-file`` of ``argv``'s ``--ros-args`` that is a robot YAML (a ``/**``
    or ``grasp_planner`` section whose parameters hold ``dry_run`` or a robot group), or None.
    """
    from moransac_core.io.yaml_files import read_yaml

    found, ros, tokens = None, False, iter(argv)
    for token in tokens:
        if token == '--ros-args':
            ros = True
        elif token == '--':
            ros = False
        elif ros and token == '--params-file':
            path = next(tokens, '')
            values = read_yaml(path, 'a --params-file') if path else None
            if _is_robot_yaml(values):
                found = path
    return found


def _is_robot_yaml(values: object) -> bool:
    """Whether a parameter file's YAML is a robot config (what :func:`load_robot_config` reads)."""
    if not isinstance(values, dict):
        return False
    for key in ('/**', 'grasp_planner'):
        section = values.get(key)
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        if isinstance(params, dict) and set(params) & {'dry_run', *ROBOT_GROUPS}:
            return True
    return False


def load_poses_file(path: str | Path) -> np.ndarray:
    """
    Load the (n, 6) TCP poses of a YAML poses file.

    The (n, 6) TCP poses of a YAML list (or of its ``poses:`` key); ConfigError (one line)
    when it is not 3 or more poses of 6 finite numbers.
    """
    from moransac_core.io.yaml_files import read_yaml

    values = read_yaml(path, 'the calibration poses')
    if isinstance(values, dict) and list(values) == ['poses']:
        values = values['poses']
    if not isinstance(values, list):
        raise ConfigError(f'{path}: expected a list of poses [x, y, z, rx, ry, rz] (or poses: '
                          'holding one)')
    for i, pose in enumerate(values):
        if not (isinstance(pose, list) and len(pose) == 6 and all(is_number(v) for v in pose)):
            raise ConfigError(f'{path}: pose {i} must be 6 finite numbers [x, y, z, rx, ry, '
                              f'rz], got {pose!r}')
    if len(values) < 3:
        raise ConfigError(f'{path}: {len(values)} poses; the solve needs 3 at least (10 to 20 '
                          'are good)')
    return np.asarray(values, dtype=float)


def detector_image(msg: Image) -> np.ndarray:
    """
    Return the colour image as the board detector takes it.

    The colour image as the board detector takes it: (H, W, 3) uint8 BGR (rgb8, bgr8) or
    (H, W) grey (mono8); ConversionError for another encoding.
    """
    if msg.encoding in ('bgr8', 'mono8'):
        return image_to_numpy(msg)
    if msg.encoding != 'rgb8':
        raise ConversionError(f'colour image must be rgb8, bgr8 or mono8, got '
                              f'{msg.encoding!r}')
    return np.ascontiguousarray(rgb_from_image(msg)[..., ::-1])


def intrinsics_from_camera_info(msg: CameraInfo, image_shape: tuple[int, ...],
                                ) -> tuple[Intrinsics, str | None]:
    """
    Return the :class:`Intrinsics` of a camera_info, and a note on ignored distortion.

    The :class:`Intrinsics` of a camera_info and the colour images' (H, W[, C]) shape, and a
    note when its distortion is ignored (a model OpenCV does not use).

    Raises
    ------
    ConversionError : an unusable ``k``, or a size other than the images'.

    """
    K = camera_info_to_intrinsics(msg)
    height, width = int(image_shape[0]), int(image_shape[1])
    if (int(msg.height), int(msg.width)) not in ((0, 0), (height, width)):
        raise ConversionError(f'camera_info is {msg.width}x{msg.height}, the colour images '
                              f'{width}x{height}')
    d = [float(v) for v in msg.d]
    distortion: tuple[float, ...] = ()
    note = None
    if any(v != 0.0 for v in d):
        if msg.distortion_model in _OPENCV_MODELS and len(d) in (4, 5, 8, 12, 14):
            distortion = tuple(d)
        else:
            note = (f'camera_info distortion model {msg.distortion_model!r} with '
                    f'{len(d)} coefficients is not for OpenCV: ignored (edit intrinsics.json '
                    'if the lens needs one)')
    try:
        return Intrinsics(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2], distortion), note
    except ConfigError as error:
        raise ConversionError(f'camera_info: {error}') from error


class _Latest:
    """The newest message of a topic and the monotonic time it arrived."""

    def __init__(self) -> None:
        self._changed = threading.Condition()
        self._msg: Any = None
        self._arrived_s = -np.inf

    def put(self, msg: Any) -> None:
        with self._changed:
            self._msg, self._arrived_s = msg, time.monotonic()
            self._changed.notify_all()

    def wait(self, after_s: float, timeout_s: float, stop: threading.Event) -> Any:
        """Return the newest message that arrived after ``after_s`` (None after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while self._arrived_s <= after_s:
                left = deadline - time.monotonic()
                if stop.is_set():
                    raise CaptureInterruptedError('interrupted')
                if left <= 0:
                    return None
                self._changed.wait(min(left, 0.1))
            return self._msg


class CalibrateCaptureNode(Node):
    """Colour frames in, the calibration views out; see the module docstring."""

    def __init__(self, robot_file: str | None = None, **node_options: Any) -> None:
        """
        Create the node.

        ``robot_file``: the robot YAML found among the ``--params-file`` arguments (see
        :func:`robot_params_file`); ``node_options`` go to :class:`rclpy.node.Node`.
        """
        super().__init__(NODE_NAME, **node_options)
        config = declare_parameters(self, [p for p in calibrate_capture_specs()
                                           if p.name == 'robot_config'])['robot_config']
        self.robot_file = config or robot_file
        defaults = load_robot_config(self.robot_file) if self.robot_file else None
        values = declare_parameters(self, [p for p in calibrate_capture_specs(defaults)
                                           if p.name != 'robot_config'])
        self._values = values
        centre = self.declare_parameter('board_centre', None, ParameterDescriptor(
            description="The board's centre [x, y, z] in the base frame, metres (jog the cup "
            'tip onto it and read the pendant); not with poses_file.', dynamic_typing=True,
            read_only=True)).value
        if not values['out']:
            raise ConfigError('no views folder given: pass -p out:=DIR')
        self.out = Path(values['out']).resolve()
        if (self.out / VIEWS_FILE).exists() and not values['overwrite']:
            raise ConfigError(f'{self.out / VIEWS_FILE} exists: choose another out, or pass '
                              '-p overwrite:=true to replace its views')
        self.board = dataclass_from_params('board', BoardSpec, values)
        self.setup = setup_from_params(values)
        self.dry_run = self.setup.driver.dry_run
        self.poses = self._poses(values, centre)
        relative = RgbdTopics().relative()  # in the node's namespace, remappable with -r
        self._color, self._info = _Latest(), _Latest()
        self._interrupted = threading.Event()
        self._robot = make_robot(self.setup)
        qos = input_qos(values['reliability'])
        overrides = QoSOverridingOptions.with_default_policies()
        self.create_subscription(Image, relative.color, self._color.put, qos,
                                 qos_overriding_options=overrides)
        self.create_subscription(CameraInfo, relative.camera_info, self._info.put, qos,
                                 qos_overriding_options=overrides)
        self.topics = RgbdTopics(*(self.resolve_topic_name(name) for name in (
            relative.color, relative.depth, relative.camera_info)), relative.frame_id)
        """The camera topics as subscribed: resolved in the namespace, remaps applied."""
        driver = self.setup.driver
        where = f' at {driver.ip}' if driver.backend != 'sim' else ''
        self.get_logger().info(
            f'{len(self.poses)} calibration poses; robot {driver.backend}{where} '
            f'(robot config: {self.robot_file or "none, the defaults"}); colour '
            f'{self.topics.color}, camera_info {self.topics.camera_info} '
            f'({values["reliability"]})')

    @property
    def robot(self) -> Robot:
        """The robot the capture moves (not connected before :func:`run`)."""
        return self._robot

    def _poses(self, values: dict[str, Any], centre: object) -> np.ndarray:
        if values['poses_file']:
            if centre is not None:
                raise ConfigError('give board_centre or poses_file, not both')
            return load_poses_file(values['poses_file'])
        if centre is None:
            raise ConfigError('no poses: pass -p board_centre:=[x,y,z] (base frame, metres) or '
                              '-p poses_file:=poses.yaml')
        items = list(centre) if isinstance(centre, (list, tuple, array.array)) else []
        if not (len(items) == 3 and all(is_number(v) for v in items)):
            raise ConfigError(f'board_centre must be 3 numbers [x, y, z], got {centre!r}')
        return calibration_poses([float(v) for v in items], values['n'],
                                 distance_m=values['distance_m'],
                                 T_tcp_cam=self.setup.hand_eye.T_tcp_cam,
                                 safety=self.setup.safety)

    # -- the capture, on the worker thread ------------------------------------------------

    def interrupt(self) -> None:
        """Stop the capture (from any thread): the move in progress stops, nothing follows."""
        self._interrupted.set()
        self._robot.request_stop()

    def capture(self) -> int:
        """Check, then capture (or, in dry run, print) the views; return the exit status."""
        log = self.get_logger()
        n = len(self.poses)
        values = self._values
        if self.dry_run:
            log.warning(f'DRY RUN: the {n} poses are planned and checked; nothing moves and no '
                        'image is taken (-p dry_run:=false to capture)')
        else:
            log.warning(f'THE ARM WILL MOVE through {n} calibration poses at '
                        f'{values["speed_m_s"]} m/s: keep clear of it; Ctrl-C stops it')
        moving = False
        try:
            intrinsics = self._camera()
            self._robot.connect()
            self._robot.clear_stop()
            targets = check_capture_plan(self._robot.tcp_pose(), self.poses, self.setup.safety,
                                         values['speed_m_s'], values['accel_m_s2'])
            if self.dry_run:
                return self._print_plan(targets)
            log.warning(f'moving: {n} views into {self.out}')
            moving = True
            capture_views(self._robot, self._grabber(n), targets, self.out, self.board,
                          intrinsics, safety=self.setup.safety, speed_m_s=values['speed_m_s'],
                          accel_m_s2=values['accel_m_s2'], settle_s=values['settle_s'],
                          progress=False)
        except CaptureInterruptedError:
            log.warning(f'interrupted (Ctrl-C); {self._stop_arm(moving)}')
            return INTERRUPTED
        except (MoransacError, ConversionError) as error:
            message = str(error).strip().splitlines()[0] if str(error).strip() else \
                type(error).__name__
            if self._interrupted.is_set():  # a move stopped by Ctrl-C
                log.warning(f'interrupted (Ctrl-C): {message}; {self._stop_arm(moving)}')
                return INTERRUPTED
            log.error(f'{message}; {self._stop_arm(moving)}')
            return 1
        except Exception as error:  # a bug: still stop the arm, and say where
            log.error(f'{type(error).__name__}: {error}; {self._stop_arm(moving)}\n'
                      f'{traceback.format_exc()}')
            return 1
        finally:
            self._robot.close()
        log.info(f'{n} views in {self.out}')
        print(f'next: moransac calibrate solve {self.out} --json {self.out / "result.json"}',
              flush=True)
        return 0

    def _stop_arm(self, moving: bool) -> str:
        """Stop the arm after an error or interrupt once it may have moved; say what is left."""
        if not moving:
            return 'nothing moved'
        try:
            self._robot.stop()
        except RobotError as error:
            return f'stopping the arm failed ({error}): STOP IT ON THE PENDANT'
        try:
            kept = len(load_views(self.out).entries)
        except ConfigError:
            kept = 0
        return f'the arm is stopped; {kept} views kept in {self.out}'

    def _camera(self) -> Intrinsics | None:
        """Wait for camera_info and a colour frame; their intrinsics (None in a dry run)."""
        timeout_s = self._values['camera_timeout_s']
        deadline = time.monotonic() + timeout_s
        info = self._info.wait(-np.inf, timeout_s, self._interrupted)
        color = self._color.wait(-np.inf, max(0.0, deadline - time.monotonic()),
                                 self._interrupted)
        missing = [topic for topic, msg in ((self.topics.camera_info, info),
                                            (self.topics.color, color)) if msg is None]
        try:
            if missing:
                raise ConfigError(f'no message on {" or ".join(missing)} within {timeout_s:g} '
                                  's (is the RealSense driver running? remap with -r '
                                  f'{missing[0]}:=...)')
            intrinsics, note = intrinsics_from_camera_info(info, detector_image(color).shape)
        except (ConfigError, ConversionError) as error:
            if not self.dry_run:
                raise
            self.get_logger().warning(f'{error}: a capture would stop here')
            return None
        if note is not None:
            self.get_logger().warning(note)
        self.get_logger().info(
            f'camera: {intrinsics.width}x{intrinsics.height}, fx {intrinsics.fx:.1f} fy '
            f'{intrinsics.fy:.1f} cx {intrinsics.cx:.1f} cy {intrinsics.cy:.1f}, '
            f'{color.encoding}')
        return intrinsics

    def _grabber(self, n: int) -> Callable[[], np.ndarray]:
        margin, timeout_s = self._values['grab_margin_s'], self._values['grab_timeout_s']
        count = [0]

        def grab_image() -> np.ndarray:
            count[0] += 1
            asked = time.monotonic()
            msg = self._color.wait(asked + margin, margin + timeout_s, self._interrupted)
            if msg is None:
                raise ConfigError(f'view {count[0]} of {n}: no colour frame on '
                                  f'{self.topics.color} within {timeout_s:g} s')
            image = detector_image(msg)
            pose = np.round(self._robot.tcp_pose(), 4).tolist()
            self.get_logger().info(f'view {count[0]} of {n} at {pose}, frame '
                                   f'{time.monotonic() - asked:.2f} s after asking')
            return image

        return grab_image

    def _print_plan(self, targets: np.ndarray) -> int:
        for i, pose in enumerate(targets):
            self.get_logger().info(f'pose {i + 1} of {len(targets)}: '
                                   f'{np.round(pose, 4).tolist()} (checked)')
        print(f'# {len(targets)} calibration poses, checked against the safety envelope from '
              'the current TCP pose (usable as a poses_file)')
        print('poses:')
        for pose in targets:
            print('  - [' + ', '.join(f'{v:.4f}' for v in pose) + ']')
        self.get_logger().warning(f'DRY RUN done: {len(targets)} poses checked; nothing moved, '
                                  'no image taken')
        print('next: the same command with -p dry_run:=false to capture, then moransac '
              f'calibrate solve {self.out}', flush=True)
        return 0

    def close(self) -> None:
        """Stop the capture if it runs, and close the robot."""
        self._interrupted.set()
        self._robot.close()


def run(node: CalibrateCaptureNode) -> int:
    """
    Run the capture on a worker thread while this thread spins the node.

    Run the capture on a worker thread while this thread spins the node; return the exit
    status. Ctrl-C and SIGTERM (in the main thread) stop the arm and end the capture.
    """
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    status: list[int] = []
    worker = threading.Thread(target=lambda: status.append(node.capture()),
                              name='calibrate-capture', daemon=True)
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, lambda *_: node.interrupt())
    try:
        worker.start()
        while worker.is_alive() and rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
        if worker.is_alive():  # the context was shut down under us
            node.interrupt()
            worker.join(timeout=30.0)
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        executor.remove_node(node)
        executor.shutdown()
    return status[0] if status else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run moransac_ros calibrate_capture``."""
    args = argv if argv is not None else sys.argv

    def make() -> CalibrateCaptureNode:
        return CalibrateCaptureNode(robot_params_file(args))

    return run_node(NODE_NAME, make, run, argv=args)


if __name__ == '__main__':
    sys.exit(main())
