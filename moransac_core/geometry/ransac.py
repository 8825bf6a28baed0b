"""
Vectorised plane-RANSAC primitives shared by the baselines and the learned method's training.

A plane is ``(nx, ny, nz, d)`` with a unit normal and ``n . x + d = 0`` (see
:mod:`moransac_core.geometry.planes`). A sample that defines no plane (collinear or repeated
points) or a cluster too small to fit one gives :data:`INVALID_PLANE` ``(0, 0, 0, inf)``: every
point is infinitely far from it, so it scores no inliers without special cases. Test with
:func:`is_valid_plane`.

Every fast function here has a ``*_naive`` twin that loops in plain Python; the tests compare
them. Randomness comes only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from moransac_core.geometry.planes import (
    INVALID_PLANE,
    fit_plane_svd,
    orient_towards_origin,
    planes_from_moments,
)

__all__ = [
    'INVALID_PLANE',
    'fit_planes_batched',
    'fit_planes_batched_naive',
    'is_valid_plane',
    'plane_from_three_points',
    'plane_from_three_points_naive',
    'plane_residuals',
    'plane_residuals_naive',
    'ransac_plane',
    'ransac_plane_naive',
    'ransac_planes_batched',
    'ransac_planes_batched_naive',
    'required_iterations',
    'sample_minimal_sets',
    'sample_minimal_sets_batched',
]

_DEGENERATE_NORM = 1e-12
"""Cross products shorter than this (square metres) mean a degenerate sample."""

_MAX_CHUNK_ELEMENTS = 1 << 22
"""Residual matrices are built in chunks of at most this many entries (~32 MiB in float64)."""


def is_valid_plane(planes: np.ndarray) -> np.ndarray:
    """Return the (...,) mask of planes (..., 4) that are not :data:`INVALID_PLANE`."""
    return cast(np.ndarray, np.isfinite(np.asarray(planes)[..., 3]))


def required_iterations(
    inlier_ratio: float, sample_size: int, confidence: float, max_iterations: int,
) -> int:
    """
    Return how many samples draw one all-inlier sample with probability ``confidence``.

    This is the standard RANSAC bound ``log(1 - confidence) / log(1 - w ** m)``, clipped to
    ``[1, max_iterations]``.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f'confidence must be in (0, 1), got {confidence}')
    good = float(np.clip(inlier_ratio, 0.0, 1.0)) ** sample_size
    if good <= 0.0:
        return max_iterations
    if good >= 1.0:
        return 1
    needed = math.log(1.0 - confidence) / math.log1p(-good)
    return int(min(max(math.ceil(needed), 1), max_iterations))


def sample_minimal_sets(
    rng: np.random.Generator, num_points: int, num_samples: int, sample_size: int = 3,
) -> np.ndarray:
    """
    Draw ``num_samples`` sets of ``sample_size`` distinct indices into ``range(num_points)``.

    Each set is uniform over the subsets of that size (order is random too). Returns
    (num_samples, sample_size) int64.
    """
    return cast(np.ndarray, sample_minimal_sets_batched(
        rng, np.array([num_points]), num_samples, sample_size)[0])


def sample_minimal_sets_batched(
    rng: np.random.Generator, lengths: np.ndarray, num_samples: int, sample_size: int = 3,
) -> np.ndarray:
    """
    Draw distinct index sets per batch element: row ``b`` indexes ``range(lengths[b])``.

    Returns (B, num_samples, sample_size) int64. Batch elements with fewer than
    ``sample_size`` points get all-zero sets (their planes must be discarded by the caller).
    The draw is vectorised: index ``k`` is drawn from ``length - k`` values and shifted past
    the ``k`` already taken, which keeps every set uniform and free of repeats.
    """
    lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
    if sample_size < 1:
        raise ValueError(f'sample_size must be >= 1, got {sample_size}')
    batch = len(lengths)
    out = np.zeros((batch, num_samples, sample_size), np.int64)
    usable = lengths >= sample_size
    if num_samples == 0 or not usable.any():
        return out
    span = np.where(usable, lengths, sample_size)[:, None]
    taken = np.empty((batch, num_samples, 0), np.int64)
    for k in range(sample_size):
        draw = rng.integers(0, span - k, size=(batch, num_samples), dtype=np.int64)
        for previous in np.sort(taken, axis=2).transpose(2, 0, 1):
            draw += draw >= previous
        taken = np.concatenate([taken, draw[..., None]], axis=2)
    out[usable] = taken[usable]
    return out


