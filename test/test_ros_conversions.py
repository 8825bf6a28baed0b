"""Message <-> numpy conversions: round trips, padding, byte order, malformed messages."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, PointCloud2, PointField
from std_msgs.msg import Header

from moransac_ros.conversions import (
    LABELLED_CLOUD_DTYPE,
    ConversionError,
    array_to_pointcloud2,
    camera_info_to_intrinsics,
    camera_info_warnings,
    depth_to_metres,
    image_to_numpy,
    label_image,
    labelled_cloud,
    numpy_to_image,
    pack_rgb,
    pointcloud2_to_array,
    rgb_from_image,
    rgbd_frame,
    unpack_rgb,
)

RNG = np.random.default_rng(5)


@pytest.mark.parametrize('encoding,array', [
    ('rgb8', RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)),
    ('bgr8', RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)),
    ('16UC1', RNG.integers(0, 65536, (6, 3), dtype=np.uint16)),
    ('32FC1', RNG.random((4, 9), dtype=np.float32)),
])
@pytest.mark.parametrize('padding', [0, 5])
@pytest.mark.parametrize('bigendian', [False, True])
def test_image_round_trip(encoding: str, array: np.ndarray, padding: int,
                          bigendian: bool) -> None:
    msg = numpy_to_image(array, encoding, step_padding=padding, bigendian=bigendian)
    assert msg.step == array.shape[1] * array.itemsize * (array.shape[2] if array.ndim == 3
                                                          else 1) + padding
    back = image_to_numpy(msg)
    assert back.dtype == array.dtype.newbyteorder('=') and np.array_equal(back, array)


def test_big_endian_bytes_are_swapped() -> None:
    msg = numpy_to_image(np.array([[0x0102]], np.uint16), '16UC1', bigendian=True)
    assert bytes(msg.data) == b'\x01\x02'
    assert image_to_numpy(msg)[0, 0] == 0x0102


def test_bgr8_becomes_rgb() -> None:
    rgb = RNG.integers(0, 256, (3, 4, 3), dtype=np.uint8)
    assert np.array_equal(rgb_from_image(numpy_to_image(rgb[..., ::-1], 'bgr8')), rgb)


def test_depth_units() -> None:
    mm = np.array([[0, 1000], [2500, 65535]], np.uint16)
    assert np.allclose(depth_to_metres(numpy_to_image(mm, '16UC1')),
                       [[0, 1.0], [2.5, 65.535]])
    metres = np.array([[np.nan, -1.0], [np.inf, 0.75]], np.float32)
    assert np.array_equal(depth_to_metres(numpy_to_image(metres, '32FC1')),
                          np.array([[0, 0], [0, 0.75]], np.float32))


def test_malformed_images_raise_one_line_value_errors() -> None:
    good = numpy_to_image(np.zeros((4, 5, 3), np.uint8), 'rgb8')
    cases = []
    bad = numpy_to_image(np.zeros((4, 5, 3), np.uint8), 'rgb8')
    bad.encoding = 'yuv422'
    cases.append((bad, 'unsupported image encoding'))
    bad = numpy_to_image(np.zeros((4, 5, 3), np.uint8), 'rgb8')
    bad.height = 5
    cases.append((bad, 'needs 75 bytes, got 60'))
    bad = numpy_to_image(np.zeros((4, 5, 3), np.uint8), 'rgb8')
    bad.step = 10
    cases.append((bad, 'step 10 is less than a row'))
    for msg, text in cases:
        with pytest.raises(ValueError, match=text) as info:
            image_to_numpy(msg)
        assert isinstance(info.value, ConversionError) and '\n' not in str(info.value)
    with pytest.raises(ConversionError, match='must be 16UC1 or 32FC1'):
        depth_to_metres(good)


def test_camera_info_to_intrinsics() -> None:
    K = np.array([[600.0, 0, 320], [0, 610, 240], [0, 0, 1]])
    assert np.array_equal(camera_info_to_intrinsics(CameraInfo(k=K.reshape(-1).tolist())), K)
    with pytest.raises(ConversionError, match='singular'):
        camera_info_to_intrinsics(CameraInfo())


def _points(shape: tuple[int, ...]) -> np.ndarray:
    points = np.zeros(shape, LABELLED_CLOUD_DTYPE)
    for name in ('x', 'y', 'z', 'rgb'):
        points[name] = RNG.random(shape, dtype=np.float32)
    points['label'] = RNG.integers(0, 9, shape)
    return points


@pytest.mark.parametrize('shape', [(11,), (3, 5), (5, 2)])
def test_pointcloud2_round_trip_row_major(shape: tuple[int, ...]) -> None:
    points = _points(shape)
    msg = array_to_pointcloud2(points, Header(frame_id='cam'))
    assert (msg.height, msg.width) == ((1, *shape) if len(shape) == 1 else shape)
    assert msg.point_step == 20 and msg.row_step == 20 * msg.width
    back = pointcloud2_to_array(msg)
    assert back.shape == shape and back.dtype == points.dtype
    assert all(np.array_equal(back[n], points[n]) for n in points.dtype.names)
    if len(shape) == 2:  # point (r, c) is at byte offset r * row_step + c * point_step
        r, c = shape[0] - 1, 1
        offset = r * msg.row_step + c * msg.point_step
        x = np.frombuffer(bytes(msg.data)[offset:offset + 4], '<f4')[0]
        assert x == points['x'][r, c]


def test_pointcloud2_with_padding_big_endian_and_float64() -> None:
    # 3 x 2 organised cloud, fields x (float64 at 0) and i (uint16 at 12), point_step 16,
    # 8 padding bytes per row, big-endian.
    rows, cols = 3, 2
    x = RNG.random((rows, cols))
    i = RNG.integers(0, 65536, (rows, cols)).astype(np.uint16)
    raw = np.zeros((rows, cols * 16 + 8), np.uint8)
    for r in range(rows):
        for c in range(cols):
            raw[r, c * 16:c * 16 + 8] = np.frombuffer(np.array(x[r, c], '>f8').tobytes(), np.uint8)
            raw[r, c * 16 + 12:c * 16 + 14] = np.frombuffer(np.array(i[r, c], '>u2').tobytes(),
                                                            np.uint8)
    msg = PointCloud2(height=rows, width=cols, is_bigendian=True, point_step=16,
                      row_step=cols * 16 + 8, fields=[
                          PointField(name='x', offset=0, datatype=PointField.FLOAT64, count=1),
                          PointField(name='i', offset=12, datatype=PointField.UINT16, count=1)])
    msg.data = raw.tobytes()
    back = pointcloud2_to_array(msg)
    assert back.shape == (rows, cols)
    assert np.array_equal(back['x'], x) and np.array_equal(back['i'], i)


def test_malformed_cloud() -> None:
    msg = array_to_pointcloud2(_points((4,)))
    msg.height = 2
    with pytest.raises(ConversionError, match='needs 160 bytes, got 80'):
        pointcloud2_to_array(msg)
    msg = array_to_pointcloud2(_points((4,)))
    msg.width = 5
    with pytest.raises(ConversionError, match='row_step 80 is less than width 5'):
        pointcloud2_to_array(msg)
    msg = array_to_pointcloud2(_points((4,)))
    msg.fields[0].datatype = 99
    with pytest.raises(ConversionError, match='unknown datatype 99'):
        pointcloud2_to_array(msg)


def test_packed_rgb_round_trip() -> None:
    rgb = RNG.integers(0, 256, (50, 3), dtype=np.uint8)
    packed = pack_rgb(rgb)
    assert packed.dtype == np.float32
    assert packed.view(np.uint32)[0] == (int(rgb[0, 0]) << 16) | (int(rgb[0, 1]) << 8) | int(
        rgb[0, 2])
    assert np.array_equal(unpack_rgb(packed), rgb)


def test_labelled_cloud_fields() -> None:
    xyz = RNG.random((6, 3)).astype(np.float32)
    rgb = RNG.integers(0, 256, (6, 3), dtype=np.uint8)
    labels = np.array([0, 1, 1, 2, 0, 3])
    msg = labelled_cloud(xyz, rgb, labels, Header(frame_id='cam'))
    assert [(f.name, f.datatype) for f in msg.fields] == [
        ('x', PointField.FLOAT32), ('y', PointField.FLOAT32), ('z', PointField.FLOAT32),
        ('rgb', PointField.FLOAT32), ('label', PointField.UINT32)]
    back = pointcloud2_to_array(msg)
    assert np.array_equal(back['label'], labels)
    assert np.array_equal(unpack_rgb(back['rgb']), rgb)
    assert np.array_equal(np.stack([back['x'], back['y'], back['z']], 1), xyz)
    with pytest.raises(ConversionError, match='labels must be >= 0'):
        labelled_cloud(xyz, rgb, -labels)


def test_rgbd_frame_checks_pairing(frame) -> None:
    color = numpy_to_image(frame.rgb, 'rgb8')
    depth = numpy_to_image((frame.depth_m * 1000).astype(np.uint16), '16UC1')
    info = CameraInfo(height=frame.shape[0], width=frame.shape[1],
                      k=frame.K.reshape(-1).tolist())
    built = rgbd_frame(color, depth, info, 'f')
    assert np.array_equal(built.rgb, frame.rgb) and np.allclose(built.depth_m, frame.depth_m)
    with pytest.raises(ConversionError, match='no camera_info'):
        rgbd_frame(color, depth, None, 'f')
    small = numpy_to_image(np.ones((4, 4), np.uint16), '16UC1')
    with pytest.raises(ConversionError, match='does not match colour'):
        rgbd_frame(color, small, info, 'f')
    info.width = 10
    with pytest.raises(ConversionError, match='camera_info is 10x'):
        rgbd_frame(color, depth, info, 'f')


def test_label_image_is_32sc1_with_the_header() -> None:
    labels = RNG.integers(0, 7, (4, 5)).astype(np.int64)
    header = Header(frame_id='cam')
    header.stamp.sec = 3
    msg = label_image(labels, header)
    assert msg.encoding == '32SC1' and (msg.height, msg.width, msg.step) == (4, 5, 20)
    assert msg.header == header
    back = image_to_numpy(msg)
    assert back.dtype == np.int32 and np.array_equal(back, labels)
    with pytest.raises(ConversionError):
        label_image(np.full((2, 2), -1))
    with pytest.raises(ConversionError):
        label_image(np.zeros((2, 2), np.float32))


def test_is_dense_only_without_nan_points() -> None:
    xyz = RNG.random((5, 3)).astype(np.float32)
    rgb = np.zeros((5, 3), np.uint8)
    assert labelled_cloud(xyz, rgb, np.ones(5, np.uint32)).is_dense
    xyz[2] = np.nan
    assert not labelled_cloud(xyz, rgb, np.ones(5, np.uint32)).is_dense
    values = np.zeros(3, [('intensity', '<f4')])
    values['intensity'][1] = np.inf
    assert not array_to_pointcloud2(values).is_dense


def test_camera_info_warnings_for_distortion_and_a_p_unlike_k() -> None:
    K = [600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0]
    P = [600.0, 0.0, 320.0, 0.0, 0.0, 600.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert camera_info_warnings(CameraInfo(k=K, p=P, d=[0.0] * 5)) == []
    assert camera_info_warnings(CameraInfo(k=K)) == []  # P unset
    distorted = camera_info_warnings(CameraInfo(k=K, p=P, d=[0.1, 0, 0, 0, 0],
                                                distortion_model='plumb_bob'))
    assert len(distorted) == 1 and 'distortion plumb_bob' in distorted[0]
    other = list(P)
    other[0] = 590.0
    shifted = list(P)
    shifted[3] = -30.0  # a stereo baseline
    for p in (other, shifted):
        warnings = camera_info_warnings(CameraInfo(k=K, p=p))
        assert len(warnings) == 1 and 'differs from K' in warnings[0]


def test_stamps_round_trip_through_nanoseconds() -> None:
    from moransac_ros.conversions import ns_to_stamp, stamp_to_ns

    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789):
        stamp = ns_to_stamp(ns)
        assert 0 <= stamp.nanosec < 1_000_000_000 and stamp_to_ns(stamp) == ns
