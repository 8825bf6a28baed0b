"""
Neighbour operations of the DPC network, run once per cloud outside autograd.

Every fast op has a ``*_naive`` twin (brute force, pure numpy or torch) that the tests compare
it with. Points are ``(N, 3)`` arrays in any length unit (the network uses its own units, see
:mod:`moransac_core.model.config`); indices come back as ``int64``.

:func:`build_hierarchy` runs all of them for one cloud and returns a :class:`Hierarchy` of
index tensors, so the network's forward pass only gathers.

A note on fpsample 1.0.2: its bucket (QuickFPS) variants read ``start_idx`` after they have
reordered the points into their kd-tree (``buildKDtree()`` permutes the point array, then
``init(points[start_idx])``), so the first sample is not ``start``. The sample they return is
exact farthest point sampling from that (deterministic, data-dependent) first point.
:func:`farthest_point_sample` puts ``start`` first itself; see there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch
from scipy.spatial import cKDTree

from moransac_core.model.config import DPCConfig

__all__ = [
    'INTERP_EPS', 'Hierarchy', 'ball_query', 'ball_query_naive', 'build_hierarchy',
    'covering_radius', 'farthest_point_sample', 'farthest_point_sample_naive', 'knn', 'knn_naive',
    'three_nn_interpolate_weights', 'three_nn_interpolate_weights_naive',
]

INTERP_EPS = 1e-8
"""Added to the distances of 3-NN interpolation before inverting them (PointNet++ value)."""


def _points(name: str, value: np.ndarray, dtype: type = np.float64) -> np.ndarray:
    array: np.ndarray = np.asarray(value, dtype=dtype)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f'{name} must have shape (N, 3), got {array.shape}')
    if not np.isfinite(array).all():
        raise ValueError(f'{name} contains NaN or infinite coordinates')
    return array


def _count(name: str, k: int, low: int, high: int) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not low <= k <= high:
        raise ValueError(f'{name} must be an int in [{low}, {high}], got {k!r}')
    return int(k)


def _tree(points: np.ndarray) -> cKDTree:
    # Sliding-midpoint splits without node compaction: builds in about half the time of
    # scipy's default (8 vs 15 ms at 32768 points here) and queries as fast.
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def _query(tree: cKDTree, query: np.ndarray, k: int, **kwargs: float) -> tuple[
        np.ndarray, np.ndarray]:
    if len(query) == 0:
        return np.zeros((0, k)), np.zeros((0, k), np.int64)
    dist, index = tree.query(query, k=k, workers=-1, **kwargs)
    return dist.reshape(len(query), k), index.reshape(len(query), k).astype(np.int64)


# --- farthest point sampling --------------------------------------------------------------


def _bucket_height(n: int) -> int:
    """Height of fpsample's kd-line tree (bucket size ``2**h``), tuned on 2e2 to 3e4 points."""
    return max(1, min(math.floor(math.log2(n)), max(3, math.floor(math.log2(n)) - 8)))


def _start_first_unique(index: np.ndarray, start: int, n: int, k: int) -> np.ndarray:
    """Put ``start`` first, drop repeats (keeping order), top up with unused indices."""
    index = np.concatenate(([start], index[index != start]))
    _, first = np.unique(index, return_index=True)
    index = index[np.sort(first)]
    if len(index) < k:
        unused = np.setdiff1d(np.arange(n), index, assume_unique=True)
        index = np.concatenate((index, unused[: k - len(index)]))
    return index[:k].astype(np.int64)