def plane_from_three_points(triplets: np.ndarray) -> np.ndarray:
    """
    Planes through point triplets (..., 3, 3) -> (..., 4), normals facing the origin.

    Degenerate triplets (collinear or repeated points) give :data:`INVALID_PLANE`.
    """
    triplets = np.asarray(triplets, dtype=np.float64)
    if triplets.shape[-2:] != (3, 3):
        raise ValueError(f'expected (..., 3, 3) triplets, got shape {triplets.shape}')
    p0, p1, p2 = triplets[..., 0, :], triplets[..., 1, :], triplets[..., 2, :]
    normal = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(normal, axis=-1, keepdims=True)
    ok = norm[..., 0] > _DEGENERATE_NORM
    normal = normal / np.where(ok[..., None], norm, 1.0)
    d = -np.einsum('...i,...i->...', normal, p0)
    planes = orient_towards_origin(np.concatenate([normal, d[..., None]], axis=-1))
    planes[~ok] = INVALID_PLANE
    return planes


def plane_from_three_points_naive(triplets: np.ndarray) -> np.ndarray:
    """Loop twin of :func:`plane_from_three_points` for (H, 3, 3) triplets."""
    triplets = np.asarray(triplets, dtype=np.float64)
    planes = np.empty((len(triplets), 4))
    for h, (p0, p1, p2) in enumerate(triplets):
        normal = np.cross(p1 - p0, p2 - p0)
        norm = float(np.linalg.norm(normal))
        if norm <= _DEGENERATE_NORM:
            planes[h] = INVALID_PLANE
            continue
        normal = normal / norm
        d = -float(normal @ p0)
        planes[h] = orient_towards_origin(np.append(normal, d))
    return planes


