"""
Frame series: frame ``index`` of series ``seed`` is a pure function of ``(seed, index, config)``.

Everything random is drawn from ``np.random.default_rng([seed, index])``: first the scene kind
(even index: ``'dense'``; odd index: mixed, sparse or rows, when ``config.kind == 'series'``),
then the layout, the camera pose, and last (from spawned child generators) lighting and noise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from moransac_core.errors import ConfigError
from moransac_core.io.frames import Frame, save_frame
from moransac_core.synthetic.camera import intrinsics, sample_camera_pose
from moransac_core.synthetic.config import SyntheticConfig
from moransac_core.synthetic.render import render_frame
from moransac_core.synthetic.scene import Scene, generate_scene

__all__ = [
    'ODD_KINDS', 'ODD_KIND_WEIGHTS', 'frame_name', 'generate_frame', 'series_kind', 'series_scene',
    'write_synthetic',
]

ODD_KINDS = ('mixed', 'sparse', 'rows')
"""Kinds of odd-index frames of a series, drawn with ``ODD_KIND_WEIGHTS``."""
ODD_KIND_WEIGHTS = (0.5, 0.2, 0.3)


def frame_name(seed: int, index: int) -> str:
    """Return ``synth_{seed:04d}_{index:05d}``, the frame and file name of a series frame."""
    return f'synth_{seed:04d}_{index:05d}'


def series_kind(index: int, rng: np.random.Generator, config: SyntheticConfig) -> str:
    """Return the kind of frame ``index``: dense on even indices, so half of a series is dense."""
    if config.kind != 'series':
        return config.kind
    if index % 2 == 0:
        return 'dense'
    return str(rng.choice(ODD_KINDS, p=ODD_KIND_WEIGHTS))


def _check(seed: int, index: int) -> None:
    for name, value in (('seed', seed), ('index', index)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ConfigError(f'{name} must be a non-negative integer, got {value!r}')


def _series_state(seed: int, index: int, config: SyntheticConfig,
                  ) -> tuple[Scene, np.ndarray, np.random.Generator]:
    _check(seed, index)
    rng = np.random.default_rng([int(seed), int(index)])
    scene = generate_scene(rng, config, kind=series_kind(index, rng, config))
    scene.name = frame_name(seed, index)
    T_world_cam = sample_camera_pose(rng, scene, config)
    return scene, T_world_cam, rng


def series_scene(seed: int, index: int, config: SyntheticConfig | None = None,
                 ) -> tuple[Scene, np.ndarray]:
    """Return the scene and ``T_world_cam`` of frame ``index`` (to re-render or edit it)."""
    scene, T_world_cam, _ = _series_state(seed, index, config or SyntheticConfig())
    return scene, T_world_cam


def generate_frame(seed: int, index: int, config: SyntheticConfig | None = None) -> Frame:
    """Return frame ``index`` of series ``seed``: same arguments, identical arrays."""
    config = config if config is not None else SyntheticConfig()
    scene, T_world_cam, rng = _series_state(seed, index, config)
    return render_frame(scene, T_world_cam, intrinsics(config), rng, config)


def write_synthetic(
    n: int,
    seed: int,
    out_dir: str | Path,
    config: SyntheticConfig | None = None,
    progress: bool = True,
) -> list[Path]:
    """
    Write frames ``0..n-1`` of series ``seed`` to ``out_dir/synth_{seed:04d}_{index:05d}.npz``.

    Returns the paths written, in index order. ``progress`` shows a tqdm bar.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ConfigError(f'n must be a non-negative integer, got {n!r}')
    _check(seed, 0)
    config = config if config is not None else SyntheticConfig()
    out_dir = Path(out_dir)
    indices = range(int(n))
    if progress:
        from tqdm import tqdm

        indices = tqdm(indices, desc=f'synth seed {seed}', unit='frame')
    paths = []
    for index in indices:
        frame = generate_frame(seed, index, config)
        paths.append(save_frame(out_dir / f'{frame_name(seed, index)}.npz', frame))
    return paths
