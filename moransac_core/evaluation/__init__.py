"""
Measuring the methods.

* :mod:`~moransac_core.evaluation.metrics`: VOI, Rand index and segmentation covering on
  voxels, against ground-truth plane labels.
* :mod:`~moransac_core.evaluation.report`: scoring methods over frame series (``moransac
  eval``), its tables, JSON and plots.
* :mod:`~moransac_core.evaluation.quality`: label-free measures for real frames (coverage,
  planarity).
* :mod:`~moransac_core.evaluation.benchmarks`: ``moransac bench``: stage times, merge scaling,
  real-frame quality, grasp selection time, network precision.
"""

__all__: list[str] = []
