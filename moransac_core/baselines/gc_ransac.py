"""
Graph-Cut RANSAC for planes (Barath and Matas, CVPR 2018), run by the iterative protocol.

Per fitted plane, following the reference implementation (danini/graph-cut-ransac):

* three-point hypotheses scored by the MSAC truncated-quadratic support
  ``sum over r < τ of (1 - r² / τ²)`` with the truncated threshold ``τ = 1.5 ε``;
* local optimisation of every so-far-best hypothesis (after ``min_iterations_before_lo``
  samples): a binary s-t graph cut (PyMaxflow) labels points inlier/outlier with unary terms
  ``(1 - λ) (1 - r² / τ²)`` for calling a near point (r <= τ) an outlier and
  ``(1 - λ) r² / τ²`` for calling a far point an inlier, and pairwise terms over the spatial
  neighbourhood graph ``λ`` for differing labels, ``λ (ẽ_p + ẽ_q) / 2`` for two outliers
  (ẽ = min(r² / τ², 1)) and 0 for two inliers; an inner RANSAC fits least-squares planes to
  random ``lo_sample_size``-point subsets of the cut's inliers (and one to all of them); the
  best one seeds the next cut while the score improves, up to ``max_graph_cuts`` cuts;
* a final Tukey-bisquare iterated least-squares refit on all pool points, kept while the
  inlier count grows; the returned inliers are the points within τ of the final plane.

Simplification for speed: sampling, scoring and the graph cuts run on a random subset of at
most ``search.score_points`` pool points; the neighbourhood radius is scaled by
``sqrt(pool / subset)`` so a point keeps about as many neighbours as on the full pool. Only
the final refit and the inliers use every pool point.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from moransac_core.baselines.config import GcRansacConfig
from moransac_core.baselines.iterative import IterativePlaneSegmenter
from moransac_core.baselines.search import Candidate, hypothesis_search, scoring_subset
from moransac_core.geometry.ransac import (
    INVALID_PLANE,
    fit_planes_batched,
    is_valid_plane,
    plane_residuals,
)

__all__ = [
    'TRUNCATION_FACTOR',
    'GcRansacSegmenter',
    'final_least_squares',
    'graph_cut_inliers',
    'msac_scores',
    'neighbour_edges',
]

TRUNCATION_FACTOR = 1.5
"""τ = 1.5 ε, as in the reference implementation."""


def msac_scores(
    points: np.ndarray, planes: np.ndarray, truncated_threshold_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """
    MSAC support of (H, 4) planes on (S, 3) points: scores (H,) and inlier counts (H,).

    ``score = sum over r < τ of (1 - r² / τ²)``.
    """
    squared = plane_residuals(points, planes) ** 2
    t2 = truncated_threshold_m ** 2
    inlier = squared < t2
    scores = np.where(inlier, 1.0 - squared / t2, 0.0).sum(axis=1)
    return scores.astype(np.float64), inlier.sum(axis=1)


def neighbour_edges(points: np.ndarray, radius_m: float, max_neighbours: int) -> np.ndarray:
    """
    Undirected edges (E, 2), ``i < j``, between points within ``radius_m`` (kNN capped).

    Each point contributes edges to at most ``max_neighbours`` nearest neighbours.
    """
    n = len(points)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    k = min(max_neighbours + 1, n)
    dist, nbr = cKDTree(points).query(points, k=k, distance_upper_bound=radius_m)
    nbr = np.where(np.isfinite(dist), nbr, -1).reshape(n, k)
    rows = np.repeat(np.arange(n), k)
    cols = nbr.reshape(-1)
    keep = (cols >= 0) & (cols != rows)
    rows, cols = rows[keep], cols[keep]
    # An edge listed from both ends is kept once, from its lower end.
    listed_back = (nbr[cols] == rows[:, None]).any(axis=1)
    keep = (rows < cols) | ~listed_back
    return np.stack([np.minimum(rows, cols)[keep], np.maximum(rows, cols)[keep]], axis=1)


def graph_cut_inliers(
    points: np.ndarray,
    edges: np.ndarray,
    plane: np.ndarray,
    truncated_threshold_m: float,
    spatial_coherence_weight: float,
) -> np.ndarray:
    """
    GC-RANSAC's inlier labelling of (S, 3) points for one plane: (S,) bool, True = inlier.

    Minimises the energy of the module docstring exactly with one s-t min cut. A pairwise
    table ``E(x, y)`` (A = E00, B = E01, C = E10, D = E11) is decomposed as
    ``A + (C - A) x + (D - C) y + (B + C - A - D) (1 - x) y``; the last term is an edge p -> q
    (cut when p is an outlier and q an inlier), the others are terminal capacities.
    """
    import maxflow

    n = len(points)
    lam = spatial_coherence_weight
    e = plane_residuals(points, plane)[0].astype(np.float64) ** 2 / truncated_threshold_m ** 2
    near = e <= 1.0
    cost_outlier = np.where(near, (1.0 - lam) * (1.0 - e), 0.0)
    cost_inlier = np.where(near, 0.0, (1.0 - lam) * e)
    graph = maxflow.Graph[float](n, max(len(edges), 1))
    nodes = graph.add_nodes(n)
    if lam > 0 and len(edges):
        p, q = edges[:, 0], edges[:, 1]
        clipped = np.minimum(e, 1.0)
        both_outliers = 0.5 * lam * (clipped[p] + clipped[q])  # A; B = C = λ, D = 0
        cost_inlier += np.bincount(p, weights=lam - both_outliers, minlength=n)  # (C - A) x
        cost_outlier += np.bincount(q, weights=np.full(len(q), lam), minlength=n)  # (D - C) y
        graph.add_edges(p, q, 2.0 * lam - both_outliers, np.zeros(len(p)))
    # A node on the sink side (inlier) cuts its source edge and pays the source capacity.
    graph.add_grid_tedges(nodes, cost_inlier, cost_outlier)
    graph.maxflow()
    return np.asarray(graph.get_grid_segments(nodes), bool)


class GcRansacSegmenter(IterativePlaneSegmenter):
    """Iterative multi-plane GC-RANSAC; ``segment`` is deterministic for a fixed seed."""

    name = 'gc-ransac'

    def __init__(self, config: GcRansacConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else GcRansacConfig()
        self.seed = seed

    def fit_plane(
        self, points: np.ndarray, rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fit one plane to (n, 3) points: the plane (4,) and the (n,) inlier mask."""
        cfg = self.config
        tau = TRUNCATION_FACTOR * cfg.distance_threshold_m
        subset = points[scoring_subset(len(points), cfg.search.score_points, rng)]
        subset32 = subset.astype(np.float32)
        radius = cfg.neighbourhood_radius_m * math.sqrt(len(points) / max(len(subset), 1))
        edges = neighbour_edges(subset, radius, cfg.neighbourhood_max_neighbours)

        def score(planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return msac_scores(subset32, planes, tau)

        def local_optimisation(start: Candidate) -> Candidate | None:
            best = start
            for _ in range(cfg.max_graph_cuts):
                inliers = np.flatnonzero(graph_cut_inliers(
                    subset, edges, best.plane, tau, cfg.spatial_coherence_weight))
                if len(inliers) < 3:
                    break
                groups = [inliers[None]]
                if len(inliers) > cfg.lo_sample_size:
                    picks = np.argsort(rng.random((cfg.lo_inner_iterations, len(inliers))), 1)
                    groups.append(inliers[picks[:, :cfg.lo_sample_size]])
                planes = np.concatenate([
                    fit_planes_batched(subset[g], np.ones(g.shape)) for g in groups])
                planes = planes[is_valid_plane(planes)]
                if len(planes) == 0:
                    break
                scores, support = score(planes)
                j = int(np.argmax(scores))
                if scores[j] <= best.score:
                    break
                best = Candidate(planes[j], float(scores[j]), int(support[j]))
            return best

        best = hypothesis_search(
            subset, score, local_optimisation, cfg.search, rng, prescreen_threshold_m=tau,
            min_iterations_before_refine=cfg.min_iterations_before_lo)
        if best is None:
            return INVALID_PLANE.copy(), np.zeros(len(points), bool)
        plane = final_least_squares(points, best.plane, tau, cfg.final_lsq_iterations)
        return plane, plane_residuals(points, plane)[0] < tau


def final_least_squares(
    points: np.ndarray, plane: np.ndarray, truncated_threshold_m: float, iterations: int,
) -> np.ndarray:
    """
    GC-RANSAC's final refit of ``plane`` to (n, 3) points.

    Tukey-bisquare weighted least squares ``w = max(0, 1 - r² / τ²)²`` over the inliers,
    repeated while the inlier count grows; if no step helps, one plain least-squares fit to
    the inliers.
    """
    t2 = truncated_threshold_m ** 2
    squared = plane_residuals(points, plane)[0] ** 2
    inlier = squared < t2
    improved = False
    for _ in range(iterations):
        if inlier.sum() < 3:
            break
        weight = np.maximum(0.0, 1.0 - squared[inlier] / t2) ** 2
        refit = fit_planes_batched(points[inlier][None], weight[None])[0]
        if not is_valid_plane(refit):
            break
        new_squared = plane_residuals(points, refit)[0] ** 2
        new_inlier = new_squared < t2
        if new_inlier.sum() <= inlier.sum():
            break
        plane, squared, inlier, improved = refit, new_squared, new_inlier, True
    if not improved and inlier.sum() >= 3:
        refit = fit_planes_batched(points[inlier][None], np.ones((1, int(inlier.sum()))))[0]
        if is_valid_plane(refit):
            plane = refit
    return plane
