"""Every segmentation method by name, the learned one and the classical baselines."""

from __future__ import annotations

from moransac_core.baselines.registry import BASELINE_METHODS, make_baseline
from moransac_core.errors import ConfigError, MethodUnavailableError
from moransac_core.segmentation import PlaneSegmenter

LEARNED_METHODS = ('mo-ransac',)
METHODS = LEARNED_METHODS + BASELINE_METHODS


def make_segmenter(name: str, seed: int = 0) -> PlaneSegmenter:
    """
    Build the segmenter called ``name`` (one of METHODS).

    Raises ConfigError for an unknown name and MethodUnavailableError for a method that is
    known but not available in this build.
    """
    if name in BASELINE_METHODS:
        return make_baseline(name, seed=seed)
    if name == 'mo-ransac':
        raise MethodUnavailableError(
            'mo-ransac: the learned DPC model is not available yet (it lands with the DPC '
            f'issue); use one of {", ".join(BASELINE_METHODS)}')
    raise ConfigError(f'unknown method {name!r}; choose from {", ".join(METHODS)}')
