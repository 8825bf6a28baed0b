"""
The frame: one RGB-D image with intrinsics and optional ground truth, stored as ``.npz``.

Keys of the file format:

``rgb``       (H, W, 3) uint8
``depth``     (H, W) float32 metres (0, negative, NaN or inf = invalid), or uint16 with
              ``depth_scale``
``depth_scale`` scalar, metres per unit (uint16 depth only)
``K``         (3, 3) float64 pinhole intrinsics
``labels``    optional (H, W) int32 plane instances (0 = non-planar/unassigned, -1 = ignore)
``objects``   optional (H, W) int32 object ids (0 = background)
``normals``   optional (H, W, 3) float32 ground-truth surface normals (synthetic frames)
"""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from moransac_core.errors import FrameError
from moransac_core.geometry.cloud import valid_depth_mask

__all__ = [
    'MAX_DEPTH_M',
    'Frame',
    'frame_from_arrays',
    'load_frame',
    'save_frame',
    'validate_frame',
]

MAX_DEPTH_M = 1000.0
"""Depth beyond this is refused as implausible (wrong units or ``depth_scale``)."""

_INT32 = np.iinfo(np.int32)


@dataclass
class Frame:
    """An RGB-D frame in memory; ``depth_m`` is float32 metres with 0 marking invalid pixels."""

    rgb: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray
    labels: np.ndarray | None = None
    objects: np.ndarray | None = None
    normals: np.ndarray | None = None
    name: str = 'frame'

    @property
    def shape(self) -> tuple[int, int]:
        return int(self.depth_m.shape[0]), int(self.depth_m.shape[1])


def _depth_to_metres(depth: np.ndarray, scale: float | None, where: str) -> np.ndarray:
    if depth.ndim != 2:
        raise FrameError(f'{where}: depth must be (H, W), got shape {depth.shape}')
    if np.issubdtype(depth.dtype, np.integer):
        if scale is None:
            raise FrameError(f'{where}: integer depth needs depth_scale (metres per unit)')
        if not np.isfinite(scale) or scale <= 0:
            raise FrameError(f'{where}: depth_scale must be positive and finite, got {scale}')
        with np.errstate(over='ignore'):
            metres = depth.astype(np.float32) * np.float32(scale)
        if np.isinf(metres).any():
            raise FrameError(f'{where}: depth x depth_scale {scale:g} overflows float32 metres')
        metres[metres < 0] = 0.0  # a negative reading is invalid, as in float depth
        return metres
    if not np.issubdtype(depth.dtype, np.floating):
        raise FrameError(f'{where}: depth dtype {depth.dtype} is neither float nor uint16')
    finite = np.isfinite(depth)
    with np.errstate(over='ignore'):
        metres = depth.astype(np.float32, copy=True)
    if np.isinf(metres[finite]).any():  # finite float64 readings that float32 cannot hold
        raise FrameError(f'{where}: depth has values beyond float32 (wrong units?)')
    # Every non-finite reading (NaN, +-inf: a sensor's "no return") is an invalid pixel, as
    # are negative ones; validate_frame still refuses a frame with no valid pixel left.
    metres[~finite | (metres < 0)] = 0.0
    return metres


def validate_frame(frame: Frame, where: str | None = None) -> Frame:
    """
    Check shapes, dtypes and physical plausibility; raise FrameError with one clear line.

    Returns the frame so calls can be chained.
    """
    where = where or frame.name
    rgb, depth, K = frame.rgb, frame.depth_m, frame.K
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise FrameError(f'{where}: rgb must be (H, W, 3), got shape {rgb.shape}')
    if rgb.dtype != np.uint8:
        raise FrameError(f'{where}: rgb must be uint8, got {rgb.dtype}')
    if depth.shape != rgb.shape[:2]:
        raise FrameError(f'{where}: depth shape {depth.shape} does not match rgb {rgb.shape[:2]}')
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise FrameError(f'{where}: K must be a finite (3, 3) matrix, got shape {K.shape}')
    with np.errstate(over='ignore', invalid='ignore'):  # det of huge entries: inf
        determinant = abs(np.linalg.det(K))
    if K[0, 0] <= 0 or K[1, 1] <= 0 or determinant < 1e-9:
        raise FrameError(f'{where}: K is singular or has non-positive focal lengths')
    valid = valid_depth_mask(depth)  # NaN, inf, 0 and negative depth: invalid pixels
    if not valid.any():
        raise FrameError(f'{where}: depth has no valid pixel (all zero, negative, NaN or inf)')
    deepest = float(depth[valid].max())
    if deepest > MAX_DEPTH_M:
        raise FrameError(f'{where}: depth up to {deepest:.3g} m is beyond {MAX_DEPTH_M:g} m '
                         '(wrong units or depth_scale?)')
    for key in ('labels', 'objects'):
        value = getattr(frame, key)
        if value is None:
            continue
        if value.shape != depth.shape:
            raise FrameError(
                f'{where}: {key} shape {value.shape} does not match depth {depth.shape}'
            )
        if not np.issubdtype(value.dtype, np.integer):
            raise FrameError(f'{where}: {key} must be an integer array, got {value.dtype}')
        if value.size and (value.min() < _INT32.min or value.max() > _INT32.max):
            raise FrameError(f'{where}: {key} values must fit int32')
    if frame.normals is not None and frame.normals.shape != rgb.shape:
        raise FrameError(f'{where}: normals shape {frame.normals.shape} must be (H, W, 3)')
    return frame


