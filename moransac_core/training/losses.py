"""
The self-supervised contrastive loss of DPC (paper Sec. III-B), with RANSAC pseudo-labels.

Per cloud, in network units (1 unit = ``coord_unit_m`` metres, 0.1 m by default):

1. K seeds ``s_1..s_K`` by farthest point sampling on the original points x (done by the data
   worker: it does not depend on the network, see :func:`draw_seeds`).
2. Votes ``p_i = x_i + Δx_i``; ``p^k = p_{s_k}`` is the voted seed of cluster k.
3. Eq. 1: point i joins ``C_l``, ``l = argmin_k ||p_i - p^k||_2``
   (:func:`~moransac_core.model.network.assign_clusters`, on detached votes).
4. RANSAC on the *original* points of each cluster, in metres
   (:func:`~moransac_core.geometry.ransac.ransac_planes_batched`, all clusters of a cloud at once)
   splits ``C_k`` into inliers ``I_k`` (closer than ``ransac_threshold_m`` to the cluster's
   plane) and outliers ``O_k``. Steps 3 and 4 run without gradient: they only make labels.
5. The loss, with the L1 norm the paper names for it::

       d_i = ||p_i - p^k||_1                        (units), i in C_k
       L_k = (1/|I_k|) sum_{i in I_k} d_i + (1/|O_k|) sum_{i in O_k} max(0, alpha - d_i)
       L   = (1/K) sum_k L_k                        (units), averaged over the batch

   A term whose set is empty is 0 (e.g. ``O_k`` when all of a cluster is coplanar; a cluster
   of fewer than three points has no plane, so all of it is ``O_k``).

Ambiguities of the paper, and what is done here:

* The norm: "a simple contrastive loss L_k with the L1 norm": ``||.||_1`` in both terms, while
  eq. 1 assigns by L2 as written.
* Gradient into ``p^k``: the formula is a function of the seed's own vote, so by default the
  gradient reaches it (the seed is pulled towards its inliers and pushed from its outliers);
  ``LossConfig.seed_gradient = False`` treats ``p^k`` as a constant target instead.
* The seed is a member of its own cluster, so it is summed too: as an inlier it adds 0 (and
  counts in ``|I_k|``); as an outlier (no plane found) it adds the constant α with no gradient.
* Empty ``I_k``/``O_k`` (0/0 in the formula) contribute 0; ``1/K`` still counts every cluster.
  Two seeds whose votes coincide exactly leave one cluster empty (``L_k = 0``).
* Units of α: the paper gives α = 3 without a unit. Here it is 3 network units of L1
  distance, 0.3 m at the default 0.1 m unit. Had the paper's network worked in metres, α = 3 m
  would be larger than a tabletop scene and the hinge would never switch off. 0.3 m is about
  the size of the largest tabletop objects and a few seed spacings (K = 196 seeds on a 1 m
  scene are 5-10 cm apart), so a pushed outlier leaves for another cluster well before the
  hinge stops pushing it; since the L1 hinge's gradient is ±1 per coordinate whatever the
  distance, α only sets where the push ends, not how hard it is.

Ragged batches: clouds are padded to N points by repetition; ``lengths`` (B,) says how many
leading points of each are real, and only those are seeds, clustered or scored.

:func:`contrastive_loss` has a loop twin :func:`contrastive_loss_naive` (per cloud, per
cluster, with :func:`~moransac_core.model.network.assign_clusters_naive` and
:func:`~moransac_core.geometry.ransac.ransac_planes_batched_naive`); the tests hold them equal.

Other label sources (``LossConfig.label_source``, :func:`pseudo_labels`). Step 4 can take its
inliers from a segment label per point instead of RANSAC: the plane segments of the
network-free pipeline (``teacher``) or a synthetic frame's plane labels (``ground_truth``),
see :mod:`.labels`. With segment ``g_i`` (0 or -1: none) the inliers of cluster k with seed
``s_k`` are ``I_k = {i in C_k : g_i = g_{s_k}, g_i > 0}`` and ``O_k = C_k - I_k``
(:func:`segment_inliers`; a seed without a segment makes all of its cluster outliers); step 5
is the same formula. Step 3 can run within parts, as inference does (``DataConfig.regime``
``inference``): the cloud's K-means part of each point is given, each part has its own seeds,
and a point joins the nearest voted seed of its own part (:func:`assign_in_parts`). Both
have loop twins (:func:`segment_inliers_naive`, :func:`assign_in_parts_naive`,
:func:`pseudo_labels_naive`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch

from moransac_core.geometry.ransac import (
    INVALID_PLANE,
    ransac_planes_batched,
    ransac_planes_batched_naive,
)
from moransac_core.model.network import assign_clusters, assign_clusters_naive
from moransac_core.model.ops import farthest_point_sample
from moransac_core.training.config import LossConfig

__all__ = [
    'LossOutput', 'PseudoLabels', 'assign_in_parts', 'assign_in_parts_naive', 'contrastive_loss',
    'contrastive_loss_from_labels', 'contrastive_loss_from_labels_naive', 'contrastive_loss_naive',
    'draw_seeds', 'pseudo_labels', 'pseudo_labels_naive', 'ransac_pseudo_labels',
    'ransac_pseudo_labels_naive', 'segment_inliers', 'segment_inliers_naive',
]


@dataclass(frozen=True)
class PseudoLabels:
    """
    Clusters and RANSAC inliers of one cloud's first ``n`` (valid) points.

    Attributes
    ----------
    labels : (n,) int64 cluster of every point, in ``[0, K)`` (eq. 1).
    seeds : (K,) int64 index of each cluster's seed point.
    inliers : (n,) bool: the point is within the threshold of its cluster's plane.
    planes : (K, 4) float64 plane of each cluster in the cloud's centred frame, metres
        (``INVALID_PLANE`` where none was found).

    """

    labels: np.ndarray
    seeds: np.ndarray
    inliers: np.ndarray
    planes: np.ndarray

    @property
    def num_clusters(self) -> int:
        """K."""
        return len(self.seeds)


@dataclass(frozen=True)
class LossOutput:
    """
    The loss of a batch and what it was made of.

    Attributes
    ----------
    loss : Scalar tensor, units (mean over the batch of ``(1/K) sum_k L_k``).
    inlier_term : Float, the batch mean of ``(1/K) sum_k`` of the inlier terms (units).
    outlier_term : Float, the same for the hinge terms (units).
    inlier_fraction : Float, share of valid points that are RANSAC inliers.
    pseudo : The :class:`PseudoLabels` of each cloud.

    """

    loss: torch.Tensor
    inlier_term: float
    outlier_term: float
    inlier_fraction: float
    pseudo: tuple[PseudoLabels, ...]


def draw_seeds(xyz: np.ndarray, length: int, k_min: int, k_max: int,
               rng: np.random.Generator) -> np.ndarray:
    """
    Draw K uniformly in ``[k_min, k_max]`` and pick K seeds by FPS on ``xyz[:length]``.

    ``xyz`` (N, 3) in any unit. K is capped at ``length``; FPS starts at a random point.
    Returns (K,) int64 indices into the first ``length`` points.
    """
    if not 1 <= length <= len(xyz):
        raise ValueError(f'length must be in [1, {len(xyz)}], got {length}')
    k = min(int(rng.integers(k_min, k_max + 1)), int(length))
    return farthest_point_sample(xyz[:length], k, int(rng.integers(length)))


def _check_inputs(xyz: torch.Tensor, votes: torch.Tensor,
                  lengths: torch.Tensor | np.ndarray | Sequence[int],
                  seeds: Sequence[np.ndarray]) -> np.ndarray:
    if xyz.ndim != 3 or xyz.shape[2] != 3 or votes.shape != xyz.shape:
        raise ValueError(f'xyz and votes must both be (B, N, 3), got {tuple(xyz.shape)} and '
                         f'{tuple(votes.shape)}')
    lengths = np.asarray(torch.as_tensor(lengths).cpu(), np.int64).reshape(-1)
    batch, points = xyz.shape[:2]
    if len(lengths) != batch or len(seeds) != batch:
        raise ValueError(f'need one length and one seed array per cloud ({batch}), got '
                         f'{len(lengths)} and {len(seeds)}')
    if (lengths < 1).any() or (lengths > points).any():
        raise ValueError(f'lengths must lie in [1, {points}], got {lengths.tolist()}')
    for b, index in enumerate(seeds):
        index = np.asarray(index)
        if index.ndim != 1 or len(index) == 0 or index.min() < 0 or index.max() >= lengths[b]:
            raise ValueError(f'seeds[{b}] must be a non-empty 1-D array of indices below the '
                             f'cloud length {lengths[b]}')
    return lengths


def _padded_clusters(points_m: np.ndarray, labels: np.ndarray, k: int) -> tuple[
        np.ndarray, np.ndarray, np.ndarray]:
    """Cluster members as a padded batch (K, P, 3), their counts (K,) and each point's slot."""
    counts = np.bincount(labels, minlength=k)
    order = np.argsort(labels, kind='stable')  # members keep their index order
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.empty(len(labels), np.int64)
    slot[order] = np.arange(len(labels)) - starts[labels[order]]
    batch = np.zeros((k, max(int(counts.max(initial=0)), 1), 3))
    batch[labels, slot] = points_m
    return batch, counts, slot


