"""The baselines by name: ``make_baseline('magsac++', seed=3).segment(cloud)``."""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

from moransac_core.baselines.config import (
    BaselineConfig,
    GcRansacConfig,
    MagsacConfig,
    MagsacPlusPlusConfig,
    O3dPatchesConfig,
    OpsConfig,
    RansacConfig,
)
from moransac_core.baselines.gc_ransac import GcRansacSegmenter
from moransac_core.baselines.magsac import MagsacSegmenter
from moransac_core.baselines.magsac_pp import MagsacPlusPlusSegmenter
from moransac_core.baselines.o3d_patches import O3dPatchesSegmenter
from moransac_core.baselines.open3d_ransac import Open3dRansacSegmenter
from moransac_core.baselines.ops import OpsSegmenter
from moransac_core.errors import ConfigError
from moransac_core.inference.segmenter import PlaneSegmenter

__all__ = ['BASELINE_METHODS', 'default_config', 'make_baseline']

BASELINE_METHODS = ('ransac', 'gc-ransac', 'magsac', 'magsac++', 'ops', 'o3d-patches')
"""The names :func:`make_baseline` accepts, in the paper's order plus the two Open3D ones."""

_FACTORIES: dict[str, tuple[type, Callable[..., PlaneSegmenter]]] = {
    'ransac': (RansacConfig, Open3dRansacSegmenter),
    'gc-ransac': (GcRansacConfig, GcRansacSegmenter),
    'magsac': (MagsacConfig, MagsacSegmenter),
    'magsac++': (MagsacPlusPlusConfig, MagsacPlusPlusSegmenter),
    'ops': (OpsConfig, OpsSegmenter),
    'o3d-patches': (O3dPatchesConfig, O3dPatchesSegmenter),
}


def default_config(name: str) -> BaselineConfig:
    """Return the default configuration of the baseline ``name``."""
    return cast(BaselineConfig, _entry(name)[0]())


def make_baseline(
    name: str, config: BaselineConfig | None = None, seed: int = 0,
) -> PlaneSegmenter:
    """
    Build the baseline ``name`` (one of :data:`BASELINE_METHODS`).

    ``config`` must be that method's configuration class (None: its defaults). Every
    ``segment`` call draws from its own ``numpy.random.default_rng(seed)``, so results are
    reproducible. Raises :class:`~moransac_core.errors.ConfigError` for an unknown name, a
    configuration of another method or a seed that is not a non-negative int.
    """
    config_type, factory = _entry(name)
    if config is not None and not isinstance(config, config_type):
        raise ConfigError(
            f'baseline {name!r} takes a {config_type.__name__}, got {type(config).__name__}')
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f'seed must be a non-negative int, got {seed!r}')
    return factory(config, seed)


def _entry(name: str) -> tuple[type, Callable[..., PlaneSegmenter]]:
    try:
        return _FACTORIES[name]
    except (KeyError, TypeError) as exc:
        raise ConfigError(
            f'unknown baseline {name!r}; use one of {", ".join(BASELINE_METHODS)}') from exc