def plane_residuals(points: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """
    Absolute point-to-plane distances of (N, 3) points to (H, 4) planes, as (H, N).

    Computed in the points' floating dtype (float32 input stays float32, which halves the cost
    of scoring many hypotheses). ``einsum`` rather than ``@``: a product with an inner
    dimension of 3 gains nothing from BLAS, whose threads stall when the cores are busy.
    """
    points = np.asarray(points)
    dtype = points.dtype if np.issubdtype(points.dtype, np.floating) else np.float64
    planes = np.asarray(planes, dtype=dtype).reshape(-1, 4)
    residual = np.einsum('hk,nk->hn', planes[:, :3], points.astype(dtype, copy=False))
    residual += planes[:, 3:]
    return cast(np.ndarray, np.abs(residual, out=residual))


def plane_residuals_naive(points: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Loop twin of :func:`plane_residuals` (float64)."""
    points = np.asarray(points, dtype=np.float64)
    planes = np.asarray(planes, dtype=np.float64).reshape(-1, 4)
    out = np.empty((len(planes), len(points)))
    for h, plane in enumerate(planes):
        for i, point in enumerate(points):
            out[h, i] = abs(float(plane[:3] @ point) + plane[3])
    return out


def fit_planes_batched(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """
    Weighted least-squares planes of a batch: points (B, P, 3), weights (B, P) >= 0 -> (B, 4).

    Padding is expressed with zero weight. The normal is the eigenvector of the smallest
    eigenvalue of the weighted covariance; normals face the origin. A batch element with fewer
    than three positively weighted points, or whose points are collinear, gives
    :data:`INVALID_PLANE`.
    """
    points = np.asarray(points, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    if points.ndim != 3 or points.shape[2] != 3 or weights.shape != points.shape[:2]:
        raise ValueError(
            f'expected points (B, P, 3) and weights (B, P), got {points.shape} and '
            f'{weights.shape}')
    if (weights < 0).any():
        raise ValueError('weights must be non-negative')
    total = weights.sum(axis=1)
    enough = ((weights > 0).sum(axis=1) >= 3) & (total > 0)
    w = weights / np.where(enough, total, 1.0)[:, None]
    centroid = np.einsum('bp,bpi->bi', w, points)
    centred = points - centroid[:, None, :]
    cov = np.einsum('bp,bpi,bpj->bij', w, centred, centred)
    # enough: at least three positively weighted points (collinear ones are invalid too)
    return planes_from_moments(centroid, cov, np.where(enough, 3, 0))


def fit_planes_batched_naive(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Loop twin of :func:`fit_planes_batched` using :func:`fit_plane_svd`."""
    points = np.asarray(points, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    planes = np.empty((len(points), 4))
    for b in range(len(points)):
        keep = weights[b] > 0
        if keep.sum() < 3:
            planes[b] = INVALID_PLANE
            continue
        sel = points[b][keep]
        centred = sel - sel.mean(axis=0)
        singular = np.linalg.svd(centred, compute_uv=False)
        if singular[1] <= 1e-6 * max(singular[0], 1e-300):
            planes[b] = INVALID_PLANE
            continue
        planes[b] = fit_plane_svd(sel, weights[b][keep])
    return planes


def _check_points(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'expected (N, 3) points, got shape {points.shape}')
    return points


def _check_ransac_args(threshold_m: float, iterations: int) -> None:
    if not threshold_m > 0:
        raise ValueError(f'threshold_m must be > 0, got {threshold_m}')
    if iterations < 1:
        raise ValueError(f'iterations must be >= 1, got {iterations}')


def ransac_plane(
    points: np.ndarray,
    threshold_m: float,
    iterations: int,
    rng: np.random.Generator,
    *,
    refine: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Fit one plane to (N, 3) points with plain RANSAC (inlier counting).

    ``iterations`` three-point hypotheses are drawn with :func:`sample_minimal_sets` and scored
    in chunks by one matrix product each; the first hypothesis with the most points closer than
    ``threshold_m`` wins. With ``refine`` its inliers are refitted by least squares and the
    inliers recomputed for the refitted plane.

    Returns the plane (4,) and the (N,) boolean inlier mask. Fewer than three points, or only
    degenerate samples, give :data:`INVALID_PLANE` and an all-false mask.
    """
    points = _check_points(points)
    _check_ransac_args(threshold_m, iterations)
    n = len(points)
    if n < 3:
        return INVALID_PLANE.copy(), np.zeros(n, bool)
    samples = sample_minimal_sets(rng, n, iterations)
    planes = plane_from_three_points(points[samples])
    chunk = max(1, _MAX_CHUNK_ELEMENTS // n)
    counts = np.concatenate([
        (plane_residuals(points, planes[start:start + chunk]) < threshold_m).sum(axis=1)
        for start in range(0, iterations, chunk)])
    best = planes[int(np.argmax(counts))]
    return _finish(points, best, threshold_m, refine)


def ransac_plane_naive(
    points: np.ndarray,
    threshold_m: float,
    iterations: int,
    rng: np.random.Generator,
    *,
    refine: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Loop twin of :func:`ransac_plane`: same samples, one hypothesis at a time."""
    points = _check_points(points)
    _check_ransac_args(threshold_m, iterations)
    n = len(points)
    if n < 3:
        return INVALID_PLANE.copy(), np.zeros(n, bool)
    samples = sample_minimal_sets(rng, n, iterations)
    best, best_count = INVALID_PLANE.copy(), -1
    for sample in samples:
        plane = plane_from_three_points_naive(points[sample][None])[0]
        count = int((plane_residuals_naive(points, plane) < threshold_m).sum())
        if count > best_count:
            best, best_count = plane, count
    return _finish(points, best, threshold_m, refine)


def _finish(
    points: np.ndarray, plane: np.ndarray, threshold_m: float, refine: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Inliers of ``plane``; with ``refine`` one least-squares refit on them first."""
    if not is_valid_plane(plane):
        return INVALID_PLANE.copy(), np.zeros(len(points), bool)
    inliers = plane_residuals(points, plane)[0] < threshold_m
    if refine and inliers.sum() >= 3:
        refit = fit_planes_batched(points[inliers][None], np.ones((1, int(inliers.sum()))))[0]
        if is_valid_plane(refit):
            plane = refit
            inliers = plane_residuals(points, plane)[0] < threshold_m
    return plane, inliers


def ransac_planes_batched(
    points: np.ndarray,
    lengths: np.ndarray,
    threshold_m: float,
    iterations: int,
    rng: np.random.Generator,
    *,
    refine: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """
    Run :func:`ransac_plane` independently on every cluster of a padded batch.

    ``points`` (B, P, 3) holds cluster ``b`` in rows ``[:lengths[b]]`` (the rest is padding
    and never an inlier). All clusters are scored together: residuals (B, H, P) are built by
    one batched product per chunk of hypotheses. Returns planes (B, 4) and the inlier mask
    (B, P). Clusters with fewer than three points get :data:`INVALID_PLANE` and no inliers.
    """
    points, lengths = _check_batch(points, lengths)
    _check_ransac_args(threshold_m, iterations)
    batch, size = points.shape[:2]
    valid = np.arange(size)[None, :] < lengths[:, None]
    points = np.where(valid[..., None], points, 0.0)  # padding may hold anything
    samples = sample_minimal_sets_batched(rng, lengths, iterations)
    planes = plane_from_three_points(points[np.arange(batch)[:, None, None], samples])  # (B, H, 4)
    planes[lengths < 3] = INVALID_PLANE
    chunk = max(1, _MAX_CHUNK_ELEMENTS // max(batch * size, 1))
    counts = np.empty((batch, iterations), np.int64)
    for start in range(0, iterations, chunk):
        part = planes[:, start:start + chunk]
        residual = np.einsum('bhk,bpk->bhp', part[..., :3], points)  # (B, h, P)
        residual = np.abs(residual + part[..., 3:], out=residual)
        counts[:, start:start + chunk] = ((residual < threshold_m) & valid[:, None, :]).sum(2)
    best = planes[np.arange(batch), np.argmax(counts, axis=1)]  # (B, 4)
    return _finish_batched(points, valid, best, threshold_m, refine)


def ransac_planes_batched_naive(
    points: np.ndarray,
    lengths: np.ndarray,
    threshold_m: float,
    iterations: int,
    rng: np.random.Generator,
    *,
    refine: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Loop twin of :func:`ransac_planes_batched`: same samples, one cluster at a time."""
    points, lengths = _check_batch(points, lengths)
    _check_ransac_args(threshold_m, iterations)
    batch, size = points.shape[:2]
    samples = sample_minimal_sets_batched(rng, lengths, iterations)
    planes = np.tile(INVALID_PLANE, (batch, 1))
    masks = np.zeros((batch, size), bool)
    for b in range(batch):
        n = int(lengths[b])
        if n < 3:
            continue
        cluster = points[b, :n]
        best, best_count = INVALID_PLANE.copy(), -1
        for sample in samples[b]:
            plane = plane_from_three_points_naive(cluster[sample][None])[0]
            count = int((plane_residuals_naive(cluster, plane) < threshold_m).sum())
            if count > best_count:
                best, best_count = plane, count
        plane, inliers = _finish(cluster, best, threshold_m, refine)
        planes[b], masks[b, :n] = plane, inliers
    return planes, masks


def _check_batch(points: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    points = np.asarray(points, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.int64).reshape(-1)
    if points.ndim != 3 or points.shape[2] != 3:
        raise ValueError(f'expected (B, P, 3) points, got shape {points.shape}')
    if len(lengths) != len(points):
        raise ValueError(f'lengths has {len(lengths)} entries for a batch of {len(points)}')
    if (lengths < 0).any() or (lengths > points.shape[1]).any():
        raise ValueError(f'lengths must lie in [0, {points.shape[1]}]')
    return points, lengths


def _finish_batched(
    points: np.ndarray, valid: np.ndarray, planes: np.ndarray, threshold_m: float,
    refine: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Batched :func:`_finish`: inliers, one weighted refit, inliers again."""
    def inliers_of(p: np.ndarray) -> np.ndarray:
        residual = np.abs(np.einsum('bk,bpk->bp', p[:, :3], points) + p[:, 3:])
        return cast(np.ndarray, (residual < threshold_m) & valid)

    inliers = inliers_of(planes)
    if refine:
        refit = fit_planes_batched(points, inliers.astype(np.float64))
        use = is_valid_plane(refit) & is_valid_plane(planes)
        planes = np.where(use[:, None], refit, planes)
        inliers = inliers_of(planes)
    return planes, inliers
