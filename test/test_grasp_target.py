"""The suction target rule and the per-cluster geometry it rests on (moransac_core.grasp)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from moransac_core.errors import ConfigError
from moransac_core.geometry.clusters import summarize_clusters
from moransac_core.geometry.transforms import rotation_to_quaternion
from moransac_core.grasp import (
    GraspConfig,
    select_grasp,
)


def _patch(rng: np.random.Generator, centre, u, v, size, n, noise=0.0005) -> np.ndarray:
    a, b = rng.uniform(-0.5, 0.5, (2, n)) * np.asarray(size)[:, None]
    points = np.asarray(centre) + np.outer(a, u) + np.outer(b, v)
    return points + rng.normal(0, noise, points.shape)


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Table at z = 0.8 (label 1), box tops at 0.7 (2) and 0.65 (3), a box side seen edge-on
    closer still (4), a tiny high patch (5) and unassigned clutter (0); camera looks down +z."""
    x, y, z = np.eye(3)
    parts = [
        (1, _patch(rng, (0, 0, 0.8), x, y, (0.6, 0.4), 4000)),
        (2, _patch(rng, (-0.1, 0, 0.7), x, y, (0.1, 0.1), 600)),
        (3, _patch(rng, (0.15, 0.05, 0.65), x, y, (0.08, 0.05), 500)),
        (4, _patch(rng, (0.0, -0.15, 0.55), x, z, (0.1, 0.05), 500)),
        (5, _patch(rng, (0.0, 0.1, 0.4), x, y, (0.01, 0.01), 20)),
        (0, rng.uniform(-0.3, 0.3, (300, 3)) + np.array([0, 0, 0.7])),
    ]
    xyz = np.concatenate([p for _, p in parts])
    labels = np.concatenate([np.full(len(p), label) for label, p in parts])
    order = rng.permutation(len(xyz))
    return xyz[order], labels[order]


def _naive_summary(xyz: np.ndarray, labels: np.ndarray, label: int):
    points = xyz[labels == label]
    centroid = points.mean(axis=0)
    _, s, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[2] if vt[2] @ centroid <= 0 else -vt[2]
    return centroid, normal, vt[0], s / np.sqrt(len(points))


def test_summary_matches_per_cluster_svd() -> None:
    xyz, labels = _scene(np.random.default_rng(0))
    clusters = summarize_clusters(xyz, labels)
    assert clusters.labels.tolist() == [1, 2, 3, 4, 5]
    assert clusters.counts.tolist() == [4000, 600, 500, 500, 20]
    for i, label in enumerate(clusters.labels):
        centroid, normal, major, sigma = _naive_summary(xyz, labels, label)
        assert np.allclose(clusters.centroids[i], centroid, atol=1e-9)
        assert np.allclose(clusters.normals[i], normal, atol=1e-6)
        assert abs(abs(clusters.rotations[i][:, 0] @ major) - 1) < 1e-6
        assert np.allclose(clusters.rms[i], sigma[2], atol=1e-7)
        assert np.allclose(clusters.extents[i], np.sqrt(12) * sigma[:2], rtol=1e-6)
        assert np.linalg.det(clusters.rotations[i]) == pytest.approx(1.0)
    assert np.allclose(clusters.extents[0], (0.6, 0.4), rtol=0.05)  # uniform patch sides
    d = clusters.planes[:, 3]
    assert np.allclose(np.einsum('ij,ij->i', clusters.normals, clusters.centroids) + d, 0)


@pytest.mark.parametrize('strategy', ['highest_centroid', 'seal_aware'])
def test_picks_the_cluster_farthest_above_the_table(strategy: str) -> None:
    xyz, labels = _scene(np.random.default_rng(1))
    selection = select_grasp(xyz, labels, GraspConfig(strategy=strategy))
    target = selection.best
    assert target is not None and selection.reason is None
    assert (target.cluster, selection.table_label) == (3, 1)  # not the side (4), not tiny 5
    if strategy == 'highest_centroid':
        assert np.allclose(target.point, xyz[labels == 3].mean(axis=0))
    else:  # a cup spot well inside the 8 x 5 cm top
        assert abs(target.point[0] - 0.15) < 0.04 - 0.015 and abs(target.point[1] - 0.05) < 0.01
    assert target.height_m == pytest.approx(0.15, abs=0.002)
    assert np.allclose(target.approach, (0, 0, 1), atol=0.01)  # into the surface, away
    assert np.allclose(target.normal, -target.approach)
    assert np.allclose(target.rotation[:, 2], target.approach)
    assert np.allclose(target.rotation.T @ target.rotation, np.eye(3), atol=1e-9)
    assert np.linalg.det(target.rotation) == pytest.approx(1.0)
    quaternion = rotation_to_quaternion(target.rotation)
    assert np.allclose(Rotation.from_quat(quaternion).as_matrix(), target.rotation, atol=1e-9)
    reasons = {s.label: s.reason for s in selection.skipped}
    assert 'tilted 90 deg' in reasons[4] and 'fewer than 200' in reasons[5]
    assert selection.candidates.cluster[0] == 3 and len(selection.candidates) >= 2


