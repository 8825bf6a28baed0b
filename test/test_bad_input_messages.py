"""
Bad ROS input to the nodes: malformed messages into the segmenter's worker and the
grasp_planner's cloud callback (in-process, one node each for every case), and bad parameters
at startup (one subprocess runs every case through ``run_node``, as ``main()`` does).

A node logs and keeps running on a bad message; a bad parameter gives one ``cannot start``
line and exit status 1 (see docs/BAD_INPUT.md). The DDS runs are in test_ros_nodes.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame, feed_segmenter, in_process_segmenter
from sensor_msgs.msg import CameraInfo, PointField

from moransac_ros.conversions import LABELLED_CLOUD_DTYPE, array_to_pointcloud2, numpy_to_image

ROOT = Path(__file__).resolve().parents[1]


def _domain(offset: int) -> int:
    return 10 + (os.getpid() * 7 + offset) % 90


# --------------------------------------------------------------------------- segmenter


def _frame_messages(frame) -> tuple:
    color = numpy_to_image(frame.rgb, 'rgb8')
    depth = numpy_to_image(np.round(frame.depth_m * 1000).astype(np.uint16), '16UC1')
    info = CameraInfo(height=frame.shape[0], width=frame.shape[1],
                      k=frame.K.reshape(-1).tolist())
    return color, depth, info


def _bad_segmenter_inputs() -> dict[str, tuple]:
    frame = analytic_frame(48, 64)
    cases = {}

    def case(name: str, change) -> None:
        color, depth, info = _frame_messages(frame)
        cases[name] = change(color, depth, info) or (color, depth, info)

    case('zero-size colour', lambda c, d, i: (numpy_to_image(np.zeros((0, 0, 3), np.uint8),
                                                             'rgb8'), d, i))
    case('step too small', lambda c, d, i: setattr(c, 'step', 10))
    case('data shorter than step x height', lambda c, d, i: setattr(c, 'data',
                                                                    bytes(c.data)[:-7]))
    case('colour encoding mono8', lambda c, d, i: (numpy_to_image(frame.rgb[..., 0], 'mono8'),
                                                   d, i))
    case('unknown encoding', lambda c, d, i: setattr(d, 'encoding', 'yuv422'))
    case('depth encoding rgb8', lambda c, d, i: (c, c, i))
    case('depth size mismatch', lambda c, d, i: (c, numpy_to_image(
        np.ones((4, 4), np.uint16), '16UC1'), i))
    case('camera_info zero K', lambda c, d, i: setattr(i, 'k', [0.0] * 9))
    case('camera_info NaN K', lambda c, d, i: setattr(i, 'k', [float('nan')] * 9))
    case('camera_info size mismatch', lambda c, d, i: setattr(i, 'width', 640))
    case('depth all NaN (32FC1)', lambda c, d, i: (c, numpy_to_image(
        np.full(frame.shape, np.nan, np.float32), '32FC1'), i))
    case('depth beyond 1000 m (32FC1)', lambda c, d, i: (c, numpy_to_image(
        np.full(frame.shape, 3e38, np.float32), '32FC1'), i))
    return cases


@pytest.fixture
def segmenter():
    with in_process_segmenter(_domain(61)) as node:
        yield node


_feed = feed_segmenter


def test_segmenter_skips_every_malformed_frame_and_keeps_working(segmenter) -> None:
    cases = _bad_segmenter_inputs()
    counts = segmenter._counts
    for stamp, (name, (color, depth, info)) in enumerate(cases.items(), 1):
        _feed(segmenter, stamp, color, depth, info)
        assert counts['malformed'] == stamp and counts['segmented'] == 0, name
    _feed(segmenter, 100, *_frame_messages(analytic_frame(48, 64)))
    assert counts['segmented'] == 1 and segmenter._worker.is_alive()
    assert f'{len(cases)} malformed skipped' in segmenter.summary()


def test_each_malformed_frame_has_a_one_line_reason() -> None:
    from moransac_core.errors import FrameError
    from moransac_ros.conversions import ConversionError, rgbd_frame

    for name, (color, depth, info) in _bad_segmenter_inputs().items():
        with pytest.raises((ConversionError, FrameError)) as caught:
            rgbd_frame(color, depth, info, 'frame 1.0')
        assert str(caught.value) and '\n' not in str(caught.value), name


# --------------------------------------------------------------------------- grasp_planner


def _cloud_points() -> np.ndarray:
    from moransac_core.geometry.cloud import backproject

    frame = analytic_frame(60, 80)
    valid = np.flatnonzero(frame.depth_m.reshape(-1) > 0)
    xyz = backproject(frame.depth_m, frame.K, valid)
    points = np.zeros(len(valid), LABELLED_CLOUD_DTYPE)
    points['x'], points['y'], points['z'] = xyz.T
    points['label'] = frame.labels.reshape(-1)[valid]
    return points


def _bad_clouds() -> dict[str, object]:
    points = _cloud_points()
    cases = {}
    without_label = np.zeros(len(points), [('x', '<f4'), ('y', '<f4'), ('z', '<f4')])
    for name in ('x', 'y', 'z'):
        without_label[name] = points[name]
    cases['no label field'] = array_to_pointcloud2(without_label)
    only_label = np.zeros(len(points), [('label', '<u4')])
    cases['no x, y, z fields'] = array_to_pointcloud2(only_label)
    msg = array_to_pointcloud2(points)
    msg.point_step = 7
    cases['point_step smaller than the fields'] = msg
    msg = array_to_pointcloud2(points)
    msg.row_step += 3
    cases['row_step does not match the data'] = msg
    msg = array_to_pointcloud2(points)
    msg.is_bigendian = True
    cases['bigendian flag on little-endian data'] = msg
    msg = array_to_pointcloud2(points)
    msg.fields = [*msg.fields[:-1], PointField(name='label', offset=16, datatype=99, count=1)]
    cases['unknown field datatype'] = msg
    msg = array_to_pointcloud2(points)
    msg.data = bytes(msg.data)[:-20]
    cases['truncated data'] = msg
    nan = points.copy()
    nan['x'][::3] = np.nan
    cases['some NaN points'] = array_to_pointcloud2(nan)
    nan = points.copy()
    nan['z'] = np.nan
    cases['all NaN points'] = array_to_pointcloud2(nan)
    cases['empty cloud'] = array_to_pointcloud2(points[:0])
    floats = np.zeros(len(points), [('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('label', '<f4')])
    for name in ('x', 'y', 'z', 'label'):
        floats[name] = points[name]
    floats['label'][::5] = np.nan
    cases['float labels with NaN'] = array_to_pointcloud2(floats)
    return cases


@pytest.fixture(scope='module')
def planner():
    import rclpy

    from moransac_ros.grasp_planner import GraspPlannerNode

    rclpy.init(args=['grasp_planner'], domain_id=_domain(62))
    node = GraspPlannerNode()
    try:
        yield node
    finally:
        close = getattr(node, 'close', None)
        if close is not None:
            close()
        node.destroy_node()
        rclpy.try_shutdown()


def test_grasp_planner_survives_every_bad_cloud(planner) -> None:
    for msg in _bad_clouds().values():
        planner._on_clusters(msg)  # raising here would end the node's spin
    planner._latest = None
    planner._on_clusters(array_to_pointcloud2(_cloud_points()))
    assert planner._latest is not None and planner._latest[0].best is not None


def test_grasp_planner_survives_a_huge_label(planner) -> None:
    points = _cloud_points()
    points['label'][points['label'] == 2] = 2**32 - 1
    planner._on_clusters(array_to_pointcloud2(points))


# --------------------------------------------------------------------------- parameters

_STARTUP = r"""
import sys
import rclpy
from moransac_ros.grasp_planner import GraspPlannerNode
from moransac_ros.replay import ReplayNode
from moransac_ros.runner import run_node
from moransac_ros.segmenter import SegmenterNode

