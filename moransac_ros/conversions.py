"""
Messages <-> numpy: Image, CameraInfo, PointCloud2 and the labelled cluster cloud.

Written here because cv_bridge and sensor_msgs_py are not on PyPI. Every malformed message
raises :class:`ConversionError` (a ValueError) with one line saying what is wrong.
"""

from __future__ import annotations

import array as array_module

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Header

from moransac_core.io.frames import Frame, validate_frame

__all__ = [
    'IMAGE_ENCODINGS',
    'LABELLED_CLOUD_DTYPE',
    'ConversionError',
    'array_to_pointcloud2',
    'camera_info_to_intrinsics',
    'camera_info_warnings',
    'depth_to_metres',
    'image_to_numpy',
    'label_image',
    'labelled_cloud',
    'ns_to_stamp',
    'numpy_to_image',
    'pack_rgb',
    'pointcloud2_to_array',
    'rgb_from_image',
    'rgbd_frame',
    'stamp_to_ns',
    'unpack_rgb',
]


class ConversionError(ValueError):
    """A message cannot be converted (unknown encoding, sizes that do not add up, ...)."""


IMAGE_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    'rgb8': (np.dtype(np.uint8), 3),
    'bgr8': (np.dtype(np.uint8), 3),
    'mono8': (np.dtype(np.uint8), 1),
    '16UC1': (np.dtype(np.uint16), 1),
    'mono16': (np.dtype(np.uint16), 1),
    '32FC1': (np.dtype(np.float32), 1),
    '32SC1': (np.dtype(np.int32), 1),
}
"""Supported encodings: element dtype and channels."""

_FIELD_DTYPES = {
    PointField.INT8: np.dtype(np.int8), PointField.UINT8: np.dtype(np.uint8),
    PointField.INT16: np.dtype(np.int16), PointField.UINT16: np.dtype(np.uint16),
    PointField.INT32: np.dtype(np.int32), PointField.UINT32: np.dtype(np.uint32),
    PointField.FLOAT32: np.dtype(np.float32), PointField.FLOAT64: np.dtype(np.float64),
}
_DTYPE_FIELDS = {dtype: code for code, dtype in _FIELD_DTYPES.items()}

LABELLED_CLOUD_DTYPE = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('rgb', '<f4'),
                                 ('label', '<u4')])
"""Points of ``/moransac/clusters``: camera frame metres, packed colour, label (0 = none)."""


def _byte_array(array: np.ndarray) -> array_module.array:
    # The message setters take an array('B') as is; bytes would be checked value by value.
    out = array_module.array('B')
    out.frombytes(np.ascontiguousarray(array).view(np.uint8).reshape(-1))
    return out


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """
    Return the ``builtin_interfaces/Time`` of ``stamp_ns`` nanoseconds.

    The inverse of :func:`stamp_to_ns`.
    """
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


# --------------------------------------------------------------------------- images


