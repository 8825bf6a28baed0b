"""
Oriented Point Sampling (Sun and Mordohai, ICRA 2019) for multi-plane detection.

* Only a random ``sample_fraction`` of the points gets a normal, by local PCA over its
  ``normal_knn`` nearest neighbours in the whole cloud (the paper's point: normals for all
  points are not needed).
* One-point hypotheses: a sampled point and its normal define a plane. A hypothesis is scored
  by the sampled points that agree with it in distance (< ``distance_threshold_m``) and normal
  (within ``angle_threshold_deg``). Hypotheses are drawn in random order, scored in batches by
  matrix products, and drawn until the adaptive bound for one-point samples,
  ``log(1 - confidence) / log(1 - w)`` with ``w`` the best inlier ratio, is met.
* The best plane is refitted by SVD to its inliers among all pool points (distance and normal
  agreement, using the cloud's normals) and the inliers recomputed.
* Planes are extracted one after another by the iterative protocol (connected components
  included), and finally near-coplanar adjacent planes are merged: normals within
  ``merge_angle_deg``, each set's mean distance to the other's plane below
  ``merge_distance_m``, and the two sets closer than ``merge_adjacency_m`` somewhere.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.baselines.config import OpsConfig
from moransac_core.baselines.iterative import empty_segmentation, iterative_segment
from moransac_core.geometry.cloud import Cloud
from moransac_core.geometry.planes import fit_plane_svd, orient_towards_origin
from moransac_core.geometry.ransac import INVALID_PLANE, plane_residuals, required_iterations
from moransac_core.inference.segmenter import Segmentation, relabel_compact

__all__ = ['OpsSegmenter', 'local_pca_normals', 'merge_coplanar']

_BATCH = 64
"""One-point hypotheses scored together."""


def local_pca_normals(xyz: np.ndarray, index: np.ndarray, knn: int) -> np.ndarray:
    """
    Estimate unit normals (n, 3) at the points ``index`` by PCA over ``knn`` neighbours.

    Neighbours are searched among all of ``xyz``. Normals face the camera at the origin.
    """
    if len(index) == 0:
        return np.zeros((0, 3))
    k = min(knn, len(xyz))
    _, nbr = cKDTree(xyz).query(xyz[index], k=k)
    neighbourhood = xyz[nbr.reshape(len(index), k)]  # (n, k, 3)
    centred = neighbourhood - neighbourhood.mean(axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(np.einsum('nki,nkj->nij', centred, centred))
    normals = vectors[:, :, 0]
    flip = np.einsum('ni,ni->n', normals, xyz[index]) > 0
    normals[flip] *= -1
    return normals


class OpsSegmenter:
    """Oriented Point Sampling; ``segment`` is deterministic for a fixed seed."""

    name = 'ops'

    def __init__(self, config: OpsConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else OpsConfig()
        self.seed = seed

    def segment(self, cloud: Cloud) -> Segmentation:
        """Return plane instances of ``cloud``."""
        cfg = self.config
        xyz = np.asarray(cloud.xyz, dtype=np.float64)
        n = len(xyz)
        if n < 3:
            return empty_segmentation(n)
        rng = np.random.default_rng(self.seed)
        count = min(n, max(3, round(cfg.sample_fraction * n)))
        sampled = np.sort(rng.choice(n, size=count, replace=False))
        sample_normals = np.zeros((n, 3))
        sample_normals[sampled] = local_pca_normals(xyz, sampled, cfg.normal_knn)
        is_sampled = np.zeros(n, bool)
        is_sampled[sampled] = True
        normals = np.asarray(cloud.normals, dtype=np.float64)

        def fit(index: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
            seeds = index[is_sampled[index]]
            return self.fit_plane(
                xyz[index], normals[index], xyz[seeds], sample_normals[seeds], rng)

        seg = iterative_segment(xyz, fit, cfg.iterative, rng)
        return merge_coplanar(xyz, seg, cfg)

    def fit_plane(
        self,
        points: np.ndarray,
        normals: np.ndarray,
        seed_points: np.ndarray,
        seed_normals: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Fit one plane to (n, 3) pool points with normals (n, 3), seeded by oriented samples.

        Returns the plane (4,) and the (n,) inlier mask.
        """
        cfg = self.config
        m = len(seed_points)
        fail = INVALID_PLANE.copy(), np.zeros(len(points), bool)
        if m < 3:
            return fail
        cos_max = float(np.cos(np.radians(cfg.angle_threshold_deg)))
        offsets = -np.einsum('ij,ij->i', seed_normals, seed_points)
        planes = np.concatenate([seed_normals, offsets[:, None]], axis=1)  # one per sample
        order = rng.permutation(m)
        limit, drawn, best, best_count = min(cfg.max_iterations, m), 0, -1, 0
        while drawn < limit:
            batch = order[drawn:drawn + min(_BATCH, limit - drawn)]
            drawn += len(batch)
            close = plane_residuals(seed_points, planes[batch]) < cfg.distance_threshold_m
            aligned = np.abs(planes[batch, :3] @ seed_normals.T) >= cos_max
            counts = (close & aligned).sum(axis=1)
            j = int(np.argmax(counts))
            if counts[j] > best_count:
                best, best_count = int(batch[j]), int(counts[j])
                limit = min(limit, _one_point_iterations(best_count / m, cfg))
        if best < 0:
            return fail
        plane = orient_towards_origin(planes[best])
        inliers = self._inliers(points, normals, plane, cos_max)
        if inliers.sum() >= 3:
            plane = fit_plane_svd(points[inliers])
            inliers = self._inliers(points, normals, plane, cos_max)
        return plane, inliers

    def _inliers(
        self, points: np.ndarray, normals: np.ndarray, plane: np.ndarray, cos_max: float,
    ) -> np.ndarray:
        close = plane_residuals(points, plane)[0] < self.config.distance_threshold_m
        return cast(np.ndarray, close & (np.abs(normals @ plane[:3]) >= cos_max))


