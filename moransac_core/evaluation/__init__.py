"""
Measuring the methods.

* :mod:`~moransac_core.evaluation.metrics`: VOI, Rand index and segmentation covering on
  voxels, against ground-truth plane labels.
* :mod:`~moransac_core.evaluation.planes`: the EVOPS benchmark's plane-level metrics
  (precision, recall and F at IoU 0.75, PQ, under- and over-segmentation, missed, noise).
* :mod:`~moransac_core.evaluation.report`: scoring methods over frame series (``moransac
  eval``), its tables, JSON and plots.
* :mod:`~moransac_core.evaluation.quality`: label-free measures for real frames (coverage,
  planarity).
* :mod:`~moransac_core.evaluation.benchmarks`: ``moransac bench``: stage times, merge scaling,
  real-frame quality, grasp selection time, network precision.
"""

__all__: list[str] = []
