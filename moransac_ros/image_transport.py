"""
image_transport's ``compressed`` and ``compressedDepth`` messages <-> Image, with OpenCV.

What the C++ plugins of ``image_transport_plugins`` write, read without them (they are not on
PyPI):

* ``compressed`` (``<topic>/compressed``): a ``sensor_msgs/CompressedImage`` holding a JPEG or
  PNG file; ``format`` is ``'<encoding>; <jpeg|png> compressed <coded encoding>'``, e.g.
  ``'rgb8; jpeg compressed bgr8'`` (an ``rgb8`` image is coded as ``bgr8``, OpenCV's order).
  A bare ``'jpeg'`` / ``'png'`` (ROS 1 and older publishers) is read as colour ``bgr8``.
* ``compressedDepth`` (``<topic>/compressedDepth``): a 12-byte ``ConfigHeader`` (int32
  format, 0 = inverse depth; float32 ``depthQuantA``, ``depthQuantB``), little-endian as on
  every ROS host, then a 16-bit PNG. For ``16UC1`` the PNG holds the depth itself; for
  ``32FC1`` it holds the quantised inverse depth ``q = uint16(A / z + B)`` with
  ``A = Z0 (Z0 + 1)``, ``B = 1 - A / depth_max`` (``q = 0``: no depth), decoded as
  ``z = A / (q - B)``. ``format`` is ``'<encoding>; compressedDepth png'`` (older
  publishers: ``'<encoding>; compressedDepth'``). RVL is not read.

Decoders return a plain :class:`Image` with the compressed message's header, so the rest of
the node converts it as a raw one; a malformed message raises
:class:`~moransac_ros.conversions.ConversionError`. The encoders are the twins the tests and
bag writers use.
"""

from __future__ import annotations

import struct

import numpy as np
from sensor_msgs.msg import CompressedImage, Image

from moransac_ros.conversions import ConversionError, image_to_numpy, numpy_to_image

__all__ = [
    'COLOR_TRANSPORTS',
    'DEPTH_TRANSPORTS',
    'decode_compressed',
    'decode_compressed_depth',
    'encode_compressed',
    'encode_compressed_depth',
    'transport_topic',
]

COLOR_TRANSPORTS = ('raw', 'compressed')
"""Values of the segmenter's ``image_transport`` parameter."""
DEPTH_TRANSPORTS = ('raw', 'compressedDepth')
"""Values of the segmenter's ``depth_image_transport`` parameter."""

_CONFIG_HEADER = struct.Struct('<iff')
_INV_DEPTH = 0
DEPTH_MAX_M = 10.0
"""compressed_depth_image_transport's default ``depth_max`` (metres)."""
DEPTH_QUANTIZATION = 100.0
"""compressed_depth_image_transport's default ``depth_quantization``."""


def transport_topic(base: str, transport: str) -> str:
    """Return the topic a ``transport`` publishes ``base`` on: ``base`` or ``base/transport``."""
    return base if transport == 'raw' else f'{base.rstrip("/")}/{transport}'


def _cv2():
    import cv2

    return cv2


def _decode_file(data: bytes, what: str) -> np.ndarray:
    cv2 = _cv2()
    buffer = np.frombuffer(bytes(data), np.uint8)
    pixels = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED) if buffer.size else None
    if pixels is None:
        raise ConversionError(f'{what}: {buffer.size} bytes that OpenCV cannot decode')
    return pixels


def decode_compressed(msg: CompressedImage) -> Image:
    """
    Return the Image of a ``compressed`` message: rgb8, bgr8 or mono8 as ``format`` says.

    ConversionError for an unknown format or data that is not a JPEG/PNG file.
    """
    encoding, _, rest = msg.format.partition(';')
    encoding = encoding.strip()
    if not rest:  # a bare 'jpeg' / 'png'
        encoding = 'bgr8' if encoding.lower() in ('jpeg', 'jpg', 'png') else encoding
    if encoding not in ('rgb8', 'bgr8', 'mono8'):
        raise ConversionError(f'compressed image format {msg.format!r}: the segmenter reads '
                              'rgb8, bgr8 or mono8')
    if rest and 'compressed' not in rest:
        raise ConversionError(f'compressed image format {msg.format!r} is not image_transport '
                              "'compressed'")
    pixels = _decode_file(msg.data, f'compressed {encoding} image')
    if encoding == 'mono8':
        if pixels.ndim != 2 or pixels.dtype != np.uint8:
            raise ConversionError(f'compressed mono8 image decoded to {pixels.dtype} '
                                  f'{pixels.shape}')
        return numpy_to_image(pixels, 'mono8', header=msg.header)
    if pixels.ndim != 3 or pixels.shape[2] != 3 or pixels.dtype != np.uint8:
        raise ConversionError(f'compressed {encoding} image decoded to {pixels.dtype} '
                              f'{pixels.shape}, not 8-bit 3-channel')
    bgr = pixels  # OpenCV decodes colour files as BGR
    return numpy_to_image(bgr[..., ::-1] if encoding == 'rgb8' else bgr, encoding,
                          header=msg.header)


