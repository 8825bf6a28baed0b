"""
MO-RANSAC inference: the pipeline that runs split, DPC, per-cluster RANSAC and merge.

* :mod:`~moransac_core.inference.config`: :class:`MORansacConfig`, every parameter, in
  metres, and the variants (``rgbd``, ``depth``, ``fps-postprocess``).
* :mod:`~moransac_core.inference.mo_ransac`: :class:`MORansacSegmenter` (the
  :class:`~moransac_core.inference.segmenter.PlaneSegmenter` of the three variants) and its stages,
  each usable on its own.

The merge itself (Algorithm 2) is :mod:`moransac_core.inference.merge`; the network is
:mod:`moransac_core.model`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from moransac_core.lazy import lazy_exports

if TYPE_CHECKING:
    from moransac_core.geometry.planes import (
        fit_planes_by_label,
    )
    from moransac_core.inference.config import (
        DEFAULT_WEIGHTS,
        METHOD_VARIANTS,
        NETWORK_SCOPES,
        VARIANTS,
        WEIGHTS_DIR,
        MORansacConfig,
    )
    from moransac_core.inference.mo_ransac import (
        STAGES,
        VOTE_NEIGHBOURS,
        MORansacSegmenter,
        assign_part,
        finish,
        fit_cluster_planes,
        split_parts,
    )

__all__ = [
    'DEFAULT_WEIGHTS',
    'METHOD_VARIANTS',
    'NETWORK_SCOPES',
    'STAGES',
    'VARIANTS',
    'VOTE_NEIGHBOURS',
    'WEIGHTS_DIR',
    'MORansacConfig',
    'MORansacSegmenter',
    'assign_part',
    'finish',
    'fit_cluster_planes',
    'fit_planes_by_label',
    'split_parts',
]

_HOMES = {
    'fit_planes_by_label': 'moransac_core.geometry.planes',
    'DEFAULT_WEIGHTS': 'moransac_core.inference.config',
    'METHOD_VARIANTS': 'moransac_core.inference.config',
    'NETWORK_SCOPES': 'moransac_core.inference.config',
    'VARIANTS': 'moransac_core.inference.config',
    'WEIGHTS_DIR': 'moransac_core.inference.config',
    'MORansacConfig': 'moransac_core.inference.config',
    'STAGES': 'moransac_core.inference.mo_ransac',
    'VOTE_NEIGHBOURS': 'moransac_core.inference.mo_ransac',
    'MORansacSegmenter': 'moransac_core.inference.mo_ransac',
    'assign_part': 'moransac_core.inference.mo_ransac',
    'finish': 'moransac_core.inference.mo_ransac',
    'fit_cluster_planes': 'moransac_core.inference.mo_ransac',
    'split_parts': 'moransac_core.inference.mo_ransac',
}
"""Where each name lives (:func:`~moransac_core.lazy.lazy_exports` loads it on first use)."""


__getattr__ = lazy_exports(__name__, _HOMES)
