"""
Readers for real robot-picking frames: ARC 2017 totes, an APC 2016 shelf bin, NVIDIA's boxes.

The frames of ``shared/data`` (its README and SOURCES.md give origins and licences), for
looking at and for self-supervised training: none has plane labels.

``arc``   ``NAME.color.png`` + ``NAME.depth.png`` (uint16, 0.1 mm, 0 = invalid) with a 3x3
          ``*intrinsics.txt`` in the same folder, searched below the path: the demos of
          andyzeng/arc-robot-vision (the suction demo's ``test-image``, the parallel-jaw one's
          ``input-0``). Their ``*background*`` frames (the empty tote) are left out unless
          asked for.
``apc``   a scene folder with ``cam.info.txt`` and ``frame-NNNNNN.color.png`` /
          ``frame-NNNNNN.depth.png`` (andyzeng/apc-vision-toolbox): depth aligned to colour,
          16-bit, 0.1 mm, its bits circularly rotated right by 3 (``readDepth.m``: decoded as
          ``(a << 13 | a >> 3) / 1e4`` m) and sparse; K is the colour camera's.
``npy``   ``.npy`` files each holding a pickled dict with ``image`` (uint8 H x W x 3),
          ``depth`` (float32 metres, NaN = invalid) and ``intrinsics_matrix`` (3, 3): the demo
          data of NVlabs/6dof-graspnet. They are unpickled with only numpy's array classes
          allowed, so a file cannot run code.

Every reader raises :class:`~moransac_core.errors.FrameError` with one line naming the file.
"""

from __future__ import annotations

import pickle
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from moransac_core.errors import FrameError
from moransac_core.io.frames import Frame, frame_from_arrays

__all__ = ['PICKING_LAYOUTS', 'detect_picking_layout', 'iter_picking_frames', 'load_apc_frame',
           'load_arc_frame', 'load_npy_frame', 'read_apc_depth_png', 'read_matrix_txt']

PICKING_LAYOUTS = ('arc', 'apc', 'npy')
_DECIMILLIMETRE = 1e-4
_COLOR, _DEPTH = '.color.png', '.depth.png'


def read_matrix_txt(path: Path, rows: int, cols: int, after: str | None = None) -> np.ndarray:
    """
    Read a ``rows`` x ``cols`` matrix of whitespace-separated numbers from a text file.

    The first ``rows`` lines of numbers, or those after the comment line that contains
    ``after``. FrameError when the file is missing or holds no such matrix.
    """
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise FrameError(f'{path}: unreadable ({exc})') from exc
    if after is not None:
        marks = [i for i, line in enumerate(lines) if line.startswith('#') and after in line]
        if not marks:
            raise FrameError(f'{path}: no "# {after}" section')
        lines = lines[marks[0] + 1:]
    values: list[list[float]] = []
    for line in lines:
        if line.strip().startswith('#') or not line.strip():
            if values:
                break
            continue
        try:
            values.append([float(v) for v in line.split()])
        except ValueError as exc:
            raise FrameError(f'{path}: not a matrix of numbers ({exc})') from exc
        if len(values) == rows:
            break
    matrix = np.array(values, dtype=np.float64) if values else np.zeros((0, 0))
    if matrix.shape != (rows, cols) or not np.isfinite(matrix).all():
        raise FrameError(f'{path}: expected a {rows}x{cols} matrix, got shape {matrix.shape}')
    return matrix


def _png(path: Path, what: str) -> np.ndarray:
    from moransac_core.io.datasets import _read_color, _read_depth_png

    return _read_color(path) if what == 'colour' else _read_depth_png(path)


def _frame(rgb: np.ndarray, depth_m: np.ndarray, K: np.ndarray, name: str) -> Frame:
    """Return the validated frame (non-finite and negative depth read as invalid: 0)."""
    return frame_from_arrays({'rgb': rgb, 'depth': depth_m, 'K': K}, name)


def load_arc_frame(color_path: str | Path) -> Frame:
    """Load ``NAME.color.png``, ``NAME.depth.png`` (0.1 mm) and the folder's intrinsics."""
    color = Path(color_path)
    name = color.name.removesuffix(_COLOR)
    intrinsics = sorted(color.parent.glob('*intrinsics.txt'))
    if not intrinsics:
        raise FrameError(f'{color.parent}: no *intrinsics.txt beside {color.name}')
    K = read_matrix_txt(intrinsics[0], 3, 3)
    depth = _png(color.with_name(name + _DEPTH), 'depth').astype(np.float64) * _DECIMILLIMETRE
    return _frame(_png(color, 'colour'), depth, K, name)


def read_apc_depth_png(path: str | Path) -> np.ndarray:
    """Return the metres of an APC 2016 depth PNG (16-bit, bits rotated right by 3, 0.1 mm)."""
    raw = _png(Path(path), 'depth').astype(np.uint16)
    return ((raw << 13) | (raw >> 3)).astype(np.float64) * _DECIMILLIMETRE


