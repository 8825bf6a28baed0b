"""Every segmentation method by name, the learned one and the classical baselines."""

from __future__ import annotations

from pathlib import Path

from moransac_core.baselines.registry import BASELINE_METHODS, make_baseline
from moransac_core.errors import ConfigError
from moransac_core.segmentation import PlaneSegmenter

LEARNED_METHODS = ('mo-ransac', 'mo-ransac-depth', 'fps-postprocess')
"""MO-RANSAC on RGB-D and on depth only (both need DPC weights), and the paper's ablation
without the network (FPS + PostProcess), which needs none."""

METHODS = LEARNED_METHODS + BASELINE_METHODS

DEMO_METHOD_PREFERENCE = ('mo-ransac', 'o3d-patches', 'ops')
"""The method ``make demo`` uses when none is named: the best one this build can run, by the
synthetic benchmark in docs/BENCHMARKS.md."""

_VARIANTS = {'mo-ransac': 'rgbd', 'mo-ransac-depth': 'depth',
             'fps-postprocess': 'fps-postprocess'}


def make_segmenter(
    name: str, seed: int = 0, weights_path: str | Path | None = None,
    precision: str = 'auto', runtime: str = 'auto',
) -> PlaneSegmenter:
    """
    Build the segmenter called ``name`` (one of METHODS) with its default configuration.

    Raises ConfigError for an unknown name and MethodUnavailableError for a method that is
    known but cannot run here (``mo-ransac`` and ``mo-ransac-depth`` without their weights
    file in ``moransac_core/weights/``). ``weights_path`` replaces the shipped DPC weights
    of the learned methods, ``precision`` (:data:`~moransac_core.precision.PRECISIONS`) and
    ``runtime`` (:data:`~moransac_core.inference.config.RUNTIMES`) set their network's; the
    baselines ignore them.
    """
    if name in BASELINE_METHODS:
        return make_baseline(name, seed=seed)
    if name in _VARIANTS:
        from moransac_core.inference import MORansacConfig, MORansacSegmenter

        config = MORansacConfig(variant=_VARIANTS[name], weights_path=weights_path,
                                precision=precision, runtime=runtime)
        return MORansacSegmenter(config, seed=seed)
    raise ConfigError(f'unknown method {name!r}; choose from {", ".join(METHODS)}')
