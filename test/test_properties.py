"""
Property-based tests (hypothesis) of the two places bad bytes come in: the ROS message
conversions (``moransac_ros.conversions``) and the frame loader (``moransac_core.io.frames``).

* Valid messages and frames round-trip exactly.
* Arbitrary mutations of a valid message (step, encoding, sizes, fields, byte order, truncated
  data) either convert or raise ``ConversionError``; arbitrary arrays and damaged files give a
  valid Frame or ``FrameError``. Nothing else may escape.

Every test is derandomized (the same examples on every run) with a small example budget.
"""

from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField

from moransac_core.errors import FrameError
from moransac_core.io.frames import Frame, frame_from_arrays, load_frame, save_frame
from moransac_ros.conversions import (
    IMAGE_ENCODINGS,
    ConversionError,
    array_to_pointcloud2,
    camera_info_to_intrinsics,
    depth_to_metres,
    image_to_numpy,
    numpy_to_image,
    pointcloud2_to_array,
    rgb_from_image,
    rgbd_frame,
)

FAST = settings(derandomize=True, deadline=None, max_examples=150, database=None,
                suppress_health_check=[HealthCheck.too_slow])
UINT32 = st.integers(0, 2**32 - 1)
SMALL = st.integers(0, 12)
FIELD_TYPES = [np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32, np.float32,
               np.float64]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shape, dtype and bytes (NaN payloads included)."""
    return a.shape == b.shape and a.dtype == b.dtype and (
        np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes())


# --------------------------------------------------------------------------- images


@st.composite
def image_arrays(draw: st.DrawFn) -> tuple[str, np.ndarray]:
    encoding = draw(st.sampled_from(sorted(IMAGE_ENCODINGS)))
    dtype, channels = IMAGE_ENCODINGS[encoding]
    shape = (draw(st.integers(1, 6)), draw(st.integers(1, 6)))
    shape += (channels,) if channels > 1 else ()
    raw = draw(st.binary(min_size=int(np.prod(shape)) * dtype.itemsize,
                         max_size=int(np.prod(shape)) * dtype.itemsize))
    return encoding, np.frombuffer(raw, dtype).reshape(shape)


@FAST
@given(image_arrays(), st.integers(0, 9), st.booleans())
def test_valid_images_round_trip_exactly(case, padding: int, bigendian: bool) -> None:
    encoding, array = case
    msg = numpy_to_image(array, encoding, step_padding=padding, bigendian=bigendian)
    assert _same(image_to_numpy(msg), array)
    if encoding in ('rgb8', 'bgr8'):
        expected = array[..., ::-1] if encoding == 'bgr8' else array
        assert _same(rgb_from_image(msg), np.ascontiguousarray(expected))


def _mutated_image(data: st.DataObject, msg: Image) -> Image:
    mutation = data.draw(st.sampled_from(
        ['step', 'height', 'width', 'encoding', 'bigendian', 'truncate', 'extend', 'huge']))
    if mutation == 'step':
        msg.step = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'height':
        msg.height = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'width':
        msg.width = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'encoding':
        msg.encoding = data.draw(st.one_of(st.sampled_from(
            [*IMAGE_ENCODINGS, 'yuv422', 'bayer_rggb8', '8UC3', '', 'RGB8']), st.text(max_size=8)))
    elif mutation == 'bigendian':
        msg.is_bigendian = data.draw(st.integers(0, 255))
    elif mutation == 'truncate':
        msg.data = bytes(msg.data)[:data.draw(st.integers(0, max(len(msg.data) - 1, 0)))]
    elif mutation == 'extend':
        msg.data = bytes(msg.data) + data.draw(st.binary(min_size=1, max_size=9))
    else:
        msg.height, msg.width, msg.step = (data.draw(UINT32) for _ in range(3))
    return msg


@FAST
@given(image_arrays(), st.data())
def test_mutated_images_convert_or_raise_conversion_error(case, data: st.DataObject) -> None:
    encoding, array = case
    msg = numpy_to_image(array, encoding, step_padding=data.draw(st.integers(0, 3)))
    for _ in range(data.draw(st.integers(1, 3))):
        msg = _mutated_image(data, msg)
    for convert in (image_to_numpy, rgb_from_image, depth_to_metres):
        try:
            out = convert(msg)
        except ConversionError as exc:
            assert '\n' not in str(exc)
        else:
            assert isinstance(out, np.ndarray) and out.shape[:2] == (msg.height, msg.width)


# --------------------------------------------------------------------------- CameraInfo

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@FAST
@given(st.lists(st.one_of(FLOATS, st.floats(-2000, 2000)), min_size=9, max_size=9),
       st.integers(0, 5000), st.integers(0, 5000))
def test_camera_info_gives_intrinsics_or_conversion_error(k: list[float], height: int,
                                                          width: int) -> None:
    msg = CameraInfo(k=k, height=height, width=width)
    try:
        K = camera_info_to_intrinsics(msg)
    except ConversionError as exc:
        assert '\n' not in str(exc)
    else:
        assert K.shape == (3, 3) and np.array_equal(K, np.reshape(k, (3, 3)))
        assert np.isfinite(K).all() and K[0, 0] > 0 and K[1, 1] > 0


GOOD_K = [50.0, 0.0, 2.0, 0.0, 50.0, 2.0, 0.0, 0.0, 1.0]


@FAST
@given(st.one_of(st.just(GOOD_K),
                 st.lists(st.one_of(FLOATS, st.floats(-2000, 2000)), min_size=9, max_size=9)),
       st.sampled_from([0, 4, 5]), st.sampled_from([0, 4, 5]),
       st.sampled_from(['16UC1', '32FC1', 'mono8']), st.binary(min_size=80, max_size=80))
def test_rgbd_frame_gives_a_valid_frame_or_a_clear_error(k, info_h, info_w, depth_encoding,
                                                         noise: bytes) -> None:
    from moransac_core.io.frames import validate_frame

    rng = np.random.default_rng(int.from_bytes(noise[:4], 'little'))
    color = numpy_to_image(rng.integers(0, 256, (4, 5, 3), dtype=np.uint8), 'rgb8')
    dtype, _ = IMAGE_ENCODINGS[depth_encoding]
    depth = numpy_to_image(np.frombuffer(noise[:20 * dtype.itemsize], dtype).reshape(4, 5),
                           depth_encoding)
    try:
        frame = rgbd_frame(color, depth, CameraInfo(k=k, height=info_h, width=info_w), 'f')
    except (ConversionError, FrameError) as exc:
        assert '\n' not in str(exc)
    else:
        assert validate_frame(frame) is frame


# --------------------------------------------------------------------------- PointCloud2


@st.composite
def structured_points(draw: st.DrawFn) -> np.ndarray:
    names = draw(st.lists(st.sampled_from(['x', 'y', 'z', 'rgb', 'label', 'intensity', 'ring',
                                           't', 'normal']), min_size=1, max_size=5,
                          unique=True))
    fields = []
    for name in names:
        base = np.dtype(draw(st.sampled_from(FIELD_TYPES))).newbyteorder(
            draw(st.sampled_from('<>=')))
        count = draw(st.integers(1, 3))
        fields.append((name, base) if count == 1 else (name, base, (count,)))
    dtype = np.dtype(fields)
    shape = draw(st.one_of(st.tuples(st.integers(0, 7)),
                           st.tuples(st.integers(2, 4), st.integers(1, 4))))
    raw = draw(st.binary(min_size=int(np.prod(shape)) * dtype.itemsize,
                         max_size=int(np.prod(shape)) * dtype.itemsize))
    return np.frombuffer(raw, dtype).reshape(shape)


@FAST
@given(structured_points())
def test_valid_clouds_round_trip_exactly(points: np.ndarray) -> None:
    back = pointcloud2_to_array(array_to_pointcloud2(points))
    assert back.shape == points.shape and back.dtype.names == points.dtype.names
    for name in points.dtype.names:
        native = points[name].astype(points.dtype.fields[name][0].base.newbyteorder('='))
        assert _same(back[name], native), name


def _mutated_cloud(data: st.DataObject, msg: PointCloud2) -> PointCloud2:
    mutation = data.draw(st.sampled_from(
        ['point_step', 'row_step', 'width', 'height', 'bigendian', 'truncate', 'extend',
         'drop_field', 'field_offset', 'field_type', 'field_count', 'field_name',
         'duplicate_field', 'no_fields']))
    fields = list(msg.fields)
    pick = data.draw(st.integers(0, max(len(fields) - 1, 0)))
    if mutation == 'point_step':
        msg.point_step = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'row_step':
        msg.row_step = data.draw(st.one_of(st.integers(0, 200), UINT32))
    elif mutation == 'width':
        msg.width = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'height':
        msg.height = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'bigendian':
        msg.is_bigendian = not msg.is_bigendian
    elif mutation == 'truncate':
        msg.data = bytes(msg.data)[:data.draw(st.integers(0, max(len(msg.data) - 1, 0)))]
    elif mutation == 'extend':
        msg.data = bytes(msg.data) + data.draw(st.binary(min_size=1, max_size=9))
    elif mutation == 'drop_field' and fields:
        del fields[pick]
    elif mutation == 'field_offset' and fields:
        fields[pick].offset = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'field_type' and fields:
        fields[pick].datatype = data.draw(st.integers(0, 255))
    elif mutation == 'field_count' and fields:
        fields[pick].count = data.draw(st.one_of(SMALL, UINT32))
    elif mutation == 'field_name' and fields:
        fields[pick].name = data.draw(st.sampled_from(['', 'x', 'label', 'a b', 'é']))
    elif mutation == 'duplicate_field' and fields:
        fields.append(PointField(name=fields[pick].name, offset=fields[pick].offset,
                                 datatype=fields[pick].datatype, count=fields[pick].count))
    elif mutation == 'no_fields':
        fields = []
    msg.fields = fields
    return msg


@FAST
@given(structured_points(), st.data())
def test_mutated_clouds_convert_or_raise_conversion_error(points: np.ndarray,
                                                          data: st.DataObject) -> None:
    msg = array_to_pointcloud2(points)
    for _ in range(data.draw(st.integers(1, 3))):
        msg = _mutated_cloud(data, msg)
    try:
        out = pointcloud2_to_array(msg)
    except ConversionError as exc:
        assert '\n' not in str(exc)
    else:
        assert out.dtype.names is not None or len(msg.fields) == 0
        assert out.size == msg.width * msg.height


# --------------------------------------------------------------------------- frames


@st.composite
def valid_arrays(draw: st.DrawFn) -> dict[str, np.ndarray]:
    h, w = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    depth = rng.uniform(0.05, 5.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < draw(st.floats(0.0, 0.9))] = 0.0
    depth.flat[draw(st.integers(0, h * w - 1))] = np.float32(0.8)  # at least one valid pixel
    fx, fy = draw(st.floats(1.0, 2000.0)), draw(st.floats(1.0, 2000.0))
    K = np.array([[fx, 0.0, draw(st.floats(-10, 10))], [0.0, fy, draw(st.floats(-10, 10))],
                  [0.0, 0.0, 1.0]])
    arrays = {'rgb': rng.integers(0, 256, (h, w, 3), dtype=np.uint8), 'depth': depth, 'K': K}
    if draw(st.booleans()):
        arrays['labels'] = rng.integers(-1, 2**31 - 1, (h, w)).astype(np.int32)
    if draw(st.booleans()):
        arrays['objects'] = rng.integers(0, 9, (h, w)).astype(np.int32)
    if draw(st.booleans()):
        arrays['normals'] = rng.normal(size=(h, w, 3)).astype(np.float32)
    return arrays


def _assert_same_frame(a: Frame, b: Frame) -> None:
    for key in ('rgb', 'depth_m', 'K', 'labels', 'objects', 'normals'):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert _same(x, y), key


@FAST
@given(valid_arrays(), st.booleans())
def test_valid_frames_round_trip_exactly(arrays: dict[str, np.ndarray], compress: bool) -> None:
    frame = frame_from_arrays(arrays, 'drawn')
    assert _same(frame.depth_m, arrays['depth']) and _same(frame.rgb, arrays['rgb'])
    with tempfile.TemporaryDirectory() as folder:
        loaded = load_frame(save_frame(Path(folder) / 'f.npz', frame, compress=compress))
    _assert_same_frame(loaded, frame)


DTYPES = [np.uint8, np.uint16, np.int16, np.int32, np.int64, np.uint64, np.float16, np.float32,
          np.float64, np.bool_, np.complex64, np.dtype('U2'), np.dtype('S2'), np.dtype('m8[s]')]


@st.composite
def any_array(draw: st.DrawFn) -> np.ndarray:
    dtype = np.dtype(draw(st.sampled_from(DTYPES)))
    shape = draw(hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=5))
    if dtype.kind in 'US':
        return np.full(shape, draw(st.sampled_from(['1', 'a', ''])), dtype)
    if dtype.kind == 'm':
        return np.ones(shape, dtype)
    return draw(hnp.arrays(dtype, shape))


KEYS = ['rgb', 'depth', 'K', 'depth_scale', 'labels', 'objects', 'normals', 'extra']


@FAST
@given(valid_arrays(), st.dictionaries(st.sampled_from(KEYS), any_array(), max_size=3),
       st.lists(st.sampled_from(KEYS), max_size=2))
def test_arbitrary_arrays_give_a_frame_or_frame_error(arrays, replace, drop) -> None:
    arrays = {**arrays, **replace}
    for key in drop:
        arrays.pop(key, None)
    try:
        frame = frame_from_arrays(arrays, 'drawn')
    except FrameError as exc:
        assert str(exc).startswith('drawn: ') and '\n' not in str(exc)
    else:
        depth = frame.depth_m
        assert depth.dtype == np.float32 and depth.shape == frame.rgb.shape[:2]
        assert np.isfinite(depth).all() and (depth >= 0).all() and (depth > 0).any()
        assert frame.K.shape == (3, 3) and np.isfinite(frame.K).all()
        for key in ('labels', 'objects'):
            value = getattr(frame, key)
            assert value is None or (value.dtype == np.int32 and value.shape == depth.shape)


@pytest.mark.filterwarnings('ignore:Duplicate name')
@settings(FAST, max_examples=80)
@given(valid_arrays(), st.booleans(), st.data())
def test_damaged_frame_files_give_a_frame_or_frame_error(arrays, compress: bool,
                                                         data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = save_frame(Path(folder) / 'f.npz', frame_from_arrays(arrays, 'x'),
                          compress=compress)
        raw = bytearray(path.read_bytes())
        how = data.draw(st.sampled_from(['truncate', 'flip', 'zero_tail', 'rename_member']))
        if how == 'truncate':
            raw = raw[:data.draw(st.integers(0, len(raw) - 1))]
        elif how == 'flip':
            for at in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=8)):
                raw[at] ^= data.draw(st.integers(1, 255))
        elif how == 'zero_tail':
            start = data.draw(st.integers(0, len(raw) - 1))
            raw[start:] = bytes(len(raw) - start)
        path.write_bytes(bytes(raw))
        if how == 'rename_member':
            with zipfile.ZipFile(path) as source:
                members = {i.filename: source.read(i) for i in source.infolist()}
            with zipfile.ZipFile(path, 'w') as target:
                for name, content in members.items():
                    target.writestr(name.replace(data.draw(st.sampled_from(['rgb', 'K', 'depth'])),
                                                 'other'), content)
        try:
            frame = load_frame(path)
        except FrameError as exc:
            assert str(path) in str(exc) and '\n' not in str(exc)
        else:
            assert isinstance(frame, Frame) and (frame.depth_m > 0).any()
