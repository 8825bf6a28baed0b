"""
image_transport's compressed and compressedDepth messages: round trips through the codec
twins, the plugin's byte layout, malformed messages, and a segmenter fed a bag recorded that
way over real DDS (its own ROS_DOMAIN_ID).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest
from helpers import analytic_frame
from rclpy.serialization import serialize_message
from sensor_msgs.msg import CompressedImage, Image, PointCloud2
from std_msgs.msg import Header

from moransac_core.io.bag import BagWriter, RgbdTopics, camera_info_message
from moransac_ros.conversions import (
    ConversionError,
    image_to_numpy,
    numpy_to_image,
    pointcloud2_to_array,
    stamp_to_ns,
)
from moransac_ros.image_transport import (
    decode_compressed,
    decode_compressed_depth,
    encode_compressed,
    encode_compressed_depth,
    transport_topic,
)
from moransac_ros.tools.harness import NodeProcess, Probe

RNG = np.random.default_rng(11)
TOPICS = RgbdTopics()
START_NS = 1_700_000_000_000_000_000
DISCOVERY_S = 3.5


def _smooth_rgb(height: int = 48, width: int = 64) -> np.ndarray:
    v, u = np.mgrid[0:height, 0:width]
    return np.stack([u * 3, v * 4, (u + v) * 2], axis=-1).clip(0, 255).astype(np.uint8)


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8'])
def test_jpeg_round_trip_within_tolerance(encoding: str) -> None:
    rgb = _smooth_rgb()
    header = Header(frame_id='cam')
    header.stamp.sec = 7
    msg = encode_compressed(numpy_to_image(rgb, encoding, header=header), 'jpeg', 95)
    assert msg.format == f'{encoding}; jpeg compressed bgr8'
    assert bytes(msg.data[:2]) == b'\xff\xd8'  # a JPEG file
    back = decode_compressed(msg)
    assert back.encoding == encoding and back.header == header
    error = np.abs(image_to_numpy(back).astype(int) - rgb.astype(int))
    assert error.mean() < 2.0 and error.max() < 24  # quality 95 on a smooth ramp


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'mono8'])
def test_png_round_trip_is_exact(encoding: str) -> None:
    shape = (5, 7) if encoding == 'mono8' else (5, 7, 3)
    pixels = RNG.integers(0, 256, shape, dtype=np.uint8)
    msg = encode_compressed(numpy_to_image(pixels, encoding), 'png')
    assert msg.format.startswith(f'{encoding}; png compressed ')
    assert bytes(msg.data[:4]) == b'\x89PNG'
    back = decode_compressed(msg)
    assert back.encoding == encoding and np.array_equal(image_to_numpy(back), pixels)


def test_bare_jpeg_format_reads_as_bgr8() -> None:
    rgb = _smooth_rgb()
    msg = encode_compressed(numpy_to_image(rgb, 'bgr8'), 'png')
    msg.format = 'png'
    assert decode_compressed(msg).encoding == 'bgr8'


def test_compressed_depth_16uc1_is_exact_with_the_plugins_header() -> None:
    mm = RNG.integers(0, 9000, (6, 9), dtype=np.uint16)
    mm[0, :3] = [0, 10_000, 65_535]  # beyond depth_max 10 m: no depth
    msg = encode_compressed_depth(numpy_to_image(mm, '16UC1'))
    assert msg.format == '16UC1; compressedDepth png'
    assert struct.unpack('<iff', bytes(msg.data[:12])) == (0, 0.0, 0.0)
    assert bytes(msg.data[12:16]) == b'\x89PNG'
    back = decode_compressed_depth(msg)
    expected = mm.copy()
    expected[0, 2] = 0
    assert back.encoding == '16UC1' and np.array_equal(image_to_numpy(back), expected)
    msg.format = '16UC1; compressedDepth'  # older publishers
    assert np.array_equal(image_to_numpy(decode_compressed_depth(msg)), expected)


def test_compressed_depth_32fc1_quantises_inverse_depth() -> None:
    depth = RNG.uniform(0.3, 5.0, (8, 8)).astype(np.float32)
    depth[0, :2] = [np.nan, 12.0]  # a hole and beyond depth_max
    msg = encode_compressed_depth(numpy_to_image(depth, '32FC1'))
    assert msg.format == '32FC1; compressedDepth png'
    _, quant_a, quant_b = struct.unpack('<iff', bytes(msg.data[:12]))
    assert quant_a == pytest.approx(100 * 101) and quant_b == pytest.approx(1 - 10100 / 10)
    back = image_to_numpy(decode_compressed_depth(msg))
    assert np.isnan(back[0, :2]).all()
    valid = np.isfinite(depth) & (depth < 10)
    # One quantisation step of q = A / z + B is dz = z^2 / A (truncation: the decoded depth
    # is never nearer, at most one step farther).
    step = depth[valid] ** 2 / quant_a
    assert np.all(back[valid] >= depth[valid] - 1e-4 * depth[valid])
    assert np.all(back[valid] - depth[valid] <= step * 1.01 + 1e-6)


@pytest.mark.parametrize('change,expected', [
    (lambda m: setattr(m, 'data', bytes(m.data[:12])), 'no image after'),
    (lambda m: setattr(m, 'data', bytes(m.data[:12]) + b'garbage'), 'cannot decode'),
    (lambda m: setattr(m, 'format', '16UC1; compressedDepth rvl'), 'only png'),
    (lambda m: setattr(m, 'format', 'rgb8; compressedDepth png'), 'depth must be'),
])
def test_malformed_compressed_depth_raises_one_line(change, expected: str) -> None:
    msg = encode_compressed_depth(numpy_to_image(np.ones((4, 4), np.uint16), '16UC1'))
    change(msg)
    with pytest.raises(ConversionError, match=expected) as caught:
        decode_compressed_depth(msg)
    assert '\n' not in str(caught.value)


def test_malformed_compressed_colour_raises() -> None:
    with pytest.raises(ConversionError, match='cannot decode'):
        decode_compressed(CompressedImage(format='rgb8; jpeg compressed bgr8', data=b'xx'))
    with pytest.raises(ConversionError, match='rgb8, bgr8 or mono8'):
        decode_compressed(CompressedImage(format='16UC1; jpeg compressed', data=b'xx'))


def test_transport_topics() -> None:
    assert transport_topic('camera/color/image_raw', 'raw') == 'camera/color/image_raw'
    assert transport_topic('camera/color/image_raw', 'compressed') == (
        'camera/color/image_raw/compressed')
    assert transport_topic('d', 'compressedDepth') == 'd/compressedDepth'


# --------------------------------------------------------------------------- over DDS


def _write_compressed_bag(path: Path, count: int) -> tuple[list[int], np.ndarray]:
    """A bag as ``ros2 bag record`` of a RealSense with compressed transports would be."""
    frame = analytic_frame()
    depth_mm = np.round(frame.depth_m * 1000).astype(np.uint16)
    stamps = []
    color_topic = transport_topic(TOPICS.color, 'compressed')
    depth_topic = transport_topic(TOPICS.depth, 'compressedDepth')
    with BagWriter(path, 'sqlite3') as bag:
        bag.add_topic(color_topic, 'sensor_msgs/msg/CompressedImage')
        bag.add_topic(depth_topic, 'sensor_msgs/msg/CompressedImage')
        for index in range(count):
            stamp = START_NS + index * 1_000_000_000
            header = Header(frame_id=TOPICS.frame_id)
            header.stamp.sec, header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            bag.write(TOPICS.camera_info, stamp,
                      camera_info_message(frame.K, frame.shape, stamp, TOPICS.frame_id))
            color = encode_compressed(numpy_to_image(frame.rgb, 'rgb8', header=header), 'jpeg')
            depth = encode_compressed_depth(numpy_to_image(depth_mm, '16UC1', header=header))
            bag.write_raw(color_topic, stamp, serialize_message(color))
            bag.write_raw(depth_topic, stamp, serialize_message(depth))
            stamps.append(stamp)
    return stamps, frame.depth_m


def test_segmenter_on_a_compressed_bag(tmp_path: Path) -> None:
    stamps, depth_m = _write_compressed_bag(tmp_path / 'bag', 3)
    domain = 10 + (os.getpid() * 7 + 41) % 90
    topics = {'/moransac/clusters': PointCloud2, '/moransac/labels': Image}
    with Probe(topics, domain) as probe:
        segmenter = NodeProcess('segmenter', domain, log_dir=tmp_path, params={
            'method': 'ransac', 'pipeline.num_points': 4000, 'image_transport': 'compressed',
            'depth_image_transport': 'compressedDepth'})
        try:
            assert segmenter.wait_for_log('warmed up', 90), segmenter.log
            assert probe.spin_until(
                lambda: probe.node.count_publishers('/moransac/clusters') == 1, 30)
            replay = NodeProcess('replay', domain, log_dir=tmp_path,
                                 params={'bag': tmp_path / 'bag', 'delay': DISCOVERY_S})
            assert replay.wait(90) == 0, replay.log
            probe.spin_until(lambda: len(probe.received['/moransac/clusters']) >= 3, 60)
            probe.spin_for(0.5)
        finally:
            status = segmenter.stop()
    log = segmenter.log
    assert status == 0 and 'Traceback' not in log, log
    assert ('segmenting /camera/camera/color/image_raw/compressed + '
            '/camera/camera/aligned_depth_to_color/image_raw/compressedDepth') in log
    assert '3 of 3 topics have subscribers' in replay.log
    clouds = [r.msg for r in probe.received['/moransac/clusters']]
    assert [stamp_to_ns(c.header.stamp) for c in clouds] == stamps, log
    valid = depth_m > 0
    for cloud in clouds:
        points = pointcloud2_to_array(cloud)
        assert points.shape == (int(valid.sum()),)  # compressedDepth 16UC1 is lossless
        assert np.allclose(np.sort(points['z']), np.sort(depth_m[valid]), atol=1e-6)
        assert len(np.unique(points['label'][points['label'] > 0])) >= 3
    assert len(probe.received['/moransac/labels']) == 3


def test_an_unknown_transport_is_refused_at_startup() -> None:
    import rclpy

    from moransac_core.errors import ConfigError
    from moransac_ros.segmenter import SegmenterNode, segmenter_specs

    specs = {s.name: s for s in segmenter_specs()}
    assert specs['image_transport'].choices == ('raw', 'compressed')
    assert specs['depth_image_transport'].choices == ('raw', 'compressedDepth')
    rclpy.init(args=['segmenter', '--ros-args', '-p', 'method:=ransac', '-p',
                     'depth_image_transport:=theora'],
               domain_id=10 + (os.getpid() * 7 + 47) % 90)
    try:
        with pytest.raises(ConfigError, match='depth_image_transport must be one of raw, '
                                              "compressedDepth, got 'theora'"):
            SegmenterNode()
    finally:
        rclpy.try_shutdown()
