"""
The segmenter and replay under ``-r __ns:=/robot1`` over real DDS (their own ROS_DOMAIN_ID):
relative names resolve in the namespace, ``/diagnostics`` stays absolute, and the ``/**``-keyed
parameter file still applies to the namespaced node.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from helpers import analytic_frame
from sensor_msgs.msg import Image, PointCloud2

from moransac_core.io.bag import RgbdTopics, write_rgbd_bag
from moransac_ros.conversions import image_to_numpy, pointcloud2_to_array, stamp_to_ns
from moransac_ros.replay import publish_name
from moransac_ros.segmenter import CLUSTERS_TOPIC, LABELS_TOPIC, PLANES_TOPIC
from moransac_ros.tools.harness import NodeProcess, Probe

ROOT = Path(__file__).resolve().parents[1]
DISCOVERY_S = 3.5
NAMESPACE = '/robot1'


def test_names_are_relative_except_diagnostics() -> None:
    assert (CLUSTERS_TOPIC, PLANES_TOPIC, LABELS_TOPIC) == (
        'moransac/clusters', 'moransac/planes', 'moransac/labels')
    relative = RgbdTopics().relative()
    assert (relative.color, relative.depth, relative.camera_info) == (
        'camera/camera/color/image_raw', 'camera/camera/aligned_depth_to_color/image_raw',
        'camera/camera/color/camera_info')
    assert relative.absolute() == RgbdTopics()
    assert publish_name('/camera/camera/color/image_raw') == 'camera/camera/color/image_raw'
    assert publish_name('/tf_static') == '/tf_static'


def test_parameter_files_are_keyed_for_every_node() -> None:
    for name in ('segmenter', 'replay'):
        assert list(yaml.safe_load((ROOT / 'config' / f'{name}.yaml').read_text())) == ['/**']


def test_namespaced_segmenter_reads_its_file_and_publishes_in_its_namespace(
        tmp_path: Path) -> None:
    # The shipped file with a method other than the node's default (mo-ransac), so that the
    # log shows whether the namespaced node read it.
    config = yaml.safe_load((ROOT / 'config' / 'segmenter.yaml').read_text())
    params = config['/**']['ros__parameters']
    params['method'], params['pipeline']['num_points'] = 'ransac', 4000
    params_file = tmp_path / 'segmenter.yaml'
    params_file.write_text(yaml.safe_dump(config))
    frame = analytic_frame()
    write_rgbd_bag(tmp_path / 'bag', [frame] * 3)  # recorded names: /camera/camera/...
    domain = 10 + (os.getpid() * 7 + 43) % 90
    topics = {f'{NAMESPACE}/moransac/clusters': PointCloud2,
              f'{NAMESPACE}/moransac/labels': Image, '/moransac/clusters': PointCloud2,
              '/diagnostics': DiagnosticArray}
    remaps = {'__ns': NAMESPACE}
    with Probe(topics, domain) as probe:
        segmenter = NodeProcess('segmenter', domain, log_dir=tmp_path, remaps=remaps,
                                params_file=params_file)
        try:
            assert segmenter.wait_for_log('warmed up', 90), segmenter.log
            assert probe.spin_until(lambda: probe.node.count_publishers(
                f'{NAMESPACE}/moransac/clusters') == 1, 30)
            assert probe.node.count_subscribers(
                f'{NAMESPACE}/camera/camera/color/image_raw') == 1
            replay = NodeProcess('replay', domain, log_dir=tmp_path / 'replay', remaps=remaps,
                                 params={'bag': tmp_path / 'bag', 'delay': DISCOVERY_S})
            assert replay.wait(90) == 0, replay.log
            probe.spin_until(
                lambda: len(probe.received[f'{NAMESPACE}/moransac/clusters']) >= 3
                and len(probe.received['/diagnostics']) >= 1, 60)
            probe.spin_for(0.5)
        finally:
            status = segmenter.stop()
    log = segmenter.log
    assert status == 0 and 'Traceback' not in log, log
    assert 'with ransac (4000 points' in log, log
    assert (f'segmenting {NAMESPACE}/camera/camera/color/image_raw + '
            f'{NAMESPACE}/camera/camera/aligned_depth_to_color/image_raw') in log
    assert '3 of 3 topics have subscribers' in replay.log, replay.log
    clouds = [r.msg for r in probe.received[f'{NAMESPACE}/moransac/clusters']]
    assert len(clouds) == 3 and probe.received['/moransac/clusters'] == []
    labels = [r.msg for r in probe.received[f'{NAMESPACE}/moransac/labels']]
    assert [m.header.stamp for m in labels] == [c.header.stamp for c in clouds]
    valid = np.flatnonzero(frame.depth_m.reshape(-1) > 0)
    for cloud, image in zip(clouds, labels, strict=True):
        assert image.encoding == '32SC1' and (image.height, image.width) == frame.shape
        assert image.header.frame_id == RgbdTopics().frame_id == cloud.header.frame_id
        # The cloud holds the valid pixels in row-major order: label image and cloud agree.
        points = pointcloud2_to_array(cloud)
        assert np.array_equal(image_to_numpy(image).reshape(-1)[valid], points['label'])
        assert np.all(np.delete(image_to_numpy(image).reshape(-1), valid) == 0)
    assert stamp_to_ns(clouds[0].header.stamp) > 0
    assert probe.received['/diagnostics'][-1].msg.status[0].name == 'moransac: segmenter'