def test_tilt_and_size_limits_decide() -> None:
    xyz, labels = _scene(np.random.default_rng(2))
    target = select_grasp(xyz, labels, GraspConfig(max_tilt_deg=90.0)).best
    assert target is not None and target.cluster == 4  # the side is nearest the camera
    selection = select_grasp(xyz, labels, GraspConfig(min_cluster_points=10))
    assert selection.best.cluster == 3  # the 1 cm patch 5 is too small for the cup ...
    assert 'smaller than the cup (' in {s.label: s.reason for s in selection.skipped}[5]
    small_cup = GraspConfig(min_cluster_points=10, cup_radius_m=0.004)
    assert select_grasp(xyz, labels, small_cup).best.cluster == 5  # ... not for a small one
    selection = select_grasp(xyz, labels, GraspConfig(min_height_m=0.5))
    assert selection.best is None and 'all 4 clusters skipped' in selection.reason


def test_no_target_without_a_table_and_an_object() -> None:
    xyz, labels = _scene(np.random.default_rng(3))
    only_table = labels == 1
    selection = select_grasp(xyz[only_table], labels[only_table])
    assert selection.best is None and 'besides the table (label 1)' in selection.reason
    selection = select_grasp(np.zeros((0, 3)), np.zeros(0, int))
    assert selection.best is None and selection.table_label is None
    assert len(summarize_clusters(np.zeros((0, 3)), np.zeros(0, int))) == 0


def test_config_validation() -> None:
    for bad in ({'min_cluster_points': 2}, {'max_tilt_deg': 91.0}, {'min_height_m': -1.0},
                {'min_cluster_points': True}, {'strategy': 'closest'}, {'cup_radius_m': 0.0},
                {'max_rim_step_m': -1.0}, {'edge_weight': float('nan')}):
        with pytest.raises(ConfigError):
            GraspConfig(**bad)


def test_quaternion_against_scipy() -> None:
    rng = np.random.default_rng(4)
    matrices = Rotation.random(200, random_state=rng).as_matrix()
    special = [np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    for R in [*matrices, *special]:
        q = rotation_to_quaternion(R)
        expected = Rotation.from_matrix(R).as_quat()
        assert q[3] >= 0 and np.isclose(np.linalg.norm(q), 1)
        assert np.allclose(q, expected, atol=1e-9) or np.allclose(q, -expected, atol=1e-9)


@pytest.mark.parametrize('strategy', ['highest_centroid', 'seal_aware'])
def test_a_high_surface_beside_the_table_is_not_a_target(strategy: str) -> None:
    rng = np.random.default_rng(5)
    xyz, labels = _scene(rng)
    x, y = np.eye(3)[:2]
    chair = _patch(rng, (0.5, 0.0, 0.6), x, y, (0.15, 0.15), 2000)  # higher than any box
    xyz = np.concatenate([xyz, chair])
    labels = np.concatenate([labels, np.full(len(chair), 6)])
    # The table in two pieces (as objects cut it): box 3 lies over the smaller one.
    labels[(labels == 1) & (xyz[:, 0] > 0.1)] = 8
    selection = select_grasp(xyz, labels, GraspConfig(strategy=strategy))
    assert selection.table_label == 1
    assert selection.best.cluster == 3
    assert {s.label: s.reason for s in selection.skipped}[6] == 'not over the table'
    anywhere = GraspConfig(strategy=strategy, over_table_only=False)
    assert select_grasp(xyz, labels, anywhere).best.cluster == 6
