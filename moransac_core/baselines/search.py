"""
The sample-score-refine loop shared by GC-RANSAC, MAGSAC and MAGSAC++.

Hypotheses are drawn in batches and verified preemptively: each is first counted against a
small random set of points (inliers within the method's threshold), and only the best
``prescreen_fraction`` of the batch is scored by the method's quality function, on a larger
random subset of the pool (:func:`scoring_subset`). Both are batched matrix expressions. The
best hypothesis of a batch, if it beats every earlier raw hypothesis, is handed to the
method's refinement (graph-cut local optimisation, σ-consensus, σ-consensus++), and the
refined model is kept if it scores better than the kept one. The number of samples adapts to
the kept model's inlier ratio as in RANSAC.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from moransac_core.baselines.config import SearchConfig
from moransac_core.geometry.ransac import (
    plane_from_three_points,
    plane_residuals,
    required_iterations,
    sample_minimal_sets,
)

__all__ = ['Candidate', 'RefineFn', 'ScoreFn', 'hypothesis_search', 'scoring_subset']


@dataclass(frozen=True)
class Candidate:
    """
    A scored plane hypothesis.

    Attributes
    ----------
    plane : (4,) plane.
    score : Higher is better; comparable only within one method and one scoring subset.
    support : Number of scoring points the method counts as inliers (drives stopping).
    iterations : Samples this model asks for; None derives them from ``support``.

    """

    plane: np.ndarray
    score: float
    support: int
    iterations: int | None = None


ScoreFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``score(planes (H, 4)) -> (scores (H,), support (H,))`` on the scoring subset."""

RefineFn = Callable[[Candidate], Candidate | None]
"""Refine a promising hypothesis; None when the refinement fails."""


def scoring_subset(pool_size: int, max_points: int, rng: np.random.Generator) -> np.ndarray:
    """Return sorted indices of at most ``max_points`` pool points, uniformly without repeats."""
    if pool_size <= max_points:
        return np.arange(pool_size)
    return np.sort(rng.choice(pool_size, size=max_points, replace=False))


def hypothesis_search(
    points: np.ndarray,
    score: ScoreFn,
    refine: RefineFn | None,
    search: SearchConfig,
    rng: np.random.Generator,
    *,
    prescreen_threshold_m: float,
    min_iterations_before_refine: int = 0,
) -> Candidate | None:
    """
    Find the best plane of (S, 3) ``points`` (the scoring subset) by adaptive sampling.

    ``prescreen_threshold_m`` is the inlier distance of the preemptive count. Returns the kept
    candidate, or None when the points admit no valid plane.
    """
    n = len(points)
    if n < 3:
        return None
    screen = points[rng.choice(n, size=min(n, search.prescreen_points), replace=False)]
    screen = screen.astype(np.float32)
    best_raw = -np.inf
    kept: Candidate | None = None
    kept_is_refined = False
    limit = search.max_iterations
    drawn = 0
    while drawn < max(search.min_iterations, min(limit, search.max_iterations)):
        count = min(search.batch_size, search.max_iterations - drawn)
        if count <= 0:
            break
        planes = plane_from_three_points(points[sample_minimal_sets(rng, n, count)])
        drawn += count
        keep = max(1, math.ceil(search.prescreen_fraction * count))
        if keep < count:
            close = (plane_residuals(screen, planes) < prescreen_threshold_m).sum(axis=1)
            planes = planes[np.argsort(-close, kind='stable')[:keep]]
        scores, support = score(planes)
        j = int(np.argmax(scores))
        if not np.isfinite(planes[j, 3]) or scores[j] <= best_raw:
            continue
        best_raw = float(scores[j])
        candidate = Candidate(planes[j], best_raw, int(support[j]))
        refine_now = refine is not None and drawn >= min_iterations_before_refine
        if refine_now:
            candidate = _refined(candidate, refine)
        if kept is None or candidate.score > kept.score:
            kept, kept_is_refined = candidate, refine_now
            limit = _iterations(kept, n, search)
    if kept is not None and refine is not None and not kept_is_refined:
        # The kept model was found before refinement could start: refine it once now.
        kept = _refined(kept, refine)
    return kept


def _refined(raw: Candidate, refine: RefineFn | None) -> Candidate:
    if refine is None:
        return raw
    better = refine(raw)
    return better if better is not None and better.score > raw.score else raw


def _iterations(candidate: Candidate, n: int, search: SearchConfig) -> int:
    if candidate.iterations is not None:
        return int(min(max(candidate.iterations, 1), search.max_iterations))
    return required_iterations(candidate.support / n, 3, search.confidence,
                               search.max_iterations)
