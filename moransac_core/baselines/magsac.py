"""
MAGSAC for planes: σ-consensus (Barath, Matas and Noskova, CVPR 2019), iterative protocol.

Following the reference implementation (danini/magsac, the 2019 ``sigmaConsensus`` and
``getModelQuality``):

* model quality marginalised over the noise scale: the residual range up to the farthest
  point closer than σ_max is cut into ``partition_number`` thresholds ``t_i``, and the
  quality is the sum over ``i`` of the MSAC support ``sum over r < t_i of (1 - r² / t_i²)``
  (evaluated in closed form per point, so a batch of hypotheses costs a few matrix passes);
* σ-consensus: for every ``t_i`` a least-squares plane is fitted to the points closer than
  ``t_i``, each of those points gets the weight ``exp(-r_i² / (2 t_i²))`` under that plane,
  the weights are summed over ``i`` (numerical integration over σ) and the model is the
  weighted least-squares plane;
* stopping: the marginalised iteration number, the mean over ``t_i`` of the RANSAC bound for
  the inlier ratio at ``t_i``.

Simplifications for speed: σ-consensus is applied to the best hypothesis of a batch when it
beats every earlier hypothesis (the reference applies it to each hypothesis, but interrupts
it early for those that cannot win); sampling and scoring run on a random subset of at most
``search.score_points`` pool points; a final σ-consensus on all pool points gives the
returned plane, whose inliers are the points closer than ``reference_threshold_m``.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from moransac_core.baselines.config import MagsacConfig
from moransac_core.baselines.iterative import IterativePlaneSegmenter
from moransac_core.baselines.search import Candidate, hypothesis_search, scoring_subset
from moransac_core.geometry.ransac import (
    INVALID_PLANE,
    fit_planes_batched,
    is_valid_plane,
    plane_residuals,
    required_iterations,
)

__all__ = [
    'MagsacSegmenter',
    'marginalised_iterations',
    'marginalised_quality',
    'marginalised_quality_naive',
    'sigma_consensus',
]

_EPS = np.finfo(np.float64).eps


def marginalised_quality(
    points: np.ndarray, planes: np.ndarray, maximum_threshold_m: float, partitions: int,
) -> np.ndarray:
    """
    MAGSAC's quality of (H, 4) planes on (S, 3) points, (H,); higher is better.

    With ``Δ`` the partition width and ``u = r / Δ``, a point adds
    ``(K - j) - u² (H2(K) - H2(j))`` where ``j = floor(u)`` and ``H2(m) = sum 1/l², l <= m``:
    the sum over the thresholds ``t_i = (i + 1) Δ > r`` of ``1 - r² / t_i²``.
    """
    residual = plane_residuals(points, planes).astype(np.float64)
    possible = residual < maximum_threshold_m
    farthest = np.where(possible, residual, 0.0).max(axis=1, initial=0.0) + _EPS
    u = residual / (farthest[:, None] / partitions)
    j = np.minimum(np.floor(u), partitions - 1).astype(np.int64)
    h2 = np.concatenate([[0.0], np.cumsum(1.0 / np.arange(1, partitions + 1) ** 2)])
    gain = (partitions - j) - u * u * (h2[partitions] - h2[j])
    return cast(np.ndarray, partitions + np.where(possible, gain, 0.0).sum(axis=1))


def marginalised_quality_naive(
    points: np.ndarray, planes: np.ndarray, maximum_threshold_m: float, partitions: int,
) -> np.ndarray:
    """Loop twin of :func:`marginalised_quality`, as written in the reference code."""
    out = np.empty(len(planes))
    for h, plane in enumerate(planes):
        residual = np.abs(np.asarray(points, np.float64) @ plane[:3] + plane[3])
        kept = residual[residual < maximum_threshold_m]
        farthest = (kept.max() if len(kept) else 0.0) + _EPS
        total = float(partitions)
        for i in range(partitions):
            threshold = (i + 1) * farthest / partitions
            for r in kept:
                if r < threshold:
                    total += 1.0 - r * r / (threshold * threshold)
        out[h] = total
    return out


def sigma_consensus(
    points: np.ndarray, plane: np.ndarray, maximum_threshold_m: float, partitions: int,
) -> np.ndarray:
    """
    σ-consensus refinement of ``plane`` on (S, 3) points; :data:`INVALID_PLANE` on failure.

    The ``partitions`` least-squares fits are one batched eigen-decomposition.
    """
    residual = plane_residuals(points, plane)[0].astype(np.float64)
    possible = residual < maximum_threshold_m
    if possible.sum() <= 3:
        return INVALID_PLANE.copy()
    sel, r = points[possible], residual[possible]
    thresholds = (np.arange(1, partitions + 1) * (r.max() + _EPS) / partitions)[:, None]
    members = r[None, :] < thresholds  # (K, n)
    usable = members.sum(axis=1) > 3
    if not usable.any():
        return INVALID_PLANE.copy()
    members, thresholds = members[usable], thresholds[usable]
    sigma_planes = fit_planes_batched(
        np.broadcast_to(sel, (len(members), *sel.shape)), members.astype(np.float64))
    good = is_valid_plane(sigma_planes)
    members, thresholds, sigma_planes = members[good], thresholds[good], sigma_planes[good]
    if len(sigma_planes) == 0:
        return INVALID_PLANE.copy()
    r_sigma = np.abs(sel @ sigma_planes[:, :3].T + sigma_planes[:, 3]).T  # (K, n)
    weight = np.where(members, np.exp(-r_sigma ** 2 / (2.0 * thresholds ** 2)), 0.0).sum(0)
    positive = weight > _EPS
    if positive.sum() < 3:
        return INVALID_PLANE.copy()
    return cast(np.ndarray, fit_planes_batched(sel[positive][None], weight[positive][None])[0])


def marginalised_iterations(
    points: np.ndarray, plane: np.ndarray, maximum_threshold_m: float, partitions: int,
    confidence: float, max_iterations: int,
) -> int:
    """MAGSAC's stopping rule: the mean over the thresholds of the RANSAC bound."""
    residual = plane_residuals(points, plane)[0]
    kept = residual[residual < maximum_threshold_m]
    if len(kept) == 0:
        return max_iterations
    thresholds = np.arange(1, partitions + 1) * (kept.max() + _EPS) / partitions
    ratios = (kept[None, :] < thresholds[:, None]).sum(axis=1) / len(points)
    return int(np.mean([required_iterations(w, 3, confidence, max_iterations)
                        for w in ratios]))