def load_apc_frame(color_path: str | Path) -> Frame:
    """Load ``frame-N.color.png``, its rotated-bit depth and ``cam.info.txt``'s colour K."""
    color = Path(color_path)
    name = color.name.removesuffix(_COLOR)
    K = read_matrix_txt(color.parent / 'cam.info.txt', 3, 3, after='Color camera intrinsic')
    depth = read_apc_depth_png(color.with_name(name + _DEPTH))
    return _frame(_png(color, 'colour'), depth, K, name)


class _ArraysOnly(pickle.Unpickler):
    """Unpickles numpy arrays, dicts, lists, strings and numbers; refuses any other class."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in (('numpy', 'ndarray'), ('numpy', 'dtype')):
            return getattr(np, name)
        if name == '_reconstruct' and module in ('numpy.core.multiarray', 'numpy._core.multiarray',
                                                  'numpy.core._multiarray_umath',
                                                  'numpy._core._multiarray_umath'):
            return _reconstruct()
        raise pickle.UnpicklingError(f'{module}.{name} is not allowed in a frame file')


def _reconstruct() -> Any:
    import importlib

    for module in ('numpy._core.multiarray', 'numpy.core.multiarray'):  # numpy 2, then 1
        try:
            return importlib.import_module(module)._reconstruct
        except (ImportError, AttributeError):
            continue
    raise pickle.UnpicklingError('this numpy has no _reconstruct to unpickle arrays with')


def load_npy_frame(path: str | Path) -> Frame:
    """Load a 6dof-graspnet ``.npy`` dict: ``image``, ``depth`` (metres), ``intrinsics_matrix``."""
    path = Path(path)
    try:
        with open(path, 'rb') as handle:
            version = np.lib.format.read_magic(handle)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            _, _, dtype = read_header(handle)
            if dtype.kind != 'O':
                raise FrameError(f'{path}: an array of {dtype}, not a pickled frame dict')
            content = _ArraysOnly(handle, encoding='latin1').load()
    except FrameError:
        raise
    except (OSError, ValueError, EOFError, pickle.UnpicklingError, AttributeError,
            TypeError) as exc:
        raise FrameError(f'{path}: unreadable frame file ({exc})') from exc
    item = content.item() if isinstance(content, np.ndarray) and content.size == 1 else content
    if not isinstance(item, dict) or not {'image', 'depth', 'intrinsics_matrix'} <= set(item):
        keys = sorted(item) if isinstance(item, dict) else type(item).__name__
        raise FrameError(f'{path}: expected a dict with image, depth and intrinsics_matrix, got '
                         f'{keys}')
    depth = np.asarray(item['depth'], dtype=np.float64)
    return _frame(np.asarray(item['image']), depth, np.asarray(item['intrinsics_matrix']),
                  path.stem)


def _arc_colours(root: Path, backgrounds: bool) -> list[Path]:
    colours = [p for p in sorted(root.rglob(f'*{_COLOR}'))
               if any(p.parent.glob('*intrinsics.txt'))]
    return [p for p in colours if backgrounds or 'background' not in p.name]


def detect_picking_layout(path: str | Path) -> str | None:
    """Return ``'apc'``, ``'arc'`` or ``'npy'`` for a folder (or file) in one, else None."""
    path = Path(path)
    if path.is_file():
        return 'npy' if path.suffix == '.npy' else None
    if not path.is_dir():
        return None
    if any(path.rglob('cam.info.txt')):
        return 'apc'
    if _arc_colours(path, backgrounds=True):
        return 'arc'
    if any(path.rglob('*.npy')):
        return 'npy'
    return None


def iter_picking_frames(path: str | Path, backgrounds: bool = False,
                        ) -> Iterator[tuple[str, Frame | FrameError]]:
    """
    Yield ``(name, frame)`` for every frame under ``path``, or ``(name, FrameError)``.

    Names are paths relative to ``path`` without the ``.color.png`` or ``.npy`` suffix. A
    bad item is yielded with its error and the rest still load. FrameError at the call when
    ``path`` is in none of the layouts.
    """
    root = Path(path)
    layout = detect_picking_layout(root)
    if layout is None:
        raise FrameError(f'{root}: not an ARC, APC or 6dof-graspnet frame folder')
    loaders: list[tuple[Path, Callable[[Path], Frame]]]
    if layout == 'npy':
        files = [root] if root.is_file() else sorted(root.rglob('*.npy'))
        loaders = [(f, load_npy_frame) for f in files]
    elif layout == 'apc':
        files = sorted(p for d in sorted({c.parent for c in root.rglob('cam.info.txt')})
                       for p in d.glob(f'frame-*{_COLOR}'))
        loaders = [(f, load_apc_frame) for f in files]
    else:
        loaders = [(f, load_arc_frame) for f in _arc_colours(root, backgrounds)]
    base = root.parent if root.is_file() else root

    def items() -> Iterator[tuple[str, Frame | FrameError]]:
        for file, load in loaders:
            name = re.sub(r'(\.color\.png|\.npy)$', '', file.relative_to(base).as_posix())
            try:
                frame = load(file)
            except FrameError as exc:
                yield name, exc
                continue
            except Exception as exc:  # deliberately broad: one bad item never stops a batch
                error = FrameError(f'{name}: unexpected {type(exc).__name__} while loading '
                                   f'({exc})')
                error.__cause__ = exc
                yield name, error
                continue
            frame.name = name
            yield name, frame

    return items()
