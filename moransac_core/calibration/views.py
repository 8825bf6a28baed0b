"""
The calibration views on disk: a folder with ``views.yaml`` and the colour images.

.. code-block:: yaml

    board: {squares_x: 7, squares_y: 5, square_m: 0.03, marker_m: 0.022,
            dictionary: DICT_5X5_100}
    intrinsics: intrinsics.json       # or the mapping itself, as below
    # intrinsics: {img_width: 640, img_height: 480, fx: 612.9, fy: 613.2, x_offset: 322.5,
    #              y_offset: 248.2, distortion: [0, 0, 0, 0, 0]}
    views:
      - {image: view_000.png, tcp_pose: [0.41, 0.02, 0.30, 3.10, 0.12, -0.05]}
      - ...

``intrinsics`` uses the keys of the frames' ``camera_params.json`` / ``intrinsics.json``
(``x_offset`` is cx, ``y_offset`` cy) plus optional OpenCV ``distortion`` coefficients
(none by default; a path is relative to the folder). ``tcp_pose`` is the UR pose
``[x, y, z, rx, ry, rz]`` (base frame, metres, rotation vector) that the controller reported
when the image was taken. A view that is malformed is kept with its problem
(:attr:`ViewEntry.problem`) so that the caller reports it and goes on.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from moransac_core.calibration.charuco import BoardSpec
from moransac_core.config_checks import is_number
from moransac_core.errors import ConfigError

__all__ = ['VIEWS_FILE', 'Intrinsics', 'ViewEntry', 'Views', 'load_views', 'write_views']

VIEWS_FILE = 'views.yaml'
"""The name of the index file in a views folder."""

_KEYS = ('img_width', 'img_height', 'fx', 'fy', 'x_offset', 'y_offset')


@dataclass(frozen=True)
class Intrinsics:
    """
    Pinhole intrinsics of the colour camera.

    Attributes
    ----------
    width, height : image size in pixels.
    fx, fy, cx, cy : focal lengths and principal point, pixels.
    distortion : OpenCV distortion coefficients (k1, k2, p1, p2[, k3, ...]); empty for none.

    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = field(default=())

    def __post_init__(self) -> None:
        for name in ('width', 'height'):
            value = getattr(self, name)
            if not (is_number(value) and value == int(value) and 0 < value <= 20000):
                raise ConfigError(f'intrinsics: {name} must be a positive whole number of '
                                  f'pixels, got {value!r}')
            object.__setattr__(self, name, int(value))
        for name in ('fx', 'fy', 'cx', 'cy'):
            value = getattr(self, name)
            if not is_number(value) or (name in ('fx', 'fy') and value <= 0):
                rule = 'a number > 0' if name in ('fx', 'fy') else 'a finite number'
                raise ConfigError(f'intrinsics: {name} must be {rule}, got {value!r}')
            object.__setattr__(self, name, float(value))
        dist = self.distortion
        if not (isinstance(dist, (list, tuple)) and len(dist) in (0, 4, 5, 8, 12, 14)
                and all(is_number(v) for v in dist)):
            raise ConfigError('intrinsics: distortion must be 4, 5, 8, 12 or 14 finite numbers '
                              f'(OpenCV order), got {dist!r}')
        object.__setattr__(self, 'distortion', tuple(float(v) for v in dist))

    @property
    def K(self) -> np.ndarray:  # noqa: N802 (the camera matrix's usual name)
        """(3, 3) camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """The distortion coefficients as an array (five zeros for none)."""
        return np.asarray(self.distortion, dtype=float) if self.distortion else np.zeros(5)

    @classmethod
    def from_dict(cls, values: object, where: str = 'intrinsics') -> Intrinsics:
        """Build from the ``camera_params.json`` keys (plus an optional ``distortion``)."""
        if not isinstance(values, dict):
            raise ConfigError(f'{where}: expected a mapping with keys {", ".join(_KEYS)}, got '
                              f'{type(values).__name__}')
        missing = [key for key in _KEYS if key not in values]
        if missing:
            raise ConfigError(f'{where}: missing key(s) {", ".join(missing)}')
        unknown = sorted(str(k) for k in set(values) - {*_KEYS, 'distortion'})
        if unknown:
            raise ConfigError(f'{where}: unknown key(s) {", ".join(unknown)}')
        try:
            return cls(values['img_width'], values['img_height'], values['fx'], values['fy'],
                       values['x_offset'], values['y_offset'],
                       tuple(values.get('distortion') or ()))
        except (ConfigError, TypeError) as error:
            raise ConfigError(f'{where}: {error}') from error

    @classmethod
    def from_json(cls, path: str | Path) -> Intrinsics:
        """Read an ``intrinsics.json`` / ``camera_params.json``."""
        path = Path(path)
        try:
            values = json.loads(path.read_text())
        except OSError as error:
            raise ConfigError(f'{path}: cannot read the intrinsics ({error.strerror})') from error
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ConfigError(f'{path}: not a JSON file ({error})') from error
        return cls.from_dict(values, str(path))

    def to_dict(self) -> dict[str, Any]:
        """Return the ``camera_params.json`` mapping (``distortion`` only when there is some)."""
        out: dict[str, Any] = {'img_width': self.width, 'img_height': self.height,
                               'fx': self.fx, 'fy': self.fy, 'x_offset': self.cx,
                               'y_offset': self.cy}
        if self.distortion:
            out['distortion'] = list(self.distortion)
        return out


@dataclass(frozen=True)
class ViewEntry:
    """
    One view of ``views.yaml``.

    Attributes
    ----------
    name : the image's file name as written (or ``'views[i]'`` when there is none).
    image : the image's path, or None when the entry names none.
    tcp_pose : (6,) the UR TCP pose at the capture, or None when it is malformed.
    problem : why the entry cannot be used, or None.

    """

    name: str
    image: Path | None
    tcp_pose: tuple[float, ...] | None
    problem: str | None = None


@dataclass(frozen=True)
class Views:
    """
    A views folder as read.

    Attributes
    ----------
    folder : the folder.
    board : the board the images show.
    intrinsics : the colour camera's intrinsics.
    entries : the views in file order, the malformed ones with their problem.

    """

    folder: Path
    board: BoardSpec
    intrinsics: Intrinsics
    entries: tuple[ViewEntry, ...]


def _pose(value: object) -> tuple[float, ...] | None:
    if isinstance(value, (list, tuple)) and len(value) == 6 and all(
            is_number(v) for v in value):
        return tuple(float(v) for v in value)
    return None


def _entry(index: int, item: object, folder: Path) -> ViewEntry:
    where = f'views[{index}]'
    if not isinstance(item, dict):
        return ViewEntry(where, None, None, f'expected {{image: ..., tcp_pose: [...]}}, got '
                         f'{type(item).__name__}')
    image = item.get('image')
    name = str(image) if isinstance(image, str) and image else where
    unknown = sorted(str(k) for k in set(item) - {'image', 'tcp_pose'})
    if unknown:
        return ViewEntry(name, None, None, f'unknown key(s) {", ".join(unknown)}')
    if not (isinstance(image, str) and image):
        return ViewEntry(name, None, None, 'no image file named')
    path = folder / image
    pose = _pose(item.get('tcp_pose'))
    if pose is None:
        got = item.get('tcp_pose')
        return ViewEntry(name, path, None, f'tcp_pose must be 6 finite numbers [x, y, z, rx, '
                         f'ry, rz], got {got!r}')
    return ViewEntry(name, path, pose)


def load_views(folder: str | Path) -> Views:
    """
    Read ``folder/views.yaml``.

    Raises
    ------
    ConfigError : no such file, invalid YAML, a bad board or intrinsics, or no list of views
        (one line naming the file); a malformed single view does not raise, see
        :attr:`ViewEntry.problem`.

    """
    from moransac_core.io.yaml_files import read_yaml

    folder = Path(folder)
    path = folder / VIEWS_FILE if folder.is_dir() or not folder.suffix else folder
    folder = path.parent
    if not path.is_file():
        raise ConfigError(f'{path}: no such views file (a views folder holds {VIEWS_FILE} '
                          'and the images)')
    values = read_yaml(path, 'the calibration views')
    if not isinstance(values, dict):
        raise ConfigError(f'{path}: expected a mapping of board, intrinsics and views')
    unknown = sorted(str(k) for k in set(values) - {'board', 'intrinsics', 'views'})
    if unknown:
        raise ConfigError(f'{path}: unknown key(s) {", ".join(unknown)}; a views file takes '
                          'board, intrinsics and views')
    try:
        board = BoardSpec.from_dict(values.get('board') or {}, 'board')
    except ConfigError as error:
        raise ConfigError(f'{path}: {error}') from error
    intrinsics_value = values.get('intrinsics')
    if isinstance(intrinsics_value, str):
        intrinsics = Intrinsics.from_json(folder / intrinsics_value)
    elif intrinsics_value is None:
        raise ConfigError(f'{path}: no intrinsics (a mapping, or the path of an '
                          'intrinsics.json)')
    else:
        intrinsics = Intrinsics.from_dict(intrinsics_value, f'{path}: intrinsics')
    items = values.get('views')
    if not isinstance(items, list):
        raise ConfigError(f'{path}: views must be a list of {{image, tcp_pose}}, got '
                          f'{type(items).__name__}')
    entries = tuple(_entry(i, item, folder) for i, item in enumerate(items))
    return Views(folder, board, intrinsics, entries)


def _flow(values: list[float], digits: int) -> str:
    return '[' + ', '.join(_number(v, digits) for v in values) + ']'


def _number(value: float, digits: int) -> str:
    """Format a float that YAML reads back as a float (``1e-07`` would be a string to PyYAML)."""
    if not math.isfinite(value):
        raise ConfigError(f'cannot write the non-finite number {value!r}')
    text = f'{value:.{digits}f}'.rstrip('0')
    text = text + '0' if text.endswith('.') else text
    return '0.0' if text == '-0.0' else text


def _scalar(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return _number(value, 6)
    return str(value)


def write_views(folder: str | Path, board: BoardSpec, intrinsics: Intrinsics,
                views: list[tuple[str, object]], header: str | None = None) -> Path:
    """
    Write ``views.yaml`` (and ``intrinsics.json`` beside it) into ``folder``.

    Parameters
    ----------
    folder : the views folder (made if missing).
    board : the board.
    intrinsics : written to ``intrinsics.json``, which ``views.yaml`` names.
    views : ``(image file name, (6,) tcp_pose)`` in capture order.
    header : a comment line for the top of the file.

    Returns
    -------
    The path of ``views.yaml``.

    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'intrinsics.json').write_text(json.dumps(intrinsics.to_dict()) + '\n')
    board_line = ', '.join(f'{key}: {_scalar(value)}' for key, value in board.to_dict().items())
    lines = [f'# {header}'] if header else []
    lines += ['# moransac calibrate: the board, the colour intrinsics and, per view, the image',
              '# and the UR TCP pose [x, y, z, rx, ry, rz] (base frame) when it was taken.',
              f'board: {{{board_line}}}', 'intrinsics: intrinsics.json', 'views:']
    if not views:
        lines[-1] = 'views: []'
    for name, pose in views:
        values = np.asarray(pose, dtype=float).ravel().tolist()
        if len(values) != 6:
            raise ConfigError(f'{name}: tcp_pose must be 6 numbers, got {len(values)}')
        lines.append(f'  - {{image: {name}, tcp_pose: {_flow(values, 7)}}}')
    path = folder / VIEWS_FILE
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text('\n'.join(lines) + '\n')
    tmp.replace(path)
    return path
