"""
The three nodes over real DDS, started as subprocesses through their installed executables
(``<prefix>/lib/moransac_ros/<node>``, found through the ament index as ``ros2 run`` does).

Each test uses its own ROS_DOMAIN_ID, derived from the process id.
"""

from __future__ import annotations

import itertools
import os
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from helpers import analytic_frame
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from moransac_core.io.bag import (
    BagWriter,
    RgbdTopics,
    camera_info_message,
    image_message,
    typestore,
    write_rgbd_bag,
)
from moransac_core.visualize import label_colors
from moransac_ros.conversions import image_to_numpy, pointcloud2_to_array, stamp_to_ns
from moransac_ros.tools.harness import NodeProcess, Probe

TOPICS = RgbdTopics()
START_NS = 1_700_000_000_000_000_000
SEGMENTER = {'method': 'ransac', 'pipeline.num_points': 4000}
DISCOVERY_S = 3.5  # Fast DDS here can take up to its 3 s announcement period to match
_DOMAINS = itertools.count()


def _domain_id() -> int:
    """A ROS domain of its own for each test (0-101 are safe with Fast DDS on Linux)."""
    return 10 + (os.getpid() * 7 + next(_DOMAINS)) % 90


def _wait_for_log(process: NodeProcess, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in process.log:
        assert process.alive(), f'{process.node} exited:\n{process.log}'
        assert time.monotonic() < deadline, f'no "{text}" from {process.node}:\n{process.log}'
        time.sleep(0.1)


def _write_pipeline_bag(path: Path) -> list[int]:
    """
    Frames 1 s apart: one before any camera_info, three good ones, one with an unknown
    colour encoding and one whose depth size does not match, then a last good one.
    Returns the stamps of the good frames.
    """
    frame = analytic_frame()
    depth_mm = np.round(frame.depth_m * 1000).astype('<u2')
    good = []
    with BagWriter(path, 'sqlite3') as bag:
        for index, kind in enumerate(['no_info', 'good', 'good', 'bad_encoding', 'good',
                                      'bad_size', 'good']):
            stamp = START_NS + index * 1_000_000_000
            if kind != 'no_info':
                bag.write(TOPICS.camera_info, stamp,
                          camera_info_message(frame.K, frame.shape, stamp, TOPICS.frame_id))
            color = image_message(frame.rgb, 'rgb8', stamp, TOPICS.frame_id)
            depth = image_message(depth_mm, '16UC1', stamp, TOPICS.frame_id)
            if kind == 'bad_encoding':
                color.encoding = 'yuv422'
            if kind == 'bad_size':
                depth = image_message(depth_mm[:50], '16UC1', stamp, TOPICS.frame_id)
            bag.write(TOPICS.color, stamp, color)
            bag.write(TOPICS.depth, stamp, depth)
            good += [stamp] if kind == 'good' else []
    return good


@pytest.fixture(scope='module')
def pipeline_run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """Replay a bag through segmenter and grasp_planner once; keep what came out."""
    folder = tmp_path_factory.mktemp('pipeline')
    good = _write_pipeline_bag(folder / 'bag')
    domain = _domain_id()
    topics = {'/moransac/clusters': PointCloud2, '/moransac/planes': MarkerArray,
              '/moransac/labels': Image, '/moransac/grasp_pose': PoseStamped,
              '/moransac/grasp_marker': Marker, '/diagnostics': DiagnosticArray}
    with Probe(topics, domain) as probe:
        segmenter = NodeProcess('segmenter', domain, log_dir=folder,
                                params={**SEGMENTER, 'diagnostics_period_s': 0.25})
        planner = NodeProcess('grasp_planner', domain, log_dir=folder)
        try:
            _wait_for_log(segmenter, 'warmed up', 90)
            assert probe.spin_until(
                lambda: probe.node.count_publishers('/moransac/clusters') == 1
                and probe.node.count_publishers('/moransac/grasp_pose') == 1, 60)
            replay = NodeProcess('replay', domain, log_dir=folder,
                                 params={'bag': folder / 'bag', 'delay': DISCOVERY_S})
            replay_status = replay.wait(90)
            probe.spin_until(lambda: len(probe.received['/moransac/grasp_pose']) >= len(good)
                             and len(probe.received['/moransac/planes']) >= len(good), 60)
            probe.spin_for(1.0)  # anything extra would arrive now
            alive = segmenter.alive()
        finally:
            statuses = (segmenter.stop(), planner.stop())
        probe.spin_for(1.0)  # the DELETEALL the segmenter sends as it closes
        return {'good': good, 'received': probe.received, 'replay_status': replay_status,
                'replay_log': replay.log, 'segmenter_log': segmenter.log, 'alive': alive,
                'statuses': statuses, 'frame': analytic_frame()}


def test_replay_exits_zero_after_the_bag(pipeline_run: dict) -> None:
    assert pipeline_run['replay_status'] == 0, pipeline_run['replay_log']
    assert 'replayed 20 messages on 3 topics' in pipeline_run['replay_log']


def test_one_labelled_cloud_per_good_frame(pipeline_run: dict) -> None:
    clouds = [r.msg for r in pipeline_run['received']['/moransac/clusters']]
    assert [stamp_to_ns(c.header.stamp) for c in clouds] == pipeline_run['good']
    frame = pipeline_run['frame']
    valid = frame.depth_m > 0
    for cloud in clouds:
        assert cloud.header.frame_id == TOPICS.frame_id
        points = pointcloud2_to_array(cloud)
        assert points.dtype.names == ('x', 'y', 'z', 'rgb', 'label')
        assert points.shape == (int(valid.sum()),)  # a label for every valid-depth pixel
        assert np.allclose(np.sort(points['z']), np.sort(frame.depth_m[valid]), atol=1e-6)
        labels = points['label']
        assert len(np.unique(labels[labels > 0])) >= 3
        assert (labels > 0).mean() > 0.5
        # No cluster straddles two surfaces (table 0.8 m, box tops 0.7 and 0.65 m).
        for label in np.unique(labels[labels > 0]):
            assert np.ptp(points['z'][labels == label]) < 1e-3, label


def test_markers_per_cluster_with_label_colours(pipeline_run: dict) -> None:
    clouds = [r.msg for r in pipeline_run['received']['/moransac/clusters']]
    arrays = [r.msg for r in pipeline_run['received']['/moransac/planes']][:len(clouds)]
    assert len(arrays) == len(clouds)
    for cloud, markers in zip(clouds, arrays, strict=True):
        assert markers.markers[0].action == Marker.DELETEALL
        labels, counts = np.unique(pointcloud2_to_array(cloud)['label'], return_counts=True)
        clusters = {int(label) for label, count in zip(labels, counts, strict=True)
                    if label > 0 and count >= 3}
        table = label_colors(max(clusters))
        for ns, kind in (('plane', Marker.CUBE), ('normal', Marker.ARROW),
                         ('id', Marker.TEXT_VIEW_FACING)):
            mine = [m for m in markers.markers[1:] if m.ns == ns]
            assert {m.id for m in mine} == clusters and all(m.type == kind for m in mine)
            for marker in mine:
                assert marker.header.frame_id == TOPICS.frame_id
                assert marker.header.stamp == cloud.header.stamp
                assert np.allclose([marker.color.r, marker.color.g, marker.color.b],
                                   table[marker.id] / 255.0)
        assert {m.text for m in markers.markers if m.ns == 'id'} == {str(c) for c in clusters}


def test_markers_cleared_on_shutdown(pipeline_run: dict) -> None:
    clouds = pipeline_run['received']['/moransac/clusters']
    arrays = [r.msg for r in pipeline_run['received']['/moransac/planes']]
    assert len(arrays) == len(clouds) + 1
    last = arrays[-1].markers
    assert len(last) == 1 and last[0].action == Marker.DELETEALL
    assert last[0].header.frame_id == TOPICS.frame_id


def test_grasp_pose_on_the_highest_box_in_the_camera_frame(pipeline_run: dict) -> None:
    poses = [r.msg for r in pipeline_run['received']['/moransac/grasp_pose']]
    assert [stamp_to_ns(p.header.stamp) for p in poses] == pipeline_run['good']
    frame = pipeline_run['frame']
    rows, cols = np.nonzero(np.abs(frame.depth_m - 0.65) < 1e-6)  # box B's top, 0.15 m up
    z = 0.65
    x_range = (cols.min() - frame.K[0, 2]) * z / frame.K[0, 0], (
        cols.max() - frame.K[0, 2]) * z / frame.K[0, 0]
    y_range = (rows.min() - frame.K[1, 2]) * z / frame.K[1, 1], (
        rows.max() - frame.K[1, 2]) * z / frame.K[1, 1]
    for pose in poses:
        assert pose.header.frame_id == TOPICS.frame_id
        p, q = pose.pose.position, pose.pose.orientation
        assert p.z == pytest.approx(z, abs=1e-3)
        assert x_range[0] < p.x < x_range[1] and y_range[0] < p.y < y_range[1]
        x, y, qz, w = q.x, q.y, q.z, q.w
        approach = [2 * (x * qz + w * y), 2 * (y * qz - w * x), 1 - 2 * (x * x + y * y)]
        assert np.allclose(approach, [0, 0, 1], atol=0.02)  # into the surface, away from camera
    markers = [r.msg for r in pipeline_run['received']['/moransac/grasp_marker']]
    assert len(markers) == len(poses) and all(m.type == Marker.ARROW for m in markers)


def test_segmenter_survives_malformed_messages(pipeline_run: dict) -> None:
    assert pipeline_run['alive'], pipeline_run['segmenter_log']
    assert pipeline_run['statuses'] == (0, 0)
    log = pipeline_run['segmenter_log']
    assert 'skipping frame' in log and 'no camera_info received yet' in log
    assert '7 frames paired, 4 segmented, 0 stale dropped, 3 malformed skipped' in log
    assert 'Traceback' not in log


def test_diagnostics_count_the_frames(pipeline_run: dict) -> None:
    # The grasp planner reports on /diagnostics too: the segmenter's statuses by name.
    statuses = [s for r in pipeline_run['received']['/diagnostics'] for s in r.msg.status
                if s.name == 'moransac: segmenter']
    assert statuses
    last = {kv.key: float(kv.value) for kv in statuses[-1].values}
    assert (last['frames_paired'], last['frames_segmented'], last['frames_malformed']) == (
        7, 4, 3)
    assert last['frames_dropped'] == 0 and last['images_pending'] <= 10
    assert 0 < last['rss_mb'] < 8000
    assert max(float(next(kv.value for kv in s.values if kv.key == 'latency_ms_median'))
               for s in statuses) > 0
    # 3 of the 7 frames were malformed, all within the 10 s window: WARN with the last reason
    # (ERROR only while the first frame, before any camera_info, was the only one).
    assert statuses[-1].level == DiagnosticStatus.WARN, statuses[-1].message
    assert statuses[-1].message.startswith('3 of 7 frames of the last 10 s rejected; last: ')
    assert 'does not match colour' in statuses[-1].message
    assert (last['recent_frames'], last['recent_rejected']) == (7, 3)
    errors = [s.message for s in statuses if s.level == DiagnosticStatus.ERROR]
    assert all(m.startswith('all 1 frames') and 'no camera_info' in m for m in errors), errors


def test_label_image_matches_the_cloud(pipeline_run: dict) -> None:
    clouds = [r.msg for r in pipeline_run['received']['/moransac/clusters']]
    images = [r.msg for r in pipeline_run['received']['/moransac/labels']]
    assert [m.header.stamp for m in images] == [c.header.stamp for c in clouds]
    frame = pipeline_run['frame']
    valid = np.flatnonzero(frame.depth_m.reshape(-1) > 0)  # the cloud's points, in this order
    for image, cloud in zip(images, clouds, strict=True):
        assert image.encoding == '32SC1' and image.header.frame_id == TOPICS.frame_id
        assert (image.height, image.width) == frame.shape
        labels = image_to_numpy(image).reshape(-1)
        assert np.array_equal(labels[valid], pointcloud2_to_array(cloud)['label'])
        assert np.all(np.delete(labels, valid) == 0)  # invalid depth: 0


def test_replay_options_on_an_mcap_bag(tmp_path: Path) -> None:
    domain = _domain_id()
    path = tmp_path / 'bag'
    string = typestore().types['std_msgs/msg/String']
    with BagWriter(path, 'mcap') as bag:
        for index in range(5):
            stamp = START_NS + index * 100_000_000
            bag.write('/image', stamp, image_message(np.full((2, 3, 3), index, np.uint8), 'rgb8',
                                                     stamp, 'cam'))
            bag.write('/text', stamp, string(data=f'm{index}'))
    topics = {'/image': Image, '/text': String, '/clock': Clock}
    with Probe(topics, domain) as probe:
        replay = NodeProcess('replay', domain, log_dir=tmp_path, params={
            'bag': path, 'rate': 2.0, 'topics': ['/image'], 'start_offset': 0.2, 'clock': True,
            'delay': DISCOVERY_S})
        start = time.monotonic()
        while replay.alive() and time.monotonic() - start < 60:
            probe.spin_for(0.1)
        status = replay.stop()
        probe.spin_for(0.5)
    assert status == 0, replay.log
    images = [r.msg for r in probe.received['/image']]
    assert [int(m.data[0]) for m in images] == [2, 3, 4]
    assert [stamp_to_ns(m.header.stamp) for m in images] == [
        START_NS + i * 100_000_000 for i in (2, 3, 4)]
    assert probe.received['/text'] == []
    clocks = [stamp_to_ns(r.msg.clock) for r in probe.received['/clock']]
    stamps = [START_NS + i * 100_000_000 for i in (2, 3, 4)]
    # Every message's time, and sim time running on between them, never going back.
    assert set(stamps) <= set(clocks) and clocks == sorted(clocks), clocks
    assert clocks[0] == stamps[0] and clocks[-1] == stamps[-1], clocks
    assert len(clocks) > len(stamps), clocks  # ticks in the 0.05 s wall gaps (50 Hz)
    arrivals = [r.arrived_s for r in probe.received['/image']]
    assert 0.05 < arrivals[-1] - arrivals[0] < 0.6  # 0.2 s of bag at rate 2


def _corrupt_bag(path: Path) -> Path:
    write_rgbd_bag(path, [analytic_frame(30, 40)] * 3)
    data = next(path.glob('*.db3'))
    data.write_bytes(b'not a database' * 100)
    return path


@pytest.mark.parametrize('case,expected', [
    ('missing', 'no such bag'),
    ('corrupt', 'bag ('),
])
def test_replay_of_a_bad_bag_fails_with_one_line(tmp_path: Path, case: str,
                                                 expected: str) -> None:
    bag = tmp_path / 'nothing' if case == 'missing' else _corrupt_bag(tmp_path / 'bag')
    replay = NodeProcess('replay', _domain_id(), params={'bag': bag, 'delay': 0.0},
                         log_dir=tmp_path)
    assert replay.wait(60) == 1
    replay.stop()
    errors = [line for line in replay.log.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1 and expected in errors[0] and str(bag) in errors[0], replay.log
    assert 'Traceback' not in replay.log


def test_segmenter_with_an_unavailable_method_exits_at_startup(tmp_path: Path) -> None:
    segmenter = NodeProcess('segmenter', _domain_id(), log_dir=tmp_path, params={
        'method': 'mo-ransac', 'model_path': tmp_path / 'missing.pt'})
    assert segmenter.wait(90) == 1
    segmenter.stop()
    errors = [line for line in segmenter.log.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1, segmenter.log
    assert 'cannot start' in errors[0] and 'no DPC weights' in errors[0]
    assert 'Traceback' not in segmenter.log