def ransac_pseudo_labels(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray,
                         coord_unit_m: float, config: LossConfig,
                         rng: np.random.Generator) -> PseudoLabels:
    """
    Eq. 1 then per-cluster RANSAC for one cloud, outside autograd.

    ``xyz`` and ``votes`` are (n, 3) network units (valid points only; numpy or detached
    torch), ``seeds`` (K,) indices. RANSAC runs on ``xyz * coord_unit_m`` (metres), all
    clusters in one :func:`~moransac_core.geometry.ransac.ransac_planes_batched` call.
    """
    labels, seed_index = assign_clusters(xyz, votes, len(seeds), seeds=np.asarray(seeds))
    points_m = np.asarray(xyz, np.float64) * coord_unit_m
    batch, counts, slot = _padded_clusters(points_m, labels, len(seed_index))
    planes, mask = ransac_planes_batched(batch, counts, config.ransac_threshold_m,
                                         config.ransac_iterations, rng,
                                         refine=config.ransac_refine)
    return PseudoLabels(labels, seed_index, mask[labels, slot], planes)


def ransac_pseudo_labels_naive(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray,
                               coord_unit_m: float, config: LossConfig,
                               rng: np.random.Generator) -> PseudoLabels:
    """Loop twin of :func:`ransac_pseudo_labels` (brute-force eq. 1, RANSAC cluster by cluster)."""
    labels, seed_index = assign_clusters_naive(xyz, votes, len(seeds), seeds=np.asarray(seeds))
    points_m = np.asarray(xyz, np.float64) * coord_unit_m
    k = len(seed_index)
    members = [np.flatnonzero(labels == c) for c in range(k)]
    counts = np.array([len(m) for m in members], np.int64)
    batch = np.zeros((k, max(int(counts.max(initial=0)), 1), 3))
    for c, index in enumerate(members):
        batch[c, :len(index)] = points_m[index]
    planes, mask = ransac_planes_batched_naive(batch, counts, config.ransac_threshold_m,
                                               config.ransac_iterations, rng,
                                               refine=config.ransac_refine)
    inliers = np.zeros(len(labels), bool)
    for c, index in enumerate(members):
        inliers[index] = mask[c, :len(index)]
    return PseudoLabels(labels, seed_index, inliers, planes)