class MagsacSegmenter(IterativePlaneSegmenter):
    """Iterative multi-plane MAGSAC; ``segment`` is deterministic for a fixed seed."""

    name = 'magsac'

    def __init__(self, config: MagsacConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else MagsacConfig()
        self.seed = seed

    def fit_plane(
        self, points: np.ndarray, rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fit one plane to (n, 3) points: the plane (4,) and the (n,) inlier mask."""
        cfg = self.config
        subset = points[scoring_subset(len(points), cfg.search.score_points, rng)]
        subset32 = subset.astype(np.float32)
        sigma_max, parts = cfg.maximum_threshold_m, cfg.partition_number

        def score(planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            quality = marginalised_quality(subset32, planes, sigma_max, parts)
            support = (plane_residuals(subset32, planes) < cfg.reference_threshold_m).sum(1)
            return quality, support

        def refine(start: Candidate) -> Candidate | None:
            plane = sigma_consensus(subset, start.plane, sigma_max, parts)
            if not is_valid_plane(plane):
                return None
            quality, support = score(plane[None])
            iterations = marginalised_iterations(
                subset, plane, sigma_max, parts, cfg.search.confidence,
                cfg.search.max_iterations)
            return Candidate(plane, float(quality[0]), int(support[0]), iterations)

        best = hypothesis_search(subset, score, refine, cfg.search, rng,
                                 prescreen_threshold_m=cfg.reference_threshold_m)
        if best is None:
            return INVALID_PLANE.copy(), np.zeros(len(points), bool)
        plane = sigma_consensus(points, best.plane, sigma_max, parts)
        if not is_valid_plane(plane):
            plane = best.plane
        return plane, plane_residuals(points, plane)[0] < cfg.reference_threshold_m
