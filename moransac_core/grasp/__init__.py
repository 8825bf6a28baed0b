"""
Suction grasp targets from plane clusters.

The clusters' geometry comes from :func:`moransac_core.geometry.clusters.summarize_clusters`.

* :mod:`~moransac_core.grasp.config`: :class:`GraspConfig`, the strategy (``STRATEGIES``),
  the cup and the scoring weights.
* :mod:`~moransac_core.grasp.select`: :func:`select_grasp` (a labelled cloud) and
  :func:`select_grasp_in_frame` (a frame and its label image) return a
  :class:`GraspSelection`: every candidate, the skipped clusters with their reasons, and the
  best choice, in the camera frame.
* :mod:`~moransac_core.grasp.seal`: where a cup seals on one cluster (``seal_aware``).
* :mod:`~moransac_core.grasp.candidates`: :class:`GraspCandidates`, a struct of arrays with
  transform, sort, save and load.
"""

from moransac_core.grasp.candidates import CandidateFileError, GraspCandidates
from moransac_core.grasp.config import STRATEGIES, GraspConfig
from moransac_core.grasp.select import (
    GraspChoice,
    GraspSelection,
    SkippedCluster,
    select_grasp,
    select_grasp_in_frame,
)

__all__ = [
    'STRATEGIES',
    'CandidateFileError',
    'GraspCandidates',
    'GraspChoice',
    'GraspConfig',
    'GraspSelection',
    'SkippedCluster',
    'select_grasp',
    'select_grasp_in_frame',
]