def image_to_numpy(msg: Image) -> np.ndarray:
    """
    Return the pixels of ``msg`` as (H, W) or (H, W, C) in native byte order.

    Row padding (``step`` larger than a row) is dropped and big-endian data swapped.
    Raises ConversionError for an unsupported encoding or sizes that do not add up.
    """
    if msg.encoding not in IMAGE_ENCODINGS:
        raise ConversionError(f'unsupported image encoding {msg.encoding!r} (supported: '
                              f'{", ".join(IMAGE_ENCODINGS)})')
    dtype, channels = IMAGE_ENCODINGS[msg.encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * channels * dtype.itemsize
    if height == 0 or width == 0:
        raise ConversionError(f'empty {msg.encoding} image ({width}x{height})')
    if step < row_bytes:
        raise ConversionError(f'{msg.encoding} image step {step} is less than a row of '
                              f'{width} pixels ({row_bytes} bytes)')
    data = np.frombuffer(msg.data, np.uint8)
    if data.size != step * height:
        raise ConversionError(f'{msg.encoding} image of {width}x{height} with step {step} '
                              f'needs {step * height} bytes, got {data.size}')
    try:
        rows = data.reshape(height, step)[:, :row_bytes]
        order = '>' if msg.is_bigendian else '<'
        pixels = np.ascontiguousarray(rows).view(dtype.newbyteorder(order))
        pixels = pixels.astype(dtype, copy=False)  # native order
        return pixels.reshape((height, width, channels) if channels > 1 else (height, width))
    except (ValueError, TypeError, MemoryError) as exc:  # a last resort: checked above
        raise ConversionError(f'malformed {msg.encoding} image ({exc})') from exc


def numpy_to_image(array: np.ndarray, encoding: str, *, header: Header | None = None,
                   step_padding: int = 0, bigendian: bool = False) -> Image:
    """
    Build an Image of ``array`` (H, W) or (H, W, C) in ``encoding``.

    ``step_padding`` extra bytes end each row; ``bigendian`` stores multi-byte pixels
    big-endian. Raises ConversionError when the array does not fit the encoding.
    """
    if encoding not in IMAGE_ENCODINGS:
        raise ConversionError(f'unsupported image encoding {encoding!r}')
    dtype, channels = IMAGE_ENCODINGS[encoding]
    array = np.asarray(array)
    expected = 2 if channels == 1 else 3
    if array.ndim != expected or (channels > 1 and array.shape[2] != channels):
        raise ConversionError(f'{encoding} needs an array of {channels} channel(s), got shape '
                              f'{array.shape}')
    height, width = array.shape[:2]
    pixels = array.astype(dtype.newbyteorder('>' if bigendian else '<'), copy=False)
    rows = np.ascontiguousarray(pixels).view(np.uint8).reshape(
        height, width * channels * dtype.itemsize)  # explicit: -1 fails on 0 rows
    if step_padding:
        rows = np.concatenate([rows, np.zeros((height, step_padding), np.uint8)], axis=1)
    msg = Image(header=header or Header(), height=height, width=width, encoding=encoding,
                is_bigendian=int(bigendian), step=rows.shape[1])
    msg.data = _byte_array(rows)
    return msg


def rgb_from_image(msg: Image) -> np.ndarray:
    """Return a colour image (rgb8 or bgr8) as (H, W, 3) uint8 RGB."""
    if msg.encoding not in ('rgb8', 'bgr8'):
        raise ConversionError(f'colour image must be rgb8 or bgr8, got {msg.encoding!r}')
    pixels = image_to_numpy(msg)
    return np.ascontiguousarray(pixels[..., ::-1]) if msg.encoding == 'bgr8' else pixels


def depth_to_metres(msg: Image) -> np.ndarray:
    """
    Return a depth image (16UC1/mono16 millimetres or 32FC1 metres) as (H, W) float32 metres.

    Invalid depth (0, NaN, inf, negative) becomes 0.
    """
    if msg.encoding in ('16UC1', 'mono16'):
        return image_to_numpy(msg).astype(np.float32) * np.float32(0.001)
    if msg.encoding != '32FC1':
        raise ConversionError(f'depth image must be 16UC1 or 32FC1, got {msg.encoding!r}')
    depth = image_to_numpy(msg).astype(np.float32, copy=True)
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth


def camera_info_warnings(msg: CameraInfo) -> list[str]:
    """
    Return what of ``msg`` the segmenter ignores, one line each (empty: nothing).

    It back-projects with ``K`` alone, so non-zero distortion ``d`` (an unrectified image)
    and a projection ``P`` whose left 3x3 differs from ``K`` or that has a translation (a
    rectified or stereo-offset camera) are worth a warning. An all-zero ``P`` counts as unset.
    """
    warnings = []
    d = np.asarray(msg.d, np.float64)
    if d.size and (~np.isfinite(d) | (d != 0)).any():
        warnings.append(f'camera_info has distortion {msg.distortion_model or "(no model)"} '
                        f'd={np.round(d, 6).tolist()}: the images are used as if rectified '
                        '(subscribe to a rectified stream)')
    P, K = np.asarray(msg.p, np.float64), np.asarray(msg.k, np.float64)
    if P.shape == (12,) and K.shape == (9,) and P.any():
        P, K = P.reshape(3, 4), K.reshape(3, 3)
        if not (np.allclose(P[:, :3], K, rtol=1e-6, atol=1e-9) and not P[:, 3].any()):
            warnings.append(f'camera_info P {np.round(P, 3).tolist()} differs from K '
                            f'{np.round(K, 3).tolist()}: the segmenter uses K')
    return warnings


def camera_info_to_intrinsics(msg: CameraInfo) -> np.ndarray:
    """Return the (3, 3) float64 intrinsics of ``msg``; ConversionError when unusable."""
    K = np.asarray(msg.k, np.float64)
    if K.shape != (9,) or not np.isfinite(K).all():
        raise ConversionError('camera_info k must hold 9 finite numbers')
    K = K.reshape(3, 3)
    with np.errstate(over='ignore', invalid='ignore'):  # det of huge entries: inf
        determinant = abs(np.linalg.det(K))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or determinant < 1e-9:
        raise ConversionError('camera_info k is singular or has non-positive focal lengths')
    return K


# --------------------------------------------------------------------------- PointCloud2


def _cloud_dtype(msg: PointCloud2) -> np.dtype:
    names, formats, offsets = [], [], []
    order = '>' if msg.is_bigendian else '<'
    point_step = int(msg.point_step)
    for field in msg.fields:
        if not field.name:
            raise ConversionError('a point field has an empty name')
        if field.name in names:
            raise ConversionError(f'point field {field.name!r} appears twice')
        if field.datatype not in _FIELD_DTYPES:
            raise ConversionError(f'point field {field.name!r} has unknown datatype '
                                  f'{field.datatype}')
        base = _FIELD_DTYPES[field.datatype].newbyteorder(order)
        count = max(int(field.count), 1)
        if int(field.offset) + count * base.itemsize > point_step:
            raise ConversionError(f'point field {field.name!r} ({count} x {base.itemsize} bytes '
                                  f'at offset {field.offset}) does not fit point_step '
                                  f'{point_step}')
        names.append(field.name)
        formats.append(base if count == 1 else np.dtype((base, (count,))))
        offsets.append(int(field.offset))
    try:
        return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                         'itemsize': int(msg.point_step)})
    except ValueError as exc:
        raise ConversionError(f'point fields do not fit point_step {msg.point_step} '
                              f'({exc})') from exc


