"""
MAGSAC++ for planes: σ-consensus++ (Barath, Noskova, Ivashechkin and Matas, CVPR 2020).

With ν the residual degrees of freedom, ``k`` the χ(ν) quantile, ``σ_max = τ_max / k`` and
``x = r² / (2 σ_max²)``, following the paper and the reference implementation (danini/magsac,
``sigmaConsensusPlusPlus`` and ``getModelQualityPlusPlus``):

* weight of a point (r < τ_max), the marginal of its inlier likelihood over σ in
  ``[0, σ_max]``: ``w(r) = C(ν) 2^((ν-1)/2) / σ_max (Γ((ν-1)/2, x) - Γ((ν-1)/2, k²/2))``
  with Γ the upper incomplete gamma function;
* loss of a point: ``2^((ν+1)/2) / σ_max (σ_max² / 2 γ((ν+1)/2, x) + r² / 4 (Γ((ν-1)/2, x) -
  Γ((ν-1)/2, k²/2)))`` for r < τ_max and the constant ``σ_max 2^((ν-1)/2) γ((ν+1)/2, k²/2)``
  beyond (γ the lower incomplete gamma); the model quality is the inverse of the total loss
  (here: its negative, the same order);
* σ-consensus++: ``irls_iterations`` steps of iteratively re-weighted least squares with
  ``w(r)``;
* stopping: the RANSAC bound for the inlier ratio at ``reference_threshold_m``.

As in the reference, ``w`` and the loss are read from look-up tables over ``x``. Same
simplifications as :mod:`moransac_core.baselines.magsac`: σ-consensus++ runs on the best
hypothesis of a batch when it beats every earlier one, sampling and scoring use a subset of at
most ``search.score_points`` points, and a final σ-consensus++ on all pool points gives the
returned plane; its inliers are the points closer than ``reference_threshold_m``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from moransac_core.baselines.config import MagsacPlusPlusConfig
from moransac_core.baselines.iterative import IterativePlaneSegmenter
from moransac_core.baselines.search import Candidate, hypothesis_search, scoring_subset
from moransac_core.geometry.ransac import (
    INVALID_PLANE,
    fit_planes_batched,
    is_valid_plane,
    plane_residuals,
)

__all__ = [
    'LOOKUP_SIZE',
    'MagsacPlusPlusKernel',
    'MagsacPlusPlusSegmenter',
    'loss_function',
    'sigma_consensus_plus_plus',
    'weight_function',
]

LOOKUP_SIZE = 4096
"""Entries of the look-up tables over ``x`` in ``[0, k² / 2]``."""


@dataclass(frozen=True)
class MagsacPlusPlusKernel:
    """
    σ-consensus++ weights and losses of one (ν, k, τ_max).

    Attributes
    ----------
    sigma_max_m : ``τ_max / k``.
    x_max : ``k² / 2``, where weights reach zero and losses saturate.
    weight_table : (LOOKUP_SIZE + 1,) ``w`` over ``x`` (last entry 0, for outliers).
    loss_table : (LOOKUP_SIZE + 1,) loss over ``x`` (last entry the outlier loss).

    """

    sigma_max_m: float
    x_max: float
    weight_table: np.ndarray
    loss_table: np.ndarray

    @classmethod
    def create(cls, dof: int, k: float, maximum_threshold_m: float) -> MagsacPlusPlusKernel:
        """Tabulate the weight and loss functions with scipy's incomplete gamma functions."""
        x, sigma, x_max = cls._grid(k, maximum_threshold_m)
        return cls(sigma, x_max, weight_function(x, dof, k, sigma),
                   loss_function(x, dof, k, sigma))

    @staticmethod
    def _grid(k: float, maximum_threshold_m: float) -> tuple[np.ndarray, float, float]:
        x_max = k * k / 2.0
        return np.linspace(0.0, x_max, LOOKUP_SIZE + 1), maximum_threshold_m / k, x_max

    def index(self, residual: np.ndarray) -> np.ndarray:
        """Table index of residuals (any shape); residuals >= τ_max map to the last entry."""
        scale = LOOKUP_SIZE / (self.x_max * 2.0 * self.sigma_max_m ** 2)
        position = np.minimum(np.square(residual, dtype=np.float64) * scale + 0.5,
                              LOOKUP_SIZE)
        return cast(np.ndarray, position.astype(np.int64))

    def weights(self, residual: np.ndarray) -> np.ndarray:
        """σ-consensus++ weights of residuals (any shape)."""
        return cast(np.ndarray, self.weight_table[self.index(residual)])

    def losses(self, residual: np.ndarray) -> np.ndarray:
        """MAGSAC++ losses of residuals (any shape)."""
        return cast(np.ndarray, self.loss_table[self.index(residual)])


