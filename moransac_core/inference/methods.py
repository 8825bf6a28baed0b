"""Every segmentation method by name, the learned one and the classical baselines."""

from __future__ import annotations

from pathlib import Path

from moransac_core.baselines.registry import BASELINE_METHODS, make_baseline
from moransac_core.errors import ConfigError
from moransac_core.inference.config import METHOD_VARIANTS
from moransac_core.inference.merge import MergeConfig
from moransac_core.inference.pair_join import PairJoinConfig
from moransac_core.inference.segmenter import PlaneSegmenter

__all__ = ['DEMO_METHOD_PREFERENCE', 'LEARNED_METHODS', 'METHODS', 'make_segmenter']

LEARNED_METHODS = tuple(METHOD_VARIANTS)
"""MO-RANSAC on RGB-D and on depth only (both need DPC weights), and the paper's ablation
without the network (FPS + PostProcess), which needs none."""

METHODS = LEARNED_METHODS + BASELINE_METHODS

DEMO_METHOD_PREFERENCE = ('mo-ransac', 'o3d-patches', 'ops')
"""The method ``make demo`` uses when none is named: the best one this build can run, by the
synthetic benchmark in docs/BENCHMARKS.md."""

def make_segmenter(
    name: str, seed: int = 0, weights: str | Path | None = None,
    precision: str = 'auto', runtime: str = 'auto', *, merge: MergeConfig | None = None,
    device: str = 'auto', pair_join: PairJoinConfig | None = None,
) -> PlaneSegmenter:
    """
    Build the segmenter called ``name`` (one of METHODS) with its default configuration.

    Raises ConfigError for an unknown name and MethodUnavailableError for a method that is
    known but cannot run here (``mo-ransac`` and ``mo-ransac-depth`` without their weights
    file in ``moransac_core/weights/``). For the learned methods, ``weights`` replaces the
    shipped DPC checkpoint, ``precision`` (:data:`~moransac_core.inference.precision.PRECISIONS`),
    ``runtime`` (:data:`~moransac_core.inference.config.RUNTIMES`) and ``device``
    (:data:`~moransac_core.inference.config.DEVICES`) set their network's, ``merge`` the
    graph merge's thresholds and ``pair_join`` the learned merge decision's (None: the
    defaults); the baselines ignore them.
    """
    if name in BASELINE_METHODS:
        return make_baseline(name, seed=seed)
    if name in METHOD_VARIANTS:
        from moransac_core.inference import MORansacConfig, MORansacSegmenter

        config = MORansacConfig(variant=METHOD_VARIANTS[name], weights_path=weights,
                                precision=precision, runtime=runtime, device=device,
                                merge=merge if merge is not None else MergeConfig(),
                                pair_join=pair_join if pair_join is not None else PairJoinConfig())
        return MORansacSegmenter(config, seed=seed)
    raise ConfigError(f'unknown method {name!r}; choose from {", ".join(METHODS)}')
