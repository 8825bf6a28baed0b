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

from moransac_core.geometry.planes import fit_planes_by_label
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
