"""
The DPC network (backbone + voting layers) and the cluster assignment of eq. 1.

Typical use for one cloud (a :class:`~moransac_core.geometry.cloud.Cloud`)::

    features, hierarchy = prepare_input(cloud.features(config.use_rgb), config)
    votes = model(features, hierarchy)[0]             # (N, 3) network units
    xyz = features[0, :, :3]                          # (N, 3) network units
    labels, seeds = assign_clusters(xyz, votes, k)    # eq. 1

Everything here is in network units (:mod:`moransac_core.model.config`).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import nn

from moransac_core.model.backbone import PointNet2Backbone
from moransac_core.model.config import DPCConfig
from moransac_core.model.ops import Hierarchy, build_hierarchy, farthest_point_sample
from moransac_core.model.voting import VotingLayers

__all__ = [
    'DPCNet', 'assign_clusters', 'assign_clusters_naive', 'prepare_input', 'to_network_units',
]


def to_network_units(xyz_m: np.ndarray, config: DPCConfig) -> tuple[np.ndarray, np.ndarray]:
    """
    Centre ``xyz_m`` (N, 3) metres on its centroid and express it in network units.

    Returns ``xyz`` (N, 3) float32 units and the centroid (3,) float64 metres, so that
    ``xyz_m = centre + xyz * config.coord_unit_m``.
    """
    points = np.asarray(xyz_m, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f'xyz_m must have shape (N, 3) with N >= 1, got {points.shape}')
    centre = points.mean(axis=0)
    return ((points - centre) / config.coord_unit_m).astype(np.float32), centre


def prepare_input(features: np.ndarray, config: DPCConfig) -> tuple[torch.Tensor, Hierarchy]:
    """
    Turn one cloud's features into network input and build its neighbour hierarchy.

    ``features`` is (N, C) ``Cloud.features(config.use_rgb)``: xyz in metres, then rgb and
    normal (or normal only). Returns the input (1, N, C) float32 with xyz in network units
    and the :class:`~moransac_core.model.ops.Hierarchy` (batch size 1).
    """
    array = np.asarray(features, dtype=np.float32)
    if array.ndim != 2 or array.shape[1] != config.in_channels:
        raise ValueError(f'features must have shape (N, {config.in_channels}) for use_rgb='
                         f'{config.use_rgb}, got {array.shape}')
    xyz, _ = to_network_units(array[:, :3], config)
    network_input = np.concatenate([xyz, array[:, 3:]], axis=1)
    return torch.from_numpy(network_input).unsqueeze(0), build_hierarchy(xyz, config)


class DPCNet(nn.Module):
    """
    Deep Plane Clustering: PointNet++ backbone, then the voting layers.

    ``forward(features (B, N, C), hierarchy)`` returns the votes Δx (B, N, 3) float32 in
    network units, and with ``return_features=True`` also the per-point features
    (B, N, feature_dim), in the compute dtype (bfloat16 under CPU autocast).
    """

    def __init__(self, config: DPCConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else DPCConfig()
        self.backbone = PointNet2Backbone(self.config)
        self.voting = VotingLayers(self.config)

    def forward(self, features: torch.Tensor, hierarchy: Hierarchy,
                return_features: bool = False) -> torch.Tensor | tuple[torch.Tensor,
                                                                      torch.Tensor]:
        """Return votes (B, N, 3), or ``(votes, features (B, N, feature_dim))``."""
        if features.ndim != 3 or features.shape[2] != self.config.in_channels:
            raise ValueError(f'features must have shape (B, N, {self.config.in_channels}), '
                             f'got {tuple(features.shape)}')
        if (hierarchy.batch_size, hierarchy.num_points) != tuple(features.shape[:2]):
            raise ValueError(f'the hierarchy is for (B, N) = ({hierarchy.batch_size}, '
                             f'{hierarchy.num_points}), features have {tuple(features.shape[:2])}')
        if hierarchy.level_sizes[1:] != self.config.sa_centroids:
            raise ValueError(f'the hierarchy has levels {hierarchy.level_sizes[1:]}, the config '
                             f'{self.config.sa_centroids}')
        point_features = self.backbone(features, hierarchy)
        votes = self.voting(point_features).float()  # float32 even under autocast
        return (votes, point_features) if return_features else votes


def _pair(xyz: np.ndarray | torch.Tensor, votes: np.ndarray | torch.Tensor) -> tuple[
        np.ndarray, np.ndarray]:
    arrays = []
    for name, value in (('xyz', xyz), ('votes', votes)):
        if isinstance(value, torch.Tensor):
            value = value.detach().to('cpu', torch.float64).numpy()
        array = np.asarray(value, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != 3:
            raise ValueError(f'{name} must have shape (N, 3), got {array.shape}')
        arrays.append(array)
    if arrays[0].shape != arrays[1].shape:
        raise ValueError(f'xyz {arrays[0].shape} and votes {arrays[1].shape} differ in shape')
    return arrays[0], arrays[1]


def _seeds(xyz: np.ndarray, k: int, seeds: np.ndarray | None, start: int) -> np.ndarray:
    n = len(xyz)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n:
        raise ValueError(f'k must be an int in [1, {n}], got {k!r}')
    if seeds is None:
        return farthest_point_sample(xyz, int(k), start)
    index = np.asarray(seeds)
    if index.shape != (k,) or not np.issubdtype(index.dtype, np.integer):
        raise ValueError(f'seeds must be ({k},) integers, got {index.shape} {index.dtype}')
    if index.min() < 0 or index.max() >= n or len(np.unique(index)) != k:
        raise ValueError(f'seeds must be {k} distinct indices in [0, {n})')
    return index.astype(np.int64)


def assign_clusters(xyz: np.ndarray | torch.Tensor, votes: np.ndarray | torch.Tensor, k: int,
                    seeds: np.ndarray | None = None, start: int = 0) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """
    Eq. 1: every voted point joins the cluster of the nearest voted seed.

    ``xyz`` and ``votes`` are (N, 3) in network units (numpy or torch). Unless ``seeds``
    (k,) are given, farthest point sampling on the original points ``xyz`` (from ``start``)
    picks them. With ``p = xyz + votes`` and ``p^k = p[seeds[k]]``, point i gets label
    ``argmin_k |p_i - p^k|`` (a kd-tree over the K voted seeds; ties broken arbitrarily).
    Returns ``labels`` (N,) int64 in [0, k) and ``seeds`` (k,) int64. With zero votes this is
    the paper's ablation "FPS + nearest seed on x".
    """
    points, offsets = _pair(xyz, votes)
    seed_index = _seeds(points, k, seeds, start)
    voted = points + offsets
    _, labels = cKDTree(voted[seed_index]).query(voted, k=1, workers=-1)
    return np.asarray(labels, np.int64).reshape(len(points)), seed_index


def assign_clusters_naive(xyz: np.ndarray | torch.Tensor, votes: np.ndarray | torch.Tensor,
                          k: int, seeds: np.ndarray | None = None, start: int = 0) -> tuple[
                              np.ndarray, np.ndarray]:
    """Brute-force twin of :func:`assign_clusters`: all N x K distances, argmin (first)."""
    points, offsets = _pair(xyz, votes)
    seed_index = _seeds(points, k, seeds, start)
    voted = torch.from_numpy(points + offsets)
    dist = torch.cdist(voted, voted[torch.from_numpy(seed_index)],
                       compute_mode='donot_use_mm_for_euclid_dist')
    return dist.argmin(dim=1).numpy().astype(np.int64), seed_index