NODES = {'segmenter': SegmenterNode, 'replay': ReplayNode, 'grasp_planner': GraspPlannerNode}
for line in sys.stdin.read().strip().splitlines():
    name, *args = line.split(' ')
    sys.stderr.write(f'@@case {line}\n'); sys.stderr.flush()
    try:
        status = run_node(name, NODES[name], lambda node: 0, argv=[name, '--ros-args', *args])
    except BaseException as exc:
        status = f'{type(exc).__name__}'
        rclpy.try_shutdown()
    sys.stderr.write(f'@@status {status}\n'); sys.stderr.flush()
"""

STARTUP_CASES = {
    'segmenter -p method:=ransac -p pipeline.num_points:=10': 'pipeline.num_points out of range',
    'segmenter -p method:=ransac -p pipeline.num_points:=abc': "expecting type 'INTEGER'",
    'segmenter -p method:=nope': "unknown method 'nope'",
    'segmenter -p method:=5': "expecting type 'STRING'",
    'segmenter -p method:=ransac -p reliability:=sometimes': 'reliability must be one of',
    'segmenter -p method:=ransac -p merge.max_gap_m:=-1.0': 'merge.max_gap_m out of range',
    'segmenter -p method:=ransac -p sync.tolerance_s:=nan': 'sync.tolerance_s out of range',
    'segmenter -p device:=tpu': "unknown torch device 'tpu'",
    'replay -p rate:=0.0': 'rate out of range',
    'replay -p bag:=5': "expecting type 'STRING'",
    'replay -p topics:=[1,2]': "expecting type 'STRING_ARRAY'",
    'replay': 'no bag given',
    'grasp_planner -p target.strategy:=nope': 'GraspConfig.strategy must be one of',
    'grasp_planner -p robot.backend:=nope': 'RobotConfig.backend must be one of',
    'grasp_planner -p target.min_cluster_points:=-5': 'target.min_cluster_points out of range',
    'grasp_planner -p safety.workspace_min_m:=[1.0]': 'workspace_min_m must be 3 finite',
    'segmenter --params-file {wrong_type_yaml}': "expecting type 'INTEGER'",
}
STARTUP_CRASHES = [
    'segmenter -p method:=ransac -p '
    'qos_overrides./camera/camera/color/image_raw.subscription.reliability:=sometimes',
    'segmenter -p method:=ransac -p '
    'qos_overrides./camera/camera/color/image_raw.subscription.depth:=-3',
    'segmenter --params-file {broken_yaml}',
]


@pytest.fixture(scope='module')
def startup_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[str, str]]:
    folder = tmp_path_factory.mktemp('params')
    files = {'wrong_type_yaml': folder / 'wrong_type.yaml', 'broken_yaml': folder / 'broken.yaml'}
    files['wrong_type_yaml'].write_text(
        'segmenter:\n  ros__parameters:\n    method: ransac\n    pipeline.num_points: abc\n')
    files['broken_yaml'].write_text('segmenter: {ros__parameters: [\n')
    env = dict(os.environ, PYTHONPATH=f'{ROOT}{os.pathsep}{os.environ.get("PYTHONPATH", "")}',
               ROS_DOMAIN_ID=str(_domain(63)), RCUTILS_COLORIZED_OUTPUT='0')
    done = subprocess.run([sys.executable, '-c', _STARTUP], cwd=ROOT, env=env, text=True,
                          capture_output=True, timeout=300,
                          input='\n'.join(c.format(**files)
                                           for c in [*STARTUP_CASES, *STARTUP_CRASHES]))
    logs: dict[str, tuple[str, str]] = {}
    for block in done.stderr.split('@@case ')[1:]:
        line, _, rest = block.partition('\n')
        body, _, status = rest.rpartition('@@status ')
        logs[line] = (status.strip(), body)
    return {case: logs[case.format(**files)] for case in [*STARTUP_CASES, *STARTUP_CRASHES]}


@pytest.mark.parametrize('case', STARTUP_CASES)
def test_bad_parameter_is_one_cannot_start_line(startup_logs: dict, case: str) -> None:
    status, log = startup_logs[case]
    errors = [line for line in log.splitlines() if '[ERROR]' in line]
    assert status == '1', log
    assert len(errors) == 1 and 'cannot start: ' in errors[0], log
    assert STARTUP_CASES[case] in errors[0], log
    assert 'Traceback' not in log


@pytest.mark.parametrize('case', STARTUP_CRASHES)
def test_bad_qos_override_or_params_file_is_one_cannot_start_line(startup_logs: dict,
                                                                  case: str) -> None:
    status, log = startup_logs[case]
    assert status == '1' and 'cannot start: ' in log, (status, log)


def test_cloud_layouts_that_numpy_refuses_are_conversion_errors() -> None:
    from moransac_ros.conversions import ConversionError, pointcloud2_to_array

    def cloud(fields: list[PointField], point_step: int, width: int = 5, height: int = 1):
        msg = array_to_pointcloud2(np.zeros(1, [('x', '<f4')]))
        msg.fields, msg.point_step, msg.width, msg.height = fields, point_step, width, height
        msg.row_step = point_step * width
        msg.data = bytes(point_step * width * height)
        return msg

    f32 = PointField.FLOAT32
    cases = {
        'a point field has an empty name': cloud([PointField(name='', datatype=f32)], 4),
        "point field 'x' appears twice": cloud(
            [PointField(name='x', datatype=f32), PointField(name='x', offset=4, datatype=f32)],
            8),
        'does not fit point_step 8': cloud(
            [PointField(name='x', datatype=f32, count=2**32 - 1)], 8),
        'does not fit point_step 4': cloud([PointField(name='x', offset=2, datatype=f32)], 4),
        'has point_step 0': cloud([], 0),
    }
    for match, msg in cases.items():
        with pytest.raises(ConversionError, match=match):
            pointcloud2_to_array(msg)
    assert pointcloud2_to_array(cloud([PointField(name='x', datatype=f32)], 4,
                                      height=0)).shape == (0,)