def assign_in_parts(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray,
                    seed_parts: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """
    Eq. 1 within parts: point i joins the nearest voted seed of its own part.

    ``xyz`` and ``votes`` (n, 3) network units, ``seeds`` (K,) indices into them, ``seed_parts``
    (K,) the part of each seed (that of its point), ``parts`` (n,) the part of every point;
    every part with points must have a seed. Returns (n,) int64 cluster labels in [0, K)
    (cluster k is seed k).
    """
    xyz, votes = np.asarray(xyz, np.float64), np.asarray(votes, np.float64)
    seeds, seed_parts, parts = (np.asarray(a, np.int64) for a in (seeds, seed_parts, parts))
    labels = np.full(len(xyz), -1, np.int64)
    for part in np.unique(parts):
        members = np.flatnonzero(parts == part)
        own = np.flatnonzero(seed_parts == part)
        if not len(own):
            raise ValueError(f'part {part} has points but no seed')
        local = np.searchsorted(members, seeds[own])
        cluster, _ = assign_clusters(xyz[members], votes[members], len(own), seeds=local)
        labels[members] = own[cluster]
    return labels


def assign_in_parts_naive(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray,
                          seed_parts: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """Brute-force twin of :func:`assign_in_parts`: all n x K distances, other parts at inf."""
    voted = torch.from_numpy(np.asarray(xyz, np.float64) + np.asarray(votes, np.float64))
    seeds = np.asarray(seeds, np.int64)
    dist = torch.cdist(voted, voted[torch.from_numpy(seeds)],
                       compute_mode='donot_use_mm_for_euclid_dist')
    other = np.asarray(parts)[:, None] != np.asarray(seed_parts)[None, :]
    dist[torch.from_numpy(other)] = float('inf')
    return dist.argmin(dim=1).numpy().astype(np.int64)


def segment_inliers(labels: np.ndarray, seeds: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """
    Inliers by segment: point i of cluster k is an inlier iff its segment is its seed's.

    ``labels`` (n,) clusters in [0, K), ``seeds`` (K,) indices, ``segments`` (n,) int segment
    labels with 0 and -1 (any value <= 0) meaning none. Returns the (n,) bool mask.
    """
    segments = np.asarray(segments, np.int64)
    seed_segment = segments[np.asarray(seeds, np.int64)][np.asarray(labels, np.int64)]
    return cast('np.ndarray', (segments > 0) & (segments == seed_segment))


def segment_inliers_naive(labels: np.ndarray, seeds: np.ndarray,
                          segments: np.ndarray) -> np.ndarray:
    """Loop twin of :func:`segment_inliers`: cluster by cluster, point by point."""
    inliers = np.zeros(len(labels), bool)
    for k, seed in enumerate(seeds):
        target = int(segments[int(seed)])
        for i in np.flatnonzero(np.asarray(labels) == k):
            inliers[i] = target > 0 and int(segments[i]) == target
    return inliers


def _pseudo_labels(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray, coord_unit_m: float,
                   config: LossConfig, rng: np.random.Generator, parts: np.ndarray | None,
                   seed_parts: np.ndarray | None, segments: np.ndarray | None,
                   naive: bool) -> PseudoLabels:
    if parts is None and segments is None:
        labeller = ransac_pseudo_labels_naive if naive else ransac_pseudo_labels
        return labeller(xyz, votes, seeds, coord_unit_m, config, rng)
    seeds = np.asarray(seeds, np.int64)
    if parts is None:
        assign = assign_clusters_naive if naive else assign_clusters
        labels, _ = assign(xyz, votes, len(seeds), seeds=seeds)
    else:
        if seed_parts is None:
            raise ValueError('parts need seed_parts')
        assign_parts = assign_in_parts_naive if naive else assign_in_parts
        labels = assign_parts(xyz, votes, seeds, seed_parts, parts)
    if segments is not None:
        inliers = (segment_inliers_naive if naive else segment_inliers)(labels, seeds, segments)
        return PseudoLabels(labels, seeds, inliers, np.tile(INVALID_PLANE, (len(seeds), 1)))
    points_m = np.asarray(xyz, np.float64) * coord_unit_m
    batch, counts, slot = _padded_clusters(points_m, labels, len(seeds))
    fit = ransac_planes_batched_naive if naive else ransac_planes_batched
    planes, mask = fit(batch, counts, config.ransac_threshold_m, config.ransac_iterations, rng,
                       refine=config.ransac_refine)
    return PseudoLabels(labels, seeds, mask[labels, slot], planes)


def pseudo_labels(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray, coord_unit_m: float,
                  config: LossConfig, rng: np.random.Generator, *,
                  parts: np.ndarray | None = None, seed_parts: np.ndarray | None = None,
                  segments: np.ndarray | None = None) -> PseudoLabels:
    """
    Clusters and inliers of one cloud by any label source, outside autograd.

    ``xyz``, ``votes`` (n, 3) network units of the valid points, ``seeds`` (K,). Eq. 1 over
    the whole cloud, or within parts when ``parts`` (n,) and ``seed_parts`` (K,) are given
    (:func:`assign_in_parts`). Inliers from ``segments`` (n,) when given
    (:func:`segment_inliers`; planes are then ``INVALID_PLANE``), else by per-cluster RANSAC
    (with neither, this is :func:`ransac_pseudo_labels`).
    """
    return _pseudo_labels(xyz, votes, seeds, coord_unit_m, config, rng, parts, seed_parts,
                          segments, naive=False)


def pseudo_labels_naive(xyz: np.ndarray, votes: np.ndarray, seeds: np.ndarray,
                        coord_unit_m: float, config: LossConfig, rng: np.random.Generator, *,
                        parts: np.ndarray | None = None, seed_parts: np.ndarray | None = None,
                        segments: np.ndarray | None = None) -> PseudoLabels:
    """Loop twin of :func:`pseudo_labels` (brute-force eq. 1, loops over clusters)."""
    return _pseudo_labels(xyz, votes, seeds, coord_unit_m, config, rng, parts, seed_parts,
                          segments, naive=True)


def contrastive_loss_from_labels(xyz: torch.Tensor, votes: torch.Tensor,
                                 pseudo: Sequence[PseudoLabels], alpha_units: float,
                                 seed_gradient: bool = True) -> tuple[torch.Tensor,
                                                                      torch.Tensor,
                                                                      torch.Tensor]:
    """
    Compute the loss of fixed pseudo-labels: all clusters of all clouds at once.

    ``xyz`` and ``votes`` are (B, N, 3) network units; ``pseudo[b]`` covers the first
    ``len(pseudo[b].labels)`` points of cloud b. Returns ``(loss, inlier_term, outlier_term)``,
    scalars in units, each the batch mean of ``(1/K_b) sum_k`` of the respective term.
    """
    batch, points = xyz.shape[:2]
    device = votes.device
    lengths = [len(p.labels) for p in pseudo]
    ks = [p.num_clusters for p in pseudo]
    offsets = np.concatenate([[0], np.cumsum(ks)[:-1]])
    point_index = np.concatenate([b * points + np.arange(n) for b, n in enumerate(lengths)])
    cluster = np.concatenate([offsets[b] + p.labels for b, p in enumerate(pseudo)])
    seed_index = np.concatenate([b * points + p.seeds for b, p in enumerate(pseudo)])
    inlier = torch.from_numpy(np.concatenate([p.inliers for p in pseudo])).to(device)
    cluster_t = torch.from_numpy(cluster).to(device)
    voted = (xyz.to(votes.dtype) + votes).reshape(batch * points, 3)  # (B*N, 3)
    voted_seeds = voted[torch.from_numpy(seed_index).to(device)]  # (sum K, 3)
    if not seed_gradient:
        voted_seeds = voted_seeds.detach()
    distance = (voted[torch.from_numpy(point_index).to(device)]
                - voted_seeds[cluster_t]).abs().sum(dim=1)  # (M,) L1, units
    total = int(sum(ks))
    zeros = torch.zeros(total, dtype=voted.dtype, device=device)
    pull = zeros.index_add(0, cluster_t, torch.where(inlier, distance, 0.0))
    push = zeros.index_add(0, cluster_t, torch.where(inlier, 0.0,
                                                     torch.relu(alpha_units - distance)))
    n_in = torch.bincount(cluster_t[inlier], minlength=total).to(voted.dtype)
    n_out = torch.bincount(cluster_t[~inlier], minlength=total).to(voted.dtype)
    pull = pull / n_in.clamp(min=1)  # (sum K,) an empty set gives 0 / 1 = 0
    push = push / n_out.clamp(min=1)
    sample = torch.from_numpy(np.repeat(np.arange(len(ks)), ks)).to(device)
    k_t = torch.tensor(ks, dtype=voted.dtype, device=device)

    def per_cloud_mean(term: torch.Tensor) -> torch.Tensor:
        return (torch.zeros(len(ks), dtype=voted.dtype, device=device)
                .index_add(0, sample, term) / k_t).mean()

    pull_mean, push_mean = per_cloud_mean(pull), per_cloud_mean(push)
    return pull_mean + push_mean, pull_mean.detach(), push_mean.detach()


def contrastive_loss_from_labels_naive(xyz: torch.Tensor, votes: torch.Tensor,
                                       pseudo: Sequence[PseudoLabels], alpha_units: float,
                                       seed_gradient: bool = True) -> tuple[
                                           torch.Tensor, torch.Tensor, torch.Tensor]:
    """Loop twin of :func:`contrastive_loss_from_labels`: one cluster at a time."""
    losses, pulls, pushes = [], [], []
    for b, p in enumerate(pseudo):
        voted = xyz[b, :len(p.labels)].to(votes.dtype) + votes[b, :len(p.labels)]
        inliers = torch.from_numpy(p.inliers).to(votes.device)
        cloud_pull, cloud_push = [], []
        for k in range(p.num_clusters):
            target = voted[int(p.seeds[k])]
            if not seed_gradient:
                target = target.detach()
            members = torch.from_numpy(p.labels == k).to(votes.device)
            distance = (voted[members] - target).abs().sum(dim=1)
            inlier = inliers[members]
            zero = voted.sum() * 0.0
            cloud_pull.append(distance[inlier].mean() if inlier.any() else zero)
            cloud_push.append(torch.relu(alpha_units - distance[~inlier]).mean()
                              if (~inlier).any() else zero)
        pull, push = torch.stack(cloud_pull).mean(), torch.stack(cloud_push).mean()
        losses.append(pull + push)
        pulls.append(pull)
        pushes.append(push)
    return (torch.stack(losses).mean(), torch.stack(pulls).mean().detach(),
            torch.stack(pushes).mean().detach())


def _loss(xyz: torch.Tensor, votes: torch.Tensor,
          lengths: torch.Tensor | np.ndarray | Sequence[int],
          seeds: Sequence[np.ndarray], rngs: Sequence[np.random.Generator], coord_unit_m: float,
          config: LossConfig, naive: bool) -> LossOutput:
    lengths = _check_inputs(xyz, votes, lengths, seeds)
    if len(rngs) != len(lengths):
        raise ValueError(f'need one generator per cloud ({len(lengths)}), got {len(rngs)}')
    labeller = ransac_pseudo_labels_naive if naive else ransac_pseudo_labels
    xyz_np = xyz.detach().to('cpu', torch.float64).numpy()
    votes_np = votes.detach().to('cpu', torch.float64).numpy()
    pseudo = tuple(
        labeller(xyz_np[b, :n], votes_np[b, :n], seeds[b], coord_unit_m, config, rngs[b])
        for b, n in enumerate(lengths))
    scorer = contrastive_loss_from_labels_naive if naive else contrastive_loss_from_labels
    loss, pull, push = scorer(xyz, votes, pseudo, config.alpha_units, config.seed_gradient)
    inliers = sum(int(p.inliers.sum()) for p in pseudo)
    return LossOutput(loss, float(pull), float(push), inliers / int(lengths.sum()), pseudo)


def contrastive_loss(xyz: torch.Tensor, votes: torch.Tensor,
                     lengths: torch.Tensor | np.ndarray | Sequence[int],
                     seeds: Sequence[np.ndarray], rngs: Sequence[np.random.Generator],
                     coord_unit_m: float, config: LossConfig) -> LossOutput:
    """
    Compute the paper's contrastive loss of a batch, RANSAC pseudo-labels included.

    Parameters
    ----------
    xyz : (B, N, 3) original points in network units (no gradient needed).
    votes : (B, N, 3) votes Δx in network units (the network output; gradient flows here).
    lengths : (B,) valid (unpadded) points of each cloud.
    seeds : Per cloud, the (K_b,) seed indices (FPS on x, :func:`draw_seeds`).
    rngs : Per cloud, the generator of its RANSAC samples.
    coord_unit_m : Metres per network unit (``DPCConfig.coord_unit_m``).
    config : α, threshold and iterations (:class:`~moransac_core.training.config.LossConfig`).

    Returns
    -------
    :class:`LossOutput`; ``loss`` is differentiable with respect to ``votes`` only.

    """
    return _loss(xyz, votes, lengths, seeds, rngs, coord_unit_m, config, naive=False)


def contrastive_loss_naive(xyz: torch.Tensor, votes: torch.Tensor,
                           lengths: torch.Tensor | np.ndarray, seeds: Sequence[np.ndarray],
                           rngs: Sequence[np.random.Generator], coord_unit_m: float,
                           config: LossConfig) -> LossOutput:
    """Loop twin of :func:`contrastive_loss` (per cloud, per cluster; same RNG use)."""
    return _loss(xyz, votes, lengths, seeds, rngs, coord_unit_m, config, naive=True)