def frame_from_arrays(arrays: dict[str, np.ndarray], name: str) -> Frame:
    """Build and validate a frame from the file format's keys (see the module docstring)."""
    for key in ('rgb', 'depth', 'K'):
        if key not in arrays:
            raise FrameError(f'{name}: missing key {key!r} (need rgb, depth, K)')
    try:
        scale = float(arrays['depth_scale']) if 'depth_scale' in arrays else None
    except (TypeError, ValueError) as exc:
        raise FrameError(f'{name}: depth_scale must be one number ({exc})') from exc
    frame = Frame(
        rgb=np.asarray(arrays['rgb']),
        depth_m=_depth_to_metres(np.asarray(arrays['depth']), scale, name),
        K=_real_array(arrays['K'], np.float64, name, 'K must be a numeric (3, 3) matrix'),
        labels=_optional_int(arrays, 'labels', name),
        objects=_optional_int(arrays, 'objects', name),
        normals=(_real_array(arrays['normals'], np.float32, name, 'normals must be numeric')
                 if 'normals' in arrays else None),
        name=name,
    )
    return validate_frame(frame)


def _real_array(value: object, dtype: type, name: str, what: str) -> np.ndarray:
    value = np.asarray(value)
    if np.iscomplexobj(value):
        raise FrameError(f'{name}: {what}, got complex {value.dtype}')
    try:
        with np.errstate(over='ignore'):
            return value.astype(dtype)
    except (TypeError, ValueError) as exc:
        raise FrameError(f'{name}: {what} ({exc})') from exc


def _optional_int(arrays: dict[str, np.ndarray], key: str, name: str) -> np.ndarray | None:
    if key not in arrays:
        return None
    value = np.asarray(arrays[key])
    if not np.issubdtype(value.dtype, np.integer):
        return value  # validate_frame names the dtype
    if value.size and (value.min() < _INT32.min or value.max() > _INT32.max):
        raise FrameError(f'{name}: {key} values must fit int32, got {value.min()}..{value.max()}')
    return value.astype(np.int32)


def load_frame(path: str | Path) -> Frame:
    """Load and validate a frame ``.npz``; any problem raises FrameError naming the file."""
    path = Path(path)
    if path.is_dir():
        raise FrameError(f'{path}: is a directory, not a frame .npz file')
    if not path.is_file():
        raise FrameError(f'{path}: no such file')
    try:
        problem = _not_an_npz(path)
        if problem:
            raise FrameError(f'{path}: {problem}')
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
            raise FrameError(f'{path}: holds a single array, not a frame .npz archive')
        with data:
            arrays = {key: data[key] for key in data.files}
    # RuntimeError: zipfile's answer to a damaged member header that reads as encrypted or as
    # an unsupported compression (NotImplementedError is one).
    except (OSError, ValueError, EOFError, RuntimeError, zipfile.BadZipFile, zlib.error) as exc:
        if 'allow_pickle' in str(exc):  # numpy's text would suggest loading it unsafely
            raise FrameError(f'{path}: holds an object (pickled) array, which is never loaded; '
                             'a frame holds numeric arrays only') from exc
        raise FrameError(f'{path}: not a readable .npz file ({_first_line(exc)})') from exc
    except MemoryError as exc:  # a member header that claims an enormous shape
        raise FrameError(f'{path}: an array in the file is too large to load ({exc})') from exc
    return frame_from_arrays(arrays, str(path))


# First bytes of what np.load reads without pickle: a zip archive (a member first, or the end
# record of an empty one) and a .npy array. Anything else it would try to unpickle.
_NUMPY_MAGIC = (b'PK\x03\x04', b'PK\x05\x06', b'\x93NUMPY')
_IMAGE_MAGIC = {b'\x89PNG\r\n\x1a\n': 'PNG', b'\xff\xd8\xff': 'JPEG'}


def _not_an_npz(path: Path) -> str | None:
    """Why ``path`` cannot be a frame file, judged by its first bytes; None if it may be one."""
    with path.open('rb') as handle:
        head = handle.read(8)
    if head.startswith(_NUMPY_MAGIC):
        return None
    for magic, kind in _IMAGE_MAGIC.items():
        if head.startswith(magic):
            return (f'a {kind} image, not an .npz frame file; pass an .npz frame, or the folder '
                    'of a NNNN-color.png/NNNN-depth.png pair with its camera_params.json')
    return 'not a readable .npz file (' + ('empty file)' if not head else 'not a zip archive)')


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def save_frame(path: str | Path, frame: Frame, compress: bool = True) -> Path:
    """Write ``frame`` as ``.npz`` (float32 metres depth). Returns the path written."""
    path = Path(path)
    if path.suffix != '.npz':  # numpy appends it; return the file actually written
        path = path.with_name(path.name + '.npz')
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {
        'rgb': frame.rgb, 'depth': frame.depth_m.astype(np.float32), 'K': frame.K,
    }
    for key in ('labels', 'objects', 'normals'):
        value = getattr(frame, key)
        if value is not None:
            arrays[key] = value
    (np.savez_compressed if compress else np.savez)(path, **arrays)
    return path
