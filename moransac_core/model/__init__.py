"""
The Deep Plane Clustering (DPC) network of MO-RANSAC: PointNet++ backbone and voting layers.

* :mod:`~moransac_core.model.config`: :class:`DPCConfig`, every hyperparameter, and the
  network's coordinate units (one unit = ``coord_unit_m``; the loss margin α is in units).
* :mod:`~moransac_core.model.ops`: farthest point sampling, kNN, ball query and 3-NN
  interpolation weights outside autograd, each with a ``*_naive`` twin, and
  :func:`build_hierarchy`, which runs them once per cloud.
* :mod:`~moransac_core.model.backbone` and :mod:`~moransac_core.model.voting`: the layers.
* :mod:`~moransac_core.model.network`: :class:`DPCNet`, :func:`prepare_input` and the
  cluster assignment of eq. 1, :func:`assign_clusters`.
* :mod:`~moransac_core.model.checkpoint`: :func:`save_checkpoint`, :func:`load_checkpoint`.

Losses and training live elsewhere; this package only builds, runs and stores the network.
"""

from moransac_core.model.checkpoint import load_checkpoint, save_checkpoint
from moransac_core.model.config import DPCConfig
from moransac_core.model.errors import CheckpointError
from moransac_core.model.network import (
    DPCNet,
    assign_clusters,
    assign_clusters_naive,
    prepare_input,
    to_network_units,
)
from moransac_core.model.ops import (
    Hierarchy,
    ball_query,
    build_hierarchy,
    farthest_point_sample,
    knn,
    three_nn_interpolate_weights,
)

__all__ = [
    'CheckpointError',
    'DPCConfig',
    'DPCNet',
    'Hierarchy',
    'assign_clusters',
    'assign_clusters_naive',
    'ball_query',
    'build_hierarchy',
    'farthest_point_sample',
    'knn',
    'load_checkpoint',
    'prepare_input',
    'save_checkpoint',
    'three_nn_interpolate_weights',
    'to_network_units',
]
