"""
Dataset readers: turn a folder (or one file) into a stream of validated frames.

Layouts recognised by :func:`detect_layout` and read by :func:`iter_frames`:

``npz``       one frame ``.npz`` file (see :mod:`moransac_core.io.frames`).
``npz_dir``   a folder of frame ``.npz`` files.
``png_pairs`` ``NNNN-color.png`` + ``NNNN-depth.png`` (uint16, millimetres, 0 = invalid) and one
              ``camera_params.json`` with ``img_width, img_height, fx, fy, x_offset (= cx),
              y_offset (= cy)`` (the layout of ``data/lab_tabletop``, from UOIS).
``ocid``      the OCID root (or any part of it down to one sequence): every ``seqNN`` folder
              holds ``rgb/``, ``depth/`` (uint16 mm), ``label/`` and ``pcd/`` with the same stem,
              e.g. ``ARID20/table/top/seq01`` or ``YCB10/floor/bottom/mixed/seq03``.
``osd``       OSD-0.2-depth: ``image_color/``, ``disparity/`` and ``annotation/`` with the same
              file names (and ``pcd/``). Despite its name ``disparity/`` holds depth in uint16
              millimetres; UOAIS (gist-ailab/uoais, ``eval/eval_utils.py``) reads it with the
              same millimetre depth normalisation as OCID's ``depth/``.
``arc``, ``apc``, ``npy``  the robot-picking frames of ``shared/data`` (ARC 2017 totes, an APC
              2016 shelf bin, 6dof-graspnet's ``.npy`` boxes): see
              :mod:`~moransac_core.io.picking_datasets`.

Ground truth. OCID ``label`` PNGs are object instances, 0 = unlabelled, 1 = floor and, in
``table`` scenes, 2 = table (UnseenObjectClustering and UOAIS set these to background); OSD
``annotation`` PNGs are object instances with 0 = background. They become ``Frame.objects``, with
the support surfaces set to 0 unless ``keep_support``. Neither dataset has plane labels: the
MO-RANSAC paper generated plane segments for each object and the background itself. Put such
plane labels, one PNG per frame with the frame's stem, in a ``plane_labels/`` folder next to
``rgb/`` (OCID) or ``image_color/`` (OSD) and they are loaded into ``Frame.labels``; otherwise
``labels`` is None. The PNGs are 8- or 16-bit integers, 0 = non-planar and, in 16-bit files,
65535 = ignore (-1); :func:`save_label_png` writes them.

Intrinsics. Neither dataset ships a calibration file. OSD was recorded with a Kinect v1; for
OCID no published intrinsics were found (its sensors are PrimeSense-type RGB-D cameras). Both
ship organised point clouds (``pcd/``, one point per pixel, camera frame), so by default K is
fitted to the frame's ``.pcd`` (exact for a pinhole cloud; needs open3d) and, where that is
missing or unusable, the nominal PrimeSense / Kinect v1 values ``fx = fy = 525, cx = 319.5,
cy = 239.5`` (Open3D's ``PrimeSenseDefault``) are used with a logged warning. Pass ``K`` to
override.

Every reader raises :class:`~moransac_core.errors.FrameError` with one line naming the file;
:func:`iter_frames` yields that error for the bad item and goes on with the rest.
:func:`iter_frame_paths` reads the paths given to ``moransac segment`` and ``grasp``: frame
files, single PNG pairs (either half) and folders in any of these layouts.
"""

from __future__ import annotations

import json
import logging
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import cast

import numpy as np

from moransac_core.errors import FrameError
from moransac_core.io.frames import Frame, frame_from_arrays, load_frame
from moransac_core.io.picking_datasets import (
    PICKING_LAYOUTS,
    detect_picking_layout,
    iter_picking_frames,
)

