"""The merge of MO-RANSAC's post-processing (Algorithm 2): fast against naive, and behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from moransac_core.errors import ConfigError
from moransac_core.geometry.planes import fit_plane_svd
from moransac_core.geometry.ransac import INVALID_PLANE
from moransac_core.inference.merge import (
    MergeConfig,
    MergeResult,
    merge_clusters,
    merge_clusters_naive,
)
from moransac_core.jit import NO_JIT_ENV


def patch(rng: np.random.Generator, origin: tuple[float, float, float],
          size: tuple[float, float], count: int = 60, noise_m: float = 0.002,
          axes: tuple[int, int] = (0, 1)) -> np.ndarray:
    """Points (count, 3) on an axis-aligned rectangle from ``origin``, noisy across it."""
    points = np.tile(np.asarray(origin, dtype=np.float64), (count, 1))
    for axis, extent in zip(axes, size, strict=True):
        points[:, axis] += rng.uniform(0, extent, count)
    normal_axis = ({0, 1, 2} - set(axes)).pop()
    points[:, normal_axis] += rng.normal(0, noise_m, count)
    return points


def clusters(*point_sets: np.ndarray, rng: np.random.Generator | None = None,
             tilt: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stack point sets as clusters 0..K-1 with their SVD planes (normals tilted a little)."""
    xyz = np.concatenate(point_sets)
    labels = np.concatenate([np.full(len(p), k) for k, p in enumerate(point_sets)])
    planes = []
    for points in point_sets:
        plane = fit_plane_svd(points)
        if rng is not None and tilt:
            plane[:3] += rng.normal(0, tilt, 3)
            plane[:3] /= np.linalg.norm(plane[:3])
            plane[3] = -plane[:3] @ points.mean(axis=0)
        planes.append(plane)
    return xyz, labels, np.array(planes)