def _one_point_iterations(inlier_ratio: float, cfg: OpsConfig) -> int:
    return required_iterations(inlier_ratio, 1, cfg.confidence, cfg.max_iterations)


def merge_coplanar(xyz: np.ndarray, seg: Segmentation, cfg: OpsConfig) -> Segmentation:
    """
    OPS's final merge of near-coplanar, adjacent planes (union-find over plane pairs).

    Merged planes are refitted by SVD. Labels are renumbered 1..M.
    """
    m = seg.num_planes
    if m < 2:
        return seg
    cos_merge = float(np.cos(np.radians(cfg.merge_angle_deg)))
    members = [np.flatnonzero(seg.labels == label) for label in range(1, m + 1)]
    trees = [cKDTree(xyz[idx]) for idx in members]
    parent = list(range(m))

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a in range(m):
        for b in range(a + 1, m):
            pa, pb = seg.planes[a], seg.planes[b]
            if abs(float(pa[:3] @ pb[:3])) < cos_merge:
                continue
            if (plane_residuals(xyz[members[a]], pb).mean() >= cfg.merge_distance_m
                    or plane_residuals(xyz[members[b]], pa).mean() >= cfg.merge_distance_m):
                continue
            small, large = (a, b) if len(members[a]) <= len(members[b]) else (b, a)
            gap, _ = trees[large].query(xyz[members[small]], k=1,
                                        distance_upper_bound=cfg.merge_adjacency_m)
            if np.isfinite(gap).any():
                parent[root(small)] = root(large)
    roots = np.array([root(a) for a in range(m)])
    if len(np.unique(roots)) == m:
        return seg
    labels = np.zeros_like(seg.labels)
    planes = np.array(seg.planes, copy=True)
    for r in np.unique(roots):
        idx = np.concatenate([members[a] for a in np.flatnonzero(roots == r)])
        labels[idx] = r + 1
        planes[r] = fit_plane_svd(xyz[idx])
    return relabel_compact(labels, planes)