def pointcloud2_to_array(msg: PointCloud2) -> np.ndarray:
    """
    Return the points of ``msg`` as a structured array in native byte order.

    Shape (height, width), row-major, for an organised cloud (height > 1), else (width,).
    Row padding (``row_step`` larger than ``width * point_step``) is dropped.
    """
    dtype = _cloud_dtype(msg)
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    if point_step == 0 and width > 0:
        raise ConversionError(f'cloud of width {width} has point_step 0')
    if row_step < width * point_step:
        raise ConversionError(f'cloud row_step {row_step} is less than width {width} x '
                              f'point_step {point_step}')
    data = np.frombuffer(msg.data, np.uint8)
    if data.size != row_step * height:
        raise ConversionError(f'cloud of {width}x{height} with row_step {row_step} needs '
                              f'{row_step * height} bytes, got {data.size}')
    try:
        rows = np.ascontiguousarray(data.reshape(height, row_step)[:, :width * point_step])
        points = rows.view(dtype).reshape(height, width)
        native = np.dtype([(name, points.dtype.fields[name][0].newbyteorder('='))
                           for name in dtype.names])
        out = np.empty(points.shape, native)
        for name in dtype.names:
            out[name] = points[name]
    except (ValueError, TypeError, MemoryError) as exc:  # a last resort: checked above
        raise ConversionError(f'malformed cloud ({exc})') from exc
    return out if height > 1 else out.reshape(-1)