def random_scene(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Build small clusters that merge in chains, and others that must not.

    Sub-clusters of a curved strip (a chain whose merging stops somewhere), two parallel
    planes 1 cm apart, a box top and side, shuffled ids, a few unassigned points; parts.
    """
    rng = np.random.default_rng(seed)
    sets = []
    curvature = rng.uniform(0.5, 3.0)
    for step in range(8):
        x = rng.uniform(0, 0.04, 30) + 0.04 * step - 0.16
        y = rng.uniform(0, 0.04, 30)
        sets.append(np.column_stack([x, y, 1 + curvature * x ** 2 + rng.normal(0, 0.001, 30)]))
    for offset in (0.0, 0.01):
        for step in range(3):
            sets.append(patch(rng, (0.04 * step, 0.1, 0.9 + offset), (0.04, 0.04), 30, 0.001))
    for step in range(3):
        sets.append(patch(rng, (0.2 + 0.03 * step, -0.1, 0.95), (0.03, 0.03), 30, 0.001))
        sets.append(patch(rng, (0.2 + 0.03 * step, -0.07, 0.95), (0.03, 0.03), 30, 0.001,
                          axes=(0, 2)))
    xyz, labels, planes = clusters(*sets, rng=rng, tilt=0.01)
    labels[rng.random(len(labels)) < 0.05] = -1
    permutation = rng.permutation(len(planes))
    labels = np.where(labels >= 0, permutation[np.maximum(labels, 0)], -1)
    planes = planes[np.argsort(permutation)]
    return xyz, labels, planes, rng.integers(0, 3, len(planes))


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two group labelings of the same clusters are equal up to renaming."""
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


# --- fast against naive ---------------------------------------------------------------------


@pytest.fixture(params=['compiled', 'numpy'])
def kernels(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Run a test with the compiled tests of the fast merge, then with their numpy twins."""
    if request.param == 'numpy':
        monkeypatch.setenv(NO_JIT_ENV, '1')
    return request.param


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('neighbours', [2, 5])
@pytest.mark.parametrize('two_stage', [False, True])
def test_fast_merge_gives_the_naive_partition(seed: int, neighbours: int,
                                              two_stage: bool, kernels: str) -> None:
    xyz, labels, planes, part = random_scene(seed)
    config = MergeConfig(graph_neighbours=neighbours, max_gap_m=0.015, plane_distance_m=0.004)
    cluster_part = part if two_stage else None
    fast = merge_clusters(xyz, labels, planes, config, cluster_part=cluster_part)
    naive = merge_clusters_naive(xyz, labels, planes, config, cluster_part=cluster_part)
    assert same_partition(fast.group, naive.group)
    np.testing.assert_array_equal(fast.group, naive.group)  # the same numbering, too
    np.testing.assert_allclose(fast.planes, naive.planes, atol=1e-9)
    assert fast.merges == naive.merges == len(planes) - fast.num_groups
    # Non-trivial: some clusters merge, in chains, and not everything does.
    sizes = np.bincount(fast.group)
    assert sizes.max() >= 3 and fast.num_groups >= 5


def test_fast_merge_gives_the_naive_partition_for_large_clusters(kernels: str) -> None:
    # Clusters of 500 points take the kd-tree path of the distance test (numpy; the compiled
    # pair loop otherwise), and merged groups of more than 2048 points the early-exit path of
    # the plane fraction.
    rng = np.random.default_rng(7)
    strips = [patch(rng, (0.05 * k, 0.0, 1.0), (0.05, 0.2), 500) for k in range(6)]
    slope = [np.column_stack([x, y, 1.0 + 0.3 * (x - 0.3) + rng.normal(0, 0.002, 500)])
             for k in range(3)
             for x, y in [(rng.uniform(0.3, 0.4, 500), rng.uniform(0.05 * k, 0.05 * k + 0.05,
                                                                    500))]]
    xyz, labels, planes = clusters(*strips, *slope, rng=rng, tilt=0.005)
    config = MergeConfig(graph_neighbours=2)
    fast = merge_clusters(xyz, labels, planes, config)
    naive = merge_clusters_naive(xyz, labels, planes, config)
    np.testing.assert_array_equal(fast.group, naive.group)
    assert np.bincount(fast.group).max() >= 5  # a chain of at least 5 strips (2500 points)


def test_result_numbers_groups_by_smallest_cluster_and_relabels() -> None:
    rng = np.random.default_rng(0)
    far = patch(rng, (1.0, 0.0, 1.0), (0.05, 0.05))
    a, b = patch(rng, (0, 0, 1), (0.05, 0.05)), patch(rng, (0.05, 0, 1), (0.05, 0.05))
    xyz, labels, planes = clusters(far, a, b)
    result = merge_clusters(xyz, labels, planes)
    np.testing.assert_array_equal(result.group, [0, 1, 1])
    np.testing.assert_array_equal(result.relabel(np.array([2, -1, 0])), [1, -1, 0])
    np.testing.assert_allclose(result.planes[0], planes[0])  # a single cluster keeps its own


# --- behaviour ------------------------------------------------------------------------------


def test_merge_joins_two_halves_of_one_plane() -> None:
    rng = np.random.default_rng(1)
    left = patch(rng, (-0.1, 0.0, 0.8), (0.1, 0.1), 200)
    right = patch(rng, (0.0, 0.0, 0.8), (0.1, 0.1), 200)
    result = merge_clusters(*clusters(left, right))
    assert result.num_groups == 1 and result.merges == 1
    plane = result.planes[0]
    np.testing.assert_allclose(plane[:3], [0, 0, -1], atol=0.02)  # faces the camera
    assert abs(plane[3] - 0.8) < 0.002


def test_merge_keeps_parallel_planes_two_centimetres_apart() -> None:
    rng = np.random.default_rng(2)
    table = patch(rng, (-0.1, 0.0, 0.8), (0.1, 0.1), 200)
    step = patch(rng, (0.0, 0.0, 0.78), (0.1, 0.1), 200)  # a thin book beside it
    # The gap threshold (0.2 m) would allow it; the plane test keeps them apart.
    result = merge_clusters(*clusters(table, step))
    assert result.num_groups == 2


def test_coplanar_box_tops_merge_only_when_beta_allows() -> None:
    rng = np.random.default_rng(3)
    top_a = patch(rng, (-0.15, 0.0, 0.7), (0.08, 0.08), 150)
    top_b = patch(rng, (0.0, 0.0, 0.7), (0.08, 0.08), 150)  # 7 cm apart, same height
    data = clusters(top_a, top_b)
    assert merge_clusters(*data, MergeConfig(max_gap_m=0.02)).num_groups == 2
    assert merge_clusters(*data).num_groups == 1  # the default, the paper's 0.2 m


def test_box_faces_stay_apart_and_table_halves_join_across_parts() -> None:
    rng = np.random.default_rng(4)
    table_a = patch(rng, (-0.2, -0.2, 0.0), (0.2, 0.4), 300)
    table_b = patch(rng, (0.0, -0.2, 0.0), (0.2, 0.4), 300)
    top = patch(rng, (0.25, 0.0, 0.1), (0.1, 0.1), 100)
    side = patch(rng, (0.25, 0.0, 0.0), (0.1, 0.1), 100, axes=(0, 2))
    xyz, labels, planes = clusters(table_a, table_b, top, side)
    xyz += [0, 0, 1]  # in front of the camera
    planes[:, 3] -= planes[:, 2]
    part = np.array([0, 1, 2, 2])
    result = merge_clusters(xyz, labels, planes, cluster_part=part)
    np.testing.assert_array_equal(result.group, [0, 0, 1, 2])


def test_relinking_joins_table_pieces_that_clutter_cuts_apart() -> None:
    # Two pieces of one table 15 cm apart, three sub-clusters each, with a box top between
    # them in twelve small sub-clusters: each table sub-cluster's 3 nearest centroids are its
    # own piece's and the box's, never the other piece's.
    rng = np.random.default_rng(6)
    left = [patch(rng, (-0.3 + 0.067 * k, 0.0, 1.0), (0.067, 0.2), 200) for k in range(3)]
    right = [patch(rng, (0.05 + 0.067 * k, 0.0, 1.0), (0.067, 0.2), 200) for k in range(3)]
    box = [patch(rng, (-0.1 + 0.025 * i, 0.05 + 0.05 * j, 0.95), (0.025, 0.05), 40)
           for i in range(6) for j in range(2)]
    xyz, labels, planes = clusters(*left, *right, *box)
    for relink_rounds, table_groups in ((0, 2), (1, 1), (3, 1)):
        config = MergeConfig(graph_neighbours=3, max_gap_m=0.2, relink_rounds=relink_rounds)
        for merge in (merge_clusters, merge_clusters_naive):
            group = merge(xyz, labels, planes, config).group
            assert len(set(group[:6])) == table_groups, (merge.__name__, relink_rounds)
            assert set(group[:6]).isdisjoint(group[6:])  # the box top stays its own


def test_clusters_without_points_or_plane_are_harmless() -> None:
    rng = np.random.default_rng(5)
    a, b = patch(rng, (0, 0, 1), (0.05, 0.05)), patch(rng, (0.05, 0, 1), (0.05, 0.05))
    xyz, labels, planes = clusters(a, b)
    planes = np.vstack([planes, INVALID_PLANE, INVALID_PLANE])
    labels[:3] = 2  # cluster 2 has three points but no plane; cluster 3 no points
    for merge in (merge_clusters, merge_clusters_naive):
        result = merge(xyz, labels, planes)
        assert result.group[3] == result.num_groups - 1 and result.group[0] == result.group[1]
    empty = merge_clusters(np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros((0, 4)))
    assert isinstance(empty, MergeResult) and empty.num_groups == 0


@pytest.mark.parametrize(('changes', 'field'), [
    ({'graph_neighbours': 0}, 'graph_neighbours'),
    ({'graph_neighbours': True}, 'graph_neighbours'),
    ({'relink_rounds': -1}, 'relink_rounds'),
    ({'max_gap_m': 0.0}, 'max_gap_m'),
    ({'plane_distance_m': float('inf')}, 'plane_distance_m'),
    ({'min_plane_fraction': 1.0}, 'min_plane_fraction'),
])
def test_merge_config_rejects_bad_values(changes: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        MergeConfig(**changes)


def test_merge_rejects_bad_input() -> None:
    xyz = np.zeros((4, 3))
    with pytest.raises(ValueError, match='labels'):
        merge_clusters(xyz, np.array([0, 1, 2, 5]), np.zeros((3, 4)))
    with pytest.raises(ValueError, match='planes'):
        merge_clusters(xyz, np.zeros(4, np.int64), np.zeros((3, 3)))
    with pytest.raises(ValueError, match='cluster_part'):
        merge_clusters(xyz, np.zeros(4, np.int64), np.zeros((1, 4)), cluster_part=[0, 1])
