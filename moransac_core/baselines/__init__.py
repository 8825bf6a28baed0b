"""
The classical plane segmenters the paper compares against, behind one interface.

``make_baseline(name, config=None, seed=0)`` returns a
:class:`~moransac_core.inference.segmenter.PlaneSegmenter` for each name in
:data:`BASELINE_METHODS`: iterative Open3D RANSAC (``ransac``), Graph-Cut RANSAC
(``gc-ransac``), MAGSAC (``magsac``), MAGSAC++ (``magsac++``), Oriented Point Sampling
(``ops``) and Open3D planar patches (``o3d-patches``). The single-model estimators are turned
into multi-plane segmenters by the protocol of :mod:`moransac_core.baselines.iterative`. All
parameters live in :mod:`moransac_core.baselines.config`.
"""

from moransac_core.baselines.config import (
    BaselineConfig,
    GcRansacConfig,
    IterativeConfig,
    MagsacConfig,
    MagsacPlusPlusConfig,
    O3dPatchesConfig,
    OpsConfig,
    RansacConfig,
    SearchConfig,
)
from moransac_core.baselines.registry import BASELINE_METHODS, default_config, make_baseline

__all__ = [
    'BASELINE_METHODS',
    'BaselineConfig',
    'GcRansacConfig',
    'IterativeConfig',
    'MagsacConfig',
    'MagsacPlusPlusConfig',
    'O3dPatchesConfig',
    'OpsConfig',
    'RansacConfig',
    'SearchConfig',
    'default_config',
    'make_baseline',
]