__all__ = [
    'DEMO_FRAMES',
    'LAYOUTS',
    'PLANE_LABEL_DIR',
    'PRIMESENSE_DEFAULT_K',
    'detect_layout',
    'intrinsics_from_organized_cloud',
    'intrinsics_from_pcd',
    'iter_frame_paths',
    'iter_frames',
    'load_ocid_frame',
    'load_osd_frame',
    'load_png_pair',
    'png_pair_of',
    'read_camera_params',
    'read_label_png',
    'save_label_png',
]

_LOG = logging.getLogger(__name__)

LAYOUTS = ('npz', 'npz_dir', 'png_pairs', 'ocid', 'osd', *PICKING_LAYOUTS)
DEMO_FRAMES = Path(__file__).resolve().parents[1] / 'data' / 'lab_tabletop'
"""The bundled lab frames (package data, with their MIT LICENSE; ``data/lab_tabletop`` in the
checkout links here): the default of ``demo`` and ``bench``, from any working directory."""
PLANE_LABEL_DIR = 'plane_labels'
PRIMESENSE_DEFAULT_K = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])
MM_TO_M = 0.001
_IGNORE_PNG_VALUE = 65535
_OCID_SUPPORT = {'floor': (1,), 'table': (1, 2)}
_CAMERA_KEYS = ('img_width', 'img_height', 'fx', 'fy', 'x_offset', 'y_offset')
_COLOR_SUFFIX, _DEPTH_SUFFIX = '-color.png', '-depth.png'
_CAMERA_FILE = 'camera_params.json'
_SIXTEEN_BIT_MODES = ('I;16', 'I;16L', 'I;16B', 'I;16N', 'I')
_LABEL_MODES = ('L', 'P', *_SIXTEEN_BIT_MODES)
_PIXEL_RMS_LIMIT = 0.5


# --------------------------------------------------------------------------- images


def _open_png(path: Path, what: str) -> tuple[np.ndarray, str]:
    """Decode an image fully; return its array and PIL mode, FrameError on any failure."""
    from PIL import Image

    if not path.is_file():
        raise FrameError(f'{path}: no such {what} file')
    try:
        with Image.open(path) as image:
            image.load()
            mode = image.mode
            array = np.asarray(image.convert('RGB') if what == 'colour' else image)
    except (OSError, SyntaxError, ValueError, EOFError, zlib.error, struct.error,
            Image.DecompressionBombError) as exc:
        raise FrameError(f'{path}: unreadable {what} image ({exc})') from exc
    return array, mode


def _read_color(path: Path) -> np.ndarray:
    rgb, _ = _open_png(path, 'colour')
    return rgb.astype(np.uint8, copy=False)


def _read_depth_png(path: Path) -> np.ndarray:
    depth, mode = _open_png(path, 'depth')
    if mode not in _SIXTEEN_BIT_MODES or depth.ndim != 2:
        raise FrameError(f'{path}: depth PNG must be 16-bit single-channel, got mode {mode}')
    if depth.dtype != np.uint16:
        if depth.min() < 0 or depth.max() > np.iinfo(np.uint16).max:
            raise FrameError(f'{path}: depth values outside 0..65535')
        depth = depth.astype(np.uint16)
    return depth


def read_label_png(
    path: str | Path, *, ignore_value: int | None = _IGNORE_PNG_VALUE,
) -> np.ndarray:
    """
    Read an integer label PNG (8-bit, palette or 16-bit) as (H, W) int32.

    Pixels equal to ``ignore_value`` (default 65535, only reachable in 16-bit files) become -1.
    Colour-coded (RGB) label images are refused: they need a palette to decode.
    """
    path = Path(path)
    labels, mode = _open_png(path, 'label')
    if mode not in _LABEL_MODES or labels.ndim != 2:
        raise FrameError(f'{path}: label PNG must be single-channel integer, got mode {mode}')
    labels = labels.astype(np.int32)
    if ignore_value is not None:
        labels[labels == ignore_value] = -1
    return labels


