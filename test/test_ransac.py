"""The RANSAC primitives: fast ops equal their naive twins, and RANSAC finds planes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from moransac_core.geometry.ransac import (
    INVALID_PLANE,
    fit_planes_batched,
    fit_planes_batched_naive,
    is_valid_plane,
    plane_from_three_points,
    plane_from_three_points_naive,
    plane_residuals,
    plane_residuals_naive,
    ransac_plane,
    ransac_plane_naive,
    ransac_planes_batched,
    ransac_planes_batched_naive,
    required_iterations,
    sample_minimal_sets,
    sample_minimal_sets_batched,
)


def noisy_plane(
    rng: np.random.Generator, count: int, normal: np.ndarray, offset: float, noise_m: float,
) -> np.ndarray:
    """Points on ``normal . x + offset = 0`` (unit normal) within a 1 m square, with noise."""
    normal = normal / np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a, b = rng.uniform(-0.5, 0.5, (2, count))
    return (-offset * normal + a[:, None] * u + b[:, None] * v
            + noise_m * rng.standard_normal((count, 1)) * normal)


def angle_deg(n1: np.ndarray, n2: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(n1 @ n2)))))


def test_plane_from_three_points_matches_naive_and_flags_degenerate() -> None:
    rng = np.random.default_rng(0)
    triplets = rng.normal(size=(200, 3, 3))
    triplets[5] = [[0, 0, 1], [1, 1, 2], [2, 2, 3]]  # collinear
    triplets[9, 2] = triplets[9, 0]  # repeated point
    fast = plane_from_three_points(triplets)
    np.testing.assert_allclose(fast, plane_from_three_points_naive(triplets), atol=1e-12)
    assert not is_valid_plane(fast[5]) and not is_valid_plane(fast[9])
    assert is_valid_plane(np.delete(fast, [5, 9], axis=0)).all()
    good = np.delete(np.arange(200), [5, 9])
    np.testing.assert_allclose(np.linalg.norm(fast[good, :3], axis=1), 1.0)
    assert (fast[good, 3] >= 0).all()  # faces the camera
    # The three points lie on their plane.
    lie = np.einsum('hk,hpk->hp', fast[good, :3], triplets[good]) + fast[good, 3:]
    np.testing.assert_allclose(lie, 0.0, atol=1e-9)
    batched = plane_from_three_points(triplets.reshape(4, 50, 3, 3))
    np.testing.assert_array_equal(batched.reshape(200, 4), fast)


def test_plane_residuals_matches_naive_and_invalid_planes_are_infinitely_far() -> None:
    rng = np.random.default_rng(1)
    points = rng.normal(size=(60, 3))
    planes = plane_from_three_points(rng.normal(size=(7, 3, 3)))
    np.testing.assert_allclose(plane_residuals(points, planes),
                               plane_residuals_naive(points, planes), atol=1e-12)
    assert np.isinf(plane_residuals(points, INVALID_PLANE)).all()
    r32 = plane_residuals(points.astype(np.float32), planes)
    assert r32.dtype == np.float32
    np.testing.assert_allclose(r32, plane_residuals_naive(points, planes), atol=1e-5)


def test_fit_planes_batched_matches_naive_including_padding_and_degenerate() -> None:
    rng = np.random.default_rng(2)
    points = rng.normal(size=(5, 40, 3))
    weights = rng.random((5, 40))
    weights[1, 2:] = 0.0  # only two weighted points
    points[2] = np.outer(np.linspace(0, 1, 40), [1.0, 2.0, 3.0])  # collinear
    points[3] = noisy_plane(rng, 40, np.array([0.2, -0.3, 1.0]), 0.7, 0.0)
    fast = fit_planes_batched(points, weights)
    slow = fit_planes_batched_naive(points, weights)
    assert not is_valid_plane(fast[1]) and not is_valid_plane(fast[2])
    np.testing.assert_allclose(fast[[0, 3, 4]], slow[[0, 3, 4]], atol=1e-9)
    np.testing.assert_array_equal(fast[[1, 2]], slow[[1, 2]])
    np.testing.assert_allclose(fast[3, :3], np.array([0.2, -0.3, 1.0]) / np.linalg.norm(
        [0.2, -0.3, 1.0]), atol=1e-9)


def test_sample_minimal_sets_are_distinct_in_range_and_uniform() -> None:
    rng = np.random.default_rng(3)
    samples = sample_minimal_sets(rng, 7, 20000)
    assert samples.shape == (20000, 3) and samples.min() >= 0 and samples.max() < 7
    ordered = np.sort(samples, axis=1)
    assert (np.diff(ordered, axis=1) > 0).all()
    counts = np.bincount(samples.ravel(), minlength=7) / samples.size
    np.testing.assert_allclose(counts, 1 / 7, atol=0.01)
    # Every one of the 35 subsets of size 3 appears about equally often.
    codes = ordered @ np.array([49, 7, 1])
    freq = np.unique(codes, return_counts=True)[1]
    assert len(freq) == 35 and freq.min() > 0.7 * 20000 / 35
    batched = sample_minimal_sets_batched(rng, np.array([3, 2, 100]), 50)
    assert (np.sort(batched[0], axis=1) == [0, 1, 2]).all()
    assert (batched[1] == 0).all()  # too few points: all-zero placeholder
    assert batched[2].max() < 100


def test_required_iterations_matches_the_formula() -> None:
    # log(0.01) / log(1 - 0.5 ** 3) = 34.49
    assert required_iterations(0.5, 3, 0.99, 10000) == 35
    assert required_iterations(0.0, 3, 0.99, 123) == 123
    assert required_iterations(1.0, 3, 0.99, 123) == 1
    assert required_iterations(0.01, 3, 0.99, 500) == 500
    with pytest.raises(ValueError, match='confidence'):
        required_iterations(0.5, 3, 1.0, 10)


def test_ransac_plane_matches_naive_and_recovers_the_plane() -> None:
    rng = np.random.default_rng(4)
    normal = np.array([0.1, -0.6, -0.8])
    inliers = noisy_plane(rng, 300, normal, 0.9, 0.002)
    outliers = rng.uniform(-1, 1, (200, 3))
    points = np.concatenate([inliers, outliers])
    fast_plane, fast_mask = ransac_plane(points, 0.008, 100, np.random.default_rng(9))
    slow_plane, slow_mask = ransac_plane_naive(points, 0.008, 100, np.random.default_rng(9))
    np.testing.assert_allclose(fast_plane, slow_plane, atol=1e-9)
    np.testing.assert_array_equal(fast_mask, slow_mask)
    assert angle_deg(fast_plane[:3], normal / np.linalg.norm(normal)) < 1.0
    assert fast_mask[:300].mean() > 0.98
    assert fast_mask[300:].mean() < 0.05


def test_ransac_plane_handles_too_few_and_degenerate_points() -> None:
    rng = np.random.default_rng(5)
    plane, mask = ransac_plane(np.zeros((2, 3)), 0.01, 10, rng)
    assert not is_valid_plane(plane) and mask.shape == (2,) and not mask.any()
    line = np.outer(np.linspace(0, 1, 20), [1.0, 1.0, 0.0])
    plane, mask = ransac_plane(line, 0.01, 10, rng)
    assert not is_valid_plane(plane) and not mask.any()
    with pytest.raises(ValueError, match='threshold_m'):
        ransac_plane(line, 0.0, 10, rng)


def test_ransac_planes_batched_matches_naive_on_ragged_clusters() -> None:
    rng = np.random.default_rng(6)
    size = 150
    lengths = np.array([150, 80, 2, 0, 40])
    points = np.full((5, size, 3), np.nan)  # padding must never matter
    for b, n in enumerate(lengths):
        normal = rng.normal(size=3)
        cluster = noisy_plane(rng, n, normal, 0.5 + b, 0.002)
        cluster[: n // 4] = rng.uniform(-1, 1, (n // 4, 3))
        points[b, :n] = cluster
    fast_planes, fast_masks = ransac_planes_batched(
        points, lengths, 0.01, 60, np.random.default_rng(11))
    slow_planes, slow_masks = ransac_planes_batched_naive(
        points, lengths, 0.01, 60, np.random.default_rng(11))
    np.testing.assert_array_equal(fast_masks, slow_masks)
    valid = is_valid_plane(slow_planes)
    assert valid.tolist() == [True, True, False, False, True]
    np.testing.assert_allclose(fast_planes[valid], slow_planes[valid], atol=1e-9)
    assert not fast_masks[2:4].any()
    assert not fast_masks[1, 80:].any()
    for b in (0, 1, 4):  # the planar three quarters are found
        n = lengths[b]
        assert fast_masks[b, n // 4:n].mean() > 0.95
