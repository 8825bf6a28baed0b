"""The neighbour ops of the DPC network against their naive twins, and the hierarchy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from moransac_core.model import ops
from moransac_core.model.config import DPCConfig

SMALL = DPCConfig(sa_centroids=(256, 64, 16, 8), sa_neighbours=(16, 16, 8, 4),
                  sa_radius_units=(0.6, 1.2, 2.4, 4.8))


def scene(rng: np.random.Generator, n: int) -> np.ndarray:
    """A table (z = 0) with two box tops and a wall, in network units, with 0.01 noise."""
    xyz = np.column_stack([rng.uniform(-5, 5, n), rng.uniform(-4, 4, n), np.zeros(n)])
    part = rng.integers(0, 4, n)
    xyz[part == 1, 2] = 1.0
    xyz[part == 1, :2] = xyz[part == 1, :2] * 0.2 + [1.5, 1.0]
    xyz[part == 2, 2] = 1.5
    xyz[part == 2, :2] = xyz[part == 2, :2] * 0.15 - [2.0, 1.0]
    xyz[part == 3] = np.column_stack([xyz[part == 3, 0], np.full((part == 3).sum(), 4.0),
                                      rng.uniform(0, 3, (part == 3).sum())])
    return xyz + rng.normal(scale=0.01, size=xyz.shape)


def distances(query: np.ndarray, ref: np.ndarray, index: np.ndarray) -> np.ndarray:
    return np.linalg.norm(ref[index] - query[:, None, :], axis=-1)


# --- farthest point sampling --------------------------------------------------------------


@pytest.mark.parametrize('start', [0, 17, 1999])
def test_fps_starts_at_start_with_distinct_deterministic_indices(start: int) -> None:
    xyz = scene(np.random.default_rng(0), 2000)
    index = ops.farthest_point_sample(xyz, 300, start=start)
    assert index.dtype == np.int64 and index.shape == (300,)
    assert index[0] == start
    assert len(np.unique(index)) == 300
    np.testing.assert_array_equal(index, ops.farthest_point_sample(xyz, 300, start=start))


@pytest.mark.parametrize('k', [8, 64, 500])
def test_fps_covering_radius_close_to_exact_fps(k: int) -> None:
    xyz = scene(np.random.default_rng(1), 3000)
    fast = ops.covering_radius(xyz, ops.farthest_point_sample(xyz, k, start=5))
    exact = ops.covering_radius(xyz, ops.farthest_point_sample_naive(xyz, k, start=5))
    assert fast <= 1.5 * exact
    assert exact <= 1.5 * fast


def test_fpsample_bucket_is_exact_fps_from_its_own_first_point() -> None:
    # What the docstring of farthest_point_sample relies on (fpsample 1.0.2).
    import fpsample

    xyz = scene(np.random.default_rng(2), 2000).astype(np.float32)
    raw = np.asarray(fpsample.bucket_fps_kdline_sampling(xyz, 200, 3, start_idx=0), np.int64)
    np.testing.assert_array_equal(raw, ops.farthest_point_sample_naive(xyz, 200, int(raw[0])))


def test_fps_naive_is_greedy_farthest() -> None:
    xyz = np.array([[0.0, 0, 0], [1, 0, 0], [10, 0, 0], [3, 0, 0], [6, 0, 0]])
    np.testing.assert_array_equal(ops.farthest_point_sample_naive(xyz, 4, 0), [0, 2, 4, 3])


def test_fps_on_duplicated_points_returns_distinct_indices() -> None:
    rng = np.random.default_rng(3)
    distinct = scene(rng, 50)
    xyz = np.concatenate([distinct] * 4)  # a padded cloud: 200 points, 50 positions
    for sample in (ops.farthest_point_sample, ops.farthest_point_sample_naive):
        index = sample(xyz, 120, start=3)
        assert index[0] == 3
        assert len(np.unique(index)) == 120
        # Every position before (almost) any repeat: the fast op may put start in front of a
        # sample that begins at a copy of it.
        assert len(np.unique(index[:51] % 50)) == 50


def test_fps_tiny_and_whole_clouds() -> None:
    xyz = scene(np.random.default_rng(4), 100)
    np.testing.assert_array_equal(ops.farthest_point_sample(xyz, 1, start=9), [9])
    everything = ops.farthest_point_sample(xyz, 100)
    np.testing.assert_array_equal(np.sort(everything), np.arange(100))
    np.testing.assert_array_equal(ops.farthest_point_sample(xyz[:5], 4, 2),
                                  ops.farthest_point_sample_naive(xyz[:5], 4, 2))


@pytest.mark.parametrize(('xyz', 'k', 'start', 'match'), [
    (np.zeros((10, 3)), 0, 0, 'k must be'),
    (np.zeros((10, 3)), 11, 0, 'k must be'),
    (np.zeros((10, 3)), 2, 10, 'start must be'),
    (np.zeros((10, 2)), 2, 0, r'shape \(N, 3\)'),
    (np.full((10, 3), np.nan), 2, 0, 'NaN'),
])
def test_fps_rejects_bad_input(xyz: np.ndarray, k: int, start: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ops.farthest_point_sample(xyz, k, start)


# --- kNN, ball query, 3-NN ----------------------------------------------------------------


@pytest.mark.parametrize('k', [1, 3, 32])
def test_knn_matches_naive(k: int) -> None:
    rng = np.random.default_rng(5)
    ref, query = scene(rng, 1500), scene(rng, 300)
    fast, naive = ops.knn(query, ref, k), ops.knn_naive(query, ref, k)
    assert fast.dtype == np.int64 and fast.shape == (300, k)
    np.testing.assert_allclose(distances(query, ref, fast), distances(query, ref, naive),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.sort(fast, axis=1), np.sort(naive, axis=1))


def test_knn_rejects_k_above_ref_size() -> None:
    with pytest.raises(ValueError, match='k must be'):
        ops.knn(np.zeros((2, 3)), np.zeros((4, 3)), 5)


def test_ball_query_matches_naive_and_pads_with_nearest() -> None:
    rng = np.random.default_rng(6)
    ref = scene(rng, 1500)
    query = np.concatenate([ref[:200], [[50.0, 50.0, 50.0]]])  # the last is far from all
    fast = ops.ball_query(query, ref, 16, radius=0.4)
    np.testing.assert_array_equal(fast, ops.ball_query_naive(query, ref, 16, radius=0.4))
    dist = distances(query, ref, fast)
    assert (dist[:-1] < 0.4).all()
    assert (fast[:-1] == fast[:-1, :1]).any(), 'some sparse queries must have been padded'
    np.testing.assert_array_equal(fast[-1], ops.knn(query[-1:], ref, 1)[0, 0])


def test_three_nn_weights_match_naive() -> None:
    rng = np.random.default_rng(7)
    ref, query = scene(rng, 400), scene(rng, 2000)
    index, weight = ops.three_nn_interpolate_weights(query, ref)
    naive_index, naive_weight = ops.three_nn_interpolate_weights_naive(query, ref)
    assert index.shape == weight.shape == (2000, 3) and weight.dtype == np.float32
    np.testing.assert_allclose(distances(query, ref, index),
                               distances(query, ref, naive_index), rtol=0, atol=1e-12)
    np.testing.assert_allclose(weight, naive_weight, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(weight.sum(axis=1), 1.0, rtol=1e-6)
    assert (np.diff(weight, axis=1) <= 1e-7).all(), 'nearest first, so weights decrease'


def test_three_nn_weight_of_a_coincident_point_is_one() -> None:
    ref = scene(np.random.default_rng(8), 50)
    index, weight = ops.three_nn_interpolate_weights(ref[:5], ref)
    np.testing.assert_array_equal(index[:, 0], np.arange(5))
    np.testing.assert_allclose(weight[:, 0], 1.0, atol=1e-6)
    with pytest.raises(ValueError, match='at least 3'):
        ops.three_nn_interpolate_weights(ref, ref[:2])


# --- hierarchy ----------------------------------------------------------------------------


@pytest.mark.parametrize('grouping', ['knn', 'ball'])
def test_hierarchy_levels_agree_with_naive_ops(grouping: str) -> None:
    config = DPCConfig(**{**SMALL.to_dict(), 'grouping': grouping})
    xyz = scene(np.random.default_rng(9), 1024)
    h = ops.build_hierarchy(xyz, config)
    assert h.batch_size == 1 and h.level_sizes == (1024, 256, 64, 16, 8)
    level = xyz
    for i, (size, neighbours, radius) in enumerate(zip(
            config.sa_centroids, config.sa_neighbours, config.sa_radius_units, strict=True)):
        sample = h.sample_index[i][0].numpy()
        group = h.group_index[i][0].numpy()
        assert sample[0] == 0 and len(np.unique(sample)) == size
        centres = level[sample]
        np.testing.assert_array_equal(group[:, 0], sample)  # the centroid is its own nearest
        if grouping == 'knn':
            naive = ops.knn_naive(centres, level, neighbours)
        else:
            naive = ops.ball_query_naive(centres, level, neighbours, radius)
        np.testing.assert_allclose(distances(centres, level, group),
                                   distances(centres, level, naive), atol=1e-12)
        naive_index, naive_weight = ops.three_nn_interpolate_weights_naive(level, centres)
        np.testing.assert_allclose(distances(level, centres, h.interp_index[i][0].numpy()),
                                   distances(level, centres, naive_index), atol=1e-12)
        np.testing.assert_allclose(h.interp_weight[i][0].numpy(), naive_weight, atol=1e-6)
        level = centres


def test_hierarchy_stack_and_checks() -> None:
    rng = np.random.default_rng(10)
    a, b = (ops.build_hierarchy(scene(rng, 512), SMALL) for _ in range(2))
    both = ops.Hierarchy.stack([a, b])
    assert both.batch_size == 2 and both.level_sizes == a.level_sizes
    assert torch.equal(both.group_index[1][1], b.group_index[1][0])
    assert both.to('cpu').level_sizes == a.level_sizes
    with pytest.raises(ValueError, match='equal level sizes'):
        ops.Hierarchy.stack([a, ops.build_hierarchy(scene(rng, 600), SMALL)])
    with pytest.raises(ValueError, match='expected'):
        ops.Hierarchy(a.sample_index, a.group_index, a.interp_index,
                      (a.interp_weight[0][:, :10], *a.interp_weight[1:]))
    with pytest.raises(ValueError, match='at least 256'):
        ops.build_hierarchy(scene(rng, 255), SMALL)