def array_to_pointcloud2(points: np.ndarray, header: Header | None = None) -> PointCloud2:
    """
    Build a PointCloud2 of a structured array: (N,) unorganised, (H, W) organised.

    Fields keep the array's order and types (each an int/uint/float of 1-8 bytes, possibly
    a fixed-length sub-array); the layout is packed little-endian. ``is_dense`` is true when
    every point is finite: its ``x, y, z`` (or, without those, every float field).
    """
    points = np.asarray(points)
    if points.dtype.names is None or points.ndim not in (1, 2):
        raise ConversionError(f'points must be a 1-D or 2-D structured array, got '
                              f'{points.dtype} with shape {points.shape}')
    fields, packed, offset = [], [], 0
    names = points.dtype.names
    checked = [n for n in ('x', 'y', 'z') if n in names] or [
        n for n in names if points.dtype.fields[n][0].base.kind == 'f']
    dense = all(bool(np.isfinite(points[n]).all()) for n in checked)
    for name in points.dtype.names:
        field_dtype = points.dtype.fields[name][0]
        base, shape = field_dtype.base.newbyteorder('<'), field_dtype.shape
        code = _DTYPE_FIELDS.get(base.newbyteorder('='))
        if code is None:
            raise ConversionError(f'field {name!r} has unsupported dtype {field_dtype}')
        count = int(np.prod(shape)) if shape else 1
        fields.append(PointField(name=name, offset=offset, datatype=code, count=count))
        packed.append((name, base, shape) if shape else (name, base))
        offset += base.itemsize * count
    height, width = points.shape if points.ndim == 2 else (1, points.shape[0])
    layout = points
    if points.dtype != np.dtype(packed):  # already packed little-endian: no second copy
        layout = np.empty(points.shape, np.dtype(packed))
        for name in points.dtype.names:
            layout[name] = points[name]
    msg = PointCloud2(header=header or Header(), height=height, width=width, fields=fields,
                      is_bigendian=False, point_step=offset, row_step=offset * width,
                      is_dense=dense)
    msg.data = _byte_array(layout)
    return msg


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """Pack (N, 3) uint8 colours into PCL's float32 ``rgb`` (0x00RRGGBB reinterpreted)."""
    rgb = np.asarray(rgb, np.uint32)
    packed = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    return packed.astype('<u4').view('<f4')


def unpack_rgb(packed: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pack_rgb`: (N,) float32 -> (N, 3) uint8."""
    value = np.ascontiguousarray(packed, '<f4').view('<u4')
    return np.stack([(value >> 16) & 255, (value >> 8) & 255, value & 255],
                    axis=-1).astype(np.uint8)


def labelled_cloud(xyz: np.ndarray, rgb: np.ndarray, labels: np.ndarray,
                   header: Header | None = None) -> PointCloud2:
    """
    Build the cluster cloud: ``xyz`` (N, 3) metres, ``rgb`` (N, 3) uint8, ``labels`` (N,).

    Fields ``x, y, z`` float32, ``rgb`` packed float32, ``label`` uint32 (0 = unassigned).
    """
    xyz = np.asarray(xyz)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(rgb) != len(xyz) or len(labels) != len(xyz):
        raise ConversionError(f'labelled cloud needs xyz (N, 3), rgb (N, 3), labels (N,); got '
                              f'{xyz.shape}, {np.shape(rgb)}, {np.shape(labels)}')
    if np.any(np.asarray(labels) < 0):
        raise ConversionError('labels must be >= 0')
    points = np.empty(len(xyz), LABELLED_CLOUD_DTYPE)
    points['x'], points['y'], points['z'] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    points['rgb'] = pack_rgb(rgb)
    points['label'] = labels
    return array_to_pointcloud2(points, header)


def label_image(labels: np.ndarray, header: Header | None = None) -> Image:
    """
    Build the label image of ``moransac/labels``: ``labels`` (H, W), ``32SC1``.

    0 = unassigned or invalid depth, 1..M = the cluster's label in the cloud.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ConversionError(f'labels must be an (H, W) integer array, got {labels.dtype} '
                              f'{labels.shape}')
    if labels.size and (labels.min() < 0 or labels.max() > np.iinfo(np.int32).max):
        raise ConversionError('labels must lie in 0 .. 2**31 - 1')
    return numpy_to_image(labels.astype(np.int32, copy=False), '32SC1', header=header)


def rgbd_frame(color: Image, depth: Image, info: CameraInfo | None, name: str) -> Frame:
    """
    Build a validated core Frame of paired colour and aligned depth images.

    Build a validated core Frame of paired colour and aligned depth images and their
    camera_info; ConversionError (or FrameError) names what is wrong.
    """
    if info is None:
        raise ConversionError('no camera_info received yet')
    rgb = rgb_from_image(color)
    depth_m = depth_to_metres(depth)
    if depth_m.shape != rgb.shape[:2]:
        raise ConversionError(f'depth {depth_m.shape[1]}x{depth_m.shape[0]} does not match '
                              f'colour {rgb.shape[1]}x{rgb.shape[0]}')
    if (int(info.height), int(info.width)) not in ((0, 0), rgb.shape[:2]):
        raise ConversionError(f'camera_info is {info.width}x{info.height}, images are '
                              f'{rgb.shape[1]}x{rgb.shape[0]}')
    return validate_frame(Frame(rgb=rgb, depth_m=depth_m, K=camera_info_to_intrinsics(info),
                                name=name))
