"""
The merge process of MO-RANSAC's post-processing (Algorithm 2 of the paper).

Clusters come with a plane each (RANSAC on the cluster's own points) and their points ``X_k``
without votes. A graph links every cluster to the ``U`` clusters with the nearest centroids.
Two linked clusters ``a`` and ``b`` are merged when

* (a) the minimum distance between a point of ``X_a`` and a point of ``X_b`` is below β, and
* (b) ``max(m_a, m_b) > γ``, where ``m_a`` is the fraction of ``X_a`` closer than δ to the
  plane of ``b`` (and ``m_b`` vice versa).

Units
-----
Everything is in metres (camera frame). The paper gives β = 0.2, γ = 0.9 and δ = 0.005
without units; read as metres (δ = 0.005 makes sense only so: 5 mm of a depth camera's
noise, against 0.5 mm in the network's 0.1 m units). The defaults, chosen on validation
frames (synthetic seeds 900-901; docs/BENCHMARKS.md says how):

* β = 0.2 m, the paper's. Clutter cuts the table into pieces that are centimetres apart;
  with β = 0.02 m (the paper's number in network units) those pieces stay apart and the
  largest surface of the scene is over-segmented (SC 0.68 against 0.74). The cost: the tops
  of two boxes of one height less than 20 cm apart merge too.
* δ = 0.008 m instead of 0.005 m: the axial noise of a D435-class camera is about 3 mm at
  1.5 m (σ grows with z²), so at 5 mm the far sub-clusters of one table fail the γ test.
* γ = 0.8 instead of 0.9: on those frames SC 0.738 against 0.732 and VOI 1.20 against 1.24
  (noise and the refitted planes of merged groups leave more than a tenth of some
  sub-clusters of one surface just outside δ).

The graph, the order of merges and the two stages
-------------------------------------------------
Algorithm 2 leaves open how the graph is updated and in which order vertices are visited.
Both implementations here do the following, so that they give the same partition:

1. The graph is built once, on the input clusters: ``a`` and ``b`` are linked when either is
   among the other's ``U`` nearest centroids (ties by lower id). A merge contracts the edge:
   the merged cluster keeps the links of both. (Recomputing the kNN graph on the merged
   centroids instead cuts a large merged cluster off: the centroid of half a table is far
   from the sub-clusters along its rim.)
2. A pass visits the live clusters in increasing id ``a``. It tests ``a``'s neighbours in
   increasing distance between the current centroids (then id); at the first ``b`` that
   passes, ``b`` is merged into ``a`` (``a`` keeps its id), the plane of ``a`` is refitted by
   least squares to the merged points, and the neighbours of the new ``a`` are tested again.
   ``a`` is done when none of its neighbours passes; passes repeat until one merges nothing.
3. With ``cluster_part`` (the K-means part of each cluster, Sec. III-C), a first stage uses
   only links within a part; the second then continues with all links, across parts.
4. Relinking (``MergeConfig.relink_rounds`` = r >= 1): the across-parts stage works on the
   groups the first stage made, so it starts by linking every two live groups whose
   bounding boxes are closer than β (every pair that can pass the distance test); then up
   to r - 1 more rounds follow, each relinking and running a stage with all links, while a
   round merges something (without parts: the single stage on the input graph, then up to
   r such rounds). Links are only ever added. Without it, pieces of one table that clutter
   cuts apart stay apart: neither their sub-clusters nor the merged pieces are among each
   other's U nearest centroids, the objects' many small clusters between them are. r = 0
   builds the graph once.

At the end no linked pair passes the test (for the links of the last stage).

Boundary evidence
-----------------
``veto(clusters_a, clusters_b)``, when given, is asked about every pair that passes both
tests, with the input cluster ids of the two groups; True forbids that merge (until either
group changes). MO-RANSAC passes :meth:`~moransac_core.inference.boundaries.BoundaryEvidence
.separated`: free space or a seam along the groups' boundary on the depth image, a step, no
adjacency between two small groups, a faint seam with a colour edge (and, opt-in, the median
colours of small groups). Both twins call it at the same point, so they still give one partition.

Cost
----
:func:`merge_clusters_naive` is Algorithm 2 literally: every test computes both fractions and
the full ``|X_a| x |X_b|`` distance matrix, every refit is an SVD of all merged points, the
graph comes from all centroid pairs, O(U K N^2) as the paper says. :func:`merge_clusters`
gives the same partition with:

* the cheap tests first: bounding-box gap (vectorised over a cluster's neighbours), then the
  plane fractions, O(|X_a| + |X_b|), in chunks that stop once too many points are off;
* the minimum distance only for pairs that pass them, and never on merged point sets: two
  groups are closer than β iff two of their input clusters are, so input-cluster pairs are
  tried in increasing bounding-box gap (those β apart skipped), each decided once and
  cached, on the points inside both boxes grown by β, by brute force when few, else by a
  kd-tree query capped at β (``query(k=1, distance_upper_bound=β)``: pruned at β, any hit
  decides);
* pair results and neighbour lists cached until a cluster involved changes;
* planes and centroids from running sums (a merge adds them, O(1)); the graph as a K x K
  matrix whose contraction is an OR of two rows.

On a 32768-point tabletop frame with 3 x 64 clusters this takes about 160-180 ms on 2 cores
(docs/BENCHMARKS.md, "Merge scaling"; about 400 ms at 131072 points).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.config_checks import check_limits, limited
from moransac_core.geometry.planes import (
    INVALID_PLANE,
    fit_plane_svd,
    is_degenerate,
    planes_from_moments,
)
from moransac_core.jit import kernel

__all__ = [
    'MergeConfig',
    'MergeResult',
    'merge_clusters',
    'merge_clusters_naive',
]

_BRUTE_FORCE_PAIRS = 1 << 14
"""Minimum distances over fewer point pairs than this are computed without a kd-tree."""

_COMPILED_BRUTE_FORCE_PAIRS = 1 << 20
"""The same with the compiled pair loop, which stops at the first close pair (a millisecond
for a million pairs that are all apart)."""

_FRACTION_CHUNK = 2048
"""Points per step of the early-exit plane-fraction test."""

Veto = Callable[[np.ndarray, np.ndarray], bool]
"""``veto(clusters_a, clusters_b)``: True forbids merging the two groups of input clusters."""


@dataclass(frozen=True)
class MergeConfig:
    """
    Parameters of the merge (paper symbols in brackets; lengths in metres).

    Attributes
    ----------
    graph_neighbours : [U] Each cluster is linked to the clusters with its U nearest
        centroids (and to those that have it among theirs). The paper gives no value; with
        8 the many small sub-clusters of the objects crowd the lists of the table's
        sub-clusters and the table of the lab frames stays split in two, 16 joins it.
    max_gap_m : [β] Merge only clusters whose closest points are nearer than this (see the
        module docstring for the choices of β, δ and γ).
    plane_distance_m : [δ] A point lies on the other cluster's plane when it is closer than
        this.
    min_plane_fraction : [γ] Merge when more than this fraction of one cluster's points lies
        on the other's plane (either way round).
    relink_rounds : Rounds that start by linking all live groups whose bounding boxes are
        closer than β (with parts, the across-parts stage is the first of them); 0: the
        kNN graph of the input clusters only. See the module docstring.

    """

    graph_neighbours: int = limited(16, low=1, high=1000, integer=True)
    max_gap_m: float = limited(0.2, low=0.0, high=1.0, low_open=True)
    plane_distance_m: float = limited(0.008, low=0.0, high=0.1, low_open=True)
    min_plane_fraction: float = limited(0.8, low=0.0, high=1.0, low_open=True, high_open=True)
    relink_rounds: int = limited(3, low=0, integer=True)

    def __post_init__(self) -> None:
        check_limits(self)


@dataclass(frozen=True)
class MergeResult:
    """
    A partition of K clusters into G groups.

    Attributes
    ----------
    group : (K,) int64, cluster ``k`` belongs to group ``group[k]``; groups are numbered
        0..G-1 in the order of their smallest cluster id. Clusters without points are
        groups of their own.
    planes : (G, 4) float64 plane of each group: the input plane of a single cluster, the
        least-squares plane of all its points for a merged group (normals face the origin;
        :data:`INVALID_PLANE` for fewer than three or collinear points).
    merges : Number of merges made (K - G).

    """

    group: np.ndarray
    planes: np.ndarray
    merges: int

    @property
    def num_groups(self) -> int:
        """Number of groups G."""
        return int(self.planes.shape[0])

    def relabel(self, labels: np.ndarray) -> np.ndarray:
        """Map cluster labels (N,) in [-1, K) to group labels (-1 stays -1)."""
        labels = np.asarray(labels, np.int64)
        return np.where(labels >= 0, self.group[np.maximum(labels, 0)], -1)


# --- input checks and shared pieces ---------------------------------------------------------


def _check(xyz: np.ndarray, labels: np.ndarray, planes: np.ndarray,
           config: MergeConfig | None, cluster_part: np.ndarray | None) -> tuple[
               np.ndarray, np.ndarray, np.ndarray, MergeConfig, np.ndarray]:
    points = np.asarray(xyz, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'xyz must have shape (N, 3), got {points.shape}')
    if not np.isfinite(points).all():
        raise ValueError('xyz contains NaN or infinite coordinates')
    label = np.asarray(labels)
    if label.shape != (len(points),) or not np.issubdtype(label.dtype, np.integer):
        raise ValueError(f'labels must be ({len(points)},) integers, got {label.shape} '
                         f'{label.dtype}')
    plane = np.asarray(planes, dtype=np.float64)
    if plane.ndim != 2 or plane.shape[1] != 4:
        raise ValueError(f'planes must have shape (K, 4), got {plane.shape}')
    label = label.astype(np.int64)
    if len(label) and (label.min() < -1 or label.max() >= len(plane)):
        raise ValueError(f'labels must lie in [-1, {len(plane)}) (-1: in no cluster)')
    config = config if config is not None else MergeConfig()
    if not isinstance(config, MergeConfig):
        raise TypeError(f'config must be a MergeConfig, got {type(config).__name__}')
    part = np.zeros(len(plane), np.int64) if cluster_part is None else np.asarray(cluster_part)
    if part.shape != (len(plane),) or not np.issubdtype(part.dtype, np.integer):
        raise ValueError(f'cluster_part must be ({len(plane)},) integers, got {part.shape} '
                         f'{part.dtype}')
    return points, label, plane, config, part.astype(np.int64)


def _canonical(parent: np.ndarray, planes: dict[int, np.ndarray],
               input_planes: np.ndarray) -> MergeResult:
    """Label groups by smallest member; merged roots carry their planes in ``planes``."""
    count = len(parent)
    root = np.arange(count)
    for k in range(count):
        r = k
        while parent[r] != r:
            r = parent[r]
        root[k] = r
    group = np.full(count, -1, np.int64)
    reps: list[int] = []
    for k in range(count):
        if group[root[k]] < 0:
            group[root[k]] = len(reps)
            reps.append(int(root[k]))
        group[k] = group[root[k]]
    out = np.array([planes.get(r, input_planes[r]) for r in reps]).reshape(-1, 4)
    return MergeResult(group, out, count - len(reps))


def _fraction_on(points: np.ndarray, plane: np.ndarray, distance: float) -> float:
    """Fraction of ``points`` (n, 3) closer than ``distance`` to ``plane`` (4,)."""
    if not len(points) or not np.isfinite(plane[3]):
        return 0.0
    residual = np.abs(points @ plane[:3] + plane[3])
    return float(np.count_nonzero(residual < distance)) / len(points)


def _fraction_exceeds(points: np.ndarray, plane: np.ndarray, distance: float,
                      fraction: float) -> bool:
    """
    Whether more than ``fraction`` of ``points`` lie closer than ``distance`` to ``plane``.

    The same answer as ``_fraction_on(...) > fraction``, in chunks that stop as soon as too
    many points are off the plane for the answer to be yes.
    """
    count = len(points)
    if not count or not np.isfinite(plane[3]):
        return False
    compiled = kernel(_build_fraction_exceeds)
    if compiled is not None:
        return bool(compiled(points, plane[0], plane[1], plane[2], plane[3], distance, fraction))
    allowed_off = (1.0 - fraction) * count  # yes iff off < allowed_off (up to rounding)
    if count <= _FRACTION_CHUNK:
        return _fraction_on(points, plane, distance) > fraction
    off = 0
    for start in range(0, count, _FRACTION_CHUNK):
        chunk = points[start:start + _FRACTION_CHUNK]
        off += int(np.count_nonzero(np.abs(chunk @ plane[:3] + plane[3]) >= distance))
        if off > allowed_off + 1:
            return False
    return (count - off) / count > fraction


def _build_fraction_exceeds(numba: Any) -> Callable[..., bool]:
    """:func:`_fraction_exceeds` compiled: one pass that stops once too many points are off."""

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def exceeds(points: np.ndarray, a: float, b: float, c: float, d: float, distance: float,
                fraction: float) -> bool:  # pragma: no cover - compiled
        count = len(points)
        allowed_off = (1.0 - fraction) * count
        off = 0
        for i in range(count):
            residual = abs(points[i, 0] * a + points[i, 1] * b + points[i, 2] * c + d)
            if not residual < distance:
                off += 1
                if off > allowed_off + 1:
                    return False
        return (count - off) / count > fraction

    return cast('Callable[..., bool]', exceeds)


def _run(alive: Callable[[int], bool], linked: Callable[[int], Iterable[int]],
         passes: Callable[[int, int], bool], merge: Callable[[int, int], None],
         count: int) -> bool:
    """
    One stage in the visiting order of the module docstring (both implementations).

    Returns whether it merged anything.
    """
    merged, any_merge = True, False
    while merged:
        merged = False
        for a in range(count):
            while alive(a):
                partner = next((int(b) for b in linked(a) if passes(a, int(b))), None)
                if partner is None:
                    break
                merge(a, partner)
                merged = any_merge = True
    return any_merge


def _schedule(part: np.ndarray, two_stage: bool,
              config: MergeConfig) -> list[tuple[np.ndarray | None, bool]]:
    """
    List the stages as (link mask or None for all links, relink first), in order.

    After the stage of parts (if any), stages with all links; each of those starts with a
    relink while rounds remain. A stage that starts with a relink and merges nothing ends
    the schedule (the caller checks).
    """
    stages: list[tuple[np.ndarray | None, bool]] = []
    if two_stage:
        stages.append((part[:, None] == part[None, :], False))
        stages += [(None, True)] * config.relink_rounds or [(None, False)]
    else:
        stages.append((None, False))
        stages += [(None, True)] * config.relink_rounds
    return stages


# --- the fast merge --------------------------------------------------------------------------


class _Groups:
    """Live groups: points, running sums, bounding boxes, the contracted graph, test cache."""

    def __init__(self, points: np.ndarray, labels: np.ndarray, planes: np.ndarray,
                 config: MergeConfig, veto: Veto | None = None) -> None:
        self.veto = veto
        count = len(planes)
        inside = labels >= 0
        self.reference = points[inside].mean(axis=0) if inside.any() else np.zeros(3)
        order = np.flatnonzero(inside)[np.argsort(labels[inside], kind='stable')]
        sizes = np.bincount(labels[inside], minlength=count)
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        sorted_points = points[order]
        self.points = [sorted_points[bounds[k]:bounds[k + 1]] for k in range(count)]
        self.cluster_points = list(self.points)  # the input clusters', never changed
        self.members = [np.array([k]) for k in range(count)]  # input clusters per group
        self.count = sizes.astype(np.int64)
        centred = sorted_points - self.reference
        self.sum = np.zeros((count, 3))
        self.outer = np.zeros((count, 3, 3))
        self.low = np.zeros((count, 3))
        self.high = np.zeros((count, 3))
        nonempty = np.flatnonzero(sizes)
        if len(nonempty):
            starts = bounds[nonempty]
            self.sum[nonempty] = np.add.reduceat(centred, starts, axis=0)
            self.outer[nonempty] = np.add.reduceat(
                np.einsum('ni,nj->nij', centred, centred), starts, axis=0)
            self.low[nonempty] = np.minimum.reduceat(sorted_points, starts, axis=0)
            self.high[nonempty] = np.maximum.reduceat(sorted_points, starts, axis=0)
        self.cluster_low, self.cluster_high = self.low.copy(), self.high.copy()
        self.touch = np.full((count, count), -1, np.int8)  # input pairs: -1 not yet known
        self.planes = planes.copy()
        self.alive = sizes > 0
        self.centroid = np.zeros((count, 3))
        self.centroid[nonempty] = (self.sum[nonempty] / sizes[nonempty, None]
                                   + self.reference)
        self.config = config
        self.link = _knn_links(self.centroid, self.alive, config.graph_neighbours)
        self.mask: np.ndarray | None = None  # links allowed in the current stage
        self.version = np.zeros(count, np.int64)
        self._cache: dict[tuple[int, int], tuple[int, int, bool]] = {}
        self._linked: dict[int, np.ndarray] = {}  # neighbour lists, until a neighbour changes

    def refit(self, a: int) -> np.ndarray:
        mean = self.sum[a] / self.count[a]
        covariance = self.outer[a] / self.count[a] - np.outer(mean, mean)
        return cast('np.ndarray',
                    planes_from_moments(mean + self.reference, covariance, self.count[a])[0])

    def merge(self, a: int, b: int) -> None:
        self.points[a] = np.concatenate([self.points[a], self.points[b]])
        self.points[b] = self.points[b][:0]
        self.members[a] = np.concatenate([self.members[a], self.members[b]])
        for array in (self.count, self.sum, self.outer):
            array[a] += array[b]
        self.low[a] = np.minimum(self.low[a], self.low[b])
        self.high[a] = np.maximum(self.high[a], self.high[b])
        self.alive[b] = False
        self.centroid[a] = self.sum[a] / self.count[a] + self.reference
        self.planes[a] = self.refit(a)
        self.version[a] += 1
        row = self.link[a] | self.link[b]
        row[[a, b]] = False
        self.link[b] = False
        self.link[:, b] = False
        self.link[a] = row
        self.link[:, a] = row
        # The lists that held a or b, or now hold a, are stale (links, centroid, box).
        for k in (a, b, *np.flatnonzero(row).tolist()):
            self._linked.pop(k, None)

    def linked(self, a: int) -> np.ndarray:
        """Neighbours of live group ``a`` in this stage, nearest centroid first (then id)."""
        near = self._linked.get(a)
        if near is None:
            near = self._linked[a] = self._neighbours(a)
        return near

    def relink(self) -> None:
        """Link every two live groups whose bounding boxes are closer than β."""
        self.link |= _box_links(self.low, self.high, self.alive, self.config.max_gap_m)

    def clear_neighbour_lists(self) -> None:
        """Forget every cached neighbour list (a new stage allows other links)."""
        self._linked.clear()

    def _neighbours(self, a: int) -> np.ndarray:
        row = self.link[a] if self.mask is None else self.link[a] & self.mask[a]
        near = np.flatnonzero(row)
        if len(near) < 2:
            return near
        diff = self.centroid[near] - self.centroid[a]
        dist = np.sqrt(np.einsum('ni,ni->n', diff, diff))
        near = near[np.argsort(dist, kind='stable')]
        # Pairs whose boxes are β apart cannot pass: drop them here, in one vectorised step
        # (this does not change which neighbour passes first).
        gap = np.maximum(0.0, np.maximum(self.low[near] - self.high[a],
                                         self.low[a] - self.high[near]))
        close = np.einsum('ni,ni->n', gap, gap) < self.config.max_gap_m ** 2
        return cast('np.ndarray', near[close])

    def passes(self, a: int, b: int) -> bool:
        """Run the test of Algorithm 2 on groups ``a`` and ``b`` (cached until either changes)."""
        key = (a, b) if a < b else (b, a)
        versions = (int(self.version[key[0]]), int(self.version[key[1]]))
        cached = self._cache.get(key)
        if cached is not None and cached[:2] == versions:
            return cached[2]
        result = self._test(a, b)
        self._cache[key] = (*versions, result)
        return result

    def _test(self, a: int, b: int) -> bool:
        # The two conditions of Algorithm 2, cheapest first (the result is their AND).
        config = self.config
        first, second = (a, b) if self.count[a] <= self.count[b] else (b, a)
        on_plane = (_fraction_exceeds(self.points[first], self.planes[second],
                                      config.plane_distance_m, config.min_plane_fraction)
                    or _fraction_exceeds(self.points[second], self.planes[first],
                                         config.plane_distance_m, config.min_plane_fraction))
        if not (on_plane and self._closer_than(a, b)):
            return False
        return self.veto is None or not self.veto(self.members[a], self.members[b])

    def _closer_than(self, a: int, b: int) -> bool:
        """
        Whether the closest points of groups ``a`` and ``b`` are nearer than β.

        That holds iff it holds for some pair of their input clusters. Pairs are tried in
        increasing bounding-box gap, skipping those at least β apart; the answer for a pair of
        input clusters never changes, so it is computed once.
        """
        gap = self.config.max_gap_m
        ma, mb = self.members[a], self.members[b]
        box = np.maximum(0.0, np.maximum(self.cluster_low[ma, None] - self.cluster_high[None, mb],
                                         self.cluster_low[None, mb] - self.cluster_high[ma, None]))
        box_gap = np.einsum('abi,abi->ab', box, box)
        rows, cols = np.nonzero(box_gap < gap * gap)
        for flat in np.argsort(box_gap[rows, cols], kind='stable'):
            i, j = int(ma[rows[flat]]), int(mb[cols[flat]])
            if self.touch[i, j] < 0:
                self.touch[i, j] = self.touch[j, i] = _closer_than(
                    self.cluster_points[i], self.cluster_points[j], gap)
            if self.touch[i, j]:
                return True
        return False


def _knn_links(centroid: np.ndarray, alive: np.ndarray, neighbours: int) -> np.ndarray:
    """Symmetric (K, K) link matrix: each live cluster to its U nearest live centroids."""
    count = len(centroid)
    link = np.zeros((count, count), bool)
    rows = np.flatnonzero(alive)
    k = min(neighbours, len(rows) - 1)
    if k < 1:
        return link
    diff = centroid[rows, None, :] - centroid[None, rows, :]
    dist = np.sqrt(np.einsum('abi,abi->ab', diff, diff))
    np.fill_diagonal(dist, np.inf)
    kth = np.partition(dist, k - 1, axis=1)[:, k - 1:k]
    # The k nearest by (distance, id): all closer than the k-th distance, then the lowest
    # ids among those exactly at it.
    closer = dist < kth
    tie = dist == kth
    chosen = closer | (tie & (np.cumsum(tie, axis=1) <= k - closer.sum(axis=1, keepdims=True)))
    link[np.ix_(rows, rows)] = chosen
    return link | link.T


def _box_links(low: np.ndarray, high: np.ndarray, alive: np.ndarray, gap: float) -> np.ndarray:
    """Symmetric (K, K) links of live groups whose boxes (K, 3) are closer than ``gap``."""
    box = np.maximum(0.0, np.maximum(low[:, None] - high[None], low[None] - high[:, None]))
    link: np.ndarray = ((np.einsum('abi,abi->ab', box, box) < gap * gap) & alive[:, None]
                        & alive[None])
    np.fill_diagonal(link, False)
    return link


def _closer_than(points_a: np.ndarray, points_b: np.ndarray, gap: float) -> bool:
    """Whether some point of ``points_a`` is closer than ``gap`` to some point of ``points_b``."""
    # Only points inside both bounding boxes grown by the gap can be that close.
    low = np.maximum(points_a.min(axis=0), points_b.min(axis=0)) - gap
    high = np.minimum(points_a.max(axis=0), points_b.max(axis=0)) + gap
    if (low > high).any():
        return False
    near_a = points_a[((points_a >= low) & (points_a <= high)).all(axis=1)]
    if not len(near_a):
        return False
    near_b = points_b[((points_b >= low) & (points_b <= high)).all(axis=1)]
    if not len(near_b):
        return False
    small, large = (near_a, near_b) if len(near_a) <= len(near_b) else (near_b, near_a)
    compiled = kernel(_build_any_closer)
    if compiled is not None and len(small) * len(large) <= _COMPILED_BRUTE_FORCE_PAIRS:
        return bool(compiled(small, large, gap * gap))
    if len(small) * len(large) <= _BRUTE_FORCE_PAIRS:
        diff = small[:, None, :] - large[None, :, :]
        return bool((np.einsum('abi,abi->ab', diff, diff) < gap * gap).any())
    dist, _ = cKDTree(small).query(large, k=1, distance_upper_bound=gap)
    return bool(np.isfinite(dist).any())


def _build_any_closer(numba: Any) -> Callable[..., bool]:
    """
    Compile the test whether two point sets (n, 3), (m, 3) have a pair closer than sqrt(gap2).

    It compares every pair, stopping at the first closer than sqrt(``gap2``).
    """

    @numba.njit(cache=True)  # type: ignore[untyped-decorator]
    def any_closer(small: np.ndarray, large: np.ndarray,
                   gap2: float) -> bool:  # pragma: no cover - compiled
        for i in range(len(small)):
            x, y, z = small[i, 0], small[i, 1], small[i, 2]
            for j in range(len(large)):
                dx, dy, dz = large[j, 0] - x, large[j, 1] - y, large[j, 2] - z
                if dx * dx + dy * dy + dz * dz < gap2:
                    return True
        return False

    return cast('Callable[..., bool]', any_closer)


def merge_clusters(xyz: np.ndarray, labels: np.ndarray, planes: np.ndarray,
                   config: MergeConfig | None = None,
                   cluster_part: np.ndarray | None = None,
                   veto: Veto | None = None) -> MergeResult:
    """
    Merge clusters that lie on one plane (Algorithm 2), fast.

    Parameters
    ----------
    xyz : np.ndarray
        (N, 3) points in metres (camera frame).
    labels : np.ndarray
        (N,) int cluster of each point in [0, K), or -1 for a point in no cluster; the
        points of cluster k are its set ``X_k``.
    planes : np.ndarray
        (K, 4) plane of each cluster ``(nx, ny, nz, d)``, unit normal (RANSAC on the
        cluster's points); :data:`INVALID_PLANE` rows are allowed (no point lies on them).
    config : MergeConfig, optional
        β, γ, δ and U; defaults to :class:`MergeConfig`.
    cluster_part : np.ndarray, optional
        (K,) int part of each cluster: merge within parts first, then across (the paper's
        two stages); None: one stage over all clusters.
    veto : callable, optional
        ``veto(clusters_a, clusters_b)`` with the input cluster ids of two groups that pass
        both tests: True forbids their merge (boundary evidence,
        :meth:`~moransac_core.inference.boundaries.BoundaryEvidence.separated`). It must depend
        only on the two sets of input clusters.

    Returns
    -------
    MergeResult
        The partition, the same as :func:`merge_clusters_naive`'s.

    """
    points, label, plane, config, part = _check(xyz, labels, planes, config, cluster_part)
    count = len(plane)
    groups = _Groups(points, label, plane, config, veto)
    parent = np.arange(count)
    merged: dict[int, np.ndarray] = {}

    def merge(a: int, b: int) -> None:
        groups.merge(a, b)
        parent[b] = a
        merged[a] = groups.planes[a]

    for mask, relink in _schedule(part, cluster_part is not None, config):
        if relink:
            groups.relink()
        groups.mask = mask
        groups.clear_neighbour_lists()
        changed = _run(lambda a: bool(groups.alive[a]), groups.linked, groups.passes, merge,
                       count)
        if relink and not changed:
            break
    return _canonical(parent, merged, plane)


# --- the literal twin ------------------------------------------------------------------------


def _naive_refit(points: np.ndarray) -> np.ndarray:
    if len(points) < 3:
        return INVALID_PLANE.copy()
    singular = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    if is_degenerate(singular[::-1] ** 2):  # the covariance's eigenvalues, times N
        return INVALID_PLANE.copy()
    return fit_plane_svd(points)


def merge_clusters_naive(xyz: np.ndarray, labels: np.ndarray, planes: np.ndarray,
                         config: MergeConfig | None = None,
                         cluster_part: np.ndarray | None = None,
                         veto: Veto | None = None) -> MergeResult:
    """
    Algorithm 2 literally, O(U K N^2): the brute-force twin of :func:`merge_clusters`.

    Same arguments and result. Every pair test computes both plane fractions and the full
    matrix of point distances; every merge refits the plane by SVD of all merged points; the
    graph comes from the distances of all centroid pairs, in plain Python.
    """
    points, label, plane, config, part = _check(xyz, labels, planes, config, cluster_part)
    count = len(plane)
    members = {k: points[label == k] for k in range(count)}
    clusters = {k: np.array([k]) for k in range(count)}
    eq = {k: plane[k].copy() for k in range(count)}
    live = {k for k in range(count) if len(members[k])}

    def centre(k: int) -> np.ndarray:
        return cast('np.ndarray', members[k].mean(axis=0))

    def nearest(k: int) -> list[int]:
        others = sorted((float(np.linalg.norm(centre(k) - centre(j))), j)
                        for j in live if j != k)
        return [j for _, j in others[:config.graph_neighbours]]

    edges: dict[int, set[int]] = {k: set() for k in range(count)}

    for k in live:
        for j in nearest(k):
            edges[k].add(j)
            edges[j].add(k)

    def relink() -> None:
        for k in live:
            for j in live:
                gap = np.maximum(0.0, np.maximum(members[k].min(axis=0) - members[j].max(axis=0),
                                                 members[j].min(axis=0) - members[k].max(axis=0)))
                if k != j and float(np.linalg.norm(gap)) < config.max_gap_m:
                    edges[k].add(j)
    parent = np.arange(count)
    merged: dict[int, np.ndarray] = {}
    stage: dict[str, np.ndarray | None] = {'mask': None}

    def linked(a: int) -> list[int]:
        mask = stage['mask']
        near = [b for b in edges[a] if mask is None or mask[a, b]]
        return sorted(near, key=lambda b: (float(np.linalg.norm(centre(a) - centre(b))), b))

    def passes(a: int, b: int) -> bool:
        m_a = _fraction_on(members[a], eq[b], config.plane_distance_m)
        m_b = _fraction_on(members[b], eq[a], config.plane_distance_m)
        diff = members[a][:, None, :] - members[b][None, :, :]
        min_d = float(np.sqrt((diff ** 2).sum(axis=2)).min())
        if not (min_d < config.max_gap_m and max(m_a, m_b) > config.min_plane_fraction):
            return False
        return veto is None or not veto(clusters[a], clusters[b])

    def merge(a: int, b: int) -> None:
        members[a] = np.concatenate([members[a], members[b]])
        members[b] = members[b][:0]
        clusters[a] = np.concatenate([clusters[a], clusters[b]])
        live.discard(b)
        eq[a] = _naive_refit(members[a])
        for j in edges.pop(b):
            edges[j].discard(b)
            if j != a:
                edges[j].add(a)
                edges[a].add(j)
        edges[b] = set()
        edges[a].discard(a)
        parent[b] = a
        merged[a] = eq[a]

    for mask, again in _schedule(part, cluster_part is not None, config):
        if again:
            relink()
        stage['mask'] = mask
        if not _run(lambda a: a in live, linked, passes, merge, count) and again:
            break
    return _canonical(parent, merged, plane)