def encode_compressed(image: Image, file_format: str = 'jpeg',
                      jpeg_quality: int = 95) -> CompressedImage:
    """
    Encode the ``compressed`` message of an Image.

    The ``compressed`` message of an rgb8, bgr8 or mono8 Image, as image_transport writes.
    """
    if file_format not in ('jpeg', 'png'):
        raise ConversionError(f'file_format must be jpeg or png, got {file_format!r}')
    if image.encoding not in ('rgb8', 'bgr8', 'mono8'):
        raise ConversionError(f'cannot compress a {image.encoding} image')
    cv2 = _cv2()
    pixels = image_to_numpy(image)
    coded = 'mono8' if image.encoding == 'mono8' else 'bgr8'
    if image.encoding == 'rgb8':
        pixels = np.ascontiguousarray(pixels[..., ::-1])
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if file_format == 'jpeg' else []
    ok, data = cv2.imencode(f'.{"jpg" if file_format == "jpeg" else "png"}', pixels, params)
    if not ok:
        raise ConversionError(f'OpenCV could not encode a {image.encoding} {file_format}')
    return CompressedImage(header=image.header, data=data.tobytes(),
                           format=f'{image.encoding}; {file_format} compressed {coded}')


def decode_compressed_depth(msg: CompressedImage) -> Image:
    """
    Return the 16UC1 or 32FC1 Image of a ``compressedDepth`` message (32FC1 holes: NaN).

    ConversionError for an unknown format, a short message or a PNG that does not decode to
    one 16-bit channel.
    """
    encoding, _, rest = msg.format.partition(';')
    encoding, rest = encoding.strip(), rest.strip()
    if rest and not (rest == 'compressedDepth' or rest.startswith('compressedDepth png')):
        raise ConversionError(f'compressedDepth format {msg.format!r}: only png is read')
    if encoding not in ('16UC1', 'mono16', '32FC1'):
        raise ConversionError(f'compressedDepth format {msg.format!r}: depth must be 16UC1 '
                              'or 32FC1')
    data = bytes(msg.data)
    if len(data) <= _CONFIG_HEADER.size:
        raise ConversionError(f'compressedDepth message of {len(data)} bytes has no image '
                              f'after its {_CONFIG_HEADER.size}-byte header')
    _, quant_a, quant_b = _CONFIG_HEADER.unpack_from(data)
    pixels = _decode_file(data[_CONFIG_HEADER.size:], f'compressedDepth {encoding} image')
    if pixels.ndim != 2 or pixels.dtype != np.uint16:
        raise ConversionError(f'compressedDepth {encoding} PNG decoded to {pixels.dtype} '
                              f'{pixels.shape}, not one 16-bit channel')
    if encoding != '32FC1':
        return numpy_to_image(pixels, encoding, header=msg.header)
    inverse = pixels.astype(np.float32)
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = np.float32(quant_a) / (inverse - np.float32(quant_b))
    depth[pixels == 0] = np.nan
    return numpy_to_image(depth.astype(np.float32), '32FC1', header=msg.header)


def encode_compressed_depth(image: Image, depth_max_m: float = DEPTH_MAX_M,
                            depth_quantization: float = DEPTH_QUANTIZATION,
                            png_level: int = 9) -> CompressedImage:
    """
    Encode the ``compressedDepth`` message of a 16UC1 (mm) or 32FC1 (m) Image.

    The ``compressedDepth`` message of a 16UC1 (mm) or 32FC1 (m) Image, as the plugin writes.

    16UC1 beyond ``depth_max_m`` and 32FC1 at or beyond it (or NaN) become 0, no depth.
    """
    cv2 = _cv2()
    pixels = image_to_numpy(image)
    if image.encoding in ('16UC1', 'mono16'):
        coded = pixels.copy()
        coded[coded > np.uint16(depth_max_m * 1000.0)] = 0
        header = _CONFIG_HEADER.pack(_INV_DEPTH, 0.0, 0.0)
    elif image.encoding == '32FC1':
        quant_a = np.float32(depth_quantization * (depth_quantization + 1.0))
        quant_b = np.float32(1.0) - quant_a / np.float32(depth_max_m)
        near = np.nan_to_num(pixels, nan=np.inf) < np.float32(depth_max_m)
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            inverse = np.where(near, quant_a / pixels + quant_b, 0.0)
        coded = np.clip(np.nan_to_num(inverse, posinf=0.0), 0, 65535).astype(np.uint16)
        header = _CONFIG_HEADER.pack(_INV_DEPTH, float(quant_a), float(quant_b))
    else:
        raise ConversionError(f'compressedDepth needs a 16UC1 or 32FC1 image, got '
                              f'{image.encoding!r}')
    ok, data = cv2.imencode('.png', coded, [cv2.IMWRITE_PNG_COMPRESSION, png_level])
    if not ok:
        raise ConversionError('OpenCV could not encode the depth PNG')
    return CompressedImage(header=image.header, data=header + data.tobytes(),
                           format=f'{image.encoding}; compressedDepth png')