def save_label_png(path: str | Path, labels: np.ndarray) -> Path:
    """
    Write (H, W) integer labels in -1..65534 as a 16-bit PNG, -1 stored as 65535.

    The inverse of :func:`read_label_png`; use it for ``plane_labels/`` files.
    """
    from PIL import Image

    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f'labels must be an (H, W) integer array, got {labels.dtype} '
                         f'{labels.shape}')
    if labels.size and (labels.min() < -1 or labels.max() >= _IGNORE_PNG_VALUE):
        raise ValueError(f'labels must lie in -1..{_IGNORE_PNG_VALUE - 1} to fit a 16-bit PNG')
    stored = np.where(labels == -1, _IGNORE_PNG_VALUE, labels).astype(np.uint16)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(stored).save(path)
    return path


# --------------------------------------------------------------------------- intrinsics


def _intrinsics(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def read_camera_params(path: str | Path) -> tuple[np.ndarray, tuple[int, int]]:
    """
    Read a UOIS-style ``camera_params.json``; return K (3, 3) and the image size (H, W).

    Keys: ``img_width``, ``img_height``, ``fx``, ``fy``, ``x_offset`` (cx), ``y_offset`` (cy).
    """
    path = Path(path)
    if not path.is_file():
        raise FrameError(f'{path}: no such camera parameter file')
    try:
        params = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FrameError(f'{path}: not a readable JSON file ({exc})') from exc
    if not isinstance(params, dict):
        raise FrameError(f'{path}: expected a JSON object with keys {", ".join(_CAMERA_KEYS)}')
    missing = [key for key in _CAMERA_KEYS if key not in params]
    if missing:
        raise FrameError(f'{path}: missing camera key(s) {", ".join(missing)}')
    try:
        values = {key: float(params[key]) for key in _CAMERA_KEYS}
    except (TypeError, ValueError) as exc:
        raise FrameError(f'{path}: camera parameters must be numbers ({exc})') from exc
    if not all(np.isfinite(list(values.values()))):
        raise FrameError(f'{path}: camera parameters must be finite')
    K = _intrinsics(values['fx'], values['fy'], values['x_offset'], values['y_offset'])
    return K, (int(values['img_height']), int(values['img_width']))


def intrinsics_from_organized_cloud(xyz: np.ndarray) -> np.ndarray:
    """
    Fit pinhole intrinsics to an organised cloud (H, W, 3) in the camera optical frame.

    Pixel ``(u, v)`` holds ``(x, y, z)`` or NaN / z <= 0 where invalid; ``u = fx x / z + cx`` and
    ``v = fy y / z + cy`` are solved by least squares. Raises ValueError when too few points are
    valid or the cloud is not a pinhole projection (RMS residual above 0.5 px).
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 3 or xyz.shape[2] != 3:
        raise ValueError(f'xyz must be an organised (H, W, 3) cloud, got shape {xyz.shape}')
    v, u = np.mgrid[0:xyz.shape[0], 0:xyz.shape[1]]
    valid = np.isfinite(xyz).all(axis=2) & (xyz[..., 2] > 0)
    if valid.sum() < 3:
        raise ValueError(f'only {int(valid.sum())} valid points; need 3 to fit intrinsics')
    z = xyz[..., 2][valid]
    params = []
    for coord, pixel in ((xyz[..., 0][valid] / z, u[valid]), (xyz[..., 1][valid] / z, v[valid])):
        if np.ptp(coord) <= 0:
            raise ValueError('valid points span a single image row or column; cannot fit K')
        design = np.stack([coord, np.ones_like(coord)], axis=1)
        (focal, centre), *_ = np.linalg.lstsq(design, pixel.astype(np.float64), rcond=None)
        rms = float(np.sqrt(np.mean((design @ (focal, centre) - pixel) ** 2)))
        if rms > _PIXEL_RMS_LIMIT:
            raise ValueError(f'cloud is not a pinhole projection (residual {rms:.2f} px RMS)')
        params.append((focal, centre))
    (fx, cx), (fy, cy) = params
    return _intrinsics(fx, fy, cx, cy)


def intrinsics_from_pcd(path: str | Path, image_shape: tuple[int, int]) -> np.ndarray:
    """
    Fit K to the organised ``.pcd`` at ``path`` whose points are the pixels of ``image_shape``.

    Reads with open3d (NaN points kept so the pixel order survives). FrameError when the file
    is unreadable, open3d is missing, the point count is not H * W, or the fit fails.
    """
    path = Path(path)
    try:
        import open3d as o3d
    except ImportError as exc:
        raise FrameError(f'{path}: reading .pcd files needs open3d (pip install open3d)') from exc
    if not path.is_file():
        raise FrameError(f'{path}: no such point cloud file')
    cloud = o3d.io.read_point_cloud(
        str(path), format='pcd',  # type: ignore[arg-type]  # open3d takes a str too
        remove_nan_points=False, remove_infinite_points=False,
    )
    points = np.asarray(cloud.points)
    height, width = image_shape
    if len(points) == 0:
        raise FrameError(f'{path}: unreadable or empty point cloud')
    if len(points) != height * width:
        raise FrameError(f'{path}: {len(points)} points, not an organised {width}x{height} cloud')
    try:
        return intrinsics_from_organized_cloud(points.reshape(height, width, 3))
    except ValueError as exc:
        raise FrameError(f'{path}: {exc}') from exc


def _dataset_intrinsics(pcd_path: Path, image_shape: tuple[int, int]) -> np.ndarray:
    if pcd_path.is_file():
        try:
            return intrinsics_from_pcd(pcd_path, image_shape)
        except FrameError as exc:
            _LOG.warning('%s; using nominal PrimeSense intrinsics instead', exc)
    else:
        _LOG.warning('%s: no point cloud to fit K; using nominal PrimeSense intrinsics',
                     pcd_path)
    return PRIMESENSE_DEFAULT_K.copy()


# --------------------------------------------------------------------------- single frames


def _frame(rgb: np.ndarray, depth: np.ndarray, depth_scale: float, K: np.ndarray, name: str,
           **ground_truth: np.ndarray | None) -> Frame:
    arrays: dict[str, np.ndarray] = {'rgb': rgb, 'depth': depth, 'K': np.asarray(K),
                                     'depth_scale': np.asarray(depth_scale)}
    arrays.update({key: value for key, value in ground_truth.items() if value is not None})
    return frame_from_arrays(arrays, name)


def load_png_pair(
    color_path: str | Path,
    depth_path: str | Path,
    camera_params_path: str | Path,
    depth_scale: float = MM_TO_M,
) -> Frame:
    """
    Load one colour PNG, its uint16 depth PNG and ``camera_params.json`` as a validated frame.

    ``depth_scale`` is metres per depth unit (0.001: millimetres); 0 marks invalid depth.
    The image must have the size named in the camera file. The frame's name is the colour
    file's stem without ``-color``.
    """
    color_path, depth_path = Path(color_path), Path(depth_path)
    K, (height, width) = read_camera_params(camera_params_path)
    rgb = _read_color(color_path)
    if rgb.shape[:2] != (height, width):
        raise FrameError(f'{color_path}: image is {rgb.shape[1]}x{rgb.shape[0]} but '
                         f'{camera_params_path} says {width}x{height}')
    depth = _read_depth_png(depth_path)
    name = color_path.name.removesuffix(_COLOR_SUFFIX).removesuffix('.png')
    return _frame(rgb, depth, depth_scale, K, name)


def png_pair_of(path: str | Path) -> tuple[Path, Path, Path] | None:
    """
    Return the colour, depth and camera files of the PNG pair ``path`` is one half of, or None.

    ``path`` names ``NNNN-color.png`` or ``NNNN-depth.png``; the camera file is
    ``camera_params.json`` in the same folder. Nothing is read: missing files are named when
    :func:`load_png_pair` opens them.
    """
    path = Path(path)
    for suffix in (_COLOR_SUFFIX, _DEPTH_SUFFIX):
        stem = path.name.removesuffix(suffix)
        if stem != path.name and stem:
            return (path.with_name(stem + _COLOR_SUFFIX), path.with_name(stem + _DEPTH_SUFFIX),
                    path.with_name(_CAMERA_FILE))
    return None


def _optional_labels(path: Path) -> np.ndarray | None:
    return read_label_png(path) if path.is_file() else None


def load_ocid_frame(
    rgb_path: str | Path,
    *,
    K: np.ndarray | None = None,
    keep_support: bool = False,
    depth_scale: float = MM_TO_M,
) -> Frame:
    """
    Load one OCID frame from its ``<seq>/rgb/<stem>.png`` path.

    Depth is ``<seq>/depth/<stem>.png`` (uint16 mm), objects ``<seq>/label/<stem>.png`` (floor
    and table set to 0 unless ``keep_support``; None when the file is missing), plane labels
    ``<seq>/plane_labels/<stem>.png`` when present. ``K`` defaults to the fit to
    ``<seq>/pcd/<stem>.pcd`` (see the module docstring).
    """
    rgb_path = Path(rgb_path)
    seq = rgb_path.parent.parent
    rgb = _read_color(rgb_path)
    depth = _read_depth_png(seq / 'depth' / rgb_path.name)
    if K is None:
        K = _dataset_intrinsics(seq / 'pcd' / f'{rgb_path.stem}.pcd', rgb.shape[:2])
    objects = _optional_labels(seq / 'label' / rgb_path.name)
    if objects is not None and not keep_support:
        # The nearest 'table' or 'floor' folder above the sequence names the scene type.
        scene = next((part for part in reversed(seq.parts) if part in _OCID_SUPPORT), 'floor')
        objects[np.isin(objects, _OCID_SUPPORT[scene])] = 0
    labels = _optional_labels(seq / PLANE_LABEL_DIR / rgb_path.name)
    name = f'{seq.name}/{rgb_path.stem}'
    return _frame(rgb, depth, depth_scale, K, name, objects=objects, labels=labels)


def load_osd_frame(
    color_path: str | Path,
    *,
    K: np.ndarray | None = None,
    depth_scale: float = MM_TO_M,
) -> Frame:
    """
    Load one OSD-0.2-depth frame from its ``<root>/image_color/<name>.png`` path.

    Depth is ``<root>/disparity/<name>.png`` (uint16 mm despite the folder name), objects
    ``<root>/annotation/<name>.png`` (0 = background; None when missing), plane labels
    ``<root>/plane_labels/<name>.png`` when present. ``K`` defaults to the fit to
    ``<root>/pcd/<stem>.pcd``, else the nominal Kinect v1 intrinsics.
    """
    color_path = Path(color_path)
    root = color_path.parent.parent
    rgb = _read_color(color_path)
    depth = _read_depth_png(root / 'disparity' / color_path.name)
    if K is None:
        K = _dataset_intrinsics(root / 'pcd' / f'{color_path.stem}.pcd', rgb.shape[:2])
    objects = _optional_labels(root / 'annotation' / color_path.name)
    labels = _optional_labels(root / PLANE_LABEL_DIR / color_path.name)
    return _frame(rgb, depth, depth_scale, K, color_path.stem, objects=objects, labels=labels)


# --------------------------------------------------------------------------- layouts


def _natural_key(path: Path) -> list[int | str]:
    return [int(part) if part.isdigit() else part for part in re.split(r'(\d+)', path.name)]


def _sorted(paths: Iterator[Path]) -> list[Path]:
    return sorted((p for p in paths if p.is_file()), key=_natural_key)


def _is_ocid_sequence(path: Path) -> bool:
    return (path / 'rgb').is_dir() and (path / 'depth').is_dir()


def _ocid_sequences(root: Path) -> list[Path]:
    if _is_ocid_sequence(root):
        return [root]
    found = {rgb.parent for rgb in root.rglob('rgb') if _is_ocid_sequence(rgb.parent)}
    return sorted(found)


def detect_layout(path: str | Path) -> str:
    """
    Return the layout of ``path``: one of :data:`LAYOUTS`.

    Checked in this order: a ``.npz`` (or a 6dof-graspnet ``.npy``) file; a folder with
    ``image_color/`` and ``disparity/`` (OSD); a folder with ``rgb/`` and ``depth/`` (one OCID
    sequence); ``*-color.png`` files; ``*.npz`` files; OCID sequences anywhere below; the
    robot-picking layouts (``apc``, ``arc``, ``npy``). FrameError when the path is missing or
    matches none of these.
    """
    path = Path(path)
    if not path.exists():
        raise FrameError(f'{path}: no such file or directory')
    if path.is_file():
        if path.suffix == '.npz':
            return 'npz'
        if path.suffix == '.npy':
            return 'npy'
        raise FrameError(f'{path}: not a frame file (expected .npz) or a dataset folder')
    if (path / 'image_color').is_dir() and (path / 'disparity').is_dir():
        return 'osd'
    if _is_ocid_sequence(path):
        return 'ocid'
    if any(path.glob(f'*{_COLOR_SUFFIX}')):
        return 'png_pairs'
    if any(path.glob('*.npz')):
        return 'npz_dir'
    if _ocid_sequences(path):
        return 'ocid'
    picking = detect_picking_layout(path)
    if picking is not None:
        return picking
    raise FrameError(
        f'{path}: no recognised layout (expected .npz files, *-color.png/*-depth.png pairs '
        'with camera_params.json, an OCID tree of rgb/ and depth/ folders, OSD '
        'image_color/ and disparity/ folders, or ARC, APC or 6dof-graspnet picking frames)'
    )


Item = tuple[str, Frame | FrameError]


def _attempt(name: str, load: Callable[[], Frame]) -> Item:
    """Run one item's loader; return its frame (renamed to ``name``) or its FrameError."""
    try:
        frame = load()
    except FrameError as exc:
        return name, exc
    except Exception as exc:  # deliberately broad: one bad item must never stop a batch
        error = FrameError(f'{name}: unexpected {type(exc).__name__} while loading ({exc})')
        error.__cause__ = exc
        return name, error
    frame.name = name
    return name, frame


def _iter_npz(paths: list[Path], root: Path) -> Iterator[Item]:
    for path in paths:
        name = path.relative_to(root).with_suffix('').as_posix()
        yield _attempt(name, cast(Callable[[], Frame], lambda path=path: load_frame(path)))


def _iter_png_pairs(root: Path) -> Iterator[Item]:
    camera = root / _CAMERA_FILE
    read_camera_params(camera)  # a bad camera file spoils every item: fail up front
    colours = _sorted(root.glob(f'*{_COLOR_SUFFIX}'))

    def items() -> Iterator[Item]:
        for colour in colours:
            stem = colour.name.removesuffix(_COLOR_SUFFIX)
            depth = root / f'{stem}{_DEPTH_SUFFIX}'
            yield _attempt(stem, cast(Callable[[], Frame],
                                      lambda c=colour, d=depth: load_png_pair(c, d, camera)))

    return items()


def _first_intrinsics(colour: Path, pcd: Path) -> np.ndarray | None:
    try:
        return _dataset_intrinsics(pcd, _read_color(colour).shape[:2])
    except FrameError:
        return None  # this item fails in its loader, with its own message


def _iter_ocid(root: Path, K: np.ndarray | None) -> Iterator[Item]:
    for seq in _ocid_sequences(root):
        seq_K = K  # one camera per sequence: fit K to its first frame's cloud
        for rgb in _sorted((seq / 'rgb').glob('*.png')):
            name = rgb.relative_to(root).with_suffix('').as_posix().replace('/rgb/', '/')
            name = name.removeprefix('rgb/')
            if seq_K is None:
                seq_K = _first_intrinsics(rgb, seq / 'pcd' / f'{rgb.stem}.pcd')
            yield _attempt(name, cast(Callable[[], Frame],
                                      lambda rgb=rgb, K=seq_K: load_ocid_frame(rgb, K=K)))


def _iter_osd(root: Path, K: np.ndarray | None) -> Iterator[Item]:
    for colour in _sorted((root / 'image_color').glob('*.png')):
        if K is None:  # one Kinect for the whole dataset: fit K to the first cloud
            K = _first_intrinsics(colour, root / 'pcd' / f'{colour.stem}.pcd')
        yield _attempt(colour.stem, cast(Callable[[], Frame],
                                         lambda c=colour, K=K: load_osd_frame(c, K=K)))


def iter_frame_paths(paths: Iterable[str | Path]) -> Iterator[Item]:
    """
    Yield ``(name, frame)`` or ``(name, FrameError)`` for each of ``paths`` in turn.

    What ``moransac segment`` and ``grasp`` accept: a frame file (``.npz``, read with
    :func:`~moransac_core.io.frames.load_frame`, named by its stem; its ``Frame.name`` stays
    the path); one half of a PNG pair (``NNNN-color.png`` or ``NNNN-depth.png`` with
    ``camera_params.json`` beside it, named ``NNNN``; both halves give the frame once); a
    folder in any layout :func:`iter_frames` reads, its items named as there. Nothing raises:
    a bad path (an unrecognised folder, a PNG of no pair, a missing file) or a bad item is
    yielded with its one-line error and the rest go on.
    """
    seen: set[Path] = set()
    for path in map(Path, paths):
        pair = png_pair_of(path) if path.suffix.lower() == '.png' else None
        if pair is not None:
            if pair[0] not in seen:
                seen.add(pair[0])
                yield _attempt(pair[0].name.removesuffix(_COLOR_SUFFIX),
                               cast(Callable[[], Frame], lambda pair=pair: load_png_pair(*pair)))
        elif path.is_dir():
            try:
                yield from iter_frames(path)
            except FrameError as exc:  # no layout, or a bad camera_params.json
                yield str(path), exc
        else:
            try:
                yield path.stem, load_frame(path)
            except FrameError as exc:
                yield path.stem, exc


def iter_frames(
    path: str | Path, *, K: np.ndarray | None = None,
) -> Iterator[tuple[str, Frame | FrameError]]:
    """
    Yield ``(name, frame)`` for every item under ``path``, or ``(name, FrameError)`` for a bad one.

    ``K`` (3, 3) overrides the intrinsics of OCID and OSD frames (default: fitted to each
    sequence's first ``.pcd``, see the module docstring); the other layouts carry their own.

    The layout is detected with :func:`detect_layout` before anything is yielded, so a missing
    path, an unrecognised folder or an unreadable ``camera_params.json`` raises FrameError at
    the call. After that nothing raises: an item that fails to load is yielded with its error
    and the batch goes on. Names are paths relative to ``path`` without extension (OCID drops
    the ``rgb/`` part, PNG pairs the ``-color`` suffix); each frame's ``name`` is set to it.
    """
    path = Path(path)
    layout = detect_layout(path)
    if layout == 'npz':
        return _iter_npz([path], path.parent)
    if layout == 'npz_dir':
        return _iter_npz(_sorted(path.glob('*.npz')), path)
    if layout == 'png_pairs':
        return _iter_png_pairs(path)
    if layout == 'ocid':
        return _iter_ocid(path, K)
    if layout in PICKING_LAYOUTS:
        return iter_picking_frames(path)
    return _iter_osd(path, K)