def _gamma_terms(x: np.ndarray, dof: int, k: float) -> tuple[np.ndarray, float, np.ndarray]:
    from scipy.special import gamma, gammainc, gammaincc

    a, b = (dof - 1) / 2.0, (dof + 1) / 2.0
    upper = gammaincc(a, x) * gamma(a)
    upper_k = float(gammaincc(a, k * k / 2.0) * gamma(a))
    lower_b = gammainc(b, x) * gamma(b)
    return upper, upper_k, lower_b


def weight_function(x: np.ndarray, dof: int, k: float, sigma_max_m: float) -> np.ndarray:
    """Return the σ-consensus++ weight at ``x = r² / (2 σ_max²)`` (0 beyond ``k² / 2``)."""
    from scipy.special import gamma

    x = np.asarray(x, dtype=np.float64)
    upper, upper_k, _ = _gamma_terms(x, dof, k)
    c = 1.0 / (2.0 ** (dof / 2.0) * gamma(dof / 2.0))
    w = c * 2.0 ** ((dof - 1) / 2.0) / sigma_max_m * (upper - upper_k)
    return np.where(x < k * k / 2.0, np.maximum(w, 0.0), 0.0)


def loss_function(x: np.ndarray, dof: int, k: float, sigma_max_m: float) -> np.ndarray:
    """Return the MAGSAC++ loss at ``x = r² / (2 σ_max²)`` (constant beyond ``k² / 2``)."""
    from scipy.special import gamma, gammainc

    x = np.asarray(x, dtype=np.float64)
    upper, upper_k, lower_b = _gamma_terms(x, dof, k)
    squared = 2.0 * sigma_max_m ** 2 * x
    inlier = 2.0 ** ((dof + 1) / 2.0) / sigma_max_m * (
        sigma_max_m ** 2 / 2.0 * lower_b + squared / 4.0 * (upper - upper_k))
    b = (dof + 1) / 2.0
    outlier = sigma_max_m * 2.0 ** ((dof - 1) / 2.0) * gammainc(b, k * k / 2.0) * gamma(b)
    return cast(np.ndarray, np.where(x < k * k / 2.0, inlier, outlier))


def sigma_consensus_plus_plus(
    points: np.ndarray, plane: np.ndarray, kernel: MagsacPlusPlusKernel, iterations: int,
) -> np.ndarray:
    """IRLS with σ-consensus++ weights from ``plane`` on (S, 3) points; invalid on failure."""
    for _ in range(iterations):
        weight = kernel.weights(plane_residuals(points, plane)[0])
        keep = weight > 0
        if keep.sum() < 3:
            return INVALID_PLANE.copy() if not is_valid_plane(plane) else plane
        refit = fit_planes_batched(points[keep][None], weight[keep][None])[0]
        if not is_valid_plane(refit):
            break
        plane = refit
    return plane


class MagsacPlusPlusSegmenter(IterativePlaneSegmenter):
    """Iterative multi-plane MAGSAC++; ``segment`` is deterministic for a fixed seed."""

    name = 'magsac++'

    def __init__(self, config: MagsacPlusPlusConfig | None = None, seed: int = 0) -> None:
        self.config = config if config is not None else MagsacPlusPlusConfig()
        self.seed = seed
        self.kernel = MagsacPlusPlusKernel.create(
            self.config.residual_dof, self.config.sigma_quantile,
            self.config.maximum_threshold_m)

    def fit_plane(
        self, points: np.ndarray, rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fit one plane to (n, 3) points: the plane (4,) and the (n,) inlier mask."""
        cfg = self.config
        subset = points[scoring_subset(len(points), cfg.search.score_points, rng)]
        subset32 = subset.astype(np.float32)

        def score(planes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            residual = plane_residuals(subset32, planes)
            total_loss = self.kernel.losses(residual).sum(axis=1)
            return -total_loss, (residual < cfg.reference_threshold_m).sum(axis=1)

        def refine(start: Candidate) -> Candidate | None:
            plane = sigma_consensus_plus_plus(
                subset, start.plane, self.kernel, cfg.irls_iterations)
            if not is_valid_plane(plane):
                return None
            scores, support = score(plane[None])
            return Candidate(plane, float(scores[0]), int(support[0]))

        best = hypothesis_search(subset, score, refine, cfg.search, rng,
                                 prescreen_threshold_m=cfg.reference_threshold_m)
        if best is None:
            return INVALID_PLANE.copy(), np.zeros(len(points), bool)
        plane = sigma_consensus_plus_plus(points, best.plane, self.kernel, cfg.irls_iterations)
        if not is_valid_plane(plane):
            plane = best.plane
        return plane, plane_residuals(points, plane)[0] < cfg.reference_threshold_m