def farthest_point_sample(xyz: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """
    Pick ``k`` well-spread points of ``xyz`` (N, 3) by farthest point sampling.

    Returns ``(k,)`` int64 distinct indices with ``index[0] == start``; deterministic for
    given points and ``start``. Uses fpsample's bucket kd-line FPS (QuickFPS), which is exact
    FPS from a first point of its own choosing (see the module docstring); ``start`` is put in
    front of that sample and the sample's last point dropped if ``start`` was not in it. So
    ``index[1:]`` keeps the exact FPS order from another first point, and the covering radius (the
    largest distance from a point to its nearest sample) is at most that of k - 1 exact FPS
    samples, hence at most twice the optimal (k - 1)-centre radius. If ``xyz`` has fewer than
    ``k`` distinct positions (padded clouds), repeated positions get distinct indices.
    """
    points = _points('xyz', xyz, np.float32)
    n = len(points)
    k = _count('k', k, 1, n)
    start = _count('start', start, 0, n - 1)
    if k == 1:
        return np.array([start], np.int64)
    if n < 8:
        return farthest_point_sample_naive(points, k, start)
    import fpsample

    index = fpsample.bucket_fps_kdline_sampling(points, k, _bucket_height(n), start_idx=start)
    return _start_first_unique(np.asarray(index, np.int64), start, n, k)


def farthest_point_sample_naive(xyz: np.ndarray, k: int, start: int = 0) -> np.ndarray:
    """
    Exact farthest point sampling, O(N k), in float64 numpy: the twin of the fast op.

    Each step picks the unpicked point farthest from the picked ones (lowest index on ties).
    Returns ``(k,)`` int64 distinct indices starting with ``start``.
    """
    points = _points('xyz', xyz)
    n = len(points)
    k = _count('k', k, 1, n)
    start = _count('start', start, 0, n - 1)
    index = np.empty(k, np.int64)
    index[0] = start
    nearest = np.full(n, np.inf)
    for i in range(1, k):
        d2 = np.square(points - points[index[i - 1]]).sum(axis=1)
        np.minimum(nearest, d2, out=nearest)
        nearest[index[i - 1]] = -np.inf  # never picked twice, even among duplicates
        index[i] = int(np.argmax(nearest))
    return index


def covering_radius(xyz: np.ndarray, index: np.ndarray) -> float:
    """Largest distance from a point of ``xyz`` (N, 3) to its nearest point ``xyz[index]``."""
    points = _points('xyz', xyz)
    dist, _ = _query(_tree(points[np.asarray(index)]), points, 1)
    return float(dist.max(initial=0.0))


# --- k nearest neighbours and ball query --------------------------------------------------


def knn(query: np.ndarray, ref: np.ndarray, k: int) -> np.ndarray:
    """
    Return indices ``(M, k)`` int64 of the ``k`` points of ``ref`` (N, 3) nearest each ``query``.

    Nearest first; a kd-tree (scipy cKDTree, all cores). Ties may be broken in any order.
    """
    q, r = _points('query', query), _points('ref', ref)
    k = _count('k', k, 1, len(r))
    return _query(_tree(r), q, k)[1]


def _pairwise_distance(query: np.ndarray, ref: np.ndarray) -> torch.Tensor:
    q = torch.from_numpy(_points('query', query))
    r = torch.from_numpy(_points('ref', ref))
    return torch.cdist(q, r, compute_mode='donot_use_mm_for_euclid_dist')


def knn_naive(query: np.ndarray, ref: np.ndarray, k: int) -> np.ndarray:
    """Brute-force twin of :func:`knn`: all M x N distances in float64 torch, then top-k."""
    dist = _pairwise_distance(query, ref)
    k = _count('k', k, 1, dist.shape[1])
    return dist.topk(k, dim=1, largest=False, sorted=True).indices.numpy().astype(np.int64)


def ball_query(query: np.ndarray, ref: np.ndarray, k: int, radius: float) -> np.ndarray:
    """
    Return the ``k`` points of ``ref`` nearest each ``query`` point among those within ``radius``.

    Returns ``(M, k)`` int64, nearest first. A query with fewer than ``k`` points within the
    radius repeats its nearest one in the empty slots (PointNet++ pads with its first
    neighbour); a query with none takes its nearest point regardless of distance.
    """
    q, r = _points('query', query), _points('ref', ref)
    k = _count('k', k, 1, len(r))
    if not radius > 0:
        raise ValueError(f'radius must be > 0, got {radius!r}')
    tree = _tree(r)
    _, index = _query(tree, q, k, distance_upper_bound=float(radius))
    missing = index == len(r)
    lonely = np.flatnonzero(missing[:, 0])
    if len(lonely):
        index[lonely, 0] = _query(tree, q[lonely], 1)[1][:, 0]
    return np.where(missing, index[:, :1], index)


def ball_query_naive(query: np.ndarray, ref: np.ndarray, k: int, radius: float) -> np.ndarray:
    """Brute-force twin of :func:`ball_query`."""
    dist = _pairwise_distance(query, ref)
    k = _count('k', k, 1, dist.shape[1])
    nearest = dist.topk(k, dim=1, largest=False, sorted=True)
    inside = nearest.values < radius
    inside[:, 0] = True
    return torch.where(inside, nearest.indices, nearest.indices[:, :1]).numpy().astype(np.int64)


# --- 3-NN interpolation -------------------------------------------------------------------


def _inverse_distance_weights(dist: np.ndarray) -> np.ndarray:
    reciprocal = 1.0 / (dist + INTERP_EPS)
    return cast(np.ndarray,
                (reciprocal / reciprocal.sum(axis=1, keepdims=True)).astype(np.float32))


def three_nn_interpolate_weights(query: np.ndarray, ref: np.ndarray) -> tuple[
        np.ndarray, np.ndarray]:
    """
    Return the 3 points of ``ref`` (N >= 3, 3) nearest each ``query`` point and their weights.

    Returns ``index (M, 3)`` int64 and ``weight (M, 3)`` float32, weights proportional to
    ``1 / (distance + 1e-8)`` and summing to 1 per row (feature propagation of PointNet++:
    a query that coincides with a ``ref`` point takes that point's feature).
    """
    q, r = _points('query', query), _points('ref', ref)
    if len(r) < 3:
        raise ValueError(f'ref needs at least 3 points for 3-NN interpolation, got {len(r)}')
    dist, index = _query(_tree(r), q, 3)
    return index, _inverse_distance_weights(dist)


def three_nn_interpolate_weights_naive(query: np.ndarray, ref: np.ndarray) -> tuple[
        np.ndarray, np.ndarray]:
    """Brute-force twin of :func:`three_nn_interpolate_weights`."""
    dist = _pairwise_distance(query, ref)
    if dist.shape[1] < 3:
        raise ValueError(f'ref needs at least 3 points for 3-NN interpolation, got '
                         f'{dist.shape[1]}')
    nearest = dist.topk(3, dim=1, largest=False, sorted=True)
    return (nearest.indices.numpy().astype(np.int64),
            _inverse_distance_weights(nearest.values.numpy()))


# --- the hierarchy ------------------------------------------------------------------------


@dataclass(frozen=True)
class Hierarchy:
    """
    The neighbour structure of a batch of B clouds with the same level sizes.

    Level 0 is the N input points, level l (1..L) the ``M_l`` centroids of set-abstraction
    level l. Entry ``l - 1`` of each tuple belongs to level l.

    Attributes
    ----------
    sample_index : ``(B, M_l)`` int64: the centroids, as indices into level l-1.
    group_index : ``(B, M_l, S_l)`` int64: each centroid's neighbours in level l-1, nearest
        first (the centroid itself comes first).
    interp_index : ``(B, M_{l-1}, 3)`` int64: for each level l-1 point its 3 nearest level-l
        centroids, as indices into level l (feature propagation from l to l-1).
    interp_weight : ``(B, M_{l-1}, 3)`` float32 inverse-distance weights, rows summing to 1.

    """

    sample_index: tuple[torch.Tensor, ...]
    group_index: tuple[torch.Tensor, ...]
    interp_index: tuple[torch.Tensor, ...]
    interp_weight: tuple[torch.Tensor, ...]

    def __post_init__(self) -> None:
        count = len(self.sample_index)
        if count == 0 or not (len(self.group_index) == len(self.interp_index)
                              == len(self.interp_weight) == count):
            raise ValueError('Hierarchy needs one entry per level in each of its four tuples')
        batch, points = self.interp_index[0].shape[:2]
        for level in range(count):
            size = self.sample_index[level].shape[1]
            expected = {
                'sample_index': (self.sample_index[level], (batch, size)),
                'group_index': (self.group_index[level], (batch, size)),
                'interp_index': (self.interp_index[level], (batch, points, 3)),
                'interp_weight': (self.interp_weight[level], (batch, points, 3)),
            }
            for name, (tensor, shape) in expected.items():
                if tuple(tensor.shape[:len(shape)]) != shape:
                    raise ValueError(f'Hierarchy.{name}[{level}] has shape '
                                     f'{tuple(tensor.shape)}, expected {shape}+')
            points = size

    @property
    def batch_size(self) -> int:
        """Number of clouds B."""
        return int(self.sample_index[0].shape[0])

    @property
    def level_sizes(self) -> tuple[int, ...]:
        """``(N, M_1, ..., M_L)``: points per level, the input first."""
        return (int(self.interp_index[0].shape[1]),
                *(int(s.shape[1]) for s in self.sample_index))

    @property
    def num_points(self) -> int:
        """Number of input points N."""
        return self.level_sizes[0]

    def to(self, device: torch.device | str) -> Hierarchy:
        """Return a copy with every tensor on ``device``."""
        return Hierarchy(*(tuple(t.to(device) for t in group) for group in (
            self.sample_index, self.group_index, self.interp_index, self.interp_weight)))

    @staticmethod
    def stack(items: Sequence[Hierarchy]) -> Hierarchy:
        """Concatenate hierarchies along the batch dimension (level sizes must agree)."""
        if not items:
            raise ValueError('Hierarchy.stack needs at least one hierarchy')
        shapes = {(*(tuple(t.shape[1:]) for t in h.group_index), h.level_sizes)
                  for h in items}
        if len(shapes) != 1:
            raise ValueError('Hierarchy.stack needs equal level sizes and neighbour counts, got '
                             f'{sorted(shapes)}')
        return Hierarchy(*(
            tuple(torch.cat([getattr(h, name)[level] for h in items])
                  for level in range(len(items[0].sample_index)))
            for name in ('sample_index', 'group_index', 'interp_index', 'interp_weight')))


def build_hierarchy(xyz: np.ndarray, config: DPCConfig) -> Hierarchy:
    """
    Build the neighbour hierarchy of one cloud ``xyz`` (N, 3) in network units.

    Level by level: farthest point sampling (starting at point 0, as PointNet++ does) picks
    the centroids, kNN or ball query groups their neighbours, and 3-NN weights map every
    level back onto the one below. Returns a :class:`Hierarchy` with batch size 1; combine
    clouds with :meth:`Hierarchy.stack`.
    """
    points = _points('xyz', xyz)
    if len(points) < config.min_points:
        raise ValueError(f'xyz has {len(points)} points; the config needs at least '
                         f'{config.min_points} (sa_centroids[0])')
    if config.sa_neighbours[0] > len(points):
        raise ValueError(f'xyz has {len(points)} points, fewer than sa_neighbours[0] = '
                         f'{config.sa_neighbours[0]}')
    sample, group, interp, weight = [], [], [], []
    level_points, tree = points, _tree(points)
    for size, neighbours, radius in zip(config.sa_centroids, config.sa_neighbours,
                                        config.sa_radius_units, strict=True):
        centres_index = farthest_point_sample(level_points, size, start=0)
        centres = level_points[centres_index]
        if config.grouping == 'ball':
            # A centroid is a point of the level it groups, so its first (nearest) neighbour,
            # itself, is always inside the radius and can pad the empty slots.
            _, neighbours_index = _query(tree, centres, neighbours,
                                         distance_upper_bound=float(radius))
            missing = neighbours_index == len(level_points)
            neighbours_index = np.where(missing, neighbours_index[:, :1], neighbours_index)
        else:
            neighbours_index = _query(tree, centres, neighbours)[1]
        centres_tree = _tree(centres)  # also the next level's grouping tree
        dist, nearest = _query(centres_tree, level_points, 3)
        sample.append(centres_index)
        group.append(neighbours_index)
        interp.append(nearest)
        weight.append(_inverse_distance_weights(dist))
        level_points, tree = centres, centres_tree
    return Hierarchy(*(tuple(torch.from_numpy(a).unsqueeze(0) for a in arrays)
                       for arrays in (sample, group, interp, weight)))
